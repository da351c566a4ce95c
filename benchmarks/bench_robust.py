"""Benchmark of `rotor robust` (issue 20): N linear verifications of the thesis rig's
H-infinity controller on a Dask LocalCluster with 1 and with 2 workers.

Reports the wall time of each run (cluster start included) and of its evaluations alone,
the speed-up (target >= 1.7x on two cores: PASS/FAIL), the per-sample cost against one
verification of `rotor synth` (the same verify_controller call, in this process), the
memory of each worker and the machine's load (os.getloadavg: the target can only be met on
a quiet machine; a run beside other work says so). Writes results/bench/robust.json.

    .venv/bin/python benchmarks/bench_robust.py [--n 200] [--out results/bench/robust.json]

The spread: every parameter of configs/thesis_rig_params.yaml with a 5 % standard deviation
and the bias current uniform within +-10 % of the model's own bias (taken from the model).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET = 1.7


def _prepare(d: Path) -> tuple[Path, Path, Path]:
    """Model, H-infinity controller and spread file of the thesis rig in ``d``."""
    import yaml

    from rotorcli.artifacts import provenance
    from rotorcli.build import build_model, write_model
    from rotorcli.config import load_rig
    from rotorcli.control.weights import load_weights
    from rotorcli.synth import synth_hinf, verification_speeds, write_controller

    rig, text = load_rig(ROOT / "configs/thesis_rig.yaml")
    res = build_model(rig, text)
    model = d / "model.h5"
    write_model(res, str(model), provenance(text))
    sp = rig.speed_range
    ctrl = synth_hinf(res.model, text, load_weights(None),
                      verification_speeds(sp.min, sp.max), model_path=model)
    cpath = d / "hinf.h5"
    write_controller(cpath, ctrl, provenance(text, [model]))
    params = yaml.safe_load((ROOT / "configs/thesis_rig_params.yaml").read_text())
    ib = float(res.model.bias_current.max())
    spread = {"parameters": [{**p, "sd": 0.05} for p in params["parameters"]],
              "bias_current": {"min": 0.9 * ib, "max": 1.1 * ib}}
    for p in spread["parameters"]:
        p.pop("bounds", None)
        p.pop("widen", None)
        p.pop("description", None)
    spath = d / "spread.yaml"
    spath.write_text(yaml.safe_dump(spread, sort_keys=False))
    return model, cpath, spath


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--out", default=str(ROOT / "results/bench/robust.json"))
    args = ap.parse_args()
    os.environ.setdefault("ROTOR_THREADS", "1")
    from rotorcli.threads import apply

    apply(1)
    from rotorcli.robust import Sample, evaluate, execute, read_inputs, robust_job

    load_before = os.getloadavg()
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        t = time.perf_counter()
        model, ctrl, spread = _prepare(d)
        print(f"prepared thesis rig model + H-inf controller in {time.perf_counter() - t:.1f} s",
              flush=True)
        inp = read_inputs(model, ctrl)
        job = robust_job(inp, args.n, 1, spread)
        # one `rotor synth` verification: the nominal plant, in this process
        single = []
        for _ in range(3):
            t = time.perf_counter()
            evaluate(job.problem, Sample(0, tuple(job.problem.center), None))
            single.append(time.perf_counter() - t)
        t_single = statistics.median(single)
        print(f"single verification (as in `rotor synth`): {t_single:.2f} s", flush=True)
        ref = None
        for w in (1, 2):
            t = time.perf_counter()
            rows, info = execute(job, d / f"r{w}.h5", workers=w)
            wall = time.perf_counter() - t
            eval_s = sum(r["metrics"]["seconds"] for r in rows)
            rss = info.get("worker_rss_bytes") or {}
            runs[w] = {"wall_s": wall, "sum_eval_s": eval_s, "per_sample_wall_s": wall / args.n,
                       "per_sample_eval_s": eval_s / args.n,
                       "worker_rss_mb": sorted(v / 2**20 for v in rss.values()),
                       "load_after": os.getloadavg()[0]}
            vals = [[r["metrics"][k] for k in sorted(r["metrics"]) if k != "seconds"]
                    for r in rows]
            runs[w]["same_as_1_worker"] = True if ref is None else vals == ref
            ref = ref or vals
            print(f"{w} worker(s): {wall:.1f} s wall ({wall / args.n:.3f} s/sample), "
                  f"evaluations {eval_s / args.n:.3f} s/sample, worker RSS "
                  + ", ".join(f"{m:.0f} MB" for m in runs[w]["worker_rss_mb"]), flush=True)
    speedup = runs[1]["wall_s"] / runs[2]["wall_s"]
    load = max(load_before[0], runs[1]["load_after"], runs[2]["load_after"])
    cores = os.cpu_count() or 1
    quiet = load < 0.5
    verdict = "PASS" if speedup >= TARGET else "FAIL"
    note = ("machine quiet" if quiet else
            f"machine NOT quiet (1-min load up to {load:.2f} on {cores} cores): other "
            "processes took CPU time from the workers, so this ratio does not measure what "
            "two free cores give; run again on a quiet machine")
    print(f"speed-up 2 vs 1 workers: {speedup:.2f}x (target >= {TARGET}x): {verdict}; {note}")
    print(f"per-sample cost on 2 workers vs one `rotor synth` verification: "
          f"{runs[2]['per_sample_wall_s'] / t_single:.2f}x (wall/N) ")
    out = {"n": args.n, "single_verification_s": t_single, "runs": runs, "speedup": speedup,
           "target": TARGET, "verdict": verdict, "load_before": load_before,
           "max_load": load, "quiet": quiet, "note": note, "cores": cores,
           "python": sys.version.split()[0], "machine": platform.platform(),
           "same_results_1_and_2_workers": runs[2]["same_as_1_worker"],
           "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2))
    print(f"written {args.out}")
    return 0 if verdict == "PASS" and runs[2]["same_as_1_worker"] else 1


if __name__ == "__main__":
    sys.exit(main())
