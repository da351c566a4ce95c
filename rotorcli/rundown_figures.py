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
        ax.set_xlabel("speed, Hz")
        ax.set_ylabel("x, um")
        ax.set_zlabel("y, um")
        ax.set_title(f"end {end}")
    fig.suptitle(title)
    return fig


def axis_panels_figure(time_s: np.ndarray, internal_m: np.ndarray, external_m: np.ndarray | None,
                       current_a: np.ndarray, speed_hz: np.ndarray, axis: str,
                       cut_s: float | None = None, touchdown_s: float | None = None) -> Figure:
    """One axis's run (Figures 7.16, 7.23, 7.24, 7.31, 7.32): internal and external reading
    (N,) m, demanded current (N,) A and speed (N,) Hz against time (N,) s; the drive cut and
    the first touchdown marked."""
    rows = [("internal, um", internal_m * 1e6), ("external, um",
                                                 None if external_m is None else external_m * 1e6),
            ("current demand, A", current_a), ("speed, Hz", speed_hz)]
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
    np.atleast_1d(axs)[-1].set_xlabel("time, s")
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
    a1.set_ylabel("1x amplitude, um")
    a2.set_ylabel("1x phase, deg")
    a2.set_xlabel("speed, Hz")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    a1.legend(fontsize=8)
    fig.suptitle(title)
    return fig
