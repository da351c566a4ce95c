"""The CLI's thread policy for the BLAS/OpenMP pools under numpy and scipy.

The stages' linear algebra is many small matrices (element assembly, 200-state eigenproblems,
frequency responses at thousands of points, RK4 steps in numba) and the pipeline runs stages
side by side (Make, CI, Dask). An OpenBLAS pool of one thread per core then spins against the
other processes and against numba: on a busy two-core machine `rotor build` took 4.7x longer
with the library default than with one thread. So every stage runs its BLAS on one thread
unless ``STAGE_THREADS`` says it measurably gains from more (`make bench` measures both; see
benchmarks/bench_threads.py).

Override, strongest first: ``rotor --threads N STAGE ...``, then the environment variable
``ROTOR_THREADS=N``; N = 0 or 'default' leaves the libraries their own default.

The limit is applied twice over: as the pools' environment variables (read when a library
loads, and the CLI loads numpy and scipy only inside a command) and through ``threadpoolctl``
for any pool that is already loaded (a user calling the library from Python).
"""

from __future__ import annotations

import os
import sys

ENV_VAR = "ROTOR_THREADS"

DEFAULT_THREADS = 1
"""BLAS threads for a stage not named in STAGE_THREADS."""

STAGE_THREADS: dict[str, int] = {}
"""Stages that measurably gain from more than one BLAS thread (none did on the machines
measured: see the README's thread-policy section)."""

POOL_ENV_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                 "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")


def parse_threads(value: str | int | None, source: str) -> int | None:
    """Thread count from an option or environment value: None (not given), 0 (the libraries'
    default) or a positive count. Raises InputError naming ``source`` otherwise."""
    from .errors import InputError

    if value is None or value == "":
        return None
    if isinstance(value, str) and value.strip().lower() == "default":
        return 0
    try:
        n = int(value)
    except (TypeError, ValueError):
        n = -1
    if n < 0 or n > 1024:
        raise InputError(f"{value!r} is not a thread count; allowed: 0 or 'default' (the "
                         "libraries' own default) or 1..1024", field=source)
    return n


def threads_for(stage: str | None, override: int | None = None) -> int:
    """BLAS threads for ``stage``: the override if given, else the stage's policy (0 = leave
    the libraries' default)."""
    if override is not None:
        return override
    return STAGE_THREADS.get(stage or "", DEFAULT_THREADS)


def apply(n: int) -> None:
    """Limit every BLAS/OpenMP pool to ``n`` threads (0: leave the defaults).

    Sets the pools' environment variables for libraries not loaded yet, and calls threadpoolctl
    for those already loaded (only if numpy is imported: importing it here would slow
    ``--help``)."""
    if n <= 0:
        return
    for var in POOL_ENV_VARS:
        os.environ[var] = str(n)
    if "numpy" in sys.modules:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=n)


def pool_info() -> list[dict]:
    """The loaded thread pools (after importing numpy and scipy.linalg): library, API,
    version, threads."""
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_info

    return [{k: p.get(k) for k in ("internal_api", "prefix", "version", "num_threads")}
            for p in threadpool_info()]
