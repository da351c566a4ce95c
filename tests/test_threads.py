"""The CLI's thread policy (rotorcli/threads.py): one BLAS thread per stage by default, an
override by --threads or ROTOR_THREADS, a clear exit 2 for a bad value."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROTOR = [sys.executable, "-c", "from rotorcli.cli import main; main()"]


def _pools(*args: str, env_extra: dict[str, str] | None = None) -> list[int]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "ROTOR_THREADS")}
    env.update(env_extra or {})
    res = subprocess.run([*ROTOR, *args, "info", "--json"], capture_output=True, text=True,
                         env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    return [p["num_threads"] for p in json.loads(res.stdout.splitlines()[-1])["thread_pools"]]


def _library_default() -> list[int]:
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS",
                                                             "OMP_NUM_THREADS")}
    code = ("import numpy, scipy.linalg, json; from threadpoolctl import threadpool_info; "
            "print(json.dumps([p['num_threads'] for p in threadpool_info()]))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=120)
    return json.loads(res.stdout)


def test_every_pool_runs_one_thread_by_default_even_without_the_makefile_variable():
    pools = _pools()
    assert pools and all(n == 1 for n in pools)


def test_override_by_option_and_by_environment():
    assert all(n == 2 for n in _pools("--threads", "2"))
    assert all(n == 2 for n in _pools(env_extra={"ROTOR_THREADS": "2"}))
    # the option beats the environment
    assert all(n == 1 for n in _pools("--threads", "1", env_extra={"ROTOR_THREADS": "2"}))
    # 'default' leaves the libraries alone: the same pools as a plain `import numpy`
    assert sorted(_pools("--threads", "default")) == sorted(_library_default())


@pytest.mark.parametrize("value", ["x", "-1", "1.5", "99999"])
def test_bad_thread_count_exits_2_naming_the_option(value: str, tmp_path: Path):
    env = dict(os.environ, ROTOR_THREADS=value)
    res = subprocess.run([*ROTOR, "info"], capture_output=True, text=True, env=env,
                         timeout=120)
    assert res.returncode == 2
    assert "ROTOR_THREADS" in res.stderr and repr(value) in res.stderr
    assert "Traceback" not in res.stderr


def test_library_users_get_the_limit_on_loaded_pools():
    code = ("import numpy, scipy.linalg; from rotorcli.threads import apply; apply(1); "
            "from threadpoolctl import threadpool_info; "
            "print(max(p['num_threads'] for p in threadpool_info()))")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=120)
    assert res.stdout.strip() == "1", res.stderr
