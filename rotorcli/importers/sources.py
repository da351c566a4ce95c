"""Readers of logger files: each returns the file's channels as named 1-D arrays.

- MATLAB ``.mat`` v4/v5/v7 (:func:`scipy.io.loadmat`) and v7.3 (HDF5, :mod:`h5py`); variables
  inside structs are named ``outer.inner`` (dSPACE ControlDesk exports, Simulink logs).
- NI TDMS (:mod:`nptdms`): channels named ``group/channel``, also by ``channel`` alone
  where that is unique; a channel's ``wf_increment`` gives the sample rate.
- CSV with a header line of any channel names.

Only numeric vectors (a row or a column) are channels; anything else in the file is left out.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError

FORMATS = {".mat": "mat", ".tdms": "tdms", ".csv": "csv", ".txt": "csv"}


@dataclass
class Source:
    """The channels of one logger file: name -> (N,) float array; ``increment_s`` the sample
    interval the file states (TDMS wf_increment), if any."""

    channels: dict[str, np.ndarray]
    increment_s: dict[str, float] = field(default_factory=dict)
    fmt: str = ""


def _vector(v) -> np.ndarray | None:
    a = np.asarray(v)
    if a.dtype.kind not in "fiub" or a.dtype.kind == "b":
        return None
    a = np.squeeze(a)
    if a.ndim != 1 or len(a) < 2:
        return None
    return a.astype(float)


def _walk_mat5(prefix: str, v, out: dict[str, np.ndarray]) -> None:
    if isinstance(v, dict):
        for k, w in v.items():
            _walk_mat5(f"{prefix}.{k}" if prefix else k, w, out)
        return
    vec = _vector(v) if isinstance(v, np.ndarray | list | int | float) else None
    if vec is not None:
        out[prefix] = vec


def read_mat(path: str) -> Source:
    """Channels of a MATLAB file, v5 through scipy.io, v7.3 (an HDF5 file) through h5py."""
    import h5py

    if h5py.is_hdf5(path):
        out: dict[str, np.ndarray] = {}

        def visit(name: str, obj) -> None:
            if isinstance(obj, h5py.Dataset) and not name.startswith("#refs#"):
                try:
                    vec = _vector(obj[()])
                except (TypeError, ValueError, OSError):
                    vec = None
                if vec is not None:
                    out[name.replace("/", ".")] = vec

        try:
            with h5py.File(path, "r") as f:
                f.visititems(visit)
        except OSError as exc:
            raise InputError(f"cannot read this MATLAB v7.3 (HDF5) file ({exc})",
                             file=path) from None
        return Source(out, fmt="mat v7.3")
    from scipy.io import loadmat
    from scipy.io.matlab import MatReadError

    try:
        data = loadmat(path, simplify_cells=True)
    except (MatReadError, ValueError, TypeError, OSError, NotImplementedError) as exc:
        raise InputError(f"not a MATLAB .mat file scipy can read ({exc})", file=path) from None
    out = {}
    for k, v in data.items():
        if not k.startswith("__"):
            _walk_mat5(k, v, out)
    return Source(out, fmt="mat v5")


def read_tdms(path: str, group: str | None = None) -> Source:
    """Channels of an NI TDMS file (of one ``group`` when given)."""
    from nptdms import TdmsFile

    try:
        tf = TdmsFile.read(path)
    except Exception as exc:  # npTDMS raises ValueError, KeyError, struct.error, ...
        raise InputError(f"not a TDMS file npTDMS can read ({type(exc).__name__}: {exc})",
                         file=path) from None
    groups = tf.groups()
    if group is not None:
        names = [g.name for g in groups]
        if group not in names:
            raise InputError(f"group {group!r} is not in the file; groups: {names}",
                             file=path, field="group")
        groups = [g for g in groups if g.name == group]
    out: dict[str, np.ndarray] = {}
    inc: dict[str, float] = {}
    short: dict[str, list[str]] = {}
    for g in groups:
        for ch in g.channels():
            vec = _vector(ch[:])
            if vec is None:
                continue
            full = f"{g.name}/{ch.name}"
            out[full] = vec
            short.setdefault(ch.name, []).append(full)
            w = ch.properties.get("wf_increment")
            if w:
                inc[full] = float(w)
    for name, fulls in short.items():
        if len(fulls) == 1 and name not in out:
            out[name] = out[fulls[0]]
            if fulls[0] in inc:
                inc[name] = inc[fulls[0]]
    return Source(out, inc, fmt="tdms")


def read_csv_channels(path: str) -> Source:
    """Channels of a CSV file with one header line of names (any names)."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            text = fh.read()
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text (byte {exc.start})", file=path) from None
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise InputError(f"not a CSV file ({exc})", file=path) from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if len(rows) < 3:
        raise InputError("expected a header line and at least 2 data lines", file=path)
    header = [h.strip() for h in rows[0]]
    if len(set(header)) != len(header):
        raise InputError(f"duplicate column names in the header {header}", file=path)
    data = np.empty((len(rows) - 1, len(header)))
    for ln, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InputError(f"line {ln} has {len(row)} values, the header has "
                             f"{len(header)}", file=path)
        for j, c in enumerate(row):
            try:
                data[ln - 2, j] = float(c)
            except ValueError:
                raise InputError(f"line {ln}, column {header[j]!r}: {c!r} is not a number",
                                 file=path) from None
    return Source({h: data[:, j] for j, h in enumerate(header)}, fmt="csv")


def read_source(path: str | Path, group: str | None = None) -> Source:
    """The channels of ``path`` by its suffix (.mat, .tdms, .csv/.txt)."""
    p = Path(path)
    if not p.is_file():
        raise InputError("no such file" if not p.exists() else "not a file", file=str(p))
    fmt = FORMATS.get(p.suffix.lower())
    if fmt is None:
        raise InputError(f"unknown file type {p.suffix!r}; allowed: .mat (v5, v7.3), "
                         ".tdms, .csv", file=str(p))
    if fmt == "mat":
        return read_mat(str(p))
    if fmt == "tdms":
        return read_tdms(str(p), group)
    return read_csv_channels(str(p))
