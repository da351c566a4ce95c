"""`make bench-diagnose`: `rotor diagnose` on rigs it was never tuned to (issue 15).

Each case (:mod:`rotorcli.diagnose.cases`, seeds 1..60, two support dead bands and a block of
rotating cases: :func:`default_seeds`): a rig geometry (the thesis rig, the
case-study-like rotor with a bearing and a shaft, or a randomly perturbed one), a truth
that differs from the nominal YAML by random +-20 % parameter changes and by structure
(modal damping; a twice finer mesh on the generated rigs), an identification on a clean
PRBS record of that truth, then a diagnosis of two PRBS records (3 A, 2 A) carrying none,
one or two library effects or one effect outside the library; the rotating block's cases
(:func:`~rotorcli.diagnose.cases.make_rotating_case`) are diagnosed on three balance-kind runs
below the first critical and carry unbalance, rotor run-out, aero load, or unbalance +
run-out (scored with the singles and pairs, and on their own: amount and angle errors).

Prints the confusion matrix (true effect -> top-1 chosen), per-effect recall and
precision, the false-positive rate on clean cases, the share of out-of-library cases left
"unexplained" with nothing accepted, the median parameter error of the chosen effects, the
error before/after and the time, with PASS/FAIL lines for the issue's targets; writes
everything to results/bench/diagnose.json.

    .venv/bin/python benchmarks/diagnose_matrix.py [--cases N] [--quick] [--jobs 2]
        [--only pair] [--seeds 18,21]

``--quick``: 10 cases. ``--only KIND`` (clean, single, pair, outside): of the seeds, run
only the cases of that kind (their draw is unchanged: seed 18 is the same case either way);
``--seeds``: an explicit list of seeds; ``--cases N``: seeds 1..N. Cases run in ``--jobs`` processes
(one BLAS thread each).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import Counter, defaultdict
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TARGETS = {"single_top1": 0.90, "pair_both": 0.70, "clean_nothing": 0.95,
           "outside_unexplained": 0.80, "param_error_median": 0.20, "minutes": 15.0}


def _one(seed: int) -> dict:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from rotorcli.threads import apply

    apply(1)
    from rotorcli.diagnose.cases import case_for, run_case

    try:
        return run_case(case_for(seed))
    except Exception as exc:  # noqa: BLE001 - a crashed case is a result, reported as such
        return {"seed": seed, "error": f"{type(exc).__name__}: {exc}"}


def default_seeds() -> list[int]:
    """Seeds 1..60 (as they always were), two support dead bands (``DEAD_BAND_SEEDS``: seeds
    1..60 draw none) and the rotating block (``ROTATING_SEEDS``: balance-kind records with
    unbalance, run-out, aero load and unbalance + run-out on each geometry)."""
    from rotorcli.diagnose.cases import DEAD_BAND_SEEDS, ROTATING_SEEDS

    return list(range(1, 61)) + list(DEAD_BAND_SEEDS) + list(ROTATING_SEEDS)


def rotating_metrics(rows: list[dict]) -> dict:
    """Scores of the rotating cases: top-1 of the singles, both of the pairs, and per
    rotating effect the median relative vector error, the median amount error and the
    median |angle error| (deg) of its (amount, angle) pairs."""
    import numpy as np

    rot = [r for r in rows if "error" not in r and r.get("rotating")]
    single = [r for r in rot if r["kind"] == "single"]
    pair = [r for r in rot if r["kind"] == "pair"]
    detail: dict[str, list] = defaultdict(list)
    for r in rot:
        for e, v in r.get("param_detail", {}).items():
            detail[e] += v
    return {"cases": len(rot),
            "single_top1": (sum(r["top1"] == r["truth"][0] for r in single) / len(single)
                            if single else None),
            "pair_both": (sum(set(r["truth"]) <= set(r["chosen"]) for r in pair) / len(pair)
                          if pair else None),
            "exact": sum(set(r["truth"]) == set(r["chosen"]) for r in rot),
            "params": {e: {"vector": float(np.median([x["vector"] for x in v])),
                           "amount": float(np.median([x["amount"] for x in v])),
                           "angle_deg": float(np.median([abs(x["angle_deg"]) for x in v])),
                           "n": len(v)} for e, v in detail.items()}}


def select(seeds: list[int], kind: str) -> list[int]:
    """The seeds whose case (:func:`~rotorcli.diagnose.cases.make_case`) is of ``kind``."""
    from rotorcli.diagnose.cases import draw_kind

    return [s for s in seeds if draw_kind(s) == kind]


def metrics(rows: list[dict]) -> dict:
    """Scores of the cases (module docstring)."""
    import numpy as np

    ok = [r for r in rows if "error" not in r]
    by = defaultdict(list)
    for r in ok:
        by[r["kind"]].append(r)
    single = by["single"]
    pair = by["pair"]
    clean = by["clean"]
    outside = by["outside"]
    confusion: dict[str, Counter] = defaultdict(Counter)
    for r in single:
        confusion[r["truth"][0]][r["top1"] or "nothing"] += 1
    for r in clean:
        confusion["clean"][r["top1"] or "nothing"] += 1
    for r in outside:
        confusion[f"outside:{r['truth'][0]}"][r["top1"] or "nothing"] += 1
    tp, fp, fn = Counter(), Counter(), Counter()
    for r in single + pair + clean + outside:
        truth = set(r["truth"]) if r["kind"] in ("single", "pair") else set()
        chosen = set(r["chosen"])
        for e in chosen & truth:
            tp[e] += 1
        for e in chosen - truth:
            fp[e] += 1
        for e in truth - chosen:
            fn[e] += 1
    names = sorted(set(tp) | set(fp) | set(fn))
    per_effect = {e: {"recall": tp[e] / (tp[e] + fn[e]) if tp[e] + fn[e] else None,
                      "precision": tp[e] / (tp[e] + fp[e]) if tp[e] + fp[e] else None,
                      "tp": tp[e], "fp": fp[e], "fn": fn[e]} for e in names}
    perr = [v for r in single + pair for v in r["param_error"].values()]

    def share(xs, pred):
        return sum(1 for x in xs if pred(x)) / len(xs) if xs else None

    return {
        "cases": len(rows), "crashed": len(rows) - len(ok),
        "counts": {k: len(v) for k, v in by.items()},
        "single_top1": share(single, lambda r: r["top1"] == r["truth"][0]),
        "pair_both": share(pair, lambda r: set(r["truth"]) <= set(r["chosen"])),
        "clean_nothing": share(clean, lambda r: not r["chosen"]),
        "clean_false_positive_rate": share(clean, lambda r: bool(r["chosen"])),
        "outside_unexplained": share(outside, lambda r: not r["chosen"] and r["unexplained"]),
        "param_error_median": float(np.median(perr)) if perr else None,
        "error_before_median": float(np.median([r["error_before"] for r in ok])) if ok else None,
        "error_after_median": float(np.median([r["error_after"] for r in ok])) if ok else None,
        "confusion": {k: dict(v) for k, v in confusion.items()},
        "per_effect": per_effect,
        "seconds_per_case_median": float(np.median([r["seconds"] for r in ok])) if ok else None,
        "rotating": rotating_metrics(rows),
    }


def report(m: dict, minutes: float, jobs: int) -> list[str]:
    lines = [f"{m['cases']} cases ({m['counts']}), {m['crashed']} crashed, "
             f"{minutes:.1f} min on {jobs} process(es)", "", "confusion (truth -> top-1):"]
    for k, v in sorted(m["confusion"].items()):
        lines.append(f"  {k:28s} " + ", ".join(f"{n}: {c}" for n, c in sorted(v.items())))
    lines += ["", "per effect: recall / precision (tp, fp, fn)"]
    for e, v in m["per_effect"].items():
        def f(x):
            return "  -  " if x is None else f"{x:5.2f}"
        lines.append(f"  {e:24s} {f(v['recall'])} / {f(v['precision'])} "
                     f"({v['tp']}, {v['fp']}, {v['fn']})")
    rot = m.get("rotating") or {}
    if rot.get("cases"):
        lines += ["", f"rotating cases: {rot['cases']} ({rot['exact']} exactly right), singles "
                  f"top-1 {rot['single_top1']}, pairs complete {rot['pair_both']}"]
        for e, v in sorted(rot["params"].items()):
            lines.append(f"  {e:24s} vector error {v['vector']:.3g}, amount {v['amount']:.3g}, "
                         f"angle {v['angle_deg']:.3g} deg (median of {v['n']})")
    lines.append("")
    lines.append(f"clean false-positive rate {m['clean_false_positive_rate']}")
    lines.append(f"error before / after (median) {m['error_before_median']} / "
                 f"{m['error_after_median']}")
    checks = [("single effects top-1", m["single_top1"], TARGETS["single_top1"], ">="),
              ("both effects of a pair", m["pair_both"], TARGETS["pair_both"], ">="),
              ("clean cases with nothing accepted", m["clean_nothing"],
               TARGETS["clean_nothing"], ">="),
              ("out-of-library unexplained, nothing accepted", m["outside_unexplained"],
               TARGETS["outside_unexplained"], ">="),
              ("chosen parameters, median relative error", m["param_error_median"],
               TARGETS["param_error_median"], "<="),
              ("whole benchmark, minutes", minutes, TARGETS["minutes"], "<=")]
    for name, v, t, op in checks:
        ok = v is not None and (v >= t if op == ">=" else v <= t)
        vs = "n/a" if v is None else f"{v:.3g}"
        lines.append(f"{'PASS' if ok else 'FAIL'}  {name}: {vs} (target {op} {t:g})")
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=None,
                    help="seeds first-seed..first-seed+N-1 (default: default_seeds())")
    ap.add_argument("--quick", action="store_true", help="10 cases")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--only", choices=("clean", "single", "pair", "outside"), default=None,
                    help="run only the seeds whose case is of this kind")
    ap.add_argument("--seeds", default=None, help="comma-separated seeds (instead of 1..N)")
    ap.add_argument("--out", default=str(ROOT / "results" / "bench" / "diagnose.json"))
    a = ap.parse_args()
    n = 10 if a.quick else a.cases
    if a.seeds:
        seeds = [int(v) for v in a.seeds.split(",")]
    elif n is None:
        seeds = default_seeds()
    else:
        seeds = list(range(a.first_seed, a.first_seed + n))
    if a.only:
        seeds = select(seeds, a.only)
    n = len(seeds)
    t0 = time.perf_counter()
    rows: list[dict] = []
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)

    def write(partial: bool) -> list[str]:
        minutes = (time.perf_counter() - t0) / 60.0
        rows.sort(key=lambda r: r["seed"])
        m = metrics(rows)
        lines = report(m, minutes, a.jobs)
        tmp = out.with_suffix(".tmp")
        tmp.write_text(json.dumps({"partial": partial, "metrics": m, "minutes": minutes,
                                   "jobs": a.jobs, "seeds": seeds, "targets": TARGETS,
                                   "report": lines, "cases": rows}, indent=1, default=str))
        tmp.replace(out)  # after every case: an interrupted run leaves its cases so far
        return lines

    with ProcessPoolExecutor(max_workers=a.jobs) as ex:
        futs = {ex.submit(_one, s): s for s in seeds}
        for k, fu in enumerate(as_completed(futs), 1):
            r = fu.result()
            rows.append(r)
            msg = r.get("error") or (f"{r['geometry']:10s} {r['kind']:7s} truth "
                                     f"{r['truth']} chosen {r['chosen']} "
                                     f"({r['seconds']:.0f} s)")
            print(f"[{k}/{n}] seed {r['seed']}: {msg}", flush=True)
            write(partial=k < n)
    lines = write(partial=False)
    print("\n".join(lines))
    return 0 if all(ln.startswith("PASS") for ln in lines if ln[:4] in ("PASS", "FAIL")) else 1


if __name__ == "__main__":
    raise SystemExit(main())
