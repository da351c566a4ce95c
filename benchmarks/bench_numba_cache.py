"""Benchmark: the simulation kernel's numba compile happens once per install, not per process
(plain script: `.venv/bin/python benchmarks/bench_numba_cache.py`).

`rotorcli/sim/kernel.py` compiles with ``@njit(cache=True)``: numba writes the machine code
beside the source (``__pycache__``) or, where that folder cannot be written (a package
installed read-only), in its user-wide cache (``NUMBA_CACHE_DIR`` or ~/.cache). Here a fresh
``NUMBA_CACHE_DIR`` is used, so that the first process must compile, and three `rotor
measure` runs in fresh processes are timed: the first compiles (about 5 s), the next two
must load the cache. Fails (exit 1) unless the cached runs are at least 2 s faster than the
first, i.e. the compile did not happen again.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROTOR = Path(sys.executable).parent / "rotor"
TRUTH = ROOT / "configs" / "overhung_rig_truth.yaml"


def one_run(env: dict, out: Path) -> float:
    t0 = time.perf_counter()
    subprocess.run([str(ROTOR), "measure", str(TRUTH), "--test", "impulse", "--duration",
                    "0.2", "-o", str(out)], env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        # numba looks beside the source first; a source folder it can write keeps using it,
        # so point the cache away from it to see a compile: NUMBA_CACHE_DIR overrides both
        env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba"),
               "ROTOR_PROGRESS": "off"}
        times = [one_run(env, Path(tmp) / f"r{i}.h5") for i in range(3)]
        files = sorted(p.name for p in (Path(tmp) / "numba").rglob("*.nbi"))
    saved = times[0] - max(times[1:])
    res = {"first_s": round(times[0], 2), "cached_s": [round(t, 2) for t in times[1:]],
           "compile_saved_s": round(saved, 2), "cache_index_files": files}
    print(json.dumps(res))
    if saved < 2.0 or not files:
        print("FAIL: the cached runs did not skip the compile", file=sys.stderr)
        return 1
    print(f"ok: compile {saved:.1f} s paid once; later processes load the cache")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
