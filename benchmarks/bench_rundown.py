"""Benchmark: a 150 -> 0 Hz run-down at the 10 kHz control rate with the H-inf controller.

The modal plant (28 modes up to 3 kHz), the nonlinear bearings and touchdown on, the order-48
discrete H-inf controller of `rotor synth hinf` in the loop, the default drag (150 -> 0 Hz in
60 s). Target: under 10 s wall. Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python
benchmarks/bench_rundown.py [WORKDIR]`` (builds the model and controller there if missing).
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    from rotorcli.artifacts import Artifact
    from rotorcli.fe.model_io import load_model
    from rotorcli.rundown import engine_controller, plan_model
    from rotorcli.sim import profile as P
    from rotorcli.sim.engine import simulate
    from rotorcli.synth import load_controller

    work = Path(sys.argv[1] if len(sys.argv) > 1 else "/tmp/bench_rundown")
    work.mkdir(parents=True, exist_ok=True)
    model_p, hinf_p = work / "model.h5", work / "hinf.h5"
    rotor = str(Path(sys.executable).parent / "rotor")
    if not model_p.exists():
        subprocess.run([rotor, "build", str(ROOT / "configs/thesis_rig.yaml"), "-o",
                        str(model_p)], check=True, capture_output=True)
    if not hinf_p.exists():
        subprocess.run([rotor, "synth", "hinf", str(model_p), "-o", str(hinf_p)], check=True,
                       capture_output=True)
    with Artifact(model_p, "rotor-model") as art:
        m = load_model(art)
        text = art.text("config")
    ctrl = load_controller(hinf_p)
    plan = plan_model(m, text, 3000.0)
    drag = P.parse_drag(P.DEFAULT_DRAG)
    dur = P.coast_time(drag, 150.0, 0.0)
    rate = 10_000.0
    tt = np.arange(int(round(dur * rate)) + 1) / rate
    sp = P.coast_speed(tt, drag, 150.0)
    unb = [(n, me * 0.25, ph) for n, me, ph in plan.pattern]
    t0 = time.perf_counter()
    res = simulate(plan.plant, dur, control_rate_hz=rate, record_rate_hz=2000.0, speed_hz=sp,
                   unbalance=unb, bearings=plan.bearings, touchdown=plan.touchdown,
                   controller=engine_controller(ctrl), record_state=True)
    wall = time.perf_counter() - t0
    print(f"run-down 150 -> 0 Hz, {dur:.1f} s simulated at {rate:g} Hz control, {plan.plant.r} "
          f"modes, H-inf order {ctrl.Kd.n}, {res.substeps} substeps: {wall:.2f} s wall, "
          f"{dur / wall:.1f}x faster than real time (target < 10 s); contacts "
          f"{len(res.contacts['time_s'])}")


if __name__ == "__main__":
    main()
