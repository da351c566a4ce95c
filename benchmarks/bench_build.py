"""Benchmark of `rotor build` pieces on the 200-state thesis rig (issue 2), and the whole
build of the thesis rig with a 1,000-element rotor (issue 23: 996 elements, 8,072 states,
the sparse path).

Run: `make bench` or `.venv/bin/python benchmarks/bench_build.py`. Prints wall times (best of
several repeats) for: assembly + modal analysis at rest, Campbell over 100 speeds, unbalance
response over 1000 speeds, and the whole build stage; then the large build's stages.
"""

from __future__ import annotations

import platform
import sys
import time
from pathlib import Path

import numpy as np

from rotorcli.build import build_model
from rotorcli.config import load_rig
from rotorcli.fe.assembly import assemble
from rotorcli.fe.modal import campbell, coupled_modes, member_modes
from rotorcli.fe.response import unbalance_response

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def best(fn, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    rig, text = load_rig(ROOT / "configs" / "thesis_rig.yaml")
    model = assemble(rig)
    speeds = np.linspace(0, 150, 100)
    rspeeds = np.linspace(0, 150, 1000)

    def modal():
        m = assemble(rig)
        for mem in m.members:
            member_modes(m, mem.name, 12)
        coupled_modes(m, 0.0, 12)

    rows = [
        ("assemble + modes at rest (members, coupled)", best(modal)),
        ("Campbell, 100 speeds, 12 modes", best(lambda: campbell(model, speeds, 12))),
        ("Campbell, 100 speeds, full eigenproblem", best(lambda: campbell(model, speeds, 12,
                                                                        n_basis=0), 2)),
        ("unbalance response, 1000 speeds", best(lambda: unbalance_response(
            model, rspeeds, [("R5", 2e-4, 0.0)]))),
        ("whole build stage (incl. 600-point SVs)", best(lambda: build_model(rig, text), 3)),
    ]
    print(f"machine: {platform.machine()} {platform.processor() or ''}, "
          f"python {platform.python_version()}, states {2 * model.n_dof}")
    for name, t in rows:
        print(f"  {name:48s} {t * 1e3:9.1f} ms")
    large(rig, text)


def large(rig, text: str, k: int = 83) -> None:
    """The whole build of the thesis rig with each rotor element cut in ``k``, once, with the
    time at which each stage ended (progress callbacks)."""
    from test_large_model import refine

    big = refine(rig, k)
    stamps: list[tuple[str, float]] = []
    t = time.perf_counter()
    result = build_model(big, text, progress=lambda st, i, n: stamps.append(
        (st, time.perf_counter() - t)) if i == n else None)
    total = time.perf_counter() - t
    print(f"thesis rig, rotor refined to {big.members[0].n_elements} elements: "
          f"states {result.states}")
    last = 0.0
    for st, at in stamps:
        print(f"  {st:48s} {(at - last) * 1e3:9.1f} ms")
        last = at
    print(f"  {'whole build stage':48s} {total * 1e3:9.1f} ms")


if __name__ == "__main__":
    main()
