"""Benchmark of the CLI's thread policy (issue 22): `rotor build` and `rotor identify` run as a
user runs them (no OPENBLAS_NUM_THREADS from make), with the policy and with the libraries'
default threading (`--threads default`), on an idle machine and beside one busy-loop process
that this script starts and stops itself. Prints the wall times and whether the policy was
slower than the library default in any case (exit 1 if it was, beyond 10 % and 0.5 s).

    .venv/bin/python benchmarks/bench_threads.py
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROTOR = [sys.executable, "-c", "from rotorcli.cli import main; main()"]
SETTINGS = {"policy": [], "library default": ["--threads", "default"]}


def user_env() -> dict[str, str]:
    """The environment of a user's shell: none of the pools' thread variables set."""
    return {k: v for k, v in os.environ.items()
            if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                         "ROTOR_THREADS")}


def run(args: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run([*ROTOR, *args], check=True, env=user_env(), stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def busy_loop() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        model, rec = d / "model.h5", d / "prbs.h5"
        run(["build", str(ROOT / "configs/thesis_rig.yaml"), "-o", str(model)])
        run(["measure", str(ROOT / "configs/thesis_rig_truth.yaml"), "--test", "prbs",
             "--seed", "21", "--duration", "2", "--amplitude", "0.02", "--sample-rate", "4000",
             "--control-rate", "8000", "-o", str(rec)])  # the pipeline's identification record
        stages = {
            "build": ["build", str(ROOT / "configs/thesis_rig.yaml"), "-o", str(d / "b.h5")],
            "identify": ["identify", str(model), str(rec), "--params",
                         str(ROOT / "configs/thesis_rig_params.yaml"), "-o", str(d / "i.h5")],
        }
        times: dict[tuple[str, str, str], float] = {}
        for load in ("idle", "one busy process"):
            proc = busy_loop() if load != "idle" else None
            try:
                for stage, args in stages.items():
                    for name, extra in SETTINGS.items():
                        times[(load, stage, name)] = run([*extra, *args])
            finally:
                if proc is not None:
                    proc.kill()
                    proc.wait()
    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}")
    slower = []
    for (load, stage, name), t in times.items():
        print(f"  {stage:9s} {load:17s} {name:16s} {t:7.1f} s")
        if name == "policy":
            ref = times[(load, stage, "library default")]
            if t > 1.1 * ref + 0.5:
                slower.append(f"{stage} {load}: {t:.1f} s against {ref:.1f} s")
    print("policy slower than the library default: " + ("; ".join(slower) or "in no case"))
    return 1 if slower else 0


if __name__ == "__main__":
    sys.exit(main())
