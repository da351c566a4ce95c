"""`rotor import`: a logger's file (.mat v5 / v7.3, TDMS, CSV) and a mapping file -> a
validated test record (docs/import.md, docs/records.md).

``import_record(path, mapping)`` returns the :class:`rotorcli.records.Record`; the CLI writes
it with :func:`rotorcli.records.write_record`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..records import Record, validate
from .mapping import Mapping, load_mapping_file, parse_mapping
from .sources import Source, read_source

__all__ = ["Mapping", "Source", "import_record", "load_mapping_file", "parse_mapping",
           "read_source"]


def _channel(src: Source, name: str, file: str, mapfile: str) -> np.ndarray:
    if name not in src.channels:
        have = sorted(src.channels)
        raise InputError(f"channel {name!r} (mapped in {mapfile}) is not in the file; its "
                         f"channels: {have[:40]}{' ...' if len(have) > 40 else ''}",
                         file=file, field=name)
    return src.channels[name]


def import_record(path: str | Path, mapping: Mapping, kind: str | None = None) -> Record:
    """The record of logger file ``path`` under ``mapping``; ``kind`` overrides the
    mapping's. Every channel must have the same length; the sample rate comes from the
    mapping, else the time channel (1 / median step), else the file's own increment."""
    p = str(path)
    src = read_source(p, mapping.group)
    kind = kind or mapping.kind
    if kind is None:
        raise InputError("no record kind: give --test or `kind:` in the mapping",
                         file=mapping.file, field="kind")
    data = {c.name: _channel(src, c.name, p, mapping.file) for c in mapping.channels}
    if mapping.time_channel:
        data["__time__"] = _channel(src, mapping.time_channel, p, mapping.file)
    lengths = {k: len(v) for k, v in data.items()}
    if len(set(lengths.values())) != 1:
        raise InputError(f"channels of different lengths: {lengths}; a record needs one "
                         "length", file=p)
    n = next(iter(lengths.values()))
    time = fs = None
    if mapping.time_channel:
        time = data["__time__"] * mapping.time_factor
        dt = np.diff(time)
        med = float(np.median(dt))
        fs = 1.0 / med if med > 0 else float("nan")
    if mapping.sample_rate_hz is not None:
        fs = mapping.sample_rate_hz
    if fs is None:
        inc = [src.increment_s[c.name] for c in mapping.channels if c.name in src.increment_s]
        if inc:
            fs = 1.0 / inc[0]
    if fs is None:
        raise InputError("no sample rate: map a time channel (`time: {channel: ...}`) or give "
                         "`sample_rate_hz`", file=mapping.file, field="sample_rate_hz")
    if time is None:
        time = np.arange(n) / fs
    axes = mapping.axes()
    arrays: dict[str, np.ndarray | None] = {}
    for ds in ("current", "internal", "external"):
        cols = {c.axis: data[c.name] * c.factor for c in mapping.channels if c.dataset == ds}
        if not cols:
            arrays[ds] = None
            continue
        missing = [a for a in axes if a not in cols]
        extra = [a for a in cols if a not in axes]
        if missing or extra:
            raise InputError(f"{ds} is mapped for axes {sorted(cols)}; the currents' axes are "
                             f"{axes}: every axis needs one channel each", file=mapping.file,
                             field="channels")
        arrays[ds] = np.column_stack([cols[a] for a in axes])
    for ds in ("speed", "forcing_hz"):
        ch = [c for c in mapping.channels if c.dataset == ds]
        arrays[ds] = data[ch[0].name] * ch[0].factor if ch else None
    a = mapping.attrs
    rec = Record(kind=kind, sample_rate_hz=float(fs), bias_current_a=float(
        a.get("bias_current_a", 0.0)), axes=axes, time=time, current=arrays["current"],
        internal=arrays["internal"], external=arrays["external"], speed=arrays["speed"],
        forcing_hz=arrays["forcing_hz"], rig=a.get("rig", ""),
        description=a.get("description", f"imported from {Path(p).name} ({src.fmt})"),
        trial=mapping.trial if kind == "balance" else None, path=p)
    if kind == "balance" and rec.trial is None:
        raise InputError("a balance record needs `trial:` (trial_mass_kg, trial_radius_m, "
                         "trial_angle_deg, trial_plane)", file=mapping.file, field="trial")
    validate(rec, p)
    return rec
