"""A sample as a virtual rig: the rig YAML with the sample's factors applied and a
``truth:`` section, for `rotor measure` (the truth format of rotorcli/sim/truth.py).

Mapping (factors are relative to the config's nominal values):

- ``support_lateral`` / ``support_rotational``: the named supports' kxx/kyy, krx/kry in the
  rig section, exactly;
- ``member_damping``: the member's Rayleigh coefficients (both planes: a one-plane damping
  factor is applied to both, and a note says so);
- ``bearing_kn`` / ``bearing_ki`` and the bias current: per bearing a bias ib' and per axis a
  bearing-constant scale s (``truth.bearings.constant_scale``) with s ib'^2 = kn factor x
  (ib/ib0)^2 and s ib' ~ ki factor x ib/ib0 (eq. 5.12: kn ~ k0 ib^2, ki ~ k0 ib): kn is
  exact; ki is exact when the axes of a bearing share their kn/ki factor ratio, and the
  largest ki mismatch is stated in the header;
- the model's current actuator (a lag or delay `rotor diagnose` found): ``truth.amplifier``.
"""

from __future__ import annotations

import math

import numpy as np

from ..fe.assembly import Model


def _prod(d: dict, key, f: float) -> None:
    d[key] = d.get(key, 1.0) * float(f)


def sample_truth(config_text: str, entries: list[dict], factor: np.ndarray,
                 bias_current: float | None, model: Model, header: str = "") -> str:
    """The truth YAML text of one sample (module docstring); checked by parsing it back
    (rotorcli.config.parse_rig, rotorcli.sim.truth.parse_truth)."""
    import yaml

    from ..config import parse_rig
    from ..sim.truth import parse_truth
    from ..yaml_safe import safe_load

    rig = parse_rig(config_text)
    data = safe_load(config_text, "<config>")
    notes = []
    sup: dict[str, dict] = {}
    damp: dict[str, float] = {}
    fn: dict[str, float] = {}
    fi: dict[str, float] = {}
    for e, f in zip(entries, np.asarray(factor, float), strict=True):
        kind = e["kind"]
        planes = e.get("planes", ["x", "y"])
        if kind in ("support_lateral", "support_rotational"):
            for s in e.get("supports", []):
                d = sup.setdefault(s, {})
                for pl in planes:
                    _prod(d, ("lat" if kind == "support_lateral" else "rot", pl), f)
        elif kind == "member_damping":
            _prod(damp, e["member"], f)
            if set(planes) != {"x", "y"}:
                notes.append(f"{e['name']}: one-plane damping factor applied to both planes")
        elif kind == "bearing_kn":
            for ax in e.get("axes", []):
                _prod(fn, ax, f)
        elif kind == "bearing_ki":
            for ax in e.get("axes", []):
                _prod(fi, ax, f)
    by_name = {s.name: s for s in rig.supports if s.name}
    for j, sd in enumerate(data.get("supports", [])):
        name = sd.get("name")
        if name not in sup:
            continue
        sp = by_name[name]
        (kxx, kxy), (kyx, kyy) = sp.lateral()[0]
        krx, kry = sp.rotational()
        d = sup[name]
        new = {k: v for k, v in sd.items() if k not in ("k", "kxx", "kyy", "kr", "krx", "kry")}
        new.update(kxx=float(kxx * d.get(("lat", "x"), 1.0)),
                   kyy=float(kyy * d.get(("lat", "y"), 1.0)))
        if krx or kry:
            new.update(krx=float(krx * d.get(("rot", "x"), 1.0)),
                       kry=float(kry * d.get(("rot", "y"), 1.0)))
        data["supports"][j] = new
    for md, mr in zip(data.get("members", []), rig.members, strict=True):
        if mr.name in damp:
            md["damping"] = {"stiffness": float(mr.damping.stiffness * damp[mr.name]),
                             "mass": float(mr.damping.mass * damp[mr.name])}
    scale: dict[str, float] = {}
    worst_ki = 0.0
    for bd, br in zip(data.get("magnetic_bearings", []), rig.magnetic_bearings, strict=True):
        ib0 = float(br.bias_current)
        ib = ib0 if bias_current is None else float(bias_current)
        q = ib / ib0 if ib0 > 0 else 1.0
        ratios = [fn.get(ax, 1.0) / fi.get(ax, 1.0) for ax in br.axes]
        r = q * math.exp(float(np.mean(np.log(ratios))))
        if ib0 > 0:
            bd["bias_current"] = float(ib0 * r)
        for ax in br.axes:
            s = fn.get(ax, 1.0) * q**2 / r**2
            if abs(s - 1.0) > 1e-12:
                scale[ax] = float(s)
            ki_got = s * r
            worst_ki = max(worst_ki, abs(ki_got / (fi.get(ax, 1.0) * q) - 1.0))
    truth = dict(data.get("truth") or {})
    if scale:
        b = dict(truth.get("bearings") or {})
        b["constant_scale"] = {**(b.get("constant_scale") or {}), **scale}
        truth["bearings"] = b
    if model.amplifier_bandwidth_hz or model.loop_delay_s:
        truth["amplifier"] = {"bandwidth_hz": model.amplifier_bandwidth_hz,
                              "delay_s": float(model.loop_delay_s)}
    data["truth"] = truth
    head = [f"# {line}" for line in header.splitlines()]
    head.append(f"# bearing current gain ki reproduced within {100 * worst_ki:.2g} % "
                "(kn exactly); sensor scales and other effects of the model are not carried")
    head += [f"# note: {n}" for n in notes]
    text = "\n".join(head) + "\n" + yaml.safe_dump(data, sort_keys=False)
    parse_truth(parse_rig(text, "<worst sample truth>"), "<worst sample truth>")
    return text
