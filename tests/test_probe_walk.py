"""The corruption probe's walk (rotorcli/artifacts.py, _walk): it reads every attribute and
every dataset value (within its byte budget) of every object, whatever their kinds, and an
error on one object does not stop it touching the rest (only a crash is a verdict)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from rotorcli import artifacts

#: (datasets, attributes) written by :func:`_kinds`
N_DATASETS, N_ATTRS = 7, 9


def _kinds(path) -> int:
    """A file with one value of each kind the walk must read: floats, ints, vlen and fixed
    strings, a compound, an array type, a zero-size array, an empty dataspace, a committed
    datatype, nested groups; returns how many values it holds."""
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "rotor-model"
        f.attrs["n"] = np.int64(3)
        g = f.create_group("a/b")
        g.attrs["names"] = ["x1", "y1"]
        g.attrs["fixed"] = np.bytes_("abc")
        g.attrs["empty"] = h5py.Empty("f8")
        g.create_dataset("K", data=np.arange(12.0).reshape(3, 4))
        g.create_dataset("i", data=np.arange(5, dtype=np.int16)).attrs["units"] = "m"
        f.create_dataset("text", data="a config", dtype=h5py.string_dtype())
        f.create_dataset("pair", data=np.array([(1, 2.0)], dtype=[("a", "i4"), ("b", "f8")]))
        f.create_dataset("arr", data=np.zeros(2, dtype=np.dtype(("f8", (3,)))))
        f.create_dataset("none", data=np.zeros((0, 4)))
        f.create_dataset("null", data=h5py.Empty("f4"))
        f["t"] = np.dtype("f4")
        f["t"].attrs["about"] = "a committed type"
        f["a"].attrs["v"] = np.array([1.5, 2.5])
        f["text"].attrs["kind"] = "config"
    # every attribute is read (the empty one included: its dataspace is null, no value),
    # every dataset but the null one
    return (N_ATTRS - 1) + (N_DATASETS - 1)


def test_walk_reads_every_value_of_every_kind(tmp_path):
    p = tmp_path / "kinds.h5"
    n = _kinds(p)
    assert artifacts._walk(str(p)) == n


def test_walk_reads_an_artifact_whole(tmp_path):
    """A rotor artifact: as many values as h5py's high-level interface finds."""
    p = tmp_path / "m.h5"
    with h5py.File(p, "w") as f:
        f.attrs["format"] = "rotor-model"
        for k in range(20):
            d = f.create_dataset(f"g{k % 3}/d{k}", data=np.full((k + 1, 2), float(k)))
            d.attrs["units"] = "N/m"
    expected = [len(h5py.File(p).attrs)]

    def count(name, obj):
        expected[0] += len(obj.attrs) + isinstance(obj, h5py.Dataset)

    with h5py.File(p) as f:
        f.visititems(count)
    assert artifacts._walk(str(p)) == expected[0] == 1 + 40


def test_an_error_on_one_value_does_not_stop_the_walk(tmp_path, monkeypatch):
    p = tmp_path / "kinds.h5"
    n = _kinds(p)
    real = h5py.h5t.py_create

    def refuse_int16(dtype, *args, **kwargs):
        if np.dtype(dtype) == np.int16:
            raise TypeError("a type this h5py cannot convert")
        return real(dtype, *args, **kwargs)

    monkeypatch.setattr(h5py.h5t, "py_create", refuse_int16)
    # the int16 dataset is passed (its 'units' attribute, read before it, still counts);
    # everything after it in the file is still read
    assert artifacts._walk(str(p)) == n - 1


@pytest.mark.parametrize("budget, datasets", [(0, 1), (8 * 12, 2), (1 << 20, N_DATASETS - 1)])
def test_walk_reads_datasets_within_its_byte_budget(tmp_path, monkeypatch, budget, datasets):
    """The attributes are read whatever the budget; the datasets, in the walk's order (by
    name), while their bytes fit in what is left: 0 bytes, only the zero-size one; 96
    bytes, also a/b/K (12 float64, the first visited), which uses it all; 1 MiB, all."""
    p = tmp_path / "kinds.h5"
    n = _kinds(p)
    monkeypatch.setattr(artifacts, "PROBE_DATA_BYTES", budget)
    assert artifacts._walk(str(p)) == (N_ATTRS - 1) + datasets
    assert (N_ATTRS - 1) + N_DATASETS - 1 == n
