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

.PHONY: all install reproduce test bench lint clean help check-golden ci screenshot
all: reproduce

help:
	@echo "make reproduce  - install, then run the whole chain on the bundled rigs"
	@echo "make test       - install, then run the tests"
	@echo "make bench      - install, then run the benchmarks"
	@echo "make lint       - ruff"

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e '.[dev]'
	touch $@

install: $(STAMP)

include pipelines/case_study.mk
include pipelines/thesis_rig.mk

reproduce: $(STAMP) case_study thesis_rig $(RESULTS)/report.html
	@echo "reproduction complete: see $(RESULTS)/"

test: $(STAMP)
	$(PY) -m pytest

# compare this run's metrics with the committed golden copies
check-golden: reproduce
	$(ROTOR) diff $(RESULTS)/case_study $(RESULTS)/golden/case_study
	$(ROTOR) diff $(RESULTS)/thesis_rig $(RESULTS)/golden/thesis_rig
	@echo "rotor inspect on every artifact (count by kind):"
	@set -o pipefail; for f in $(RESULTS)/*/*.h5 $(RESULTS)/*/records/*.h5; do \
	  $(ROTOR) inspect $$f | sed -n 1p || exit 1; done | awk '{print $$2}' | sort | uniq -c

ci: test check-golden

bench: $(STAMP)
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

lint: $(STAMP)
	$(VENV)/bin/ruff check rotorcli tests benchmarks

clean:
	rm -rf $(RESULTS)/case_study $(RESULTS)/thesis_rig

$(RESULTS)/report.html: $(CS_OUT) $(TR_OUT)
	$(ROTOR) report $(RESULTS) -o $@

# look at the report as a browser shows it (needs Debian's chromium)
screenshot: $(RESULTS)/report.html
	chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
	  --disable-background-networking --disable-component-update --disable-sync \
	  --user-data-dir=$$(mktemp -d) --window-size=1200,6000 \
	  --screenshot=$(RESULTS)/report.png file://$(abspath $(RESULTS)/report.html)
