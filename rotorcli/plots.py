"""Figures (matplotlib, Agg). Each function takes data and returns a Figure; nothing computes.

``save_png(fig, path)`` writes it atomically and closes it.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

WHIRL_STYLE = {"forward": ("tab:red", "^"), "backward": ("tab:blue", "v"),
               "planar": ("tab:gray", "o"), "none": ("tab:green", ".")}


def tight_crop(fig: Figure, dpi: float) -> np.ndarray | None:
    """``fig`` drawn once on an Agg canvas at ``dpi`` and cut to its tight bounding box plus
    savefig's margin (rcParams ``savefig.pad_inches``, inches): the RGBA pixels (h, w, 4)
    uint8 of what ``savefig(bbox_inches="tight")`` writes (which draws the figure twice:
    once for the box, once cropped), or None when the padded box leaves the figure (an
    artist drawn outside it: the caller falls back to savefig, which grows the canvas).
    Sizes as savefig's: int(box size x dpi) pixels; the box's corner is rounded to whole
    pixels (savefig shifts the drawing by the fraction instead: anti-aliased edges differ by
    that sub-pixel shift)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    fig.set_dpi(dpi)
    canvas.draw()
    pad = float(matplotlib.rcParams["savefig.pad_inches"])
    box = fig.get_tightbbox(canvas.get_renderer()).padded(pad)
    W, H = canvas.get_width_height()
    w, h = int(box.width * dpi), int(box.height * dpi)
    x0 = int(round(box.x0 * dpi))
    top = int(round(H - box.y0 * dpi - h))  # rows run down from the figure's top edge
    if x0 < 0 or top < 0 or x0 + w > W or top + h > H or w < 1 or h < 1:
        return None
    return np.asarray(canvas.buffer_rgba())[top:top + h, x0:x0 + w]


def save_png(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` as PNG through :func:`rotorcli.artifacts.atomic_path` and
    close it; returns ``path``. Cropped to the figure's tight box as ``bbox_inches="tight"``
    does, but drawn once (:func:`tight_crop`) and written by matplotlib's own PNG writer
    (the dpi in the file's pHYs, savefig's metadata); savefig itself where the box leaves
    the figure."""
    from matplotlib import image

    from .artifacts import atomic_path

    p = Path(path)
    try:
        with atomic_path(p) as tmp:
            rgba = tight_crop(fig, dpi)
            if rgba is None:
                fig.savefig(tmp, format="png", dpi=dpi, bbox_inches="tight")
            else:
                image.imsave(tmp, rgba, format="png", origin="upper", dpi=dpi)
    finally:
        plt.close(fig)
    return p


def campbell_figure(c, title: str = "Campbell diagram", fmax: float | None = None,
                    operating: tuple[float, float] | None = None,
                    criticals: list | None = None) -> Figure:
    """Damped natural frequencies against speed, marked by whirl; the 1x line dashed.

    ``operating``: (min, max) Hz of the operating range, shaded; ``criticals``: the
    :class:`rotorcli.api684.Critical` list, each marked on the 1x line with its AF. The
    legend sits outside the axes so that it covers no mode."""
    import math

    fig, ax = plt.subplots(figsize=(8.5, 5))
    for whirl, (color, marker) in WHIRL_STYLE.items():
        mask = c.whirl == whirl
        if mask.any():
            S = np.broadcast_to(c.speeds_hz[:, None], c.frequency_hz.shape)
            ax.plot(S[mask], c.frequency_hz[mask], marker, color=color, ms=3, ls="none",
                    label="no rotor motion" if whirl == "none" else f"{whirl} whirl")
    top = fmax if fmax is not None else float(np.nanmax(c.frequency_hz)) * 1.05
    ax.plot(c.speeds_hz, c.speeds_hz, "k--", lw=1, label="1x")
    if operating is not None:
        ax.axvspan(operating[0], operating[1], color="tab:green", alpha=0.12,
                   label=f"operating range {operating[0]:g}-{operating[1]:g} Hz")
    if criticals:
        for k, cr in enumerate(criticals):
            af = cr.af_half_power if math.isfinite(cr.af_half_power) else cr.af_modal
            ax.plot([cr.speed_hz], [cr.speed_hz], "o", mfc="none", mec="k", ms=8,
                    label="critical speed (AF: API 684)" if k == 0 else None)
            txt = "AF inf" if not math.isfinite(af) else f"AF {af:.3g}"
            below = cr.whirl == "backward" or (cr.whirl != "forward" and k % 2 == 1)
            ax.annotate(f"{cr.speed_hz:.1f} Hz {cr.whirl[:1]}\n{txt}",
                        (cr.speed_hz, cr.speed_hz), textcoords="offset points",
                        xytext=(8, -26) if below else (-62, 8), fontsize=7)
    else:
        for s, _ in c.critical_speeds():
            ax.axvline(s, color="k", lw=0.5, alpha=0.4)
    ax.set_xlim(float(c.speeds_hz.min()), float(c.speeds_hz.max()))
    ax.set_ylim(0, top)
    ax.set_xlabel("rotor speed (Hz)")
    ax.set_ylabel("natural frequency (Hz)")
    ax.set_title(title)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def unbalance_figure(speeds_hz: np.ndarray, curves: dict[str, np.ndarray],
                     title: str = "Unbalance response (RMS over rotor nodes)",
                     note: str = "") -> Figure:
    """Figure 3.8: RMS rotor response (m, plotted in um) against speed for each coupling
    state; ``note`` written under the title (e.g. that an undamped peak is grid-limited)."""
    fig, ax = plt.subplots(figsize=(8, 4.8))
    for (label, y), ls in zip(curves.items(), ("-", "--", ":", "-."), strict=False):
        ax.semilogy(speeds_hz, 1e6 * np.asarray(y), ls, label=label)
    ax.set_xlabel("rotor speed (Hz)")
    ax.set_ylabel("RMS orbit major semi-axis (um)")
    ax.set_title(title + (f"\n{note}" if note else ""), fontsize=10 if note else None)
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    return fig


def probe_response_figure(speeds_hz: np.ndarray, labels: list[str], phasors: np.ndarray,
                          bands: list | None = None,
                          title: str = "Unbalance response at the probes") -> Figure:
    """1x amplitude (um, log) and phase (deg) of the steady unbalance response at each probe
    against speed: ``phasors`` (s, p) m for the p ``labels``; ``bands``: per probe a list
    of :class:`rotorcli.api684.HalfPower` whose half-power band is shaded with its AF."""
    import math

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    written: set[str] = set()
    for j, lab in enumerate(labels):
        amp = np.abs(phasors[:, j])
        line, = a1.semilogy(speeds_hz, 1e6 * np.where(amp > 0, amp, np.nan), label=lab)
        ph = np.degrees(np.unwrap(np.angle(phasors[:, j])))
        a2.plot(speeds_hz, ph, color=line.get_color())
        for hp in (bands or [[]] * len(labels))[j]:
            if math.isfinite(hp.af):
                a1.axvspan(hp.n1, hp.n2, color=line.get_color(), alpha=0.12)
                text = f"{hp.peak_speed:.1f} Hz: AF {hp.af:.3g}"
                if text not in written:  # probes that agree share one label
                    written.add(text)
                    a1.annotate(text, (hp.peak_speed, 1e6 * hp.peak_amplitude), fontsize=7,
                                textcoords="offset points", xytext=(4, -4 - 9 * len(written)))
    a1.set_ylabel("1x amplitude (um)")
    a2.set_ylabel("1x phase (deg)")
    a2.set_xlabel("rotor speed (Hz)")
    a1.set_title(title + " (shaded: half-power band, API 684)")
    a1.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    for a in (a1, a2):
        a.grid(alpha=0.3, which="both")
    return fig


def singular_value_figure(freqs_hz: np.ndarray, curves: dict[str, np.ndarray], speed_hz: float,
                          title: str = "Maximum singular value of the rotor receptance") -> Figure:
    """Figure 3.7 / 6.10: largest singular value against frequency."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for (label, y), ls in zip(curves.items(), ("-", "--", ":"), strict=False):
        ax.semilogy(freqs_hz, y, ls, label=label)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("max singular value")
    ax.set_title(f"{title} at {speed_hz:g} Hz")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    return fig


def mode_shape_figure(members: list[tuple[str, np.ndarray, np.ndarray]], title: str) -> Figure:
    """Deflected shapes: (member name, z (nodes,) m, lateral amplitude (nodes,)) per member."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, z, amp in members:
        ax.plot(z, amp, "-o", ms=3, label=name)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("axial position (m)")
    ax.set_ylabel("lateral displacement (normalised)")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    return fig


def balance_prediction_figure(speeds_hz: np.ndarray, before: np.ndarray, after: np.ndarray,
                              balance_speed_hz: float, asis: np.ndarray | None = None,
                              residual: np.ndarray | None = None) -> Figure:
    """Model-predicted 1x response over speed (m, plotted in um; 2-norm over the external
    sensors) of the estimated unbalance (``before``) and of the correction masses alone
    (``after``): where the estimated unbalance lies in the balancing planes the two are one
    curve, drawn once and said so. ``asis`` and ``residual`` (channels,) complex, m: the
    measured as-is 1x vector at the balance speed and the residual the influence
    coefficients predict after the correction, drawn as their 2-norms at that speed."""
    fig, ax = plt.subplots(figsize=(8, 4.8))
    b, a = 1e6 * np.asarray(before), 1e6 * np.asarray(after)
    same = np.allclose(a, b, rtol=1e-3, atol=1e-9 * max(float(b.max(initial=0.0)), 1e-30))
    ax.semilogy(speeds_hz, b, label="estimated unbalance as is (model)"
                + (" = correction masses alone" if same else ""))
    if not same:
        ax.semilogy(speeds_hz, a, "--", label="correction masses alone (model)")
    if asis is not None:
        ax.semilogy([balance_speed_hz], [1e6 * float(np.linalg.norm(asis))], "ko",
                    label="measured as is at the balance speed")
    if residual is not None:
        r = 1e6 * float(np.linalg.norm(residual))
        if r > 0:
            ax.semilogy([balance_speed_hz], [r], "rv", ms=8,
                        label=f"predicted residual after correction ({r:.3g} um)")
    ax.axvline(balance_speed_hz, color="k", lw=0.6, alpha=0.5)
    ax.set_xlabel("rotor speed (Hz)")
    ax.set_ylabel("1x amplitude (um)")
    ax.set_title(f"Predicted effect of the correction (balanced at {balance_speed_hz:g} Hz)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return fig


def mode_planes_figure(modes: list[dict], speed_hz: float) -> Figure:
    """Chosen mode shapes in both planes: one row per mode, x plane left, y plane right;
    each mode dict: {'index', 'frequency_hz', 'damping_ratio', 'whirl', 'members':
    [(name, z (nodes,) m, x (nodes,) complex, y (nodes,) complex)]}, shapes normalised to a
    largest amplitude of 1 and drawn at the instant of that largest deflection (solid) and a
    quarter period later (dashed)."""
    fig, axs = plt.subplots(len(modes), 2, figsize=(10, 2.6 * len(modes) + 0.6), squeeze=False,
                            sharex=True)
    for r, m in enumerate(modes):
        for c, plane in enumerate(("x", "y")):
            a = axs[r, c]
            for k, (name, z, x, y) in enumerate(m["members"]):
                v = x if plane == "x" else y
                color = f"C{k}"
                a.plot(z, v.real, "-o", ms=2.5, color=color, label=name)
                a.plot(z, -v.imag, "--", lw=0.8, color=color)
            a.axhline(0, color="k", lw=0.5)
            a.set_ylim(-1.1, 1.1)
            a.set_ylabel(f"{plane} (normalised)")
            z = m["damping_ratio"] if abs(m["damping_ratio"]) > 1e-9 else 0.0
            whirl = "no rotor motion" if m["whirl"] == "none" else f"{m['whirl']} whirl"
            a.set_title(f"mode {m['index']}: {m['frequency_hz']:.2f} Hz, zeta {z:.2g}, "
                        f"{whirl}; {plane} plane", fontsize=9)
            a.grid(alpha=0.3)
        axs[r, 0].legend(fontsize=7, loc="upper right")
    for a in axs[-1]:
        a.set_xlabel("axial position (m)")
    fig.suptitle(f"Mode shapes at {speed_hz:g} Hz (solid: t = 0; dashed: a quarter period "
                 "later)")
    fig.tight_layout()
    return fig


def mode_orbits_3d_figure(modes: list[dict], speed_hz: float) -> Figure:
    """3-D orbit view of the chosen modes: at every node the orbit x + j y over one period
    against the axial position, the deflected line at t = 0, and a dot a tenth of a
    period later on each orbit so the whirl direction reads off (spin from x to y)."""
    n = len(modes)
    cols = min(n, 3)
    rows = int(np.ceil(n / cols))
    fig = plt.figure(figsize=(5 * cols, 4.4 * rows))
    wt = np.linspace(0, 2 * np.pi, 60)
    for i, m in enumerate(modes):
        a = fig.add_subplot(rows, cols, i + 1, projection="3d")
        for k, (name, z, x, y) in enumerate(m["members"]):
            color = f"C{k}"
            for zz, xx, yy in zip(z, x, y, strict=True):
                ox = np.real(xx * np.exp(1j * wt))
                oy = np.real(yy * np.exp(1j * wt))
                a.plot(np.full_like(wt, zz), ox, oy, color=color, lw=0.6)
                a.plot([zz], [ox[6]], [oy[6]], ".", color="k", ms=3)
            a.plot(z, x.real, y.real, "-", color=color, lw=1.5, label=name)
        a.set_xlabel("z (m)")
        a.set_ylabel("x (norm.)")
        a.set_zlabel("y (norm.)")
        a.set_title(f"mode {m['index']}: {m['frequency_hz']:.2f} Hz, {m['whirl']}", fontsize=9)
        if i == 0:
            a.legend(fontsize=7)
    fig.suptitle(f"Mode orbits at {speed_hz:g} Hz (dots: a tenth of a period after t = 0)")
    return fig
