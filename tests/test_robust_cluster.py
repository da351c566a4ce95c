"""`rotor robust` on a real Dask cluster: a `dask scheduler` and two `dask worker` processes on
127.0.0.1 started as subprocesses (as a user starts them on their nodes); a job through
`--scheduler`, and a job that loses a worker (SIGKILL) mid-run and still gets every sample,
with the numbers of an in-process run."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_robust import COARSE, _metrics, job, reference, rig_files  # noqa: F401  (fixtures)
from typer.testing import CliRunner

from rotorcli.cli import app

runner = CliRunner()
BIN = Path(sys.executable).parent
pytestmark = pytest.mark.slow


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A scheduler and two single-threaded workers (no nanny: a killed worker stays dead);
    yields (address, [worker Popen])."""
    d = tmp_path_factory.mktemp("dask")
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "ROTOR_THREADS": "1"}
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"],
                              stdout=open(d / "scheduler.log", "w"), stderr=subprocess.STDOUT,
                              env=env)]
    workers = [subprocess.Popen([str(BIN / "dask"), "worker", addr, "--nthreads", "1",
                                 "--no-nanny", "--no-dashboard", "--host", "127.0.0.1"],
                                stdout=open(d / f"worker{i}.log", "w"),
                                stderr=subprocess.STDOUT, env=env) for i in range(2)]
    procs += workers
    try:
        from dask.distributed import Client

        t0 = time.time()
        while True:
            try:
                with Client(addr, timeout="5s") as c:
                    c.wait_for_workers(2, timeout=60)
                break
            except (OSError, TimeoutError):
                if time.time() - t0 > 60:
                    raise
                time.sleep(0.5)
        yield addr, workers
    finally:
        # SIGTERM to all at once; one still exiting after 3 s is killed (nothing of it is
        # needed any more; waiting up to 10 s each made this teardown take 10-12 s at times)
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(3)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(10)


def test_job_through_scheduler(cluster, rig_files, reference, tmp_path):  # noqa: F811
    """`rotor robust --scheduler tcp://127.0.0.1:PORT`: both workers used, every sample, the
    in-process numbers (the seed, not the cluster, fixes the samples)."""
    from rotorcli.robust import load_robust

    addr, _ = cluster
    out = tmp_path / "r.h5"
    r = runner.invoke(app, ["robust", str(rig_files["model"]), str(rig_files["ctrl"]), "-n",
                            "6", "--seed", "11", "--spread", str(rig_files["spread"]),
                            "--scheduler", addr, *COARSE, "-o", str(out), "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["run"]["workers"] == 2 and s["n_samples"] == 6
    art = load_robust(out)
    workers = {w.rsplit(":", 1)[-1] for w in h5_workers(out)}
    assert len(workers) == 2, workers  # both worker processes did samples
    got = np.array([[art["metrics"][k][i] for k in sorted(art["metrics"]) if k != "seconds"]
                    for i in range(6)])
    np.testing.assert_array_equal(got, _metrics(reference))


def h5_workers(path: Path) -> list[str]:
    import h5py

    with h5py.File(path) as f:
        return list(f["samples/worker"].asstr()[:])


def test_worker_killed_mid_run_every_sample_arrives(cluster, job, reference, tmp_path):  # noqa: F811
    """SIGKILL one of the two workers after the first result: the scheduler moves its
    tasks to the other; all samples arrive with the in-process values."""
    from rotorcli.robust import execute

    addr, workers = cluster
    victim = workers[0]
    state = {"killed": False, "at": None}

    def progress(stage, done, total):
        if done >= 1 and not state["killed"]:
            os.kill(victim.pid, signal.SIGKILL)
            state.update(killed=True, at=done)

    rows, info = execute(job, tmp_path / "k.h5", scheduler=addr, progress=progress)
    assert state["killed"] and state["at"] < len(job.samples)
    assert victim.wait(10) == -signal.SIGKILL
    assert [r["index"] for r in rows] == list(range(len(job.samples)))
    np.testing.assert_array_equal(_metrics(rows), _metrics(reference))
    assert info["workers"] == 1  # the survivor did the rest
