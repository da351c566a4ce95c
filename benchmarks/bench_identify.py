"""Benchmark: identify the 23 parameters of configs/thesis_rig_params.yaml from one 2 s PRBS
record at 5 kHz of a deviated thesis rig (target: under 30 s). Prints the wall time.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_identify.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main() -> None:
    from test_identify import truth_text  # the deviated rig of the acceptance tests

    from rotorcli.config import load_rig, parse_rig
    from rotorcli.fe.assembly import assemble
    from rotorcli.identify import identify
    from rotorcli.identify_params import load_params
    from rotorcli.measure import MeasureOptions, measure
    from rotorcli.sim.truth import parse_truth

    rig, _ = load_rig(ROOT / "configs" / "thesis_rig.yaml")
    model = assemble(rig)
    params, _ = load_params(ROOT / "configs" / "thesis_rig_params.yaml")
    trig = parse_rig(truth_text(True))
    rec = measure(trig, parse_truth(trig), MeasureOptions(
        test="prbs", seed=1, duration_s=2.0, sample_rate_hz=5000.0, amplitude_a=0.02))
    t0 = time.perf_counter()
    ident = identify(model, rig, params, [("bench", rec)])
    dt = time.perf_counter() - t0
    print(f"identify: {len(ident.names)} parameters, {rec.n} samples at "
          f"{rec.sample_rate_hz:g} Hz: {dt:.1f} s wall (target < 30 s); NRMSE "
          f"{ident.fit_before['overall']:.4f} -> {ident.fit_after['overall']:.4f}; stages "
          + ", ".join(f"{s.domain} {s.seconds:.1f} s" for s in ident.stages))
    for name, why in ident.frozen.items():
        print(f"  not identifiable from this record: {name} ({why})")


if __name__ == "__main__":
    main()
