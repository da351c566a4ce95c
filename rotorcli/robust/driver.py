"""Run the samples of a job on Dask (``dask.distributed``): a LocalCluster on this machine's
cores, or an existing cluster at ``--scheduler tcp://HOST:8786``.

What goes over the wire: the :class:`~rotorcli.robust.evaluate.Problem` once (pickled, about
(2 P + 8) n^2 x 8 bytes: the model's matrices and the factor patterns, 4.2 MB for the thesis
rig with 23 parameters; ``Client.scatter``
with ``broadcast=True``, so every worker holds a copy and a lost worker loses none), then per
task a :class:`~rotorcli.robust.evaluate.Sample` (an index, P factors, a bias: well under a
kilobyte) and back a dict of about 16 floats. Workers import ``rotorcli`` (the same
installation on every node) and run :func:`~rotorcli.robust.evaluate.evaluate` itself, never
a closure.

Failures: a worker that dies has its tasks rescheduled by the scheduler; a task lost for good
(its worker died ``distributed.scheduler.allowed-failures`` times, the shared data lost) is
submitted again, up to ``resubmits`` times, with the Problem scattered again. Results are
handed to ``on_result`` as they finish (in any order); nothing depends on that order.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable, Iterable

from ..errors import CheckFailed, InputError
from .evaluate import Problem, Sample, evaluate


def _rss_bytes() -> int:
    """Resident memory of this process (a worker), bytes."""
    import psutil

    return int(psutil.Process().memory_info().rss)


def evaluate_serial(problem: Problem, samples: Iterable[Sample],
                    on_result: Callable[[dict], None], func: Callable = evaluate,
                    extra: object = None) -> None:
    """The same tasks in this process, one after the other (``--workers 0``)."""
    for s in samples:
        on_result(func(problem, s) if extra is None else func(problem, extra, s))


@contextlib.contextmanager
def client_for(scheduler: str | None, workers: int | None):
    """A dask Client: on ``scheduler`` (an address) or on a new LocalCluster of ``workers``
    processes (default: the machine's cores), one thread each, no dashboard. Closed (and the
    cluster shut down) on exit."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="15s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot connect to the Dask scheduler {scheduler!r} ({exc})",
                             field="--scheduler") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR,
                           env={"ROTOR_THREADS": os.environ.get("ROTOR_THREADS", "1")})
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def run_dask(client, problem: Problem, samples: list[Sample], on_result: Callable[[dict], None],
             job: str = "robust", retries: int = 2, resubmits: int = 3,
             on_start: Callable[[object], None] | None = None, func: Callable = evaluate,
             extra: object = None) -> dict:
    """Evaluate ``samples`` on ``client``'s cluster; ``on_result`` gets each result as it
    finishes. Returns {"workers", "resubmitted", "worker_rss_bytes"}. ``job`` prefixes the
    task keys; ``retries``: dask's own retries of a task that raised; ``on_start(futures)``
    is called once the tasks are submitted (tests use it to kill a worker); ``func``: the
    task, ``func(problem, sample)`` or, with ``extra`` (small settings shipped with each
    task), ``func(problem, extra, sample)``."""
    from dask.distributed import as_completed

    if not samples:
        return {"workers": len(client.scheduler_info(n_workers=-1).get("workers", {})),
                "resubmitted": 0, "worker_rss_bytes": {}}
    shared = client.scatter(problem, broadcast=True, hash=False)
    attempts: dict[int, int] = {}

    def submit(s: Sample, data):
        attempts[s.index] = attempts.get(s.index, 0) + 1
        args = (data, s) if extra is None else (data, extra, s)
        return client.submit(func, *args, key=f"{job}-{s.index}-{attempts[s.index]}",
                             retries=retries, pure=False)

    by_key = {}
    futs = []
    for s in samples:
        f = submit(s, shared)
        by_key[f.key] = s
        futs.append(f)
    if on_start is not None:
        on_start(futs)
    resubmitted = 0
    ac = as_completed(futs)
    for fut in ac:
        s = by_key.pop(fut.key)
        if fut.status == "finished":
            on_result(fut.result())
            fut.release()
            continue
        exc = None
        with contextlib.suppress(Exception):
            exc = fut.exception()
        if fut.status == "error" and exc is not None and not _lost(exc):
            raise CheckFailed(f"sample {s.index} failed on its worker: "
                              f"{type(exc).__name__}: {exc}")
        if attempts[s.index] > resubmits:
            raise CheckFailed(f"sample {s.index} was lost {attempts[s.index]} times "
                              f"({type(exc).__name__ if exc else fut.status}); the finished "
                              "samples are kept: run again with --resume")
        with contextlib.suppress(Exception):
            shared = client.scatter(problem, broadcast=True, hash=False)
        nf = submit(s, shared)
        by_key[nf.key] = s
        ac.add(nf)
        resubmitted += 1
    rss = {}
    with contextlib.suppress(Exception):
        rss = client.run(_rss_bytes)
    return {"workers": len(rss) or len(client.scheduler_info(n_workers=-1).get("workers", {})),
            "resubmitted": resubmitted, "worker_rss_bytes": rss}


def _lost(exc: BaseException) -> bool:
    """A failure of the cluster (a worker killed, data lost), not of the evaluation."""
    name = type(exc).__name__
    return name in ("KilledWorker", "FutureCancelledError", "CancelledError",
                    "CommClosedError", "FutureLostError") or "lost" in str(exc).lower()
