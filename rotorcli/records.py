"""The measured-record contract: one HDF5 file per test record (docs/records.md).

Root attributes: ``format`` = "rotor-record", ``format_version`` = 1, ``kind`` (one of
:data:`KINDS`), ``sample_rate_hz``, ``bias_current_a``, ``axes`` (e.g. [x1, y1, x2, y2]),
``rig``, ``description``, provenance (:func:`rotorcli.artifacts.provenance`); for balance runs
``trial_mass_kg`` (0 for the as-is run), ``trial_radius_m``, ``trial_angle_deg``,
``trial_plane`` (rotor node name).

Datasets, SI, each with a ``units`` attribute: ``/time`` (N,) s, uniform and increasing;
``/current`` (N, a) A, demanded control current per axis; ``/internal`` (N, a) m, rotor
relative to shaft; ``/external`` (N, a) m, absolute rotor (optional); ``/speed`` (N,) Hz
(optional; required for rundown and balance); ``/forcing_hz`` (N,) Hz (required for sweep).
Optional group ``/contacts`` (touchdown events of a virtual rig).

:func:`read_record` validates everything and raises :class:`~rotorcli.errors.InputError`
naming the file, the dataset and the first bad sample.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .artifacts import atomic_h5, write_array
from .errors import InputError

FORMAT = "rotor-record"
VERSION = 1
KINDS = ("prbs", "impulse", "sweep", "rundown", "balance", "static")
DEFAULT_AXES = ("x1", "y1", "x2", "y2")

#: dataset -> (dimension, ndim); units accepted per dimension with their factor to SI
DATASETS = {
    "time": ("time", 1), "current": ("current", 2), "internal": ("length", 2),
    "external": ("length", 2), "speed": ("frequency", 1), "forcing_hz": ("frequency", 1),
}
SI = {"time": "s", "current": "A", "length": "m", "frequency": "Hz"}
UNITS = {
    "time": {"s": 1.0, "ms": 1e-3},
    "current": {"A": 1.0, "mA": 1e-3},
    "length": {"m": 1.0, "mm": 1e-3, "um": 1e-6},
    "frequency": {"Hz": 1.0, "rpm": 1.0 / 60.0},
}
REQUIRED = {"rundown": ("speed",), "balance": ("speed",), "sweep": ("forcing_hz",)}
TRIAL_ATTRS = ("trial_mass_kg", "trial_radius_m", "trial_angle_deg", "trial_plane")
#: relative tolerance on each time step against 1 / sample_rate_hz
TIME_RTOL = 1e-3


@dataclass
class Record:
    """One test record in memory (SI). Shapes: time (N,), current/internal/external (N, a)."""

    kind: str
    sample_rate_hz: float
    bias_current_a: float
    axes: list[str]
    time: np.ndarray
    current: np.ndarray
    internal: np.ndarray
    external: np.ndarray | None = None
    speed: np.ndarray | None = None
    forcing_hz: np.ndarray | None = None
    rig: str = ""
    description: str = ""
    trial: dict[str, Any] | None = None  # trial_mass_kg, trial_radius_m, trial_angle_deg, ...
    attrs: dict[str, Any] = field(default_factory=dict)  # further attributes, kept as they are
    contacts: dict[str, np.ndarray] | None = None
    path: str = "<memory>"

    @property
    def n(self) -> int:
        return len(self.time)

    @property
    def duration_s(self) -> float:
        return self.n / self.sample_rate_hz


# ---------------------------------------------------------------------------------------
def _fail(file: str, field: str, msg: str) -> None:
    raise InputError(msg, file=file, field=field)


def _check_finite(file: str, name: str, arr: np.ndarray, axes: list[str]) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = np.argwhere(bad)[0]
        col = f", axis {axes[idx[1]]}" if arr.ndim == 2 and idx[1] < len(axes) else ""
        v = float(arr[tuple(idx)])
        _fail(file, f"/{name}", f"non-finite value {v!r} at sample {idx[0]}{col}")


def validate(rec: Record, file: str | None = None) -> None:
    """Check ``rec`` against the contract; raises InputError on the first problem."""
    f = file or rec.path
    if rec.kind not in KINDS:
        _fail(f, "kind", f"attribute 'kind' is {rec.kind!r}; allowed: {', '.join(KINDS)}")
    if not (math.isfinite(rec.sample_rate_hz) and rec.sample_rate_hz > 0):
        _fail(f, "sample_rate_hz", f"must be a finite number > 0, got {rec.sample_rate_hz!r}")
    if not (math.isfinite(rec.bias_current_a) and rec.bias_current_a >= 0):
        _fail(f, "bias_current_a", f"must be a finite number >= 0, got {rec.bias_current_a!r}")
    axes = list(rec.axes)
    if not axes or len(set(axes)) != len(axes):
        _fail(f, "axes", f"attribute 'axes' {axes} must list distinct axis names")
    t = np.asarray(rec.time)
    if t.ndim != 1 or len(t) < 2:
        _fail(f, "/time", f"has shape {t.shape}; expected (N,) with N >= 2")
    n = len(t)
    _check_finite(f, "time", t, axes)
    dt = np.diff(t)
    T = 1.0 / rec.sample_rate_hz
    nonpos = np.nonzero(dt <= 0)[0]
    if len(nonpos):
        i = int(nonpos[0]) + 1
        _fail(f, "/time", f"not increasing at sample {i}: t[{i}] = {float(t[i])!r} s after "
                          f"t[{i - 1}] = {float(t[i - 1])!r} s")
    off = np.nonzero(np.abs(dt - T) > TIME_RTOL * T)[0]
    if len(off):
        i = int(off[0]) + 1
        _fail(f, "/time", f"not uniform at sample {i}: step {float(dt[i - 1]):.6g} s, "
                          f"expected 1/sample_rate_hz = {T:.6g} s")
    for name in ("current", "internal", "external"):
        arr = getattr(rec, name)
        if arr is None:
            if name != "external":
                _fail(f, f"/{name}", "dataset is missing")
            continue
        arr = np.asarray(arr)
        if arr.shape != (n, len(axes)):
            _fail(f, f"/{name}", f"has shape {arr.shape}; expected {(n, len(axes))} "
                                 f"(samples of /time, axes {axes})")
        _check_finite(f, name, arr, axes)
    for name in ("speed", "forcing_hz"):
        arr = getattr(rec, name)
        if arr is None:
            if name in REQUIRED.get(rec.kind, ()):
                _fail(f, f"/{name}", f"dataset is missing; a {rec.kind} record needs it")
            continue
        arr = np.asarray(arr)
        if arr.shape != (n,):
            _fail(f, f"/{name}", f"has shape {arr.shape}; expected {(n,)} (samples of /time)")
        _check_finite(f, name, arr, axes)
        if np.any(arr < 0):
            i = int(np.nonzero(arr < 0)[0][0])
            _fail(f, f"/{name}", f"negative value {float(arr[i])!r} Hz at sample {i}")
    if rec.kind == "balance":
        tr = rec.trial or {}
        for k in TRIAL_ATTRS:
            if k not in tr:
                _fail(f, k, f"attribute {k!r} is missing; a balance record needs "
                            f"{', '.join(TRIAL_ATTRS)}")
        for k in ("trial_mass_kg", "trial_radius_m"):
            v = float(tr[k])
            if not (math.isfinite(v) and v >= 0):
                _fail(f, k, f"must be a finite number >= 0, got {tr[k]!r}")
        if not math.isfinite(float(tr["trial_angle_deg"])):
            _fail(f, "trial_angle_deg", f"must be finite, got {tr['trial_angle_deg']!r}")
        if float(tr["trial_mass_kg"]) > 0 and (not str(tr["trial_plane"])
                                               or float(tr["trial_radius_m"]) <= 0):
            _fail(f, "trial_plane", "a trial mass > 0 needs trial_plane (a rotor node) and "
                                    "trial_radius_m > 0")


def check_axes(record: Record, model_axes: list[str] | tuple[str, ...]) -> None:
    """Refuse a record whose axes are not the model's (same names, same order)."""
    if list(record.axes) != list(model_axes):
        raise InputError(f"attribute 'axes' is {list(record.axes)}; the model's axes are "
                         f"{list(model_axes)}", file=record.path, field="axes")


# ---------------------------------------------------------------------------------------
def write_record(path: str | Path, rec: Record, prov: dict[str, Any]) -> None:
    """Validate ``rec`` and write it atomically to ``path``."""
    validate(rec, str(path))
    with atomic_h5(path, FORMAT, VERSION, prov) as f:
        f.attrs["kind"] = rec.kind
        f.attrs["sample_rate_hz"] = float(rec.sample_rate_hz)
        f.attrs["bias_current_a"] = float(rec.bias_current_a)
        f.attrs["axes"] = np.array(rec.axes, dtype=h5py.string_dtype())
        f.attrs["rig"] = rec.rig
        f.attrs["description"] = rec.description
        if rec.trial:
            for k, v in rec.trial.items():
                f.attrs[k] = v
        for k, v in rec.attrs.items():
            f.attrs[k] = json.dumps(v) if isinstance(v, dict) else v
        write_array(f, "time", rec.time, "s")
        write_array(f, "current", rec.current, "A")
        write_array(f, "internal", rec.internal, "m")
        if rec.external is not None:
            write_array(f, "external", rec.external, "m")
        if rec.speed is not None:
            write_array(f, "speed", rec.speed, "Hz")
        if rec.forcing_hz is not None:
            write_array(f, "forcing_hz", rec.forcing_hz, "Hz")
        if rec.contacts is not None:
            g = f.create_group("contacts")
            units = {"time_s": "s", "speed_hz": "Hz", "bearing": "1", "penetration_m": "m",
                     "force_n": "N", "angle_deg": "deg", "duration_s": "s"}
            for k, v in rec.contacts.items():
                write_array(g, k, np.asarray(v), units.get(k, "1"))


def _attr(f: h5py.File, name: str, file: str, required: bool = True) -> Any:
    if name not in f.attrs:
        if required:
            _fail(file, name, f"attribute {name!r} is missing")
        return None
    v = f.attrs[name]
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray):
        return [x.decode() if isinstance(x, bytes) else x for x in v.tolist()]
    return v.item() if isinstance(v, np.generic) else v


def _dataset(f: h5py.File, name: str, file: str, required: bool) -> np.ndarray | None:
    if name not in f:
        if required:
            _fail(file, f"/{name}", "dataset is missing")
        return None
    ds = f[name]
    if not isinstance(ds, h5py.Dataset):
        _fail(file, f"/{name}", "is a group, expected a dataset")
    dim, ndim = DATASETS[name]
    units = ds.attrs.get("units")
    if units is None:
        _fail(file, f"/{name}", f"has no 'units' attribute (expected {SI[dim]!r})")
    units = units.decode() if isinstance(units, bytes) else str(units)
    if units not in UNITS[dim]:
        _fail(file, f"/{name}", f"units {units!r} are not known for a {dim}; allowed: "
                                f"{', '.join(UNITS[dim])}")
    try:
        arr = np.asarray(ds[()])
    except (OSError, KeyError) as exc:
        _fail(file, f"/{name}", f"cannot be read ({exc})")
    if arr.dtype.kind not in "fiu":
        _fail(file, f"/{name}", f"has dtype {arr.dtype}; expected numbers")
    if arr.ndim != ndim:
        _fail(file, f"/{name}", f"has shape {arr.shape}; expected {ndim} dimension(s)")
    return arr.astype(float) * UNITS[dim][units]


def read_record(path: str | Path) -> Record:
    """Open, validate and return the record at ``path`` (values converted to SI)."""
    from .artifacts import Artifact

    p = str(path)
    with Artifact(p, FORMAT, VERSION) as art:
        f = art.f
        kind = _attr(f, "kind", p)
        try:
            fs = float(_attr(f, "sample_rate_hz", p))
            bias = float(_attr(f, "bias_current_a", p))
        except (TypeError, ValueError) as exc:
            raise InputError(f"attribute is not a number ({exc})", file=p) from None
        axes = _attr(f, "axes", p)
        if isinstance(axes, str):
            axes = [axes]
        axes = [str(a) for a in axes]
        trial = None
        if kind == "balance" or any(k in f.attrs for k in TRIAL_ATTRS):
            trial = {k: _attr(f, k, p, required=False) for k in TRIAL_ATTRS}
            trial = {k: v for k, v in trial.items() if v is not None}
        known = {"format", "format_version", "kind", "sample_rate_hz", "bias_current_a", "axes",
                 "rig", "description", *TRIAL_ATTRS}
        extra = {k: _attr(f, k, p) for k in f.attrs if k not in known}
        contacts = None
        if "contacts" in f and isinstance(f["contacts"], h5py.Group):
            contacts = {k: art.array(f"contacts/{k}") for k in f["contacts"]}
        rec = Record(
            kind=str(kind), sample_rate_hz=fs, bias_current_a=bias, axes=axes,
            time=_dataset(f, "time", p, True), current=_dataset(f, "current", p, True),
            internal=_dataset(f, "internal", p, True),
            external=_dataset(f, "external", p, False), speed=_dataset(f, "speed", p, False),
            forcing_hz=_dataset(f, "forcing_hz", p, False),
            rig=str(_attr(f, "rig", p, required=False) or ""),
            description=str(_attr(f, "description", p, required=False) or ""),
            trial=trial, attrs=extra, contacts=contacts, path=p,
        )
    validate(rec, p)
    return rec


# ---------------------------------------------------------------------------------------
def read_csv(path: str | Path, kind: str, *, rig: str = "", bias_current_a: float = 0.0,
             description: str = "", axes: tuple[str, ...] = DEFAULT_AXES,
             trial: dict[str, Any] | None = None) -> Record:
    """A record from a rig's CSV log (SI): header ``time, current_<axis>..., internal_<axis>...``
    and optionally ``external_<axis>...``, ``speed`` (Hz), ``forcing_hz``.

    The sample rate is 1 / the median time step; the record is validated before it returns.
    """
    p = str(path)
    try:
        fh = open(p, newline="")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise InputError(f"cannot read the file: {exc.strerror}", file=p) from None
    with fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise InputError("the file is empty; expected a header line", file=p) from None
        rows = []
        for ln, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise InputError(f"line {ln} has {len(row)} values, the header has "
                                 f"{len(header)}", file=p)
            vals = []
            for c, h in zip(row, header, strict=True):
                try:
                    vals.append(float(c))
                except ValueError:
                    raise InputError(f"line {ln}, column {h!r}: {c!r} is not a number",
                                     file=p) from None
            rows.append(vals)
    if len(set(header)) != len(header):
        raise InputError(f"duplicate column names in the header {header}", file=p)
    col = {h: i for i, h in enumerate(header)}
    data = np.array(rows, dtype=float).reshape(len(rows), len(header))

    def group(prefix: str, required: bool) -> np.ndarray | None:
        names = [f"{prefix}_{a}" for a in axes]
        have = [n for n in names if n in col]
        if not have and not required:
            return None
        missing = [n for n in names if n not in col]
        if missing:
            raise InputError(f"missing column(s) {missing}; columns: {header}", file=p)
        return data[:, [col[n] for n in names]]

    if "time" not in col:
        raise InputError(f"missing column 'time'; columns: {header}", file=p)
    known = {"time", "speed", "forcing_hz"} | {f"{g}_{a}" for g in
                                                ("current", "internal", "external")
                                                for a in axes}
    unknown = [h for h in header if h not in known]
    if unknown:
        raise InputError(f"unknown column(s) {unknown}; allowed: time, current_<axis>, "
                         f"internal_<axis>, external_<axis>, speed, forcing_hz with axes "
                         f"{list(axes)}", file=p)
    t = data[:, col["time"]]
    if len(t) < 2:
        raise InputError(f"{len(t)} data line(s); a record needs at least 2", file=p)
    dt = np.diff(t)
    med = float(np.median(dt)) if np.all(np.isfinite(dt)) else float("nan")
    fs = 1.0 / med if med > 0 else float("nan")
    rec = Record(
        kind=kind, sample_rate_hz=fs if math.isfinite(fs) else 1.0,
        bias_current_a=bias_current_a, axes=list(axes), time=t,
        current=group("current", True), internal=group("internal", True),
        external=group("external", False),
        speed=data[:, col["speed"]] if "speed" in col else None,
        forcing_hz=data[:, col["forcing_hz"]] if "forcing_hz" in col else None,
        rig=rig, description=description, trial=trial, path=p,
    )
    validate(rec, p)
    return rec
