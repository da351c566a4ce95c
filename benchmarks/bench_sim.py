"""Benchmark of the time-domain engine (plain script: `.venv/bin/python benchmarks/bench_sim.py`).

1. A 60 s run-down (150 -> 0 Hz) of the nominal thesis rig at a 10 kHz control rate with the
   nonlinear bearings at 3 A bias, the declared unbalance and touchdown, on the modal basis
   of the structure up to 3 kHz: wall time and ratio to real time (target >= 30x).
2. The same on the full model (all 100 modes = the 200-state model): the RK4 step is then set
   by its fastest eigenvalue, the top modes' stiffness-proportional (Rayleigh) damping
   beta w^2 ~ 2e8 1/s, so only a short run (0.05 s), with the ratio per simulated second.
3. The linear part against scipy.signal.lsim on the same modal system: a 60 s PRBS current
   input at 0 speed, linearised bearings (eq. 5.12), no touchdown; wall times and the largest
   difference of the internal-sensor outputs.

Numba compile time is measured separately (first call) and kept out of the timings.
Options: --quick (shorter runs, for a smoke test).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    dur = 6.0 if args.quick else 60.0
    full_dur = 0.01 if args.quick else 0.05

    from scipy import signal

    from rotorcli.config import load_rig
    from rotorcli.fe.assembly import assemble
    from rotorcli.sim.engine import Bearings, Touchdown, make_plant, simulate
    from rotorcli.sim.signals import linear_speed, prbs

    rig, _ = load_rig(ROOT / "configs" / "thesis_rig.yaml")
    model = assemble(rig)
    ub = [(u.node, u.mass * u.radius, u.phase) for u in rig.unbalance]
    out: dict = {}

    t0 = time.perf_counter()
    plant = make_plant(model, f_max_hz=3000.0)
    simulate(plant, 0.01, speed_hz=100.0, unbalance=ub)  # compile (or load the cache)
    out["first_call_s (numba compile or cache load)"] = round(time.perf_counter() - t0, 3)

    def rundown(p, duration):
        n = int(round(duration * 1e4))
        speed = linear_speed(np.arange(n + 1) * 1e-4, 150.0, 0.0, duration)
        t1 = time.perf_counter()
        res = simulate(p, duration, speed_hz=speed, unbalance=ub, record_rate_hz=2000.0)
        return time.perf_counter() - t1, res

    wall, res = rundown(plant, dur)
    out["modal"] = {"modes": plant.r, "substeps_per_period": res.substeps,
                    "substeps_in_contact": res.substeps_contact,
                    "step_s": res.step_s, "simulated_s": dur, "wall_s": round(wall, 3),
                    "x_real_time": round(dur / wall, 1),
                    "us_per_control_period": round(wall / (dur * 1e4) * 1e6, 3),
                    "touchdown_events": len(res.contacts["time_s"]) + res.contacts_dropped,
                    "first_touchdown_speed_hz": (round(float(res.contacts["speed_hz"][0]), 2)
                                                 if res.touchdown else None)}

    full = make_plant(model, f_max_hz=None)
    # the full-order run-down over its first full_dur seconds (same law, same profile slope)
    n = int(round(full_dur * 1e4))
    speed = linear_speed(np.arange(n + 1) * 1e-4, 150.0, 150.0 - 2.5 * full_dur, full_dur)
    t1 = time.perf_counter()
    resf = simulate(full, full_dur, speed_hz=speed, unbalance=ub, record_rate_hz=2000.0)
    wall_f = time.perf_counter() - t1
    out["full"] = {"modes": full.r, "states": 2 * full.r, "substeps_per_period": resf.substeps,
                   "substeps_in_contact": resf.substeps_contact,
                   "step_s": resf.step_s, "simulated_s": full_dur, "wall_s": round(wall_f, 3),
                   "x_real_time": round(full_dur / wall_f, 3),
                   "wall_for_60s_estimate_s": round(60.0 * wall_f / full_dur, 1)}
    resm = simulate(plant, full_dur, speed_hz=speed, unbalance=ub, record_rate_hz=2000.0)
    out["full"]["max_internal_difference_vs_modal_m"] = float(
        np.max(np.abs(resf.internal - resm.internal)))
    out["full"]["max_internal_m"] = float(np.max(np.abs(resf.internal)))

    # linear part against scipy.signal.lsim (ZOH input, same modal system)
    a = len(model.axes)
    n = int(round(dur * 1e4))
    t = np.arange(n) * 1e-4
    cur = prbs(t, a, 0.2, seed=1)
    t1 = time.perf_counter()
    lin = simulate(plant, dur, current=cur, bearings=Bearings(law="linear"),
                   touchdown=Touchdown(enabled=False))
    wall_e = time.perf_counter() - t1
    b = plant.basis
    r = b.r
    K = b.Kr - plant.Pb.T @ np.diag(model.kn) @ plant.Pb
    A = np.block([[np.zeros((r, r)), np.eye(r)], [-K, -b.Cr]])
    B = np.vstack([np.zeros((r, a)), plant.Pb.T @ np.diag(model.ki)])
    C = np.hstack([plant.Pi, np.zeros((a, r))])
    sys = signal.StateSpace(A, B, C, np.zeros((a, a)))
    t1 = time.perf_counter()
    _, y, _ = signal.lsim(sys, cur, t, interp=False)
    wall_l = time.perf_counter() - t1
    out["linear_vs_lsim"] = {
        "simulated_s": dur, "engine_wall_s": round(wall_e, 3), "lsim_wall_s": round(wall_l, 3),
        "lsim_over_engine_time": round(wall_l / wall_e, 1),
        "max_abs_difference_m": float(np.max(np.abs(y - lin.internal))),
        "max_abs_output_m": float(np.max(np.abs(y))),
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
