"""Benchmark of `rotor synth` on the 200-state thesis rig (issues 8 and 21).

Run: `.venv/bin/python benchmarks/bench_synth.py [--cli]`. Prints wall times (best of
several repeats) and, for the whole stages, the CPU time of the process and its children
(the synthesis runs in a child process; on a shared machine the CPU time is the steadier
figure) for: the reduction to the design model, the well-posedness checks, the gamma
bisection over sb10fd (in-process with the swept norm at every step, decided by ab13dd
alone, with the Parrott floor that skips the gammas no controller can reach, the latter
confirmed and backed off as `synth hinf` runs it, and in the time-limited child process),
the whole H-inf stage with verification on the full model, its parts (the full-model
verification at every speed, the loop curves), the PD stage, the overhung rig's H-inf stage
with plant-derived weights and its relaxation retries; the plant-derived defaults (PD gains,
H-inf weights); the export of the 48-state controller (C source, balanced truncation to 12
states, second-order sections of the reduced one) and the loop curves. ``--cli`` adds the
import time of ``rotorcli.synth`` and the wall time of `rotor synth hinf` as a user runs it
(the CLI limits BLAS to one thread, rotorcli.threads; this script applies the same policy:
with the library's default two threads on a busy two-core machine the bisection took 13x the
CPU).
"""

from __future__ import annotations

import platform
import resource
import shutil
import subprocess
import sys
import tempfile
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


def _cpu() -> float:
    """CPU seconds of this process and its (waited-for) children."""
    a, b = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def best(fn, repeats: int = 3) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def best_cpu(fn, repeats: int = 3) -> tuple[float, float, object]:
    """(best wall s, best CPU s of the process and its children, result)."""
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        t, c = time.perf_counter(), _cpu()
        out = fn()
        walls.append(time.perf_counter() - t)
        cpus.append(_cpu() - c)
    return min(walls), min(cpus), out


def cli(args: list[str], repeats: int = 3) -> float:
    """Best wall time of a fresh interpreter running ``args`` (s)."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run(args, cwd=ROOT, check=True, capture_output=True)
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    from rotorcli.threads import apply, threads_for

    apply(threads_for("synth"))  # the CLI's BLAS policy (one thread), as a user runs it
    rig, text = load_rig(ROOT / "configs" / "thesis_rig.yaml")
    model = assemble(rig)
    w = load_weights()
    speeds = verification_speeds(rig.speed_range.min, rig.speed_range.max)
    t_red, red = best(lambda: reduce(model, "second-order", 1000.0))
    aug = H.augmented_plant(reduced_plant(red, model, 0.0), w, model.axes, model.external_axes)
    t_wp, _ = best(lambda: H.check_well_posed(aug))
    scaled, _ = H.scale_plant(aug)
    t_bis, bis = best(lambda: H.bisect_gamma(scaled))
    t_fast, fast = best(lambda: H.bisect_gamma(scaled, swept=False))
    t_floor, floor = best(lambda: H.parrott_bound(scaled))
    t_fl, fl = best(lambda: H.bisect_gamma(scaled, swept=False, floor=floor))
    t_des, des = best(lambda: H.bisect_and_back_off(scaled, aug))
    t_child, _ = best(lambda: H.synthesise(scaled))
    t_hinf, c_hinf, ctrl = best_cpu(lambda: synth_hinf(model, text, w, speeds))
    t_pd, c_pd, _ = best_cpu(lambda: synth_pd(model, text, PDGains(), speeds))
    from rotorcli.control.verify import verify_controller

    Kc, Kd0 = ctrl.Kc, ctrl.Kd
    t_ver, _ = best(lambda: verify_controller(model, (Kc.A, Kc.B, Kc.C, Kc.D),
                                              (Kd0.A, Kd0.B, Kd0.C, Kd0.D), Kd0.dt, speeds,
                                              max_zone="B"))
    from rotorcli.control.weights import plant_weights as _pw
    from rotorcli.synth import config_unbalance

    orig, otext = load_rig(ROOT / "configs" / "overhung_rig.yaml")
    omodel = assemble(orig)
    ow = _pw(omodel, config_unbalance(otext))
    ospeeds = verification_speeds(orig.speed_range.min, orig.speed_range.max)
    t_ov, c_ov, octrl = best_cpu(lambda: synth_hinf(omodel, otext, ow, ospeeds), repeats=2)
    relaxed = octrl.info.get("weights_relaxed", {}).get("factor", 1)
    print(f"python {platform.python_version()}, numpy {np.__version__}, "
          f"{platform.machine()}")
    print(f"design model {red.states} states, augmented plant {aug.P.n} states")
    print(f"reduce (second-order, 1 kHz)      {t_red:8.3f} s")
    print(f"well-posedness checks             {t_wp:8.3f} s")
    print(f"gamma bisection ({len(bis.history)} sb10fd calls)  {t_bis:8.3f} s "
          f"(gamma {bis.gamma:.4g})")
    print(f"  decided by ab13dd (swept=False) {t_fast:8.3f} s (same gammas: "
          f"{str(fast.history) == str(bis.history)})")
    print(f"  with the Parrott floor {floor:.5g}    {t_fl:8.3f} s ({len(fl.history)} sb10fd "
          f"calls, {len(fl.skipped)} gammas skipped; the bound {t_floor:.3f} s; same "
          f"controller: {fl.gamma == fast.gamma and np.array_equal(fl.K.A, fast.K.A)})")
    print(f"bisection + confirmation + back-off {t_des:6.3f} s (gamma_opt {des.gamma_opt:.6g}, "
          f"backed off {des.backed_off})")
    print(f"bisection in child process        {t_child:8.3f} s")
    print(f"synth hinf (with verification)    {t_hinf:8.3f} s, CPU {c_hinf:.3f} s (order "
          f"{ctrl.order}, gamma {ctrl.gamma:.4g}, verified {ctrl.verified})")
    print(f"  verification ({len(speeds)} speeds)        {t_ver:8.3f} s")
    print(f"synth pd (with verification)      {t_pd:8.3f} s, CPU {c_pd:.3f} s")
    print(f"overhung synth hinf (derived)     {t_ov:8.3f} s, CPU {c_ov:.3f} s (rotor target "
          f"relaxed {relaxed:g}x, verified {octrl.verified})")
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
    if "--cli" in sys.argv:
        py = sys.executable
        rotor = str(Path(py).with_name("rotor"))
        t_imp = cli([py, "-c", "import rotorcli.synth"])
        t_ctl = cli([py, "-c", "import control"])
        tmp = Path(tempfile.mkdtemp(prefix="bench_synth_"))
        t_cli = min(cli([rotor, "synth", "hinf", "results/thesis_rig/diagnosed.h5",
                         "--weights", "configs/thesis_rig_weights.yaml",
                         "-o", str(tmp / f"h{k}.h5")], repeats=1) for k in range(3))
        shutil.rmtree(tmp)
        print(f"import rotorcli.synth (fresh)     {t_imp:8.3f} s (python-control alone "
              f"{t_ctl:.3f} s)")
        print(f"rotor synth hinf (CLI, thesis)    {t_cli:8.3f} s")


if __name__ == "__main__":
    main()
