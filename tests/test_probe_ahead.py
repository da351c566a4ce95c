"""The corruption probe started ahead (rotorcli.artifacts.probe_ahead): the walks of a
stage's HDF5 inputs run in forked children while the stage imports, and the readers collect
their verdicts instead of walking the files again."""

from __future__ import annotations

import os
import signal

import h5py
import numpy as np
import pytest

import rotorcli.artifacts as artifacts


@pytest.fixture
def fresh(monkeypatch):
    """Empty verdict and pending tables, and a count of the forks started."""
    monkeypatch.setattr(artifacts, "_PROBED", {})
    monkeypatch.setattr(artifacts, "_PENDING", {})
    started: list[str] = []
    real = artifacts._start_probe

    def counted(file: str):
        started.append(file)
        return real(file)

    monkeypatch.setattr(artifacts, "_start_probe", counted)
    return started


def _h5(path) -> str:
    with h5py.File(path, "w") as f:
        f["x"] = np.arange(10.0)
        f.attrs["format"] = "test"
    return str(path)


def test_a_walk_started_ahead_is_collected_not_repeated(fresh, tmp_path):
    a, b = _h5(tmp_path / "a.h5"), _h5(tmp_path / "b.h5")
    yaml = tmp_path / "rig.yaml"
    yaml.write_text("name: x\n")
    artifacts.probe_ahead([a, None, yaml, tmp_path / "missing.h5", b])
    assert fresh == [a, b]  # only the HDF5 files that exist
    assert len(artifacts._PENDING) == 2
    assert artifacts.probe_hdf5(a) is None and artifacts.probe_hdf5(b) is None
    assert fresh == [a, b] and not artifacts._PENDING  # collected, not walked again
    artifacts.probe_ahead([a])  # probed already: nothing started
    assert fresh == [a, b]


def test_a_crash_found_ahead_is_the_readers_verdict(fresh, tmp_path, monkeypatch):
    a = _h5(tmp_path / "a.h5")
    monkeypatch.setattr(artifacts, "_walk", lambda file: os.kill(os.getpid(), signal.SIGSEGV))
    artifacts.probe_ahead([a])
    assert artifacts.probe_hdf5(a) == "the HDF5 library crashed (SIGSEGV) reading it"
    with pytest.raises(artifacts.InputError, match=r"crashed \(SIGSEGV\).*corrupted"):
        artifacts.open_hdf5(a)
    assert fresh == [a]


def test_a_changed_file_is_walked_again(fresh, tmp_path):
    a = _h5(tmp_path / "a.h5")
    artifacts.probe_ahead([a])
    os.utime(a, ns=(1, 1))  # a new version (mtime): the walk ahead was of the old one
    assert artifacts.probe_hdf5(a) is None
    assert fresh == [a, a]


def test_at_most_the_limit_pending_and_all_reaped(fresh, tmp_path):
    files = [_h5(tmp_path / f"f{i}.h5") for i in range(artifacts.PROBE_AHEAD_MAX + 3)]
    artifacts.probe_ahead(files)
    assert len(artifacts._PENDING) == artifacts.PROBE_AHEAD_MAX
    pids = [job[0] for job in artifacts._PENDING.values()]
    artifacts._drop_pending()
    assert not artifacts._PENDING
    for pid in pids:  # reaped: no child of that pid is left to wait for
        with pytest.raises(ChildProcessError):
            os.waitpid(pid, os.WNOHANG)


def test_a_file_this_process_wrote_is_not_walked_until_it_changes(fresh, tmp_path):
    """An artifact written here (atomic_h5: renamed into place) is this process's own; a
    copy of it, or the file once changed, is a new version and is walked."""
    a = tmp_path / "a.h5"
    with artifacts.atomic_h5(a, "test", 1, {}) as f:
        f["x"] = np.arange(10.0)
    assert artifacts.probe_hdf5(str(a)) is None
    artifacts.probe_ahead([a])
    assert fresh == [] and not artifacts._PENDING
    copy = tmp_path / "copy.h5"
    copy.write_bytes(a.read_bytes())
    assert artifacts.probe_hdf5(str(copy)) is None
    assert fresh == [str(copy)]
    os.utime(a, ns=(1, 1))
    assert artifacts.probe_hdf5(str(a)) is None
    assert fresh == [str(copy), str(a)]
