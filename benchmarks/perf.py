"""The performance harness of issue 21: every stage timed as a user runs it, against its target.

Run: ``make bench`` or ``.venv/bin/python benchmarks/perf.py [--runs N] [--only STAGE,...]
[--with-make] [--json]``. Each row is the `rotor` command in a fresh subprocess (wall time,
``time.perf_counter`` around ``subprocess.run``) on a temporary copy of the bundled thesis
rig's artifacts (``results/thesis_rig/``; nothing in ``results/`` is modified), repeated
``--runs`` times; the row's min is compared with its target (PASS/FAIL). A FAIL row is a
result, not an error: the exit status is 0 unless the harness itself fails. Writes
``results/bench/perf.json`` (schema: :func:`report`); docs/performance.md explains each row.

Rows (``--only`` names; ``ross`` and ``make`` select their groups):

- ``help``: `rotor --help`, <= 0.5 s.
- ``numba_cache``: `rotor measure` (0.2 s PRBS) in fresh processes with an empty
  ``NUMBA_CACHE_DIR``: one cold run, then ``--runs`` warm ones, each through a probe that
  counts numba's compilations (the dispatchers' cache misses) before the process exits; PASS
  when no warm run compiles.
- ``identify``: the pipeline's identification (two PRBS records), <= 10 s.
- ``diagnose``: one diagnosis record (``prbs_diag_3A.h5``), <= 20 s per record.
- ``synth_hinf``: `rotor synth hinf` with the thesis weights, verification included, <= 1 s.
- ``rundown``: the H-inf run-down on the virtual rig, simulated seconds of all engine calls
  (calibration, touchdown detection, the recorded pass) / wall seconds, >= 50x real time.
- ``ross_campbell``, ``ross_unbalance``, ``ross_scaling``: rotor against ROSS 2.3 on the case
  study rotor through ``benchmarks/perf_ross.py`` (skipped when ROSS or that module is
  missing); no ratio is printed unless the first three frequencies agree within 1 %.
- ``make_test``, ``make_reproduce``: only with ``--with-make``, once each, in a fresh `git
  clone` (commit HEAD) in a temporary folder.
- ``scaling``: ``benchmarks/perf_scaling.py`` (a table, no target) in a subprocess; its
  markdown goes to ``scaling.md`` beside perf.json and its data into perf.json.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = Path(__file__).resolve().parent
TR = ROOT / "results" / "thesis_rig"
CONFIGS = ROOT / "configs"
DEFAULT_OUT = ROOT / "results" / "bench" / "perf.json"
ROSS_FREQ_RTOL = 0.01
#: the artifacts the rows read, copied from results/thesis_rig/ into the work folder
INPUTS = ("model.h5", "identified.h5", "diagnosed.h5", "hinf.h5", "rundown_none.h5",
          "records/prbs_id.h5", "records/prbs_id_2A.h5", "records/prbs_diag_3A.h5")
SCHEMA = "rotor-perf/1"


class HarnessError(RuntimeError):
    """The harness itself cannot run (missing inputs, a broken probe): exit 1."""


@dataclass(frozen=True)
class Target:
    """A target: ``value`` in ``unit``, met when the measured value is ``sense`` ("<=" or
    ">=") it."""

    value: float | None
    unit: str
    sense: str

    def met(self, measured: float | None) -> bool | None:
        """True/False, or None when nothing was measured (or the target is unknown)."""
        if measured is None or self.value is None or not math.isfinite(measured):
            return None
        return measured <= self.value if self.sense == "<=" else measured >= self.value

    def text(self) -> str:
        value = "?" if self.value is None else f"{self.value:g}"
        return f"{self.sense} {value} {self.unit}"


TARGETS = {
    "help": Target(0.5, "s", "<="),
    "numba_cache": Target(0, "compilations in a warm run", "<="),
    "identify": Target(10.0, "s", "<="),
    "diagnose": Target(20.0, "s per record", "<="),
    "synth_hinf": Target(1.0, "s", "<="),
    "rundown": Target(50.0, "x real time", ">="),
    "ross_campbell": Target(10.0, "x faster than ROSS", ">="),
    "ross_unbalance": Target(10.0, "x faster than ROSS", ">="),
    # the value is ROSS's log-log growth exponent, measured in the same run (None until then)
    "ross_scaling": Target(None, "growth exponent (ROSS's)", "<="),
    "make_test": Target(300.0, "s", "<="),
    "make_reproduce": Target(180.0, "s", "<="),
}
GROUPS = {"ross": ("ross_campbell", "ross_unbalance", "ross_scaling"),
          "make": ("make_reproduce", "make_test")}


@dataclass
class Row:
    """One line of the table and one entry of perf.json.

    runs_s: wall seconds of each run (empty when not measured); value: what is compared
    with the target (min_s, or a rate/ratio/count in the target's unit); status: "PASS",
    "FAIL", "skipped", "not measured" or "error"."""

    name: str
    command: str
    target: Target
    runs_s: list[float] = field(default_factory=list)
    cpu_s: list[float] = field(default_factory=list)
    value: float | None = None
    status: str = "not measured"
    notes: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def min_s(self) -> float | None:
        return min(self.runs_s) if self.runs_s else None

    @property
    def median_s(self) -> float | None:
        return statistics.median(self.runs_s) if self.runs_s else None

    @property
    def passed(self) -> bool | None:
        return {"PASS": True, "FAIL": False, "error": False}.get(self.status)

    def as_dict(self) -> dict:
        return {"name": self.name, "command": self.command, "runs_s": self.runs_s,
                "min_s": self.min_s, "median_s": self.median_s, "cpu_s": self.cpu_s,
                "target": asdict(self.target), "value": self.value, "pass": self.passed,
                "status": self.status, "notes": self.notes, **self.extra}


def judge(row: Row, value: float | None) -> Row:
    """Set ``row.value`` and its PASS/FAIL status from the target (unchanged if None)."""
    row.value = value
    ok = row.target.met(value)
    if ok is not None:
        row.status = "PASS" if ok else "FAIL"
    return row


# ---------------------------------------------------------------------------- running


def rotor_exe() -> str:
    """The `rotor` script of the interpreter running the harness (the venv's)."""
    exe = Path(sys.executable).parent / "rotor"
    return str(exe) if exe.exists() else "rotor"


def base_env() -> dict:
    """The environment `make` gives the stages (one BLAS thread, Agg) and no progress bars."""
    env = dict(os.environ)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env.setdefault("MPLBACKEND", "Agg")
    env["ROTOR_PROGRESS"] = "off"
    return env


@dataclass
class Run:
    """One subprocess run: wall seconds, CPU seconds of the child (user + system), output."""

    seconds: float
    returncode: int
    stdout: str
    stderr: str
    cpu_s: float = 0.0


def children_cpu() -> float:
    """User + system CPU seconds of this process's waited-for children so far."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def timed(argv: Sequence[str], env: dict | None = None, cwd: Path | None = None,
          timeout: float | None = None) -> Run:
    """Run ``argv`` once; wall seconds around ``subprocess.run`` and the child's CPU time."""
    c0 = children_cpu()
    t0 = time.perf_counter()
    p = subprocess.run([str(a) for a in argv], env=env, cwd=cwd, capture_output=True,
                       text=True, timeout=timeout)
    wall = time.perf_counter() - t0
    return Run(wall, p.returncode, p.stdout, p.stderr, children_cpu() - c0)


def tail(text: str, n: int = 3) -> str:
    return " | ".join(line.strip() for line in text.strip().splitlines()[-n:])


def repeat(row: Row, make_argv: Callable[[int], Sequence[str]], runs: int, env: dict,
           cwd: Path) -> list[Run]:
    """Run ``make_argv(i)`` for i < runs; fills ``row.runs_s``; on a failing run the row
    becomes "error" with the stderr's tail and the remaining runs are not made."""
    out = []
    for i in range(runs):
        r = timed(make_argv(i), env, cwd)
        if r.returncode != 0:
            row.status = "error"
            row.notes = f"exit {r.returncode}: {tail(r.stderr or r.stdout)}"
            return out
        row.runs_s.append(r.seconds)
        row.cpu_s.append(r.cpu_s)
        out.append(r)
    return out


def shown(argv: Sequence[str], work: Path) -> str:
    """The command as a user types it: the venv's rotor as `rotor`, paths relative."""
    parts = []
    for a in argv:
        a = str(a)
        if a == rotor_exe():
            a = "rotor"
        for base, name in ((str(work), "$WORK"), (str(ROOT), ".")):
            a = a.replace(base + os.sep, "" if name == "." else name + "/")
        parts.append(a)
    return " ".join(parts)


def workspace(tmp: Path) -> Path:
    """A copy of the thesis rig's artifacts the rows read (HarnessError if one is missing)."""
    work = tmp / "thesis_rig"
    for rel in INPUTS:
        src = TR / rel
        if not src.exists():
            raise HarnessError(f"{src} is missing: run `make reproduce` first")
        (work / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, work / rel)
    return work


# ---------------------------------------------------------------------------- stage rows


def row_help(runs: int, env: dict, work: Path) -> Row:
    argv = [rotor_exe(), "--help"]
    row = Row("help", shown(argv, work), TARGETS["help"])
    repeat(row, lambda i: argv, runs, env, work)
    return judge(row, row.min_s) if row.status != "error" else row


def row_identify(runs: int, env: dict, work: Path) -> Row:
    def argv(i):
        return [rotor_exe(), "identify", work / "model.h5", work / "records/prbs_id.h5",
                work / "records/prbs_id_2A.h5", "--params", CONFIGS / "thesis_rig_params.yaml",
                "-o", work / f"identified_{i}.h5", "--json"]

    row = Row("identify", shown(argv(0), work), TARGETS["identify"])
    repeat(row, argv, runs, env, work)
    return judge(row, row.min_s) if row.status != "error" else row


def row_diagnose(runs: int, env: dict, work: Path) -> Row:
    recs = [work / "records/prbs_diag_3A.h5"]

    def argv(i):
        return [rotor_exe(), "diagnose", work / "identified.h5", *recs,
                "-o", work / f"diagnosed_{i}.h5", "--json"]

    row = Row("diagnose", shown(argv(0), work), TARGETS["diagnose"])
    repeat(row, argv, runs, env, work)
    if row.status == "error":
        return row
    row.notes = f"{len(recs)} record; seconds per record = wall / {len(recs)}"
    return judge(row, row.min_s / len(recs))


def row_synth(runs: int, env: dict, work: Path) -> Row:
    def argv(i):
        return [rotor_exe(), "synth", "hinf", work / "diagnosed.h5", "--weights",
                CONFIGS / "thesis_rig_weights.yaml", "-o", work / f"hinf_{i}.h5", "--json"]

    row = Row("synth_hinf", shown(argv(0), work), TARGETS["synth_hinf"])
    repeat(row, argv, runs, env, work)
    return judge(row, row.min_s) if row.status != "error" else row


def engine_seconds(attrs: dict, calibration: dict) -> dict:
    """Simulated seconds of every engine call of one `rotor rundown`, from its artifact's root
    attributes and /calibration attributes (rotorcli/rundown.py: run_rundown and
    calibrate_unbalance). Returns {"calibration_s", "detection_s", "recorded_s", "total_s"}.

    The artifact's own count, attribute ``simulated_s`` (RundownResult.info, where the stage
    stores it), is taken as the total as is. Otherwise (older artifacts, whose run-down ran
    the detection and the recorded pass separately): the calibration (when calibrated) is a
    linear spin-up to the top speed plus one nonlinear spin-up to min(top, 2 x the linear
    peak's speed) per trial (``nonlinear_steps`` + 1 if a trial touched down); the touchdown
    detection is a spin-up to the top speed; the recorded pass runs from 0 to the cut and
    coasts down to ``end_hz``, in whole control periods."""
    from rotorcli.sim import profile as P

    if "simulated_s" in attrs:
        return {"calibration_s": None, "detection_s": None, "recorded_s": None,
                "total_s": float(attrs["simulated_s"]),
                "source": "the artifact's attribute simulated_s"}
    up = P.parse_spinup(str(attrs["spinup_profile"]))
    drag = P.parse_drag(str(attrs["drag"]))
    to_hz = float(attrs["to_hz"])
    rate = float(attrs["control_rate_hz"])
    t_up = P.spinup_time(up, drag, to_hz)
    calib = 0.0
    if str(attrs.get("unbalance_source")) == "calibrated":
        top = min(to_hz, 2.0 * float(calibration["peak_speed_hz"]))
        touched = math.isfinite(float(calibration["open_loop_touchdown_hz"]))
        trials = int(calibration["nonlinear_steps"]) + (1 if touched else 0)
        calib = t_up + trials * P.spinup_time(up, drag, top)
    cut, cut_hz, end_hz = (float(attrs[k]) for k in ("cut_time_s", "cut_speed_hz", "end_hz"))
    coast = P.coast_time(drag, cut_hz, end_hz) if cut_hz > end_hz else 0.0
    recorded = math.ceil((cut + coast) * rate) / rate
    return {"calibration_s": calib, "detection_s": t_up, "recorded_s": recorded,
            "total_s": calib + t_up + recorded,
            "source": "reconstructed from the artifact's attributes"}


def read_rundown_attrs(path: Path) -> tuple[dict, dict]:
    import h5py

    with h5py.File(path, "r") as f:
        return dict(f.attrs), dict(f["calibration"].attrs) if "calibration" in f else {}


def row_rundown(runs: int, env: dict, work: Path) -> Row:
    """The H-inf run-down as the pipeline runs it: the unbalance calibrated once, by the
    uncontrolled run-down, and reused (``--calibration``). Rate = the run-down's own
    simulated seconds (spin-up and coast-down: the artifact's ``profile_s``) over the wall
    time of all engine calls (counted by the probe; the least disturbed run); every engine
    call's simulated seconds and the whole command's rate are in the notes."""
    def argv(i):
        return [sys.executable, "-c", PROBE, "rundown", work / "diagnosed.h5", "--truth",
                CONFIGS / "thesis_rig_truth.yaml", "--controller", work / "hinf.h5",
                "--calibration", work / "rundown_none.h5", "-o", work / f"rundown_{i}.h5",
                "--json"]

    row = Row("rundown", shown([rotor_exe(), *argv(0)[3:]], work), TARGETS["rundown"])
    got = repeat(row, argv, runs, env, work)
    if row.status == "error":
        return row
    calls = [probe_stats(r.stderr)["engine_s"] for r in got]
    total = sum(calls[0])
    if any(abs(sum(c) - total) > 1e-9 for c in calls):
        row.notes = "the runs simulated different durations; "
    attrs, calib = read_rundown_attrs(work / "rundown_0.h5")
    rec = engine_seconds(attrs, calib)
    profile_s = float(attrs.get("profile_s", rec["total_s"]))
    row.extra.update({"simulated_s": total, "engine_calls_s": calls[0], "profile_s": profile_s,
                      "artifact_simulated_s": rec})
    row.notes += (f"run-down {profile_s:.1f} s; all engine calls simulated {total:.1f} s in "
                  f"{len(calls[0])} call(s) ({', '.join(f'{c:.1f}' for c in calls[0])} s); "
                  f"{rec['source']}: {rec['total_s']:.1f} s")
    if abs(rec["total_s"] - total) > 1e-3 * total:
        row.notes += " -- differs from the engine calls' total"
    row.extra["rate_by_cpu"] = profile_s / min(row.cpu_s)
    row.notes += f"; by the child's CPU time {row.extra['rate_by_cpu']:.1f}x"
    engine_wall = min(sum(probe_stats(r.stderr).get("engine_wall_s") or [math.inf]) for r in got)
    row.extra["engine_wall_s"] = engine_wall
    row.extra["rate_whole_command"] = profile_s / row.min_s
    row.notes += (f"; whole command (start-up, analysis, figures) {profile_s / row.min_s:.1f}x; "
                  f"judged: inside the engine calls, {engine_wall:.2f} s")
    return judge(row, profile_s / engine_wall)


#: `rotor` as its script runs it (``python -c PROBE ARGS``; the app through
#: ``rotorcli.cli.run``, then the interpreter's normal exit instead of the script's
#: ``leave``, so that the statistics are written after it), plus, on stderr before it exits,
#: "PERF_PROBE {json}": the numba compilations (dispatchers' cache misses) and cache loads
#: of the process, and the simulated seconds of every rotorcli.sim.engine.simulate call (its
#: result's info["simulated_s"] where the engine reports it, e.g. a run cut short, else the
#: duration_s asked for)
PROBE = r"""
import gc, json, sys, time
import rotorcli.sim.engine as _engine
_calls, _walls, _simulate = [], [], _engine.simulate
def _counted(plant, duration_s, *args, **kwargs):
    t0 = time.perf_counter()
    res = _simulate(plant, duration_s, *args, **kwargs)
    _walls.append(time.perf_counter() - t0)
    info = getattr(res, "info", None) or {}
    _calls.append(float(info.get("simulated_s", duration_s)))
    return res
_engine.simulate = _counted
from rotorcli.cli import run
sys.argv = ["rotor", *sys.argv[1:]]
code = run()
stats = {"numba_loaded": "numba" in sys.modules, "compiled": 0, "loaded": 0, "functions": [],
         "engine_s": _calls, "engine_wall_s": _walls}
if stats["numba_loaded"]:
    from numba.core.dispatcher import Dispatcher

    def dispatchers():
        for o in gc.get_objects():
            try:
                if isinstance(o, Dispatcher):
                    yield o
            except ReferenceError:  # a dead weak proxy
                pass

    for d in dispatchers():
        s = d.stats
        miss, hit = sum(s.cache_misses.values()), sum(s.cache_hits.values())
        if miss or hit:
            name = d.py_func.__qualname__
            if name not in stats["functions"]:
                stats["functions"].append(name)
        stats["compiled"] += miss
        stats["loaded"] += hit
sys.stderr.write("\nPERF_PROBE " + json.dumps(stats) + "\n")
sys.exit(code)
"""


def probe_stats(stderr: str) -> dict:
    """The probe's line of ``stderr`` -> its dict (HarnessError when absent)."""
    for line in reversed(stderr.splitlines()):
        if line.startswith("PERF_PROBE "):
            return json.loads(line[len("PERF_PROBE "):])
    raise HarnessError(f"the probe printed no statistics: {tail(stderr)}")


def row_numba(runs: int, env: dict, work: Path) -> Row:
    """One cold run (empty cache) and ``runs`` warm ones, each a fresh process."""
    cache = work / "numba_cache"
    if cache.exists():
        shutil.rmtree(cache)
    env = {**env, "NUMBA_CACHE_DIR": str(cache)}

    def argv(i):
        return [sys.executable, "-c", PROBE, "measure",
                CONFIGS / "thesis_rig_truth.yaml", "--test", "prbs", "--seed", "1",
                "--duration", "0.2", "-o", work / f"measure_{i}.h5"]

    user = [rotor_exe(), *argv(0)[3:]]
    row = Row("numba_cache", shown(user, work) + "  (NUMBA_CACHE_DIR empty at the first run)",
              TARGETS["numba_cache"])
    cold = Row("cold", "", row.target)
    got = repeat(cold, argv, 1, env, work)
    if cold.status == "error":
        row.status, row.notes = "error", f"cold run: {cold.notes}"
        return row
    first = probe_stats(got[0].stderr)
    warm = repeat(row, lambda i: argv(i + 1), runs, env, work)
    if row.status == "error":
        return row
    stats = [probe_stats(r.stderr) for r in warm]
    compiled = max(s["compiled"] for s in stats)
    row.extra.update({"first_run_s": cold.runs_s[0], "first_run_compiled": first["compiled"],
                      "warm_compiled": [s["compiled"] for s in stats],
                      "warm_loaded": [s["loaded"] for s in stats]})
    row.notes = (f"first run {cold.runs_s[0]:.2f} s compiled {first['compiled']} "
                 f"(functions: {', '.join(first['functions']) or 'none'}); warm runs compiled "
                 f"{[s['compiled'] for s in stats]}, loaded {[s['loaded'] for s in stats]} "
                 "from the cache; runs_s are the warm runs")
    if first["compiled"] == 0:
        row.notes += "; the cold run compiled nothing either (numba not used?)"
    return judge(row, compiled)


# ---------------------------------------------------------------------------- ROSS rows


def load_perf_ross():
    """benchmarks/perf_ross.py as a module, or (None, reason)."""
    if str(BENCH) not in sys.path:
        sys.path.insert(0, str(BENCH))
    try:
        import perf_ross
    except ImportError as exc:
        return None, f"perf_ross missing ({exc})"
    return perf_ross, ""


def loglog_slope(x: Sequence[float], y: Sequence[float]) -> float:
    """Least-squares slope of log y against log x (the cost's growth exponent)."""
    lx = [math.log(v) for v in x]
    ly = [math.log(v) for v in y]
    mx, my = statistics.fmean(lx), statistics.fmean(ly)
    sxx = sum((a - mx) ** 2 for a in lx)
    return sum((a - mx) * (b - my) for a, b in zip(lx, ly, strict=True)) / sxx


def ross_rows(runs: int, module=None, reason: str = "") -> list[Row]:
    """The three ROSS rows from ``module.compare(runs)`` (module: perf_ross or a stand-in).

    No ratio is given unless the first three frequencies agree within ROSS_FREQ_RTOL: then
    every row is FAIL with the frequencies in its notes."""
    names = GROUPS["ross"]
    rows = [Row(n, f"benchmarks/perf_ross.py compare(runs={runs})", TARGETS[n]) for n in names]
    if module is None:
        for r in rows:
            r.status, r.notes = "skipped", f"skipped: ROSS not installed / {reason}"
        return rows
    ok, why = module.available()
    if not ok:
        for r in rows:
            r.status, r.notes = "skipped", f"skipped: ROSS not installed ({why})"
        return rows
    try:
        res = module.compare(runs=runs)
    except RuntimeError as exc:  # perf_ross's own refusal: the two models differ
        for r in rows:
            r.status, r.notes = "FAIL", f"not the same rotor, no ratio: perf_ross: {exc}"
        return rows
    except Exception as exc:  # ROSS or perf_ross failing is this row's result
        for r in rows:
            r.status, r.notes = "error", f"perf_ross.compare failed: {type(exc).__name__}: {exc}"
        return rows
    fr = res["frequencies_hz"]
    gate = (f"first frequencies rotor {[round(f, 3) for f in fr['rotor']]} Hz, ROSS "
            f"{[round(f, 3) for f in fr['ross']]} Hz, max rel. diff {fr['max_rel_diff']:.2%}")
    for r in rows:
        r.extra["frequencies_hz"] = fr
    if not fr["max_rel_diff"] <= ROSS_FREQ_RTOL:
        for r in rows:
            r.status = "FAIL"
            r.notes = f"not the same rotor, no ratio: {gate} > {ROSS_FREQ_RTOL:.0%}"
        return rows
    for r, key, what in ((rows[0], "campbell", "speeds"), (rows[1], "unbalance",
                                                          "frequencies")):
        d = res[key]
        r.runs_s = list(d["rotor_s"])
        r.extra["ross_runs_s"] = list(d["ross_s"])
        r.extra["ross_min_s"] = min(d["ross_s"])
        ratio = min(d["ross_s"]) / r.min_s
        r.notes = (f"{d[what]} {what}; ROSS min {min(d['ross_s']):.3g} s / rotor min "
                   f"{r.min_s:.3g} s = {ratio:.1f}x; {gate}")
        judge(r, ratio)
    sc = res["scaling"]
    a, b = loglog_slope(sc["nodes"], sc["rotor_s"]), loglog_slope(sc["nodes"], sc["ross_s"])
    r = rows[2]
    r.target = Target(round(b, 3), TARGETS["ross_scaling"].unit, "<=")
    r.runs_s = []
    r.extra.update({"nodes": sc["nodes"], "rotor_s": sc["rotor_s"], "ross_s": sc["ross_s"],
                    "rotor_exponent": a, "ross_exponent": b})
    r.notes = (f"time ~ nodes^p over nodes {sc['nodes']}: rotor p = {a:.2f}, ROSS p = {b:.2f}; "
               f"{gate}")
    judge(r, round(a, 3))
    return rows


# ---------------------------------------------------------------------------- make rows

#: (row name, argv) in order; a row name None is a preparation step, timed into the notes:
#: the clone's install first, and `make clean`, because a clone holds the committed results
#: and `make reproduce` would otherwise find them up to date
MAKE_STEPS = ((None, ["make", "install"]), (None, ["make", "clean"]),
              ("make_reproduce", ["make", "reproduce"]), ("make_test", ["make", "test"]))


def make_rows(with_make: bool, repo: Path = ROOT, steps=MAKE_STEPS,
              env: dict | None = None) -> list[Row]:
    """The README's `make reproduce` and `make test`, once each, in a fresh `git clone` of
    ``repo`` (its HEAD: uncommitted changes are not in it) after the preparation steps; or
    "not measured" without ``with_make``. ``steps``: see MAKE_STEPS (tests give fake ones).
    A failing preparation step makes every row "error"."""
    rows = [Row(name, " ".join(argv) + "  (fresh git clone)", TARGETS[name])
            for name, argv in steps if name is not None]
    if not with_make:
        for r in rows:
            r.notes = "not measured (use --with-make)"
        return rows
    with tempfile.TemporaryDirectory(prefix="rotor-perf-clone-") as tmp:
        clone = Path(tmp) / "clone"
        p = subprocess.run(["git", "clone", "--quiet", str(repo), str(clone)],
                           capture_output=True, text=True)
        if p.returncode != 0:
            raise HarnessError(f"git clone {repo} failed: {tail(p.stderr)}")
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=clone,
                              capture_output=True, text=True).stdout.strip()
        clean = {k: v for k, v in (env or os.environ).items() if k != "VIRTUAL_ENV"}
        prep: list[str] = []
        byname = {r.name: r for r in rows}
        for name, argv in steps:
            run = timed(argv, clean, clone)
            if name is None:
                prep.append(f"{' '.join(argv)} {run.seconds:.1f} s")
                if run.returncode != 0:
                    for r in rows:
                        r.status = "error"
                        r.notes = (f"preparation `{' '.join(argv)}` exit {run.returncode}: "
                                   f"{tail(run.stdout + run.stderr)}")
                    return rows
                continue
            r = byname[name]
            r.extra["commit"] = head
            r.runs_s, r.cpu_s = [run.seconds], [run.cpu_s]
            if run.returncode != 0:
                r.status = "error"
                r.notes = f"exit {run.returncode}: {tail(run.stdout + run.stderr)}"
                continue
            r.notes = f"once, in a fresh clone of commit {head}, after {'; '.join(prep)}"
            judge(r, r.min_s)
    return rows


# ---------------------------------------------------------------------------- scaling


def scaling_section(runs: int, env: dict) -> tuple[dict | None, str]:
    """benchmarks/perf_scaling.py --json in a subprocess -> (its result, "") or (None, why)."""
    r = timed([sys.executable, str(BENCH / "perf_scaling.py"), "--runs", str(runs), "--json",
               "--no-write"], env, ROOT)
    if r.returncode != 0:
        return None, f"perf_scaling failed (exit {r.returncode}): {tail(r.stderr)}"
    lines = r.stdout.strip().splitlines()
    return json.loads(lines[-1]), ""


# ---------------------------------------------------------------------------- report


def git_commit() -> dict:
    def git(*args):
        p = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)
        return p.stdout.strip() if p.returncode == 0 else ""

    return {"commit": git("rev-parse", "HEAD"), "dirty": bool(git("status", "--porcelain"))}


def cpu_model() -> str:
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def machine(load_start: tuple, load_end: tuple) -> dict:
    return {"cpu_count": os.cpu_count(), "cpu_model": cpu_model(),
            "python": platform.python_version(), "numpy": version("numpy"),
            "scipy": version("scipy"), "numba": version("numba"),
            "platform": platform.platform(),
            "loadavg_start": list(load_start), "loadavg_end": list(load_end)}


def summary_line(rows: Sequence[Row]) -> str:
    """"N of M targets met" (M: every row) and how many were not measured or skipped."""
    met = sum(1 for r in rows if r.status == "PASS")
    other = {}
    for r in rows:
        if r.status not in ("PASS", "FAIL"):
            other[r.status] = other.get(r.status, 0) + 1
    rest = ", ".join(f"{n} {k}" for k, n in other.items())
    return f"{met} of {len(rows)} targets met" + (f" ({rest})" if rest else "")


def busy_note(load_start: Sequence[float], load_end: Sequence[float], cpus: int | None) -> str:
    """A warning when the 1-minute load exceeded the cores at the start or the end, else ""."""
    peak = max(load_start[0], load_end[0])
    if cpus and peak > cpus:
        return (f"note: the machine was busy (1-min load up to {peak:.1f} on {cpus} cores): "
                "wall times include waiting for a core; compare the cpu s column")
    return ""


def fmt(x: float | None, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}g}"


def table(rows: Sequence[Row]) -> str:
    """The printed table: stage, runs, min/median wall s, min CPU s of the child process,
    measured value, target, status; then each row's command and notes."""
    head = f"{'stage':15s} {'runs':>4s} {'min s':>7s} {'median s':>8s} {'cpu s':>7s} " \
           f"{'value':>7s}  {'target':34s} status"
    out = [head, "-" * len(head)]
    for r in rows:
        cpu = min(r.cpu_s) if r.cpu_s else None
        out.append(f"{r.name:15s} {len(r.runs_s):4d} {fmt(r.min_s):>7s} {fmt(r.median_s):>8s} "
                   f"{fmt(cpu):>7s} {fmt(r.value):>7s}  {r.target.text():34s} {r.status}")
    out.append("")
    out += [f"  {r.name}: {r.command}" + (f"\n      {r.notes}" if r.notes else "")
            for r in rows]
    return "\n".join(out)


def report(rows: Sequence[Row], runs: int, load_start: tuple, load_end: tuple,
           started_utc: str, scaling: dict | None = None) -> dict:
    """perf.json: {"schema", "utc", "runs", "git", "machine", "summary", "stages": [Row
    dicts: name, command, runs_s, min_s, median_s, target {value, unit, sense}, value, pass,
    status, notes, ...], "scaling" (perf_scaling's result, if run)}."""
    out = {"schema": SCHEMA, "utc": started_utc, "runs": runs, "git": git_commit(),
           "machine": machine(load_start, load_end), "summary": summary_line(rows),
           "stages": [r.as_dict() for r in rows]}
    if scaling is not None:
        out["scaling"] = scaling
    return out


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` to ``path``, keeping an earlier file's "scaling" when this run has none
    (perf_scaling.py writes it on its own too)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if "scaling" not in data and path.exists():
        with contextlib.suppress(ValueError, OSError):
            old = json.loads(path.read_text())
            if "scaling" in old:
                data = {**data, "scaling": old["scaling"]}
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1, default=float) + "\n")
    tmp.replace(path)


STAGES: dict[str, Callable[[int, dict, Path], Row]] = {
    "help": row_help, "numba_cache": row_numba, "identify": row_identify,
    "diagnose": row_diagnose, "synth_hinf": row_synth, "rundown": row_rundown,
}
ALL = (*STAGES, *GROUPS["ross"], *GROUPS["make"], "scaling")
#: the rows that read the bundled thesis rig's artifacts (the others run on a fresh clone)
FROM_ARTIFACTS = ("identify", "diagnose", "synth_hinf", "rundown")


def parse_only(text: str | None) -> list[str]:
    """``--only`` -> stage names in table order (groups expanded); ValueError on a bad one."""
    if not text:
        return list(ALL)
    want = set()
    for name in (s.strip() for s in text.split(",") if s.strip()):
        if name in GROUPS:
            want.update(GROUPS[name])
        elif name in ALL:
            want.add(name)
        else:
            raise ValueError(f"unknown stage {name!r}; choose from {', '.join(ALL)}, "
                             f"{', '.join(GROUPS)}")
    return [n for n in ALL if n in want]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="runs per row (default 3)")
    ap.add_argument("--only", help="STAGE[,STAGE]: " + ", ".join(ALL) + "; groups: "
                    + ", ".join(GROUPS))
    ap.add_argument("--with-make", action="store_true",
                    help="time `make test` and `make reproduce` once each in a fresh clone")
    ap.add_argument("--json", action="store_true", help="print perf.json's object last")
    ap.add_argument("-o", "--output", type=Path, default=DEFAULT_OUT, help="perf.json path")
    a = ap.parse_args(argv)
    if a.runs < 1:
        ap.error("--runs must be >= 1")
    try:
        only = parse_only(a.only)
    except ValueError as exc:
        ap.error(str(exc))
    started = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    load0 = os.getloadavg()
    env = base_env()
    rows: list[Row] = []
    scaling, scaling_error = None, ""
    try:
        with tempfile.TemporaryDirectory(prefix="rotor-perf-") as tmp:
            work = workspace(Path(tmp)) if any(n in FROM_ARTIFACTS for n in only) else Path(tmp)
            for name in only:
                if name in STAGES:
                    print(f"... {name}", file=sys.stderr, flush=True)
                    try:
                        rows.append(STAGES[name](a.runs, env, work))
                    except (HarnessError, OSError, ValueError, KeyError) as exc:  # the row's
                        rows.append(Row(name, "", TARGETS[name], status="error",
                                        notes=f"{type(exc).__name__}: {exc}"))
        if any(n in GROUPS["ross"] for n in only):
            print("... ross", file=sys.stderr, flush=True)
            module, why = load_perf_ross()
            rows += [r for r in ross_rows(a.runs, module, why) if r.name in only]
        if any(n in GROUPS["make"] for n in only):
            steps = tuple(st for st in MAKE_STEPS if st[0] is None or st[0] in only)
            rows += make_rows(a.with_make, steps=steps, env=env)
        if "scaling" in only:
            print("... scaling", file=sys.stderr, flush=True)
            scaling, scaling_error = scaling_section(a.runs, env)
    except HarnessError as exc:
        print(f"perf: {exc}", file=sys.stderr)
        return 1
    data = report(rows, a.runs, load0, os.getloadavg(), started, scaling)
    if scaling_error:
        data["scaling_error"] = scaling_error
    write_json(a.output, data)
    if scaling is not None:  # the README's table, beside perf.json
        (a.output.parent / "scaling.md").write_text(scaling.get("markdown", "") + "\n")
    m = data["machine"]
    print(f"rotor performance, {started}, {m['cpu_count']} x {m['cpu_model']}, python "
          f"{m['python']}, numpy {m['numpy']}, scipy {m['scipy']}; load "
          f"{' '.join(f'{x:.2f}' for x in load0)} at start, "
          f"{' '.join(f'{x:.2f}' for x in m['loadavg_end'])} at end; min of {a.runs} run(s)")
    print(table(rows))
    busy = busy_note(load0, m["loadavg_end"], m["cpu_count"])
    if busy:
        print(busy)
    if scaling is not None:
        print()
        print(scaling.get("markdown", ""))
    if scaling_error:
        print(f"scaling table: {scaling_error}")
    print(data["summary"])
    print(f"written {a.output}")
    if a.json:
        print(json.dumps(data, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
