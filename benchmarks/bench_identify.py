"""Benchmark of `rotor identify` (issue 16): over random truths on two rig geometries, the
median parameter error, the coverage of the 2-sigma intervals, the NRMSE before / after and the
time per identification (target <= 30 s on two cores). Writes results/bench/identify.json.

    .venv/bin/python benchmarks/bench_identify.py [--truths 24] [--thesis 1]

Geometries (neither is the thesis rig; ``--thesis 1``, the default, also times one
identification of the thesis rig's 23 factors, the 30 s target):

- ``tiny``: one magnetic bearing (x1, y1), a rotor on soft end mounts, a secondary shaft
  clamped at one end (TINY of tests/rigs.py); 7 factors;
- ``twin``: two bearings (x1, y1, x2, y2), the rotor between two clamped secondary shafts,
  one per end; 11 factors (kn, ki per axis, both shafts' damping, each clamp pair per plane).

Truths: every factor uniform in 1 +- 15 %, sensor noise 1e-7 m, 0.02 A PRBS (0.4 s tiny,
0.6 s twin, 2 kHz). Coverage counts the factors reported identifiable; issue 16's criterion is
per factor: one line per factor and geometry, PASS when its 2-sigma intervals held the truth
in >= 85 % of the >= 20 truths where it was reported identifiable, FAIL below, 'too few' when
it was so reported in fewer than 20 (use more ``--truths``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

TWIN = {
    "name": "twin", "description": "two-bearing rig of benchmarks/bench_identify.py",
    "materials": {"steel": {"E": 2.1e11, "density": 7850}},
    "members": [
        {"name": "rotor", "rotating": True, "material": "steel", "node_prefix": "R",
         "damping": {"stiffness": 4e-5},
         "elements": [{"length": 0.1, "od": 0.07, "id": 0.06, "repeat": 6}]},
        {"name": "shaft_1", "material": "steel", "node_prefix": "S", "z0": -0.12,
         "damping": {"stiffness": 3e-5},
         "elements": [{"length": 0.11, "od": 0.02, "repeat": 3}]},
        {"name": "shaft_2", "material": "steel", "node_prefix": "T", "z0": 0.39,
         "damping": {"stiffness": 2.5e-5},
         "elements": [{"length": 0.11, "od": 0.022, "repeat": 3}]}],
    "discs": [{"name": "disc", "node": "R4", "mass": 1.2, "diameter": 0.12, "thickness": 0.02}],
    "supports": [{"name": "end_a", "node": "R1", "k": 8e4},
                 {"name": "end_b", "node": "R7", "k": 5e4},
                 {"name": "clamp_1a", "node": "S1", "k": 1e7, "kr": 1e4},
                 {"name": "clamp_1b", "node": "S2", "k": 1e7, "kr": 1e4},
                 {"name": "clamp_2a", "node": "T3", "k": 1.2e7, "kr": 1e4},
                 {"name": "clamp_2b", "node": "T4", "k": 1.2e7, "kr": 1e4}],
    "magnetic_bearings": [
        {"name": "mb_1", "rotor_node": "R2", "shaft_node": "S4", "axes": ["x1", "y1"],
         "turns": 100, "pole_area": 0.6e-4, "gap": 0.6e-3, "bias_current": 2.5,
         "current_limit": 5.0, "clearance": 0.3e-3},
        {"name": "mb_2", "rotor_node": "R6", "shaft_node": "T1", "axes": ["x2", "y2"],
         "turns": 110, "pole_area": 0.6e-4, "gap": 0.65e-3, "bias_current": 2.5,
         "current_limit": 5.0, "clearance": 0.3e-3}],
    "sensors": {"internal": [{"name": "i1", "rotor_node": "R3", "shaft_node": "S3",
                              "axes": ["x1", "y1"]},
                             {"name": "i2", "rotor_node": "R5", "shaft_node": "T2",
                              "axes": ["x2", "y2"]}],
                "external": [{"name": "e1", "rotor_node": "R3", "axes": ["x1", "y1"]},
                             {"name": "e2", "rotor_node": "R5", "axes": ["x2", "y2"]}]},
    "speed_range": {"min": 0, "max": 100},
}
TWIN_PARAMS = """
max_extra_stages: 0
small_signal: false
frequency: {f_min_hz: 8, f_max_hz: 360, segment_s: 0.2}
stages: [{domain: frequency}, {domain: time}]
parameters:
""" + "".join(f"  - {{name: kn_{a}, kind: bearing_kn, axes: [{a}]}}\n"
              f"  - {{name: ki_{a}, kind: bearing_ki, axes: [{a}]}}\n"
              for a in ("x1", "y1", "x2", "y2")) + """
  - {name: shaft_1_damping, kind: member_damping, member: shaft_1}
  - {name: shaft_2_damping, kind: member_damping, member: shaft_2}
  - {name: clamp_1_x, kind: support_lateral, supports: [clamp_1a, clamp_1b], planes: [x]}
  - {name: clamp_1_y, kind: support_lateral, supports: [clamp_1a, clamp_1b], planes: [y]}
  - {name: clamp_2_x, kind: support_lateral, supports: [clamp_2a, clamp_2b], planes: [x]}
"""


def twin_truth(rng: np.random.Generator, spread: float = 0.15, noise: float = 1e-7):
    from rotorcli.config import parse_rig

    d = yaml.safe_load(yaml.safe_dump(TWIN))
    f: dict[str, float] = {}
    for m in d["members"][1:]:
        f[f"{m['name']}_damping"] = v = float(rng.uniform(1 - spread, 1 + spread))
        m["damping"]["stiffness"] *= v
    for end in ("1", "2"):
        fx, fy = (float(v) for v in rng.uniform(1 - spread, 1 + spread, 2))
        if end == "2":
            fy = 1.0  # clamp_2_y is not a factor of TWIN_PARAMS: the truth keeps it nominal
        f[f"clamp_{end}_x"], f[f"clamp_{end}_y"] = fx, fy
        for s in d["supports"]:
            if s["name"].startswith(f"clamp_{end}"):
                k = s.pop("k")
                s["kxx"], s["kyy"] = k * fx, k * fy
    ks = {ax: float(rng.uniform(1 - spread, 1 + spread)) for ax in ("x1", "y1", "x2", "y2")}
    for ax, v in ks.items():
        f[f"kn_{ax}"] = f[f"ki_{ax}"] = v
    d["truth"] = {"bearings": {"constant_scale": ks},
                  "sensors": {"internal": {"noise": noise}, "external": {"noise": noise}}}
    return parse_rig(yaml.safe_dump(d, sort_keys=False)), f


def run_geometry(name, rig, model, params, truths, duration, progress) -> dict:
    from test_identify_honest import prbs

    from rotorcli.identify import identify

    errors, hits, before, after, seconds = [], [], [], [], []
    per: dict[str, list[bool]] = {}
    for k, (trig, truth) in enumerate(truths):
        rec = prbs(trig, 1000 + k, duration)
        t0 = time.perf_counter()
        ident = identify(model, rig, params, [(f"{name}_{k}", rec)],
                         require_convergence=False)
        seconds.append(time.perf_counter() - t0)
        before.append(ident.fit_before["overall"])
        after.append(ident.fit_after["overall"])
        for i, n in enumerate(ident.names):
            errors.append(abs(ident.theta[i] / truth[n] - 1))
            if ident.identifiable(n):
                h = bool(abs(ident.theta[i] - truth[n]) <= 2 * ident.stderr[i])
                hits.append(h)
                per.setdefault(n, []).append(h)
        progress(name, k + 1, len(truths))
    return {
        "truths": len(truths), "factors": len(params.parameters),
        "median_abs_error": float(np.median(errors)),
        "coverage_2sigma": float(np.mean(hits)) if hits else None,
        "coverage_per_factor": {n: float(np.mean(h)) for n, h in per.items()},
        "reported_per_factor": {n: len(h) for n, h in per.items()},
        "reported_identifiable": len(hits),
        "nrmse_before_median": float(np.median(before)),
        "nrmse_after_median": float(np.median(after)),
        "seconds_median": float(np.median(seconds)), "seconds_max": float(np.max(seconds)),
    }


COVERAGE = 0.85  # issue 16: each factor reported identifiable, over >= MIN_TRUTHS truths
MIN_TRUTHS = 20


def coverage_lines(geometry: str, r: dict) -> list[str]:
    """One PASS / FAIL line per factor of a geometry's result ``r`` (run_geometry): PASS when
    its 2-sigma intervals held the truth in >= COVERAGE of the >= MIN_TRUTHS truths where it
    was reported identifiable; FAIL below; 'too few' when it was reported identifiable in
    fewer truths (the criterion then does not apply: say so rather than pass it)."""
    out = []
    for n, c in r["coverage_per_factor"].items():
        k = r["reported_per_factor"][n]
        verdict = ("too few" if k < MIN_TRUTHS else "PASS" if c >= COVERAGE else "FAIL")
        out.append(f"  {geometry:6s} {n:18s} coverage {c:5.2f} over {k:3d} truths  {verdict}")
    return out


def thesis_timing() -> dict:
    """One identification of configs/thesis_rig_params.yaml's 23 factors from a 2 s PRBS
    record at 5 kHz of tests/test_identify.py's deviated thesis rig: wall time."""
    from test_identify import truth_text

    from rotorcli.config import load_rig, parse_rig
    from rotorcli.fe.assembly import assemble
    from rotorcli.identify import identify
    from rotorcli.identify.params import load_params
    from rotorcli.measure import MeasureOptions, measure
    from rotorcli.sim.truth import parse_truth

    rig, _ = load_rig(ROOT / "configs" / "thesis_rig.yaml")
    model = assemble(rig)
    params, _ = load_params(ROOT / "configs" / "thesis_rig_params.yaml")
    trig = parse_rig(truth_text(True))
    rec = measure(trig, parse_truth(trig), MeasureOptions(
        test="prbs", seed=1, duration_s=2.0, sample_rate_hz=5000.0, amplitude_a=0.02))
    t0 = time.perf_counter()
    ident = identify(model, rig, params, [("bench", rec)], require_convergence=False)
    return {"seconds": time.perf_counter() - t0, "factors": len(ident.names),
            "nrmse_before": ident.fit_before["overall"],
            "nrmse_after": ident.fit_after["overall"],
            "not_estimated": [n for n in ident.names if not ident.identifiable(n)]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--truths", type=int, default=24, help="per geometry (>= 20 reports of "
                    "each factor are needed for its PASS / FAIL: a few truths leave one at "
                    "a bound)")
    ap.add_argument("--thesis", type=int, default=1, help="1: also time the 23 factors of "
                    "configs/thesis_rig_params.yaml on the deviated thesis rig (0: skip)")
    ap.add_argument("--out", default=str(ROOT / "results" / "bench" / "identify.json"))
    a = ap.parse_args()

    from test_identify_honest import PARAMS_7, tiny, truth_rig

    from rotorcli.config import parse_rig
    from rotorcli.fe.assembly import assemble
    from rotorcli.identify.params import parse_params

    def progress(name: str, i: int, n: int) -> None:
        print(f"  {name}: {i}/{n}", flush=True)

    out = {}
    rig, model = tiny()
    out["tiny"] = run_geometry("tiny", rig, model, parse_params(PARAMS_7),
                               [truth_rig(np.random.default_rng(5000 + k))
                                for k in range(a.truths)], 0.4, progress)
    trig = parse_rig(yaml.safe_dump(TWIN, sort_keys=False))
    out["twin"] = run_geometry("twin", trig, assemble(trig), parse_params(TWIN_PARAMS),
                               [twin_truth(np.random.default_rng(6000 + k))
                                for k in range(a.truths)], 0.6, progress)
    if a.thesis:
        out["thesis_rig_timing"] = thesis_timing()
    verdicts: list[str] = []
    print(f"{'geometry':8s} {'truths':>6s} {'median |err|':>12s} {'coverage':>9s} "
          f"{'NRMSE before':>12s} {'after':>8s} {'s / ident':>9s}")
    for g, r in out.items():
        if g == "thesis_rig_timing":
            print(f"thesis rig, 23 factors, one 2 s record at 5 kHz: {r['seconds']:.1f} s "
                  f"(target < 30 s); NRMSE {r['nrmse_before']:.4f} -> {r['nrmse_after']:.4f}")
            continue
        cov = f"{r['coverage_2sigma']:.3f}" if r["coverage_2sigma"] is not None else "-"
        print(f"{g:8s} {r['truths']:6d} {r['median_abs_error']:12.2e} {cov:>9s} "
              f"{r['nrmse_before_median']:12.4f} {r['nrmse_after_median']:8.4f} "
              f"{r['seconds_median']:9.1f}")
        for line in coverage_lines(g, r):
            verdicts.append(next(v for v in ("PASS", "FAIL", "too few") if line.endswith(v)))
            print(line)
    ok = verdicts and all(v == "PASS" for v in verdicts)
    print(f"per-factor coverage >= {COVERAGE:.2f}: {'PASS' if ok else 'FAIL'} "
          f"({verdicts.count('PASS')} of {len(verdicts)} factor-geometry pairs)")
    out["per_factor_coverage_pass"] = bool(ok)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out, indent=1))
    print(f"written {a.out}")


if __name__ == "__main__":
    main()
