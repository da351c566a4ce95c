"""Benchmark: a whole `rotor rundown` (issue 21 target: >= 50x real time on two cores).

Times :func:`rotorcli.rundown.run_rundown` on the thesis rig's truth with the H-inf controller
(calibrated unbalance, ramp:2 spin-up to 150 Hz, coast-down to 0 Hz), as `rotor rundown
results/thesis_rig/diagnosed.h5 --truth configs/thesis_rig_truth.yaml --controller
results/thesis_rig/hinf.h5` runs it (without reading and writing files or drawing figures),
and prints, min of N runs with the load average: ``rate_engine`` = the run-down's own
seconds (spin-up + coast-down, ``profile_s``) / the wall seconds inside all engine calls
(calibration and check runs included: the issue-21 target), ``rate_wall`` = ``simulated_s``
(all engine calls' simulated seconds) / the whole call's wall seconds, and ``rate_cpu``.
The compile is paid (or the cache loaded) by a short warm-up run first. Run:
``OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_rundown.py [N] [CONTROLLER]
[reuse]`` (CONTROLLER hinf, pd or none; ``reuse``: the calibration of an untimed uncontrolled
run-down reused, as `rotor rundown --calibration` does; the bundled pipeline's artifacts in
results/thesis_rig/ must exist).
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "results" / "thesis_rig"
TRUTH = ROOT / "configs" / "thesis_rig_truth.yaml"


def setup(kind: str):
    """(plan, speed_max_hz, controller or None) of the thesis rig's truth."""
    from rotorcli.artifacts import Artifact
    from rotorcli.config import load_rig
    from rotorcli.fe.model_io import MODEL_FORMATS
    from rotorcli.rundown import plan_truth
    from rotorcli.sim.truth import parse_truth, virtual_rig

    with Artifact(RIG / "diagnosed.h5", MODEL_FORMATS) as art:
        smax = float(art.attrs()["speed_max_hz"])
    rig, _ = load_rig(TRUTH)
    plan = plan_truth(virtual_rig(rig, parse_truth(rig, str(TRUTH))), 3000.0)
    ctrl = None
    if kind != "none":
        from rotorcli.synth import load_controller

        ctrl = load_controller(RIG / f"{kind}.h5")
    return plan, smax, ctrl


def quiet(*args, **kwargs) -> None:
    """No progress bar."""


def timed_engine(walls: list[float]):
    """Wrap rotorcli.rundown.simulate so that each engine call's wall seconds go to
    ``walls`` (the wrapper of the previous call is replaced, not stacked)."""
    import rotorcli.rundown as R

    orig = getattr(R.simulate, "engine", R.simulate)

    def counted(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return orig(*args, **kwargs)
        finally:
            walls.append(time.perf_counter() - t0)

    counted.engine = orig
    R.simulate = counted


def main() -> None:
    from rotorcli.rundown import RundownOptions, run_rundown

    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    kind = sys.argv[2] if len(sys.argv) > 2 else "hinf"
    reuse = len(sys.argv) > 3 and sys.argv[3] == "reuse"
    plan, smax, ctrl = setup(kind)
    run_rundown(plan, RundownOptions(to_hz=2.0, end_hz=1.0, unbalance=[]), smax, ctrl,
                kind, progress=quiet)  # warm-up: compile or load the numba cache
    opts = RundownOptions()
    if reuse:  # the calibration of the uncontrolled run-down, as --calibration takes it
        c = run_rundown(plan, RundownOptions(), smax, None, "none", progress=quiet)
        opts.reuse = (c.unbalance, c.calibration, "the uncontrolled run-down")
    walls, cpus, engine, res = [], [], [], None
    load = [os.getloadavg()[0]]
    for _ in range(runs):
        calls: list[float] = []
        timed_engine(calls)
        c0, t0 = time.process_time(), time.perf_counter()
        res = run_rundown(plan, opts, smax, ctrl, kind, progress=quiet)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        engine.append(sum(calls))
        load.append(os.getloadavg()[0])
    sim = float(res.info["simulated_s"])
    prof = float(res.info["profile_s"])
    print(json.dumps({
        "controller": kind, "calibration_reused": reuse, "simulated_s": round(sim, 3),
        "profile_s": round(prof, 3), "engine_calls": int(res.info["engine_calls"]),
        "wall_s": [round(w, 2) for w in walls], "cpu_s": [round(c, 2) for c in cpus],
        "engine_wall_s": [round(w, 2) for w in engine],
        "rate_engine": round(prof / min(engine), 1),
        "rate_wall": round(sim / min(walls), 1), "rate_cpu": round(sim / min(cpus), 1),
        "load_1min": [round(x, 2) for x in load], "target_rate": 50.0,
        "touchdown_speed_hz": res.touchdown_speed_hz,
        "max_current_a": res.max_current_a,
        "max_rotor_amplitude_m": res.max_rotor_amplitude_m,
        "unbalance_scale": res.calibration.get("scale")}))


if __name__ == "__main__":
    main()
