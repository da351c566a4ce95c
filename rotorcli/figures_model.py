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
    save_png,
    singular_value_figure,
    unbalance_figure,
)

LABELS = {"declared": "couplings as declared", "all_couplings_on": "all couplings on",
          "couplings_off": "couplings off"}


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
        written.append(save_png(campbell_figure(c, f"Campbell diagram: {name}"),
                                out / "campbell.png"))
        if "unbalance" in f:
            sp = art.array("unbalance/speeds_hz")
            curves = {LABELS.get(k, k): art.array(f"unbalance/{k}/rms_rotor_m")
                      for k in f["unbalance"] if k != "speeds_hz"}
            written.append(save_png(unbalance_figure(sp, curves, f"Unbalance response: {name}"),
                                    out / "unbalance.png"))
        if "singular_values" in f:
            fr = art.array("singular_values/frequency_hz")
            curves = {k.replace("_", " "): art.array(f"singular_values/{k}")
                      for k in f["singular_values"] if k != "frequency_hz"}
            spd = float(f["singular_values"].attrs["speed_hz"])
            written.append(save_png(singular_value_figure(fr, curves, spd),
                                    out / "singular_values.png"))
        if "unbalance" in f and len(model.members) > 1:
            written.append(save_png(response_shape_figure(model, art), out / "response_shape.png"))
        freqs = art.array("modal/coupled/frequency_hz")
        shapes = art.array("modal/coupled/shapes")
        rows = []
        k = int(np.argmax(freqs > 1e-3)) if np.any(freqs > 1e-3) else 0
        v = shapes[:, k]
        phase = np.exp(-1j * np.angle(v[np.argmax(np.abs(v))]))
        for m in model.members:
            s = m.dofs
            x = np.real(v[s][0::4] * phase)
            y = np.real(v[s][1::4] * phase)
            amp = x if np.abs(x).max() >= np.abs(y).max() else y
            rows.append((m.name, m.z, amp / np.abs(np.real(v * phase)).max()))
        written.append(save_png(mode_shape_figure(rows, f"First coupled mode, {freqs[k]:.1f} Hz"),
                                out / "mode_1.png"))
    return written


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
            rows.append((f"{m.name}, {label}", m.z, 1e3 * major[0]))
    fig = mode_shape_figure(rows, f"Unbalance response shape at {speed:.1f} Hz")
    fig.axes[0].set_ylabel("orbit major semi-axis (mm)")
    return fig
