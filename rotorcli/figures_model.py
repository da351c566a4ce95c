"""The figures of a model artifact (Campbell, Figure 3.7, Figure 3.8, mode shapes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .artifacts import Artifact
from .fe.modal import Campbell
from .fe.model_io import load_model
from .plots import (
    campbell_figure,
    mode_shape_figure,
    probe_response_figure,
    save_png,
    singular_value_figure,
    unbalance_figure,
)

LABELS = {"declared": "couplings as declared", "all_couplings_on": "all couplings on",
          "couplings_off": "couplings off"}


def api684_of_model(art, campbell: Campbell, operating: tuple[float, float] | None = None
                    ) -> tuple[list, tuple[float, float]]:
    """API 684 assessment (:func:`rotorcli.api684.assess`) of the critical speeds of an open
    model artifact ``art`` with its ``campbell`` data: operating range ``operating`` (Hz), by
    default the rig's speed range; the half-power AF from the declared unbalance response
    (RMS over the rotor) where the model has one. Returns (criticals, operating range)."""
    from .api684 import assess, campbell_damping
    from .errors import InputError

    op = operating or (float(art.attr("speed_min_hz", float, default=0.0)),
                       float(art.attr("speed_max_hz", float,
                                      default=float(campbell.speeds_hz.max()))))
    if not (np.isfinite(op).all() and 0 <= op[0] <= op[1]):
        raise InputError(f"attributes speed_min_hz, speed_max_hz are {op}; expected "
                         "0 <= min <= max", file=str(art.path), field="speed_min_hz")
    crit = campbell.critical_speeds()
    damp = [campbell_damping(campbell, s) for s, _ in crit]
    sp = amp = None
    if "unbalance/declared/rms_rotor_m" in art.f:
        sp = art.array("unbalance/speeds_hz", (None,), kind="real")
        amp = art.array("unbalance/declared/rms_rotor_m", (len(sp),), kind="real")
    return assess(crit, damp, op[0], op[1], sp, amp), op


def model_clearance(path: str | Path) -> dict[str, float]:
    """End ('1', '2') -> the smallest touchdown clearance of that end's bearing axes, m,
    of a model artifact."""
    with Artifact(path, "rotor-model") as art:
        model = load_model(art)
    out: dict[str, float] = {}
    for ax, c in zip(model.axes, model.clearance, strict=False):
        out[ax[1:]] = min(out.get(ax[1:], float("inf")), float(c))
    return out


def mode_shape_data(model, md, indices: list[int]) -> list[dict]:
    """The chosen modes (1-based ``indices`` into :class:`rotorcli.fe.modal.Modes` ``md``)
    as the dicts :func:`rotorcli.plots.mode_planes_figure` draws: per member the node
    positions and the complex x and y deflections, normalised so that the largest
    translation is 1 and real at t = 0."""
    out = []
    for i in indices:
        v = md.shapes[:, i - 1]
        tr = np.concatenate([v[m.dofs][0::4] for m in model.members]
                            + [v[m.dofs][1::4] for m in model.members])
        big = tr[np.argmax(np.abs(tr))]
        v = v / big if abs(big) > 0 else v
        members = [(m.name, m.z, v[m.dofs][0::4], v[m.dofs][1::4]) for m in model.members]
        out.append({"index": i, "frequency_hz": float(md.frequency_hz[i - 1]),
                    "damping_ratio": float(md.damping_ratio[i - 1]),
                    "whirl": md.whirl[i - 1], "members": members})
    return out


def model_figures(path: str | Path, outdir: str | Path) -> list[Path]:
    """Write the model's figures as PNGs into ``outdir``; returns their paths."""
    out = Path(outdir)
    written: list[Path] = []
    with Artifact(path, "rotor-model") as art:
        name = str(art.attrs().get("rig", ""))
        model = load_model(art)
        f = art.f
        c = Campbell(art.array("campbell/speeds_hz"), art.array("campbell/frequency_hz"),
                     art.array("campbell/damping_ratio"), art.array("campbell/whirl").astype(str),
                     art.array("campbell/rotor_fraction"))
        crit, op = api684_of_model(art, c)
        written.append(save_png(campbell_figure(c, f"Campbell diagram: {name}", operating=op,
                                                criticals=crit), out / "campbell.png"))
        if "unbalance" in f:
            sp = art.array("unbalance/speeds_hz")
            curves = {LABELS.get(k, k): art.array(f"unbalance/{k}/rms_rotor_m")
                      for k in f["unbalance"] if k != "speeds_hz"}
            written.append(save_png(unbalance_figure(sp, curves, f"Unbalance response: {name}",
                                                     _undamped_note(crit)),
                                    out / "unbalance.png"))
            written.append(save_png(probe_figure(model, art, crit), out / "probes.png"))
        if "singular_values" in f:
            fr = art.array("singular_values/frequency_hz")
            curves = {k.replace("_", " "): art.array(f"singular_values/{k}")
                      for k in f["singular_values"] if k != "frequency_hz"}
            spd = float(f["singular_values"].attrs["speed_hz"])
            written.append(save_png(singular_value_figure(fr, curves, spd),
                                    out / "singular_values.png"))
        if "unbalance" in f and len(model.members) > 1:
            written.append(save_png(response_shape_figure(model, art), out / "response_shape.png"))
        written.append(save_png(_rest_modes_figure(model, art), out / "modes_0Hz.png"))
    return written


def _rest_modes_figure(model, art, k: int = 4):
    """The first ``k`` coupled modes at rest with a natural frequency (stored in the
    artifact), in both planes (:func:`rotorcli.plots.mode_planes_figure`)."""
    from types import SimpleNamespace

    from .plots import mode_planes_figure

    md = SimpleNamespace(frequency_hz=art.array("modal/coupled/frequency_hz"),
                         damping_ratio=art.array("modal/coupled/damping_ratio"),
                         whirl=[str(w) for w in art.array("modal/coupled/whirl").astype(str)],
                         shapes=art.array("modal/coupled/shapes"))
    pick = [i + 1 for i in np.flatnonzero(md.frequency_hz > 1e-3)[:k]] or [1]
    return mode_planes_figure(mode_shape_data(model, md, pick), 0.0)


def _undamped_note(crit) -> str:
    """A line for the unbalance figure when a critical speed has no damping: its peak is
    then set by how close a speed of the grid falls to the critical, not by the rig."""
    import math

    und = [c.speed_hz for c in crit if not math.isfinite(c.af_modal)]
    if not und:
        return ""
    return ("undamped critical speed(s) at " + ", ".join(f"{s:.1f}" for s in und)
            + " Hz: the peak height is set by the speed grid, not by damping (AF infinite)")


def probe_figure(model, art, crit):
    """1x amplitude and phase of the config's unbalance response at each sensor (or, on a
    rig without sensors, at the unbalance nodes), couplings as declared, with the
    half-power band (API 684) of each probe's peak near each critical speed."""
    from .api684 import half_power, peak_near
    from .config import parse_rig
    from .fe.response import probe_responses, unbalance_response

    rig = parse_rig(art.text("config"), art.path)
    ub = [(u.node, u.mass * u.radius, u.phase) for u in rig.unbalance]
    sp = art.array("unbalance/speeds_hz")
    # every few speeds of the stored grid, and all of them within 10 % of a critical speed
    # (where the half-power band needs them)
    keep = np.zeros(len(sp), dtype=bool)
    keep[::max(1, len(sp) // 300)] = True
    for c in crit:
        keep |= np.abs(sp - c.speed_hz) <= 0.1 * c.speed_hz
    sp = sp[keep]
    Q = unbalance_response(model, sp, ub)
    labels, P = probe_responses(model, Q, list(dict.fromkeys(u.node for u in rig.unbalance)))
    bands = []
    for j in range(P.shape[1]):
        amp = np.abs(P[:, j])
        hp = []
        for c in crit:
            i = peak_near(sp, amp, c.speed_hz)
            if i is not None:
                hp.append(half_power(sp, amp, i))
        bands.append(list({h.peak_speed: h for h in hp}.values()))
    return probe_response_figure(sp, labels, P, bands,
                                 f"Unbalance response at the probes: {rig.name}")


def response_shape_figure(model, art):
    """Figures 3.9 / 3.10: deflected shape (orbit major semi-axis along z) of the rotor with
    the couplings off and on, and of the secondary shafts with them on, at the speed of the
    uncoupled response peak, for the config's unbalance."""
    from .config import parse_rig
    from .fe.response import orbit_radii, unbalance_response

    rig = parse_rig(art.text("config"), art.path)
    ub = [(u.node, u.mass * u.radius, u.phase) for u in rig.unbalance]
    sp = art.array("unbalance/speeds_hz")
    key = "couplings_off" if "unbalance/couplings_off" in art.f else "declared"
    speed = (rig.analysis.shape_speed if rig.analysis.shape_speed is not None
             else float(sp[np.argmax(art.array(f"unbalance/{key}/rms_rotor_m"))]))
    rows = []
    for label, cpl in (("couplings off", "none"), ("couplings on", "all")):
        Q = unbalance_response(model, np.array([speed]), ub, couplings=cpl)
        for m in model.members:
            if cpl == "none" and not m.rotating:
                continue
            first = m.first_dof + 4 * np.arange(len(m.nodes))
            major, _ = orbit_radii(Q, first)
            rows.append((f"{m.name}, {label}", m.z, 1e6 * major[0]))
    fig = mode_shape_figure(rows, f"Unbalance response shape at {speed:.1f} Hz")
    fig.axes[0].set_ylabel("orbit major semi-axis (um)")
    return fig
