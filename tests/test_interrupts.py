"""SIGINT, SIGTERM and SIGKILL during a stage (issue 23).

SIGINT/SIGTERM: the stage stops within a second or two (the compiled simulation hands
control back to Python every kernel.BLOCK periods, so the handler runs), exits 130/143 with
"interrupted", and leaves the previous artifact byte-identical and no temporary. SIGKILL is
seen by no handler: its temporary (named with the writer's pid) is removed by the next run
of the stage, and a concurrent writer's is not. A stage's set of outputs (identify's pair)
carries one run_id and readers refuse a pair from two runs."""

from __future__ import annotations

import functools
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from test_output_paths import TINY
from typer.testing import CliRunner

from rotorcli.cli import app

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
TRUTH = CONFIGS / "thesis_rig_truth.yaml"
ROTOR = str(Path(sys.executable).parent / "rotor")
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
runner = CliRunner()


def _run(args: list):
    return runner.invoke(app, [str(a) for a in args])


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def _catches(pid: int, sig: int) -> bool:
    """Whether process ``pid`` has a handler for ``sig`` (Linux: SigCgt in /proc)."""
    with open(f"/proc/{pid}/status") as fh:
        mask = next(int(ln.split()[1], 16) for ln in fh if ln.startswith("SigCgt:"))
    return bool(mask >> (sig - 1) & 1)


def _wait_for_handlers(p: subprocess.Popen, timeout: float = 60.0) -> None:
    """Until the stage has installed its SIGTERM handler (Python alone catches only SIGINT)."""
    end = time.monotonic() + timeout
    while not _catches(p.pid, signal.SIGTERM):
        assert p.poll() is None, "the stage ended before it started computing"
        assert time.monotonic() < end, "the stage never installed its signal handlers"
        time.sleep(0.01)


@pytest.fixture(scope="module")
def good_record(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("interrupts")
    out = d / "x.h5"
    r = _run(["measure", TRUTH, "--test", "prbs", "--duration", "0.2", "-o", out])
    assert r.exit_code == 0, r.output
    return out


# ------------------------------------------------------------------------------------------
# SIGINT / SIGTERM


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_a_long_measure(sig, good_record, tmp_path):
    out = tmp_path / "x.h5"
    out.write_bytes(good_record.read_bytes())
    before = _sha(out)
    p = subprocess.Popen([ROTOR, "measure", str(TRUTH), "--test", "prbs", "--duration", "120",
                          "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=ENV, cwd=tmp_path)
    try:
        _wait_for_handlers(p)
        time.sleep(1.0)  # into the computation (the 120 s record takes several seconds)
        assert p.poll() is None, "the measurement ended before the signal"
        t0 = time.monotonic()
        p.send_signal(sig)
        _, err = p.communicate(timeout=30)
        took = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 128 + sig, (p.returncode, err[-2000:])
    assert took < 3.0, f"stopped {took:.2f} s after the signal"
    assert f"error: interrupted ({signal.Signals(sig).name}); {out} left unchanged" in err
    assert "Traceback" not in err
    assert _sha(out) == before and _hidden(tmp_path) == []


def test_compiled_simulation_yields_to_signals(monkeypatch):
    """The numba kernel runs in blocks: a signal 0.2 s into a 60 s simulation is handled
    within milliseconds, not when the compiled loop ends (one call took seconds)."""
    from rotorcli.config import load_rig
    from rotorcli.measure import MeasureOptions, measure
    from rotorcli.sim import kernel
    from rotorcli.sim.truth import parse_truth

    class Alarm(Exception):
        pass

    def on_alarm(signum, frame):
        raise Alarm

    started = []
    run = kernel.run

    def timed_run(*args, **kwargs):
        started.append(time.monotonic())
        signal.setitimer(signal.ITIMER_REAL, 0.2)
        return run(*args, **kwargs)

    rig, _ = load_rig(TRUTH)
    truth = parse_truth(rig, str(TRUTH))
    old = signal.signal(signal.SIGALRM, on_alarm)
    monkeypatch.setattr(kernel, "run", timed_run)
    try:
        with pytest.raises(Alarm):
            measure(rig, truth, MeasureOptions(test="prbs", duration_s=60.0))
        took = time.monotonic() - started[0]
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert len(started) == 1 and took < 1.0, f"{took:.2f} s"


def test_blocks_give_the_same_result(monkeypatch):
    """Running the kernel in blocks of 37 periods, of kernel.BLOCK, or in one call gives
    bit-identical records (noise generator, controller, loop delay, coil lag, contact)."""
    from rotorcli.config import load_rig
    from rotorcli.measure import MeasureOptions, measure
    from rotorcli.sim import kernel
    from rotorcli.sim.truth import parse_truth

    rig, _ = load_rig(TRUTH)
    truth = parse_truth(rig, str(TRUTH))
    opts = MeasureOptions(test="impulse", duration_s=0.5, amplitude_a=3.0, seed=4)
    run = kernel.run
    recs = []
    for block in (37, kernel.BLOCK, 10**9):
        monkeypatch.setattr(kernel, "run", functools.partial(run, block=block))
        recs.append(measure(rig, truth, opts))
    for r in recs[1:]:
        for name in ("current", "internal", "external"):
            assert np.array_equal(getattr(r, name), getattr(recs[0], name)), name
    assert np.ptp(recs[0].internal) > 0  # a response, not zeros


def test_rename_of_a_set_is_not_cut_by_a_signal(tmp_path, monkeypatch):
    """SIGTERM arriving between the renames of a set waits until the set is in place."""
    from rotorcli import artifacts
    from rotorcli.artifacts import Interrupted, atomic_paths, interrupt_handler

    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    a.write_bytes(b"old a")
    b.write_bytes(b"old b")
    replace = os.replace
    calls = []

    def replace_and_signal(src, dst):
        calls.append(dst)
        replace(src, dst)
        if len(calls) == 1:
            os.kill(os.getpid(), signal.SIGTERM)  # handled at the next bytecode

    old = signal.signal(signal.SIGTERM, interrupt_handler)
    monkeypatch.setattr(artifacts.os, "replace", replace_and_signal)
    try:
        with pytest.raises(Interrupted) as exc, atomic_paths([a, b]) as (ta, tb):
            ta.write_bytes(b"new a")
            tb.write_bytes(b"new b")
    finally:
        signal.signal(signal.SIGTERM, old)
        artifacts.reset_interrupts()
    assert exc.value.exit_code == 143
    assert calls == [b, a]  # the first target (the one a Makefile names) last
    assert (a.read_bytes(), b.read_bytes()) == (b"new a", b"new b")
    assert _hidden(tmp_path) == []


# ------------------------------------------------------------------------------------------
# SIGKILL: the next run removes the temporary


HOLD = """
import sys, time
from rotorcli.artifacts import atomic_path
with atomic_path(sys.argv[1]) as tmp:
    tmp.write_bytes(b"half an artifact")
    print(tmp, flush=True)
    time.sleep(120)
"""


def _holder(target: Path) -> tuple[subprocess.Popen, Path]:
    """A writer that stops in the middle of its atomic write of ``target``."""
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(target)], stdout=subprocess.PIPE,
                         text=True, env=ENV)
    return p, Path(p.stdout.readline().strip())


def test_next_run_removes_a_killed_writers_temporary(tmp_path):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(TINY)
    out = tmp_path / "model.h5"
    killed, stale = _holder(out)
    alive, live = _holder(out)
    try:
        assert stale.name.startswith(f".model.h5.{killed.pid}.") and stale.is_file()
        killed.kill()
        killed.wait()
        assert stale.is_file()  # SIGKILL: no handler ran
        r = _run(["build", cfg, "-o", out])
        assert r.exit_code == 0, r.output
        assert not stale.exists()  # its writer is gone
        assert live.is_file() and live.read_bytes() == b"half an artifact"  # still writing
        with h5py.File(out, "r") as f:
            assert f.attrs["format"] == "rotor-model"
    finally:
        alive.kill()
        alive.wait()
    r = _run(["build", cfg, "-o", out])
    assert r.exit_code == 0, r.output
    assert _hidden(tmp_path) == []


def test_sigkill_during_the_write_of_a_real_stage(good_record, tmp_path):
    """`rotor measure` killed while its record is being written leaves .x.h5.<pid>.*.tmp
    and the old x.h5; the next `rotor measure -o x.h5` removes the temporary."""
    out = tmp_path / "x.h5"
    out.write_bytes(good_record.read_bytes())
    before = _sha(out)
    p = subprocess.Popen([ROTOR, "measure", str(TRUTH), "--test", "prbs", "--duration", "30",
                          "-o", str(out)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, env=ENV, cwd=tmp_path)
    prefix = f".x.h5.{p.pid}."
    seen: dict[str, float] = {}
    try:
        while p.poll() is None:
            now = time.monotonic()
            names = [n for n in os.listdir(tmp_path) if n.startswith(prefix)]
            for n in names:
                seen.setdefault(n, now)
            # the write's temporary, not the output check's probe (there for microseconds)
            if any(now - seen[n] > 0.02 for n in names):
                p.kill()
                break
            time.sleep(0.002)
    finally:
        p.kill()
        p.wait()
    assert p.returncode == -signal.SIGKILL, "the run ended before its temporary was seen"
    left = [n for n in os.listdir(tmp_path) if n.startswith(prefix)]
    assert left and _sha(out) == before
    r = _run(["measure", TRUTH, "--test", "prbs", "--duration", "0.2", "-o", out])
    assert r.exit_code == 0, r.output
    assert _hidden(tmp_path) == [] and _sha(out) != before


# ------------------------------------------------------------------------------------------
# identify's pair: one run id


PARAMS = """basis_max_hz: 2500
frequency: {f_min_hz: 5, f_max_hz: 450, segment_s: 0.5}
stages:
  - {domain: time}
parameters:
  - {name: kn_x1, kind: bearing_kn, axes: [x1]}
  - {name: ki_x1, kind: bearing_ki, axes: [x1]}
"""


@pytest.fixture(scope="module")
def identified(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("pair")
    work = d / "work"
    for args in (["build", CONFIGS / "thesis_rig.yaml", "-o", work / "model.h5"],
                 ["measure", TRUTH, "--test", "prbs", "--seed", "21", "--duration", "0.5",
                  "--amplitude", "0.02", "--sample-rate", "4000", "--control-rate", "8000",
                  "-o", work / "prbs.h5"]):
        r = _run(args)
        assert r.exit_code == 0, r.output
    (work / "params.yaml").write_text(PARAMS)
    rig = d / "results" / "thesis_rig"
    r = _run(["identify", work / "model.h5", work / "prbs.h5", "--params",
              work / "params.yaml", "-o", rig / "identified.h5"])
    assert r.exit_code == 0, r.output
    return rig / "identified.h5"


def _attrs(p: Path) -> dict:
    with h5py.File(p, "r") as f:
        return {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}


@pytest.mark.slow  # a real identify run (build, measure, fit: ~10 s)
def test_identify_pair_shares_one_run_id(identified):
    red = identified.with_name("identified.reduced.h5")
    a, b = _attrs(identified), _attrs(red)
    assert a["run_id"] == b["run_id"] and len(a["run_id"]) == 32
    assert json.loads(a["run_set"]) == json.loads(b["run_set"]) == ["identified.h5",
                                                                      "identified.reduced.h5"]
    r = _run(["metrics", identified.parent])
    assert r.exit_code == 0, r.output


@pytest.mark.slow  # a real identify run (build, measure, fit: ~10 s)
def test_mismatched_pair_refused(identified, tmp_path):
    """A reduced model from another run beside identified.h5: `rotor metrics` and
    `rotor report` (its readers) exit 2 naming both files."""
    import shutil

    rig = tmp_path / "results" / "thesis_rig"
    shutil.copytree(identified.parent, rig)
    (rig / "metrics.json").unlink(missing_ok=True)
    red = rig / "identified.reduced.h5"
    with h5py.File(red, "a") as f:  # as if written by another run
        f.attrs["run_id"] = "0" * 32
    for args in (["metrics", rig], ["report", tmp_path / "results", "-o",
                                    tmp_path / "report.html"]):
        r = _run(args)
        assert r.exit_code == 2, r.output
        assert f"{rig / 'identified.h5'}" in r.output and f"{red}" in r.output, r.output
        assert "not written by the same run" in r.output
    assert not (rig / "metrics.json").exists() and not (tmp_path / "report.html").exists()


def test_pair_cut_between_its_renames_is_refused(tmp_path, monkeypatch):
    """What a SIGKILL between identify's renames leaves (the reduced model new, identified.h5
    old) is refused by the readers; the first target is renamed last, so make still sees the
    old identified.h5 and runs identify again."""
    from rotorcli import artifacts
    from rotorcli.artifacts import (
        atomic_h5,
        atomic_paths,
        check_run_set,
        new_run_id,
        run_set_attrs,
    )
    from rotorcli.errors import InputError

    out, red = tmp_path / "identified.h5", tmp_path / "identified.reduced.h5"

    def write_pair() -> None:
        prov = run_set_attrs(new_run_id(), [out, red])
        with atomic_paths([out, red]) as (t_out, t_red):
            for t, fmt in ((t_out, "rotor-model"), (t_red, "rotor-reduced")):
                with atomic_h5(t, fmt, 1, prov):
                    pass

    write_pair()
    check_run_set(out)
    check_run_set(red)
    replace = os.replace

    def killed_after_one(src, dst):
        replace(src, dst)
        raise SystemExit("killed")  # stands for SIGKILL: nothing after the first rename

    monkeypatch.setattr(artifacts.os, "replace", killed_after_one)
    old_id = _attrs(out)["run_id"]
    with pytest.raises(SystemExit):
        write_pair()
    assert _attrs(out)["run_id"] == old_id != _attrs(red)["run_id"]
    for p in (out, red):
        with pytest.raises(InputError, match="not written by the same run") as exc:
            check_run_set(p)
        assert str(out) in str(exc.value) and str(red) in str(exc.value)


def test_interrupt_lost_in_a_callback_is_not_printed(monkeypatch):
    """Seen: SIGTERM arriving inside a weakref callback printed "Exception ignored in ...
    Traceback" (Python cannot propagate an exception from there; the stage stops on the
    recorded signal instead). While a stage runs, such a lost Interrupted is dropped
    quietly; any other unraisable exception still reaches the previous hook, which is put
    back afterwards."""
    from rotorcli.artifacts import Interrupted
    from rotorcli.cli.common import _install_interrupts

    class Raises:
        def __init__(self, exc: BaseException):
            self.exc = exc

        def __del__(self):
            raise self.exc

    seen: list = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: seen.append(u.exc_value))
    before = sys.unraisablehook
    restore = _install_interrupts()
    try:
        Raises(Interrupted(signal.SIGTERM))
        assert seen == []
        Raises(ValueError("kept"))
        assert [type(e) for e in seen] == [ValueError]
    finally:
        restore()
    assert sys.unraisablehook is before
    Raises(Interrupted(signal.SIGINT))  # outside a stage: reported as before
    assert [type(e) for e in seen] == [ValueError, Interrupted]
