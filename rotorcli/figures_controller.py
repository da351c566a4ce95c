"""Figures of a controller artifact: Figure 7.7 (rotor response to the unbalance disturbance,
open loop, closed loop and the eq. 7.12 target), the predicted unbalance response over speed
(Figures 7.20, 7.27) and the current it needs; and the loop figures an AMB engineer judges a
controller by: per axis |S| against the ISO 14839-3 zone limits with its peak marked, |T|,
|KS| against the current limit, a Bode plot of the loop gain with its margins, a Nyquist
plot, and for H-infinity the singular values of every weighted channel against their bound
(all from the curves the synth stage stored: /verification/loops, /design_sigma)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from .artifacts import Artifact  # noqa: E402
from .control.verify import ISO_ZONES, loop_margins  # noqa: E402
from .plots import save_png  # noqa: E402

_STYLES = ("-", "--", ":", "-.")


def _speed_label(sp: float, design: float) -> str:
    return f"{sp:g} Hz" + (" (design)" if sp == design else "")


def sensitivity_figure(f_hz: np.ndarray, speeds_hz: np.ndarray, S: np.ndarray,
                       axes: list[str], design_speed_hz: float, kind: str) -> Figure:
    """|S_ii| per axis (2 x 2 panels for 4 axes), one line per speed, the ISO 14839-3 zone
    limits (A/B 3, B/C 4, C/D 5) and the peak marked with its value and frequency.
    ``S`` (s, f, a) complex."""
    a = len(axes)
    cols = 2 if a > 1 else 1
    rows = int(np.ceil(a / cols))
    fig, grid = plt.subplots(rows, cols, figsize=(10, 3.4 * rows), sharex=True, squeeze=False)
    for j, ax_name in enumerate(axes):
        ax = grid.flat[j]
        for i, sp in enumerate(speeds_hz):
            ax.semilogx(f_hz, np.abs(S[i, :, j]), _STYLES[i % 4], color=f"C{i}",
                        label=_speed_label(sp, design_speed_hz))
        mag = np.abs(S[:, :, j])
        i, k = np.unravel_index(int(np.argmax(mag)), mag.shape)
        ax.plot(f_hz[k], mag[i, k], "kv")
        ax.annotate(f"peak {mag[i, k]:.2f} ({20 * np.log10(mag[i, k]):.1f} dB)\n"
                    f"at {f_hz[k]:.1f} Hz, {speeds_hz[i]:g} Hz speed", (f_hz[k], mag[i, k]),
                    textcoords="offset points", xytext=(8, 4), fontsize=7)
        for (zone, lim), c in zip(ISO_ZONES, ("g", "orange", "r"), strict=True):
            ax.axhline(lim, color=c, lw=0.8, ls="--")
            ax.text(f_hz[0], lim, f" zone {zone} < {lim:g}", color=c, fontsize=7, va="bottom")
        ax.set_title(f"{ax_name}: |S| ({kind})", fontsize=9)
        ax.set_ylim(0, max(5.5, 1.1 * float(mag.max())))
        ax.grid(alpha=0.3, which="both")
        if j % cols == 0:
            ax.set_ylabel("|S| (1)")
        if j >= a - cols:
            ax.set_xlabel("frequency (Hz)")
    grid.flat[0].legend(fontsize=7, title="rotor speed", title_fontsize=7)
    for j in range(a, rows * cols):
        grid.flat[j].set_visible(False)
    fig.suptitle("Output sensitivity of the digital loop, full model, ISO 14839-3 limits")
    fig.tight_layout()
    return fig


def t_ks_figure(f_hz: np.ndarray, speeds_hz: np.ndarray, S: np.ndarray, KS: np.ndarray,
                axes: list[str], design_speed_hz: float, current_limit: np.ndarray,
                gap_m: float | None, kind: str) -> Figure:
    """|T_ii| = |1 - S_ii| and |(K S)_ii| (A/m, current demand per unit displacement
    disturbance at the sensor) per axis and speed; the KS panel shows the current limit
    divided by the nominal air gap (where |KS| is above it, a disturbance of one air gap
    would ask for more than the limit)."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for j, ax_name in enumerate(axes):
        for i, sp in enumerate(speeds_hz):
            lab = f"{ax_name}, {_speed_label(sp, design_speed_hz)}"
            a1.loglog(f_hz, np.abs(1 - S[i, :, j]), _STYLES[i % 4], color=f"C{j}", lw=1,
                      label=lab)
            a2.loglog(f_hz, np.abs(KS[i, :, j]), _STYLES[i % 4], color=f"C{j}", lw=1)
    a1.axhline(1.0, color="k", lw=0.6)
    a1.set_ylabel("|T| (1)")
    a1.set_title(f"Complementary sensitivity and control effort ({kind})")
    a1.legend(fontsize=6, ncol=2)
    lim = float(np.min(current_limit))
    if gap_m:
        a2.axhline(lim / gap_m, color="r", ls="--",
                   label=f"current limit / air gap = {lim:g} A / {1e3 * gap_m:g} mm")
        a2.legend(fontsize=7)
    a2.set_ylabel("|KS| (A/m)")
    a2.set_xlabel("frequency (Hz)")
    for a in (a1, a2):
        a.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


def bode_figure(f_hz: np.ndarray, L: np.ndarray, axes: list[str], speed_hz: float,
                kind: str) -> Figure:
    """Bode plot of each axis' return ratio L_i (f, a) (negative-feedback form, the other
    loops closed) with the gain margin (at the -180 deg crossing) and the phase margin
    (at |L| = 1) marked (python-control's stability_margins on the FRD data)."""
    fig, (am, ap) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for j, ax_name in enumerate(axes):
        Lj = L[:, j]
        m = loop_margins(Lj, f_hz)
        ph = np.degrees(np.unwrap(np.angle(Lj)))
        am.semilogx(f_hz, 20 * np.log10(np.abs(Lj)), color=f"C{j}",
                    label=f"{ax_name}: GM {m['gm_db']:.1f} dB, PM {m['pm_deg']:.1f} deg")
        ap.semilogx(f_hz, ph, color=f"C{j}")
        if np.isfinite(m["gm_freq_hz"]):
            am.plot(m["gm_freq_hz"], -m["gm_db"], "v", color=f"C{j}")
            am.vlines(m["gm_freq_hz"], -m["gm_db"], 0, color=f"C{j}", lw=0.8)
        if np.isfinite(m["pm_freq_hz"]):
            k = int(np.argmin(np.abs(f_hz - m["pm_freq_hz"])))
            ap.plot(m["pm_freq_hz"], ph[k], "o", color=f"C{j}", mfc="none")
    am.axhline(0, color="k", lw=0.6)
    lo = np.floor(np.nanmin(np.degrees(np.unwrap(np.angle(L), axis=0))) / 180) * 180
    hi = np.ceil(np.nanmax(np.degrees(np.unwrap(np.angle(L), axis=0))) / 180) * 180
    for y in np.arange(lo, hi + 1, 180):
        if round(y / 180) % 2:  # the -180 deg (mod 360) lines
            ap.axhline(y, color="k", lw=0.4, ls=":")
    am.set_ylabel("|L| (dB)")
    ap.set_ylabel("phase L (deg)")
    ap.set_xlabel("frequency (Hz)")
    am.set_title(f"Loop gain per axis at {speed_hz:g} Hz ({kind}); v: gain margin, "
                 "o: phase margin")
    am.legend(fontsize=7)
    for a in (am, ap):
        a.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


def nyquist_figure(L: np.ndarray, axes: list[str], speed_hz: float, kind: str) -> Figure:
    """Nyquist plot of each L_i (positive and negative frequencies), the critical point -1
    and the circles |1 + L| = 1/3, 1/4, 1/5 (|S| = the ISO 14839-3 zone limits)."""
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    for j, ax_name in enumerate(axes):
        ax.plot(L[:, j].real, L[:, j].imag, color=f"C{j}", lw=1, label=ax_name)
        ax.plot(L[:, j].real, -L[:, j].imag, color=f"C{j}", lw=0.6, ls=":")
    t = np.linspace(0, 2 * np.pi, 200)
    for (zone, lim), c in zip(ISO_ZONES, ("g", "orange", "r"), strict=True):
        ax.plot(-1 + np.cos(t) / lim, np.sin(t) / lim, color=c, lw=0.8, ls="--",
                label=f"|S| = {lim:g} (zone {zone} limit)")
    ax.plot([-1], [0], "k+", ms=12)
    ax.set_xlim(-3, 2)
    ax.set_ylim(-2.5, 2.5)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.set_title(f"Nyquist plot of the loop gain per axis at {speed_hz:g} Hz ({kind})")
    ax.legend(fontsize=7, loc="upper right")
    ax.grid(alpha=0.3)
    return fig


def sigma_figure(f_hz: np.ndarray, channels: dict[str, tuple[np.ndarray, np.ndarray, str]],
                 gamma: float) -> Figure:
    """MATLAB-style sigma plots: per weighted channel of Figure 7.6 the largest singular
    value of the unweighted closed loop and its bound gamma / (|W_z| |W_w|)."""
    keys = sorted(channels)
    cols = 2
    rows = int(np.ceil(len(keys) / cols))
    fig, grid = plt.subplots(rows, cols, figsize=(10, 2.8 * rows), sharex=True, squeeze=False)
    for ax, k in zip(grid.flat, keys, strict=False):
        sv, bound, label = channels[k]
        ax.loglog(f_hz, sv, label="sigma_max (closed loop)")
        ax.loglog(f_hz, bound, "k--", lw=0.8, label="gamma / |W_z W_w|")
        ax.set_title(label, fontsize=8)
        ax.grid(alpha=0.3, which="both")
    for ax in grid.flat[len(keys):]:
        ax.set_visible(False)
    grid.flat[0].legend(fontsize=7)
    for ax in grid[-1]:
        ax.set_xlabel("frequency (Hz)")
    fig.suptitle(f"H-infinity design: weighted channels against their bound (gamma "
                 f"{gamma:.4g}), design plant")
    fig.tight_layout()
    return fig


def response_figure(f_hz: np.ndarray, open_abs_d: np.ndarray, closed_abs_d: np.ndarray,
                    kind: str, target: np.ndarray | None = None) -> Figure:
    """Figure 7.7: |absolute rotor displacement / rotor force| per axis, open and closed."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.semilogy(f_hz, np.abs(open_abs_d[:, 0]), label="open loop")
    ax.semilogy(f_hz, np.abs(closed_abs_d[:, 0]), "--", label=f"closed loop ({kind})")
    if target is not None:
        ax.semilogy(f_hz, target, ":", color="k", label="target, eq. 7.12")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("rotor displacement / force (m/N), axis 1")
    ax.set_title("Rotor response to a force on the rotor at the bearing")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    return fig


def unbalance_figure(speed_hz: np.ndarray, open_m: np.ndarray, closed_m: np.ndarray,
                     current_a: np.ndarray, kind: str, axes: list[str]) -> Figure:
    """Figures 7.20 / 7.27: predicted (linear) unbalance response and control current."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    for j, ax in enumerate(axes):
        a1.semilogy(speed_hz, 1e6 * open_m[:, j], color=f"C{j}", alpha=0.5,
                    label=f"{ax} open loop")
        a1.semilogy(speed_hz, 1e6 * closed_m[:, j], "--", color=f"C{j}", label=f"{ax} {kind}")
        a2.plot(speed_hz, np.abs(current_a[:, j]), color=f"C{j}", label=ax)
    a1.set_ylabel("rotor 1x amplitude (um)")
    a1.set_title(f"Predicted unbalance response, open loop against {kind}")
    a1.legend(fontsize=7, ncol=2)
    a2.set_ylabel("control current amplitude (A)")
    a2.set_xlabel("rotor speed (Hz)")
    a2.legend(fontsize=7)
    for a in (a1, a2):
        a.grid(alpha=0.3, which="both")
    return fig


def controller_figures(path: str | Path, outdir: str | Path) -> list[Path]:
    """Write ``<stem>.response.png``, ``<stem>.unbalance.png`` and, when the artifact holds
    the loop curves, ``<stem>.sensitivity.png``, ``<stem>.t_ks.png``, ``<stem>.bode.png``,
    ``<stem>.nyquist.png`` (and ``<stem>.sigma.png`` for H-infinity) into ``outdir``."""
    out, stem = Path(outdir), Path(path).stem
    with Artifact(path, "rotor-controller") as art:
        at = art.attrs()
        kind = str(at.get("kind", "controller"))
        axes = [str(a) for a in art.array("controller/axes")]
        f = art.array("verification/response/frequency_hz")
        oa = art.array("verification/response/open_abs_d")
        ca = art.array("verification/response/closed_abs_d")
        target = None
        if kind == "hinf" and "weights" in art.f:
            target = _rotor_target(art.text("weights"), f)
        written = [save_png(response_figure(f, oa, ca, kind, target),
                            out / f"{stem}.response.png")]
        if "verification/unbalance" in art.f:
            written.append(save_png(unbalance_figure(
                art.array("verification/unbalance/speed_hz"),
                art.array("verification/unbalance/open"),
                art.array("verification/unbalance/closed"),
                art.array("verification/unbalance/current"), kind, axes),
                out / f"{stem}.unbalance.png"))
        if "verification/loops" in art.f:
            g = "verification/loops"
            fl, sp = art.array(f"{g}/frequency_hz"), art.array(f"{g}/speeds_hz")
            S, KS, L = (np.asarray(art.f[f"{g}/{n}"][()]) for n in ("S", "KS", "L"))
            design = float(at.get("design_speed_hz", 0.0))
            lim = art.array("controller/current_limit")
            gap = float(at["bearing_gap_m"]) if "bearing_gap_m" in at else None
            i0 = int(np.argmin(np.abs(sp - design)))
            written.append(save_png(sensitivity_figure(fl, sp, S, axes, design, kind),
                                    out / f"{stem}.sensitivity.png"))
            written.append(save_png(t_ks_figure(fl, sp, S, KS, axes, design, lim, gap, kind),
                                    out / f"{stem}.t_ks.png"))
            written.append(save_png(bode_figure(fl, L[i0], axes, float(sp[i0]), kind),
                                    out / f"{stem}.bode.png"))
            written.append(save_png(nyquist_figure(L[i0], axes, float(sp[i0]), kind),
                                    out / f"{stem}.nyquist.png"))
        if "design_sigma" in art.f:
            g = art.f["design_sigma"]
            fs = g["frequency_hz"][()]
            ch = {k[:-6]: (g[k][()], g[k[:-6] + "_bound"][()], str(g[k].attrs.get("label", k)))
                  for k in g if k.endswith("_sigma")}
            written.append(save_png(sigma_figure(fs, ch, float(g.attrs.get("gamma", np.nan))),
                                    out / f"{stem}.sigma.png"))
    return written


def _rotor_target(weights_text: str, f_hz: np.ndarray) -> np.ndarray | None:
    """|1 / W_ROTOR(j 2 pi f)|, the eq. 7.12 target of the weights the controller used."""
    from .control.weights import parse_weights

    try:
        w = parse_weights(weights_text)
    except Exception:  # noqa: BLE001 - a figure aid only
        return None
    return 1.0 / np.abs(w.tfs["rotor"](2j * np.pi * f_hz))


def compare_controllers_figure(paths: list[str | Path], labels: list[str]) -> Figure:
    """Several controllers of one plant overlaid: worst-axis |S| at the design speed (with
    the ISO 14839-3 limits), the predicted unbalance current demand over speed against the
    current limit, and the predicted unbalance response (open loop once, from the first
    controller's verification, and closed loop per controller). ValueError naming the
    file if an artifact lacks the curves (a controller from an older synth)."""
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(8, 10))
    open_drawn = False
    for j, (p, lab) in enumerate(zip(paths, labels, strict=True)):
        with Artifact(p, "rotor-controller") as art:
            if "verification/loops" not in art.f or "verification/unbalance" not in art.f:
                raise ValueError(f"{p}: no loop curves or unbalance prediction (written by an "
                                 "older `rotor synth`; run it again)")
            at = art.attrs()
            fl, sp = art.array("verification/loops/frequency_hz"), art.array(
                "verification/loops/speeds_hz")
            S = np.asarray(art.f["verification/loops/S"][()])
            i0 = int(np.argmin(np.abs(sp - float(at.get("design_speed_hz", 0.0)))))
            mag = np.abs(S[i0]).max(axis=1)
            k = int(np.argmax(mag))
            a1.semilogx(fl, mag, color=f"C{j}",
                        label=f"{lab} ({at.get('kind', '?')}): peak {mag[k]:.2f} at "
                        f"{fl[k]:.1f} Hz")
            us = art.array("verification/unbalance/speed_hz")
            cur = np.abs(art.array("verification/unbalance/current")).max(axis=1)
            a2.plot(us, cur, color=f"C{j}", label=lab)
            lim = float(np.min(art.array("controller/current_limit")))
            a2.axhline(lim, color=f"C{j}", ls=":", lw=0.8)
            if not open_drawn:
                a3.semilogy(us, 1e6 * art.array("verification/unbalance/open").max(axis=1),
                            color="k", alpha=0.5, label="open loop")
                open_drawn = True
            a3.semilogy(us, 1e6 * art.array("verification/unbalance/closed").max(axis=1),
                        color=f"C{j}", label=lab)
    for (zone, lim), c in zip(ISO_ZONES, ("g", "orange", "r"), strict=True):
        a1.axhline(lim, color=c, lw=0.8, ls="--")
        a1.text(a1.get_xlim()[0], lim, f" zone {zone} < {lim:g}", color=c, fontsize=7,
                va="bottom")
    a1.set_ylabel("max over axes |S|")
    a1.set_xlabel("frequency (Hz)")
    a1.set_title("Sensitivity at the design speed (digital loop, full model)")
    a2.set_ylabel("unbalance current demand (A)")
    a2.set_xlabel("rotor speed (Hz)")
    a2.set_title("Predicted current demand (dotted: current limit)")
    a3.set_ylabel("rotor 1x amplitude (um)")
    a3.set_xlabel("rotor speed (Hz)")
    a3.set_title("Predicted unbalance response, worst external axis")
    for a in (a1, a2, a3):
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=7)
    fig.tight_layout()
    return fig
