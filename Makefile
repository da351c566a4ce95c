# rotor: `make reproduce` and `make test` do all set-up on a fresh machine.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
ROTOR := $(VENV)/bin/rotor
STAMP := $(VENV)/.installed-stamp
RESULTS ?= results
# one BLAS thread per process: several processes share the two cores
export OPENBLAS_NUM_THREADS ?= 1
export MPLBACKEND ?= Agg

.PHONY: all install reproduce chain test test-fast fuzz test-latest lock golden bench lint clean help \
        check-golden ci screenshot bench-diagnose bench-identify bench-robust
all: reproduce

help:
	@echo "make reproduce  - install, then run the whole chain on the bundled rigs"
	@echo "make test       - install, then run the tests (in parallel, all of them)"
	@echo "make test-fast  - the tests without the slow end-to-end ones (the edit loop)"
	@echo "make check-golden - reproduce, then diff the key metrics with results/golden/"
	@echo "make golden     - reproduce, then make this run's metrics the golden copy"
	@echo "make lock       - re-resolve requirements.lock from the ranges in pyproject.toml"
	@echo "make test-latest - the tests in a separate venv with the newest allowed versions"
	@echo "make bench      - install, then run the benchmarks"
	@echo "make bench-diagnose / bench-identify / bench-robust - one stage's randomised benchmark"
	@echo "make lint       - ruff"

# The environment comes from the lock file (exact versions and hashes); `make lock` refreshes it
# from the ranges in pyproject.toml, `make test-latest` tries the newest versions they allow.
LOCK := requirements.lock
BENCH_LOCK := requirements-bench.lock
$(STAMP): pyproject.toml $(LOCK)
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --no-cache-dir --require-hashes -r $(LOCK)
	$(VENV)/bin/pip install --quiet --no-cache-dir --no-deps --no-build-isolation -e .
	touch $@

# the package's bytecode: the editable install leaves it to the first import, which does not
# write it where PYTHONDONTWRITEBYTECODE is set; every `rotor` command then compiles its modules
# again (0.1 s of `rotor synth hinf`'s 1.3 s). compileall rewrites only what changed; a source
# newer than its bytecode is compiled again at import, as always
PYC := $(VENV)/.bytecode-stamp
$(PYC): $(STAMP) $(wildcard rotorcli/*.py rotorcli/*/*.py)
	$(PY) -m compileall -q rotorcli
	touch $@

install: $(PYC)

include pipelines/case_study.mk
include pipelines/thesis_rig.mk
include pipelines/overhung_rig.mk

# the three rigs' chains are independent: run them on every core (JOBS), each job's output kept together
JOBS ?= $(shell nproc 2>/dev/null || echo 2)
reproduce: $(PYC)
	$(MAKE) --no-print-directory -j$(JOBS) --output-sync=target chain
	@echo "reproduction complete: see $(RESULTS)/"
chain: case_study thesis_rig overhung_rig $(RESULTS)/report.html

# tests run on every core (pytest-xdist); `-m "not slow"` leaves out the end-to-end ones
PYTEST_WORKERS ?= auto
test: $(PYC)
	$(PY) -m pytest -n $(PYTEST_WORKERS) --dist worksteal

# the fuzz suites with many more examples than `make test` runs (counts in results/fuzz_*.json)
FUZZ_EXAMPLES ?= 200
fuzz: $(PYC)
	@mkdir -p $(RESULTS)
	ROTOR_FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) ROTOR_FUZZ_STATS=$(RESULTS)/fuzz_config.json \
	  $(PY) -m pytest -p no:xdist -s tests/test_fuzz_config.py
	ROTOR_FUZZ_EXAMPLES=$$(( $(FUZZ_EXAMPLES) / 8 )) ROTOR_FUZZ_SLOW=1 \
	  ROTOR_FUZZ_STATS=$(RESULTS)/fuzz_records.json \
	  $(PY) -m pytest -p no:xdist -s tests/test_fuzz_records.py

test-fast: $(PYC)
	$(PY) -m pytest -n $(PYTEST_WORKERS) -m "not slow"

# the lock: exact versions with hashes, for Python 3.11+ on any platform (uv's resolver),
# plus the build backend so the editable install needs nothing unlocked
lock:
	$(PYTHON) -m venv $(VENV)-lock
	$(VENV)-lock/bin/pip install --quiet uv
	printf 'setuptools>=68\nwheel\n' | $(VENV)-lock/bin/uv pip compile pyproject.toml - \
	  --extra dev --universal --python-version 3.11 --generate-hashes -o $(LOCK)
	printf 'setuptools>=68\nwheel\n' | $(VENV)-lock/bin/uv pip compile pyproject.toml - \
	  --extra dev --extra bench --universal --python-version 3.11 --generate-hashes \
	  -c $(LOCK) -o $(BENCH_LOCK)
	echo 'pip>=26' | $(VENV)-lock/bin/uv pip compile - --universal --python-version 3.11 \
	  --generate-hashes -o requirements-pip.lock
	rm -rf $(VENV)-lock

# the newest versions the ranges in pyproject.toml allow, in their own venv (not in CI)
LATEST := $(VENV)-latest
test-latest:
	rm -rf $(LATEST)
	$(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/pip install --quiet --no-cache-dir --upgrade -e '.[dev]'
	$(LATEST)/bin/pip freeze --exclude-editable > $(LATEST)/versions.txt
	@echo "testing with:"; cat $(LATEST)/versions.txt
	$(LATEST)/bin/python -m pytest -n $(PYTEST_WORKERS) --dist worksteal

# compare this run's metrics with the committed golden copies
check-golden: reproduce
	$(ROTOR) diff $(RESULTS)/case_study $(RESULTS)/golden/case_study
	$(ROTOR) diff $(RESULTS)/thesis_rig $(RESULTS)/golden/thesis_rig
	$(ROTOR) diff $(RESULTS)/overhung_rig $(RESULTS)/golden/overhung_rig
	@echo "rotor inspect on every artifact (count by kind):"
	@set -o pipefail; for f in $(RESULTS)/*/*.h5 $(RESULTS)/*/records/*.h5; do \
	  $(ROTOR) inspect $$f | sed -n 1p || exit 1; done | awk '{print $$2}' | sort | uniq -c

ci: test check-golden

# regenerate the golden metrics on purpose (review `git diff results/golden` before committing)
golden: reproduce
	cp $(RESULTS)/case_study/metrics.json $(RESULTS)/golden/case_study/metrics.json
	cp $(RESULTS)/thesis_rig/metrics.json $(RESULTS)/golden/thesis_rig/metrics.json
	mkdir -p $(RESULTS)/golden/overhung_rig
	cp $(RESULTS)/overhung_rig/metrics.json $(RESULTS)/golden/overhung_rig/metrics.json

# `make bench`: the performance table of issue 21 (benchmarks/perf.py: each stage's min/median of
# 3 runs against its target, results/bench/perf.json; the ROSS comparison needs the `bench` extra,
# installed here from its own lock, a superset of requirements.lock with the same pins; and the
# scaling table, results/bench/scaling.md), then the quick per-stage benchmarks. `make bench BENCH_ROSS=0` leaves ROSS out.
BENCH_STAMP := $(VENV)/.bench-stamp
BENCH_ROSS ?= 1
# (ROSS's dependencies ask for a package with an extra, which the venv's own pip 23 refuses in
# --require-hashes mode: a newer pip, itself locked, installs them)
PIP_LOCK := requirements-pip.lock
$(BENCH_STAMP): $(STAMP) $(BENCH_LOCK) $(PIP_LOCK)
	$(VENV)/bin/python -m pip install --quiet --no-cache-dir --require-hashes -r $(PIP_LOCK)
	$(VENV)/bin/pip install --quiet --no-cache-dir --require-hashes -r $(BENCH_LOCK)
	touch $@
bench: $(PYC) $(if $(filter 1,$(BENCH_ROSS)),$(BENCH_STAMP))
	$(PY) benchmarks/perf.py $(PERF_ARGS)
	@for b in $(filter-out $(STAGE_BENCHES),$(wildcard benchmarks/bench_*.py)); do \
	  echo "== $$b"; $(PY) $$b || exit 1; done

# the randomised benchmarks of single stages (each writes results/bench/<stage>.json; long,
# so `make bench` leaves them to their own targets)
STAGE_BENCHES := benchmarks/bench_identify.py benchmarks/bench_robust.py
bench-diagnose: $(PYC)
	$(PY) benchmarks/diagnose_matrix.py
bench-identify: $(PYC)
	$(PY) benchmarks/bench_identify.py
bench-robust: $(PYC)
	$(PY) benchmarks/bench_robust.py

lint: $(STAMP)
	$(VENV)/bin/ruff check rotorcli tests benchmarks

clean:
	rm -rf $(RESULTS)/case_study $(RESULTS)/thesis_rig $(RESULTS)/overhung_rig

$(RESULTS)/report.html: $(CS_OUT) $(TR_OUT) $(OV_OUT)
	$(ROTOR) report $(RESULTS) -o $@

# look at the report as a browser shows it (needs Debian's chromium)
screenshot: $(RESULTS)/report.html
	chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
	  --disable-background-networking --disable-component-update --disable-sync \
	  --user-data-dir=$$(mktemp -d) --window-size=1200,6000 \
	  --screenshot=$(RESULTS)/report.png file://$(abspath $(RESULTS)/report.html)
