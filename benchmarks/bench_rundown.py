"""Benchmark: a whole `rotor rundown` (issue 21 target: >= 50x real time on two cores).

Times :func:`rotorcli.rundown.run_rundown` on the thesis rig's truth with the H-inf controller
(calibrated unbalance, ramp:2 spin-up to 150 Hz, coast-down to 0 Hz), as `rotor rundown
results/thesis_rig/diagnosed.h5 --truth configs/thesis_rig_truth.yaml --controller
results/thesis_rig/hinf.h5` runs it (without reading and writing files or drawing figures),
and prints the rate = simulated seconds of all engine calls (the run's ``simulated_s``) /
wall seconds, min of N runs, with the load average. The compile is paid (or the cache loaded)
by a short warm-up run first. Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python
benchmarks/bench_rundown.py [N] [CONTROLLER]`` (CONTROLLER hinf, pd or none; the bundled
pipeline's artifacts in results/thesis_rig/ must exist).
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


def main() -> None:
    from rotorcli.rundown import RundownOptions, run_rundown

    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    kind = sys.argv[2] if len(sys.argv) > 2 else "hinf"
    plan, smax, ctrl = setup(kind)
    run_rundown(plan, RundownOptions(to_hz=2.0, end_hz=1.0, unbalance=[]), smax, ctrl,
                kind, progress=quiet)  # warm-up: compile or load the numba cache
    walls, cpus, res = [], [], None
    load = [os.getloadavg()[0]]
    for _ in range(runs):
        c0, t0 = time.process_time(), time.perf_counter()
        res = run_rundown(plan, RundownOptions(), smax, ctrl, kind, progress=quiet)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        load.append(os.getloadavg()[0])
    sim = float(res.info["simulated_s"])
    print(json.dumps({
        "controller": kind, "simulated_s": round(sim, 3),
        "engine_calls": int(res.info["engine_calls"]),
        "wall_s": [round(w, 2) for w in walls], "cpu_s": [round(c, 2) for c in cpus],
        "rate_wall": round(sim / min(walls), 1), "rate_cpu": round(sim / min(cpus), 1),
        "load_1min": [round(x, 2) for x in load], "target_rate": 50.0,
        "touchdown_speed_hz": res.touchdown_speed_hz,
        "max_current_a": res.max_current_a,
        "max_rotor_amplitude_m": res.max_rotor_amplitude_m,
        "unbalance_scale": res.calibration.get("scale")}))


if __name__ == "__main__":
    main()
