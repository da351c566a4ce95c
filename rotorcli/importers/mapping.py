"""The mapping file of `rotor import`: which logger channel is which record dataset and axis,
in what unit, with what scale and sign (docs/import.md).

```yaml
kind: rundown                 # prbs | impulse | sweep | rundown | balance | static
sample_rate_hz: 5000          # optional: else from the time channel (or the TDMS wf_increment)
time: {channel: t, unit: s}   # optional
group: Run1                   # TDMS only: the group, when the file has several
attrs: {rig: my_rig, bias_current_a: 3.0, description: "..."}
trial: {trial_mass_kg: 0.002, trial_radius_m: 0.05, trial_angle_deg: 90, trial_plane: R5}
channels:
  MB1_Ix:   {dataset: current, axis: x1, unit: A}
  Prox_A:   {dataset: external, axis: x1, unit: V, scale: 1.27e-4, sign: -1}  # 7.87 V/mm
  Tacho:    {dataset: speed, unit: rpm}
```

Each sample becomes ``sign * scale * raw * unit factor``; a unit that is not one the record
contract knows for the dataset (records.UNITS) must be ``V`` (or ``1``) with ``scale`` giving the
SI value per volt. Nothing else is accepted: every mistake is an InputError naming the mapping
file, the key and what is allowed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..records import DATASETS, KINDS, SI, TRIAL_ATTRS, UNITS
from ..yaml_safe import load_mapping, read_text

AXIS_DATASETS = ("current", "internal", "external")
SCALAR_DATASETS = ("speed", "forcing_hz")
RAW_UNITS = ("V", "1")  # logger units with no physical dimension: scale gives SI per unit
TOP_KEYS = ("kind", "sample_rate_hz", "time", "group", "attrs", "trial", "channels")
CHANNEL_KEYS = ("dataset", "axis", "unit", "scale", "sign")
ATTR_KEYS = ("rig", "bias_current_a", "description")


@dataclass(frozen=True)
class Channel:
    """One mapped channel: logger name, record dataset, axis (None for speed / forcing_hz),
    and the factor sign * scale * unit factor that turns a raw sample into SI."""

    name: str
    dataset: str
    axis: str | None
    factor: float


@dataclass
class Mapping:
    kind: str | None
    channels: list[Channel]
    sample_rate_hz: float | None = None
    time_channel: str | None = None
    time_factor: float = 1.0
    group: str | None = None
    attrs: dict[str, Any] = field(default_factory=dict)
    trial: dict[str, Any] | None = None
    file: str = "<mapping>"

    def axes(self) -> list[str]:
        """The record's axes: those of the mapped current channels, in the order x1 y1 x2 y2
        (then any other name as first given)."""
        names = [c.axis for c in self.channels if c.dataset == "current" and c.axis]
        order = {a: i for i, a in enumerate(("x1", "y1", "x2", "y2"))}
        return sorted(dict.fromkeys(names), key=lambda a: (order.get(a, 99), names.index(a)))


def _bad(file: str, key: str, msg: str) -> InputError:
    return InputError(msg, file=file, field=key)


def _number(file: str, key: str, v: Any, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or (
            positive and v <= 0):
        raise _bad(file, key, f"value {v!r}; expected a finite number{' > 0' if positive else ''}")
    return float(v)


def _unit_factor(file: str, key: str, dataset: str, unit: Any) -> float:
    dim = DATASETS[dataset][0]
    allowed = list(UNITS[dim]) + list(RAW_UNITS)
    if not isinstance(unit, str) or unit not in allowed:
        raise _bad(file, key, f"unit {unit!r} for {dataset}; allowed: {', '.join(allowed)} "
                   f"(V or 1 with a scale in {SI[dim]} per unit)")
    return UNITS[dim].get(unit, 1.0)


def parse_mapping(data: Any, file: str = "<mapping>") -> Mapping:
    """Check a parsed mapping document and return it as a :class:`Mapping`."""
    if not isinstance(data, dict):
        raise _bad(file, "(top level)", "expected a mapping with a 'channels' key")
    unknown = [k for k in data if k not in TOP_KEYS]
    if unknown:
        raise _bad(file, str(unknown[0]), f"unknown key; allowed: {', '.join(TOP_KEYS)}")
    kind = data.get("kind")
    if kind is not None and kind not in KINDS:
        raise _bad(file, "kind", f"value {kind!r}; allowed: {', '.join(KINDS)}")
    chans = data.get("channels")
    if not isinstance(chans, dict) or not chans:
        raise _bad(file, "channels", "expected a mapping of logger channel name -> "
                   "{dataset, axis, unit, scale, sign}")
    out: list[Channel] = []
    seen: dict[tuple[str, str | None], str] = {}
    for name, spec in chans.items():
        key = f"channels.{name}"
        if not isinstance(spec, dict):
            raise _bad(file, key, "expected {dataset: ..., axis: ..., unit: ...}")
        bad = [k for k in spec if k not in CHANNEL_KEYS]
        if bad:
            raise _bad(file, f"{key}.{bad[0]}", f"unknown key; allowed: {', '.join(CHANNEL_KEYS)}")
        ds = spec.get("dataset")
        if ds not in AXIS_DATASETS + SCALAR_DATASETS:
            raise _bad(file, f"{key}.dataset", f"value {ds!r}; allowed: "
                       f"{', '.join(AXIS_DATASETS + SCALAR_DATASETS)}")
        axis = spec.get("axis")
        if ds in AXIS_DATASETS:
            if not isinstance(axis, str) or not axis.strip():
                raise _bad(file, f"{key}.axis", f"value {axis!r}; {ds} needs an axis, e.g. x1")
        elif axis is not None:
            raise _bad(file, f"{key}.axis", f"value {axis!r}; {ds} has no axis")
        unit = spec.get("unit", SI[DATASETS[ds][0]])
        f = _unit_factor(file, f"{key}.unit", ds, unit)
        scale = _number(file, f"{key}.scale", spec.get("scale", 1.0))
        if unit in RAW_UNITS and "scale" not in spec:
            raise _bad(file, f"{key}.scale", f"unit {unit!r} needs a scale (SI per {unit})")
        sign = spec.get("sign", 1)
        if sign not in (1, -1) or isinstance(sign, bool):
            raise _bad(file, f"{key}.sign", f"value {sign!r}; allowed: 1, -1")
        slot = (ds, axis)
        if slot in seen:
            raise _bad(file, key, f"{ds}{'' if axis is None else ' ' + axis} is already mapped "
                       f"from channel {seen[slot]!r}")
        seen[slot] = str(name)
        out.append(Channel(str(name), ds, axis, sign * scale * f))
    m = Mapping(kind, out, file=file)
    if "sample_rate_hz" in data:
        m.sample_rate_hz = _number(file, "sample_rate_hz", data["sample_rate_hz"], True)
    t = data.get("time")
    if t is not None:
        if not isinstance(t, dict) or not isinstance(t.get("channel"), str) or any(
                k not in ("channel", "unit") for k in t):
            raise _bad(file, "time", "expected {channel: NAME, unit: s | ms}")
        m.time_channel = t["channel"]
        m.time_factor = _unit_factor(file, "time.unit", "time", t.get("unit", "s"))
        if t.get("unit") in RAW_UNITS:
            raise _bad(file, "time.unit", "allowed: s, ms")
    g = data.get("group")
    if g is not None and not isinstance(g, str):
        raise _bad(file, "group", f"value {g!r}; expected a TDMS group name")
    m.group = g
    attrs = data.get("attrs") or {}
    if not isinstance(attrs, dict) or any(k not in ATTR_KEYS for k in attrs):
        raise _bad(file, "attrs", f"expected a mapping with keys among {', '.join(ATTR_KEYS)}")
    if "bias_current_a" in attrs:
        attrs["bias_current_a"] = _number(file, "attrs.bias_current_a", attrs["bias_current_a"])
    for k in ("rig", "description"):
        if k in attrs and not isinstance(attrs[k], str):
            raise _bad(file, f"attrs.{k}", f"value {attrs[k]!r}; expected text")
    m.attrs = attrs
    trial = data.get("trial")
    if trial is not None:
        if not isinstance(trial, dict) or any(k not in TRIAL_ATTRS for k in trial):
            raise _bad(file, "trial", f"expected a mapping with keys {', '.join(TRIAL_ATTRS)}")
        m.trial = {k: trial.get(k, "" if k == "trial_plane" else 0.0) for k in TRIAL_ATTRS}
    for ds in ("current", "internal"):
        if not any(c.dataset == ds for c in out):
            raise _bad(file, "channels", f"no channel is mapped to {ds}; a record needs "
                       "current and internal per axis")
    return m


def load_mapping_file(path: str | Path) -> Mapping:
    """Read and check a mapping YAML (through the one YAML loader)."""
    p = str(path)
    return parse_mapping(load_mapping(read_text(p), p, "record mapping keys"), p)
