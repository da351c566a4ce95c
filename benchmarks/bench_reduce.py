"""Timings of `rotor reduce` on the thesis rig (200 states).

Run: .venv/bin/python benchmarks/bench_reduce.py [config.yaml]
Prints: time to reduce by each method, time to validate, and the time of one frequency
response over 1000 frequencies of the reduced model against the full model (direct
second-order solves, and the full first-order state space).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from rotorcli import reduce as R
from rotorcli.config import load_rig
from rotorcli.fe.assembly import assemble

ROOT = Path(__file__).resolve().parents[1]


def best(fn, repeat: int = 3) -> float:
    """Best wall time of ``repeat`` calls, s."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    cfg = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "configs" / "thesis_rig.yaml"
    rig, _ = load_rig(cfg)
    model = assemble(rig)
    print(f"{rig.name}: {2 * model.n_dof} states")
    freqs = np.linspace(0.0, 1000.0, 1000)
    for method in R.METHODS:
        t_red = best(lambda m=method: R.reduce(model, m, 1000.0))
        red = R.reduce(model, method, 1000.0)
        ss = R.reduced_state_space(red, 150.0)
        t_frf = best(lambda ss=ss: R.ss_frequency_response(*ss, freqs))
        print(f"  {method:>12s}: reduce {1e3 * t_red:8.1f} ms -> {red.states} states; "
              f"FRF 1000 freqs at 150 Hz speed {1e3 * t_frf:7.1f} ms")
    t_full = best(lambda: R.full_frequency_response(model, freqs, 150.0), repeat=2)
    full_ss = R.full_state_space(model, 150.0)
    t_full_ss = best(lambda: R.ss_frequency_response(*full_ss, freqs), repeat=2)
    print(f"  full model FRF 1000 freqs: {1e3 * t_full:8.1f} ms (second-order solves, n = "
          f"{model.n_dof}), {1e3 * t_full_ss:8.1f} ms (state space, {2 * model.n_dof} states)")
    red = R.reduce(model, "second-order", 1000.0)
    t_val = best(lambda: R.validate(model, red, [0.0, 75.0, 150.0]), repeat=1)
    print(f"  validation (3 speeds, 2 x 2001 + 400 frequencies, step): {t_val:.2f} s")


if __name__ == "__main__":
    main()
