"""A default parameter set derived from the model, for a rig without a hand-written params
file (`rotor identify` without ``--params``; ``--write-params`` writes it for editing).

What it frees (every factor on a quantity that is non-zero in the nominal model):

- each bearing axis's negative stiffness kn and current gain ki (``kn_<axis>``,
  ``ki_<axis>``): per axis, since both follow from the axis's own bearing constant (eq. 5.12);
- each member's Rayleigh damping (``<member>_damping``) where it has any;
- each named support's lateral stiffness per plane (``<group>_x``, ``<group>_y``) and its
  rotational stiffness per plane (``<group>_torsional_x``, ``_y``) where non-zero, the
  supports grouped per member end: the supports of one member on the same side of its
  mid-length (e.g. the two clamps of a secondary shaft's end) share their factors, which
  is how the thesis identified its clamps (Section 6.3).

The stages are a frequency stage on the stiffness-like factors, one on all, then two time
stages (the thesis rig's file keeps only the time stages: on its records both frequency
stages are rejected, docs/params.md); ``freeze_unidentifiable`` on, so that factors
the records cannot determine are fixed and reported rather than wander. Unnamed supports
cannot be referred to by a params file and are left out (named in ``notes``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import yaml

from ..config import Rig
from ..errors import InputError
from ..fe.assembly import Model
from .params import ParamsFile, parse_params

BASIS_OVER_BAND = 6.0  # the reduced test system's modal basis: up to 6 x the fitted band

HEADER = (
    "# Parameters of `rotor identify` derived from the model {model} (`rotor identify\n"
    "# --write-params`): every factor on a quantity that is non-zero in the nominal model.\n"
    "# value = factor x nominal. Edit freely: the schema is in docs/params.md.\n"
)


@dataclass
class DefaultParams:
    """The derived parameter set: ``params`` (validated), its YAML ``text`` and ``notes``."""

    params: ParamsFile
    text: str
    notes: list[str]


def _node_z(rig: Rig) -> dict[str, tuple[str, float, float]]:
    """node -> (member, z m, member mid-length z m)."""
    out = {}
    for m in rig.members:
        z = [m.z0]
        for e in m.elements:
            for _ in range(e.repeat):
                z.append(z[-1] + e.length)
        mid = 0.5 * (z[0] + z[-1])
        for n, zn in zip(m.node_names(), z, strict=True):
            out[n] = (m.name, zn, mid)
    return out


def _group_name(names: list[str], member: str, end: int) -> str:
    if len(names) == 1:
        return names[0]
    prefix = os.path.commonprefix(names).rstrip("_-.")
    return prefix if prefix and prefix not in names else f"{member}_end_{end}"


def default_params(model: Model, rig: Rig, model_name: str = "",
                   band: dict[str, float] | None = None) -> DefaultParams:
    """The default parameter set of ``model`` (whose rig description is ``rig``); ``band``
    the frequency stages' options (:func:`frequency_band`; default: the schema's)."""
    freq = dict(band or frequency_band(None, None, None, len(model.axes)))
    notes: list[str] = []
    plist: list[dict] = []
    for ax, kn, ki in zip(model.axes, model.kn, model.ki, strict=True):
        if kn != 0:
            plist.append({"name": f"kn_{ax}", "kind": "bearing_kn", "axes": [ax]})
        if ki != 0:
            plist.append({"name": f"ki_{ax}", "kind": "bearing_ki", "axes": [ax]})
    for m in rig.members:
        if m.damping.mass != 0 or m.damping.stiffness != 0:
            plist.append({"name": f"{m.name}_damping", "kind": "member_damping",
                          "member": m.name})
    where = _node_z(rig)
    groups: dict[tuple[str, int], list] = {}
    for s in rig.supports:
        if not s.name:
            notes.append(f"the unnamed support at node {s.node} is not identified (a params "
                         "file refers to supports by name)")
            continue
        member, z, mid = where[s.node]
        groups.setdefault((member, 1 if z <= mid else 2), []).append(s)
    for (member, end), sups in groups.items():
        names = [s.name for s in sups]
        g = _group_name(names, member, end)
        lat = [s.lateral()[0] for s in sups]
        rot = [s.rotational() for s in sups]
        for j, pl in enumerate("xy"):
            if any(k[j][j] != 0 for k in lat):
                plist.append({"name": f"{g}_{pl}", "kind": "support_lateral",
                              "supports": [s.name for s, k in zip(sups, lat, strict=True)
                                           if k[j][j] != 0], "planes": [pl]})
        for j, pl in enumerate("xy"):
            if any(r[j] != 0 for r in rot):
                plist.append({"name": f"{g}_torsional_{pl}", "kind": "support_rotational",
                              "supports": [s.name for s, r in zip(sups, rot, strict=True)
                                           if r[j] != 0], "planes": [pl]})
    if not plist:
        raise InputError("the model has no non-zero bearing, damping or support quantity to "
                         "identify", file=model_name or model.name)
    data = {
        "stage_width": 0.2, "widen_factor": 2.0, "max_extra_stages": 0,
        "freeze_unidentifiable": True,
        "basis_max_hz": float(f"{BASIS_OVER_BAND * freq['f_max_hz']:.4g}"),
        "frequency": freq,
        "stages": [{"domain": "frequency", "kinds": ["bearing_kn", "bearing_ki",
                                                      "support_lateral",
                                                      "support_rotational"]},
                   {"domain": "frequency"}, {"domain": "time"}, {"domain": "time"}],
        "parameters": plist,
    }
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    text = HEADER.format(model=model_name or model.name) + "".join(
        f"# note: {n}\n" for n in notes) + body
    return DefaultParams(parse_params(text, f"<parameters derived from {model_name}>"),
                         text, notes)


def frequency_band(sample_rate_hz: float | None, duration_s: float | None,
                   prbs_clock_hz: float | None, n_axes: int) -> dict[str, float]:
    """The frequency stages' band and Welch segment from the records (the shortest record,
    the lowest rate): f_max = 0.9 x min(PRBS clock, Nyquist) (a PRBS's spectrum falls to
    zero at its clock), segment = 2 T / (a + 3) (a + 2 segments at 50 % overlap: the H1
    estimate needs more than a), f_min = 2.5 bins. Without records: the schema's defaults."""
    if not sample_rate_hz or not duration_s:
        fo = ParamsFile.model_fields["frequency"].default
        return {"f_min_hz": fo.f_min_hz, "f_max_hz": fo.f_max_hz, "segment_s": fo.segment_s}
    top = 0.5 * sample_rate_hz
    if prbs_clock_hz and prbs_clock_hz > 0:
        top = min(top, prbs_clock_hz)
    seg = 2.0 * duration_s / (n_axes + 3)
    return {"f_min_hz": float(f"{2.5 / seg:.3g}"), "f_max_hz": float(f"{0.9 * top:.4g}"),
            "segment_s": float(f"{seg:.3g}")}
