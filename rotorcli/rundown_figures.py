"""Figures of `rotor rundown` (Figures 7.15-7.32). Each takes data and returns a Figure."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from . import plots  # noqa: F401  (selects the Agg backend)

MAX_POINTS = 20_000


def _envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS
              ) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) decimated to about ``max_points`` by keeping each block's min and max."""
    n = len(t)
    if n <= max_points:
        return t, y
    k = int(np.ceil(2 * n / max_points))
    m = n // k
    tb = t[:m * k].reshape(m, k)
    yb = y[:m * k].reshape(m, k)
    tt = np.repeat(tb[:, 0], 2)
    yy = np.column_stack([yb.min(axis=1), yb.max(axis=1)]).ravel()
    return tt, yy


def waterfall_figure(speed_hz: np.ndarray, orbits_m: np.ndarray, ends: list[str],
                     title: str = "Rotor orbit against speed") -> Figure:
    """3D orbits against speed (Figures 7.15, 7.29, 7.30): speed_hz (B,), orbits_m
    (B, ends, 2, P) x/y of one revolution per speed band, m (plotted in um)."""
    fig = Figure(figsize=(6 * max(len(ends), 1), 5))
    for k, end in enumerate(ends):
        ax = fig.add_subplot(1, max(len(ends), 1), k + 1, projection="3d")
        for b, sp in enumerate(speed_hz):
            x = np.append(orbits_m[b, k, 0], orbits_m[b, k, 0, :1]) * 1e6
            y = np.append(orbits_m[b, k, 1], orbits_m[b, k, 1, :1]) * 1e6
            ax.plot(np.full_like(x, sp), x, y, lw=0.8)
        ax.set_xlabel("rotor speed (Hz)")
        ax.set_ylabel("x (um)")
        ax.set_zlabel("y (um)")
        ax.set_title(f"end {end}")
    fig.suptitle(title)
    return fig


def axis_panels_figure(time_s: np.ndarray, internal_m: np.ndarray, external_m: np.ndarray | None,
                       current_a: np.ndarray, speed_hz: np.ndarray, axis: str,
                       cut_s: float | None = None, touchdown_s: float | None = None) -> Figure:
    """One axis's run (Figures 7.16, 7.23, 7.24, 7.31, 7.32): internal and external reading
    (N,) m, demanded current (N,) A and speed (N,) Hz against time (N,) s; the drive cut and
    the first touchdown marked."""
    rows = [("internal (um)", internal_m * 1e6), ("external (um)",
                                                 None if external_m is None else external_m * 1e6),
            ("current demand (A)", current_a), ("rotor speed (Hz)", speed_hz)]
    rows = [r for r in rows if r[1] is not None]
    fig = Figure(figsize=(9, 2.0 * len(rows) + 0.5))
    axs = fig.subplots(len(rows), 1, sharex=True)
    for ax, (label, y) in zip(np.atleast_1d(axs), rows, strict=True):
        tt, yy = _envelope(time_s, y)
        ax.plot(tt, yy, lw=0.5)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        if cut_s is not None:
            ax.axvline(cut_s, color="k", ls="--", lw=0.8)
        if touchdown_s is not None:
            ax.axvline(touchdown_s, color="tab:red", ls=":", lw=1.0)
    np.atleast_1d(axs)[-1].set_xlabel("time (s)")
    fig.suptitle(f"axis {axis}: run-down (dashed: drive cut; dotted: first touchdown)")
    return fig


def phase_figure(speed_hz: np.ndarray, amp_m: np.ndarray, phase_deg: np.ndarray,
                 axes: list[str], title: str = "1x orbit through the critical speed") -> Figure:
    """Amplitude (um) and unwrapped phase (deg) of the 1x component against speed (Figure
    7.28's phase twist): speed_hz (B,), amp_m, phase_deg (B, k) for the k ``axes``."""
    fig = Figure(figsize=(8, 6))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    order = np.argsort(speed_hz)
    for j, ax_name in enumerate(axes):
        a1.plot(speed_hz[order], amp_m[order, j] * 1e6, label=ax_name)
        ph = np.degrees(np.unwrap(np.radians(phase_deg[order, j])))
        a2.plot(speed_hz[order], ph, label=ax_name)
    a1.set_ylabel("1x amplitude (um)")
    a2.set_ylabel("1x phase (deg)")
    a2.set_xlabel("rotor speed (Hz)")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    a1.legend(fontsize=8)
    fig.suptitle(title)
    return fig


# -- run-down analysis of a record (measured or virtual): cascade, 1x Bode and polar,
#    orbits. Displacements in um, speeds and frequencies in Hz.
UM = 1e6


def _grid(n: int, width: float = 5.2, height: float = 3.8) -> tuple[Figure, np.ndarray]:
    cols = min(n, 2)
    rows = int(np.ceil(n / cols))
    fig = Figure(figsize=(width * cols, height * rows))
    fig.subplots_adjust(hspace=0.4, wspace=0.3)
    axs = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for a in axs[n:]:
        a.set_visible(False)
    return fig, axs


def cascade_figure(c, axes: list[str], signal: str, fmax_hz: float | None = None,
                   title: str = "Cascade (waterfall) of amplitude spectra") -> Figure:
    """Stacked amplitude spectra against speed, one panel per probe: each spectrum drawn
    with its baseline at its speed; the 1x and 2x order lines. ``c``: a
    :class:`rotorcli.order_tracking.Cascade` (amplitude in m, plotted in um)."""
    fig, axs = _grid(len(axes))
    top = fmax_hz or min(float(c.freq_hz[-1]), 3.5 * float(c.speed_hz.max()))
    sel = c.freq_hz <= top
    order = np.argsort(c.speed_hz)
    sp = c.speed_hz[order]
    step = float(np.median(np.abs(np.diff(sp)))) if len(sp) > 1 else 1.0
    for j, (a, name) in enumerate(zip(axs, axes, strict=False)):
        amp = c.amplitude[order][:, sel, j] * UM
        peak = float(amp.max()) or 1.0
        h = 4.0 * step / peak  # the largest peak spans four spectra
        for b in range(len(sp) - 1, -1, -1):
            base = sp[b]
            a.fill_between(c.freq_hz[sel], base, base + h * amp[b], color="white", lw=0)
            a.plot(c.freq_hz[sel], base + h * amp[b], color="tab:blue", lw=0.7)
        lo, hi = float(sp.min()), float(sp.max())
        for n, ls in ((1, "--"), (2, ":")):
            a.plot([n * lo, n * hi], [lo, hi], "r" + ls, lw=1, label=f"{n}x")
        a.set_xlim(0, top)
        a.set_xlabel("frequency (Hz)")
        a.set_ylabel("rotor speed (Hz)")
        a.set_title(f"{signal} {name}: peak {peak:.3g} um = {4 * step:.3g} Hz of height",
                    fontsize=9)
        a.legend(loc="lower right", fontsize=8)
        a.grid(alpha=0.25)
    fig.suptitle(title)
    return fig


def bode_figure(track, axes: list[str], signal: str, criticals: list | None = None,
                title: str = "1x Bode plot (order tracked)") -> Figure:
    """1x amplitude (um) and phase (deg) against speed per probe; ``criticals``:
    :class:`rotorcli.api684.HalfPower` per probe (or None), its half-power band shaded
    and its AF written."""
    import math

    fig = Figure(figsize=(9, 6.5))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    order = np.argsort(track.speed_hz)
    sp = track.speed_hz[order]
    amp = track.amplitude(1.0)[order] * UM
    ph = np.degrees(np.unwrap(np.angle(track.phasors[order, track.orders.index(1.0)]),
                              axis=0))
    for j, name in enumerate(axes):
        line, = a1.plot(sp, amp[:, j], label=f"{signal} {name}")
        a2.plot(sp, ph[:, j], color=line.get_color())
        hp = (criticals or [None] * len(axes))[j]
        if hp is not None and math.isfinite(hp.af):
            a1.axvspan(hp.n1, hp.n2, color=line.get_color(), alpha=0.12)
            a1.annotate(f"{hp.peak_speed:.1f} Hz, AF {hp.af:.3g}",
                        (hp.peak_speed, hp.peak_amplitude * UM), fontsize=7,
                        textcoords="offset points", xytext=(4, 4))
    a1.set_ylabel("1x amplitude (um)")
    a2.set_ylabel("1x phase (deg)")
    a2.set_xlabel("rotor speed (Hz)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    a1.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(title + " (shaded: half-power band, API 684)")
    return fig


def polar_figure(track, axes: list[str], signal: str,
                 title: str = "1x polar (Nyquist) plot") -> Figure:
    """The 1x vector (um) in the complex plane against speed, one panel per probe, equal
    axes; a few speeds written along each curve."""
    fig, axs = _grid(len(axes), 4.6, 4.6)
    order = np.argsort(track.speed_hz)
    sp = track.speed_hz[order]
    P = track.phasors[order, track.orders.index(1.0)] * UM
    for j, (a, name) in enumerate(zip(axs, axes, strict=False)):
        a.plot(P[:, j].real, P[:, j].imag, "-", lw=1)
        sc = a.scatter(P[:, j].real, P[:, j].imag, c=sp, s=8, cmap="viridis")
        for i in np.linspace(0, len(sp) - 1, 5).astype(int):
            a.annotate(f"{sp[i]:.0f} Hz", (P[i, j].real, P[i, j].imag), fontsize=7)
        a.plot([0], [0], "k+")
        a.set_aspect("equal", adjustable="datalim")
        a.set_xlabel("1x real (um)")
        a.set_ylabel("1x imaginary (um)")
        a.set_title(f"{signal} {name}", fontsize=9)
        a.grid(alpha=0.3)
    fig.colorbar(sc, ax=list(axs[:len(axes)]), label="rotor speed (Hz)", shrink=0.8)
    fig.suptitle(title)
    return fig


def orbits_figure(orbits: list[tuple], signal: str, title: str = "Orbits") -> Figure:
    """Orbit panels: (end, speed Hz, x (n,) m, y (n,) m, keyphasor indices, whirl,
    clearance m or None) each, plotted in um on equal axes with the keyphasor dots, an
    arrow in the direction of travel and the clearance circle when known."""
    fig, axs = _grid(len(orbits), 4.2, 4.2)
    for a, (end, sp, x, y, keys, whirl, clearance_m) in zip(axs, orbits, strict=False):
        xu, yu = x * UM, y * UM
        a.plot(xu, yu, lw=0.8)
        if len(keys):
            a.plot(xu[keys], yu[keys], "o", color="k", ms=5, label="keyphasor")
        n = len(xu)
        if n > 4:
            i = n // 4
            a.annotate("", xy=(xu[i + 1], yu[i + 1]), xytext=(xu[i - 1], yu[i - 1]),
                       arrowprops={"arrowstyle": "-|>", "color": "tab:red", "lw": 1.5})
        if clearance_m:
            ang = np.linspace(0, 2 * np.pi, 200)
            r = clearance_m * UM
            a.plot(r * np.cos(ang), r * np.sin(ang), "k--", lw=0.8, label="clearance")
        a.set_aspect("equal", adjustable="datalim")
        a.set_xlabel(f"x{end} (um)")
        a.set_ylabel(f"y{end} (um)")
        a.set_title(f"end {end}, {sp:.1f} Hz: {whirl} whirl", fontsize=9)
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{title} ({signal} sensors; spin from x to y)")
    return fig
