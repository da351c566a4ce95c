"""Benchmark of `rotor synth` on the 200-state thesis rig (issue 8).

Run: `.venv/bin/python benchmarks/bench_synth.py`. Prints wall times (best of several
repeats) for: the reduction to the design model, the well-posedness checks, the gamma
bisection over sb10fd (in-process and in the time-limited child process), the whole H-inf
stage with verification on the full model, and the PD stage; the plant-derived defaults
(PD gains, H-inf weights); the export of the 48-state controller (C source, balanced
truncation to 12 states, second-order sections of the reduced one) and the loop curves.
"""

from __future__ import annotations

import platform
import time
from pathlib import Path

import numpy as np

from rotorcli.config import load_rig
from rotorcli.control import hinf as H
from rotorcli.control.pd import PDGains
from rotorcli.control.verify import reduced_plant
from rotorcli.control.weights import load_weights
from rotorcli.fe.assembly import assemble
from rotorcli.reduce import reduce
from rotorcli.synth import synth_hinf, synth_pd, verification_speeds

ROOT = Path(__file__).resolve().parents[1]


def best(fn, repeats: int = 3) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def main() -> None:
    rig, text = load_rig(ROOT / "configs" / "thesis_rig.yaml")
    model = assemble(rig)
    w = load_weights()
    speeds = verification_speeds(rig.speed_range.min, rig.speed_range.max)
    t_red, red = best(lambda: reduce(model, "second-order", 1000.0))
    aug = H.augmented_plant(reduced_plant(red, model, 0.0), w, model.axes, model.external_axes)
    t_wp, _ = best(lambda: H.check_well_posed(aug))
    scaled, _ = H.scale_plant(aug)
    t_bis, bis = best(lambda: H.bisect_gamma(scaled))
    t_child, _ = best(lambda: H.synthesise(scaled))
    t_hinf, ctrl = best(lambda: synth_hinf(model, text, w, speeds), repeats=2)
    t_pd, _ = best(lambda: synth_pd(model, text, PDGains(), speeds), repeats=2)
    print(f"python {platform.python_version()}, numpy {np.__version__}, "
          f"{platform.machine()}")
    print(f"design model {red.states} states, augmented plant {aug.P.n} states")
    print(f"reduce (second-order, 1 kHz)      {t_red:8.3f} s")
    print(f"well-posedness checks             {t_wp:8.3f} s")
    print(f"gamma bisection ({len(bis.history)} sb10fd calls)  {t_bis:8.3f} s "
          f"(gamma {bis.gamma:.4g})")
    print(f"bisection in child process        {t_child:8.3f} s")
    print(f"synth hinf (with verification)    {t_hinf:8.3f} s (order {ctrl.order}, "
          f"gamma {ctrl.gamma:.4g}, verified {ctrl.verified})")
    print(f"synth pd (with verification)      {t_pd:8.3f} s")
    from rotorcli.control import export as X
    from rotorcli.control.pd import plant_pd_gains
    from rotorcli.control.verify import loop_curves
    from rotorcli.control.weights import plant_weights

    t_pg, _ = best(lambda: plant_pd_gains(model))
    t_pw, _ = best(lambda: plant_weights(model))
    Kd = ctrl.Kd
    e = X.Exported(Kd.A, Kd.B, Kd.C, Kd.D, Kd.dt, list(model.axes), model.current_limit,
                   "hinf", "tustin")
    t_c, _ = best(lambda: X.to_c(e))
    t_red, (Kr, Krd, _) = best(lambda: X.reduce_controller(ctrl.Kc, 12, Kd.dt))
    er = X.Exported(Krd.A, Krd.B, Krd.C, Krd.D, Kd.dt, list(model.axes), model.current_limit,
                    "hinf", "tustin")
    t_sos, ch = best(lambda: X.to_sos(er))
    t_loops, _ = best(lambda: loop_curves(model, (Kd.A, Kd.B, Kd.C, Kd.D), Kd.dt,
                                          [0.0, float(speeds.max())]), repeats=2)
    print(f"plant PD gains (kd scan)          {t_pg:8.3f} s")
    print(f"plant H-inf weights               {t_pw:8.3f} s")
    print(f"export C ({Kd.n} states)             {t_c:8.3f} s")
    print(f"balanced truncation to 12         {t_red:8.3f} s")
    print(f"second-order sections (12 states) {t_sos:8.3f} s ({len(ch)} channels)")
    print(f"loop curves (2 speeds)            {t_loops:8.3f} s")


if __name__ == "__main__":
    main()
