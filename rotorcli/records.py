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
import io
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


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(
        v, bool | np.bool_)


def _number(file: str, field: str, v: Any, low: float | None = None,
            low_open: bool = False) -> float:
    """``v`` as a finite float (>= / > ``low``), else InputError naming ``field``."""
    bound = "" if low is None else f" {'>' if low_open else '>='} {low:g}"
    if not _is_number(v) or not math.isfinite(float(v)) or (
            low is not None and (float(v) <= low if low_open else float(v) < low)):
        _fail(file, field, f"must be a finite number{bound}, got {v!r}")
    return float(v)


def _numeric(file: str, name: str, arr: Any) -> np.ndarray:
    """``arr`` as an array of real numbers (bool, text and complex refused)."""
    a = np.asarray(arr)
    if a.dtype.kind not in "fiu":
        _fail(file, f"/{name}", f"has dtype {a.dtype}; expected real numbers")
    return a


def validate(rec: Record, file: str | None = None) -> None:
    """Check ``rec`` against the contract; raises InputError on the first problem."""
    f = file or rec.path
    if not isinstance(rec.kind, str) or rec.kind not in KINDS:
        _fail(f, "kind", f"attribute 'kind' is {rec.kind!r}; allowed: {', '.join(KINDS)}")
    _number(f, "sample_rate_hz", rec.sample_rate_hz, 0.0, low_open=True)
    _number(f, "bias_current_a", rec.bias_current_a, 0.0)
    axes = list(rec.axes) if isinstance(rec.axes, list | tuple) else None
    if not axes or len(set(axes)) != len(axes) or not all(isinstance(a, str) and a
                                                          for a in axes):
        _fail(f, "axes", f"attribute 'axes' {rec.axes!r} must list distinct axis names")
    t = _numeric(f, "time", rec.time)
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
        arr = _numeric(f, name, arr)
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
        arr = _numeric(f, name, arr)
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
        mass = _number(f, "trial_mass_kg", tr["trial_mass_kg"], 0.0)
        radius = _number(f, "trial_radius_m", tr["trial_radius_m"], 0.0)
        _number(f, "trial_angle_deg", tr["trial_angle_deg"])
        if not isinstance(tr["trial_plane"], str):
            _fail(f, "trial_plane", f"must be text (a rotor node), got {tr['trial_plane']!r}")
        if mass > 0 and radius <= 0:
            _fail(f, "trial_radius_m", f"is {radius!r} with trial_mass_kg = {mass!r}: a trial "
                                       "mass > 0 needs trial_radius_m > 0")
        if mass > 0 and not tr["trial_plane"]:
            _fail(f, "trial_plane", "is empty with trial_mass_kg > 0: a trial mass needs "
                                    "trial_plane (a rotor node)")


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
            for k, v in rec.contacts.items():
                write_array(g, k, np.asarray(v), CONTACT_UNITS.get(k, "1"))


#: attributes some stages read when present (identify: the PRBS clock and control rate;
#: diagnose: settle_s; the impulse spectrum: the burst): (kind, read_attr bounds)
OPTIONAL_ATTRS: dict[str, dict[str, Any]] = {
    "control_rate_hz": {"kind": float, "low": 0.0, "low_open": True},
    "prbs_clock_hz": {"kind": float, "low": 0.0},
    "settle_s": {"kind": float, "low": 0.0},
    "impulse_start_s": {"kind": float, "low": 0.0},
    "impulse_width_s": {"kind": float, "low": 0.0},
}
#: each trial attribute's kind and range (balance records)
TRIAL_SPECS: dict[str, dict[str, Any]] = {
    "trial_mass_kg": {"kind": float, "low": 0.0}, "trial_radius_m": {"kind": float, "low": 0.0},
    "trial_angle_deg": {"kind": float}, "trial_plane": {"kind": str},
}
#: the units of the /contacts datasets (text: bearing, phase)
CONTACT_UNITS = {"time_s": "s", "speed_hz": "Hz", "bearing": "1", "penetration_m": "m",
                 "force_n": "N", "angle_deg": "deg", "duration_s": "s"}


def _extra_attr(art: Any, name: str) -> Any:
    """An attribute no rule covers, kept as it is (text decoded, arrays as lists)."""
    from .artifacts import READ_ERRORS, _plain

    try:
        raw = art.f.attrs[name]
    except READ_ERRORS as exc:
        _fail(art.path, name, f"attribute cannot be read ({exc}): the file is corrupted")
    v = _plain(raw, art.path, name)
    if isinstance(v, np.ndarray):
        return [_plain(x, art.path, name) for x in v.tolist()]
    return v


def _dataset(art: Any, name: str, required: bool) -> np.ndarray | None:
    """Dataset ``name`` of a record in SI: present if ``required``, numbers, known units,
    ``ndim`` of :data:`DATASETS`; finiteness and shape against /time are for validate()."""
    file = art.path
    if art.node(name, required=False) is None:
        if required:
            _fail(file, f"/{name}", "dataset is missing")
        return None
    ds = art.node(name)
    if not isinstance(ds, h5py.Dataset):
        _fail(file, f"/{name}", "is a group, expected a dataset")
    dim, ndim = DATASETS[name]
    from .artifacts import read_attr

    units = read_attr(ds, "units", str, file=file, where=f"/{name}", default=None)
    if units is None:
        _fail(file, f"/{name}", f"has no 'units' attribute (expected {SI[dim]!r})")
    if units not in UNITS[dim]:
        _fail(file, f"/{name}", f"units {units!r} are not known for a {dim}; allowed: "
                                f"{', '.join(UNITS[dim])}")
    arr = art.array(name, finite=False, kind="real")
    if arr.dtype.kind not in "fiu":
        _fail(file, f"/{name}", f"has dtype {arr.dtype}; expected numbers")
    if arr.ndim != ndim:
        _fail(file, f"/{name}", f"has shape {arr.shape}; expected {ndim} dimension(s)")
    return arr.astype(float) * UNITS[dim][units]


def _contacts(art: Any) -> dict[str, np.ndarray] | None:
    node = art.node("contacts", required=False)
    if node is None:
        return None
    if not isinstance(node, h5py.Group):
        _fail(art.path, "/contacts", "is a dataset; expected a group of touchdown events")
    out = {}
    for k in node:
        kind = "text" if k in ("bearing", "phase") else "real"
        arr = art.array(f"contacts/{k}", kind=kind)
        if arr.ndim != 1:
            _fail(art.path, f"/contacts/{k}", f"has shape {arr.shape}; expected (k,), one "
                                              "value per touchdown event")
        out[k] = arr
    sizes = {k: len(v) for k, v in out.items()}
    if len(set(sizes.values())) > 1:
        _fail(art.path, "/contacts", f"datasets hold different numbers of events {sizes}; "
                                     "expected one value per event in each")
    return out


def read_record(path: str | Path) -> Record:
    """Open, validate and return the record at ``path`` (values converted to SI)."""
    from .artifacts import Artifact

    p = str(path)
    with Artifact(p, FORMAT, VERSION) as art:
        f = art.f
        kind = art.attr("kind", str, choices=KINDS)
        fs = art.attr("sample_rate_hz", float, low=0.0, low_open=True)
        bias = art.attr("bias_current_a", float, low=0.0)
        axes = art.attr("axes", "text_list")
        trial = None
        if kind == "balance" or any(k in f.attrs for k in TRIAL_ATTRS):
            trial = {k: art.attr(k, default=None, **TRIAL_SPECS[k]) for k in TRIAL_ATTRS}
            trial = {k: v for k, v in trial.items() if v is not None}
        for k, spec in OPTIONAL_ATTRS.items():
            art.attr(k, default=None, **spec)
        known = {"format", "format_version", "kind", "sample_rate_hz", "bias_current_a", "axes",
                 "rig", "description", *TRIAL_ATTRS}
        extra = {k: _extra_attr(art, k) for k in f.attrs if k not in known}
        for k in OPTIONAL_ATTRS:
            if k in extra:
                extra[k] = float(extra[k])
        rec = Record(
            kind=kind, sample_rate_hz=fs, bias_current_a=bias, axes=axes,
            time=_dataset(art, "time", True), current=_dataset(art, "current", True),
            internal=_dataset(art, "internal", True),
            external=_dataset(art, "external", False), speed=_dataset(art, "speed", False),
            forcing_hz=_dataset(art, "forcing_hz", False),
            rig=art.attr("rig", str, default=""),
            description=art.attr("description", str, default=""),
            trial=trial, attrs=extra, contacts=_contacts(art), path=p,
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
        with open(p, newline="", encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise InputError(f"cannot read the file: {exc.strerror}", file=p) from None
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text (byte {exc.start}): a CSV log is text, this looks "
                         "like a binary file", file=p) from None
    try:
        reader = csv.reader(io.StringIO(text, newline=""))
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
    except csv.Error as exc:
        raise InputError(f"not a CSV file ({exc})", file=p) from None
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
