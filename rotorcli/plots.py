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


def save_png(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` as PNG through :func:`rotorcli.artifacts.atomic_path` and
    close it; returns ``path``."""
    from .artifacts import atomic_path

    p = Path(path)
    try:
        with atomic_path(p) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi, bbox_inches="tight")
    finally:
        plt.close(fig)
    return p


def campbell_figure(c, title: str = "Campbell diagram", fmax: float | None = None) -> Figure:
    """Damped natural frequencies against speed, marked by whirl; the 1x line dashed."""
    fig, ax = plt.subplots(figsize=(7, 5))
    for whirl, (color, marker) in WHIRL_STYLE.items():
        mask = c.whirl == whirl
        if mask.any():
            S = np.broadcast_to(c.speeds_hz[:, None], c.frequency_hz.shape)
            ax.plot(S[mask], c.frequency_hz[mask], marker, color=color, ms=3, ls="none",
                    label="no rotor motion" if whirl == "none" else whirl)
    top = fmax if fmax is not None else float(np.nanmax(c.frequency_hz)) * 1.05
    ax.plot(c.speeds_hz, c.speeds_hz, "k--", lw=1, label="1x")
    for s, _ in c.critical_speeds():
        ax.axvline(s, color="k", lw=0.5, alpha=0.4)
    ax.set_ylim(0, top)
    ax.set_xlabel("rotor speed (Hz)")
    ax.set_ylabel("natural frequency (Hz)")
    ax.set_title(title)
    ax.legend(loc="upper left")
    ax.grid(alpha=0.3)
    return fig


def unbalance_figure(speeds_hz: np.ndarray, curves: dict[str, np.ndarray],
                     title: str = "Unbalance response (RMS over rotor nodes)") -> Figure:
    """Figure 3.8: RMS rotor response against speed for each coupling state."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for (label, y), ls in zip(curves.items(), ("-", "--", ":", "-."), strict=False):
        ax.semilogy(speeds_hz, y, ls, label=label)
    ax.set_xlabel("rotor speed (Hz)")
    ax.set_ylabel("RMS amplitude (m)")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3, which="both")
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
                              balance_speed_hz: float) -> Figure:
    """Model-predicted 1x response over speed of the estimated unbalance and of the correction
    masses alone (2-norm over the external sensors); with the unbalance in the planes they
    cancel at every speed."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.semilogy(speeds_hz, before, label="estimated unbalance (as is)")
    ax.semilogy(speeds_hz, after, "--", label="correction masses alone")
    ax.axvline(balance_speed_hz, color="k", lw=0.6, alpha=0.5)
    ax.set_xlabel("rotor speed (Hz)")
    ax.set_ylabel("1x amplitude at the external sensors (m)")
    ax.set_title(f"Predicted effect of the correction (balanced at {balance_speed_hz:g} Hz)")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    return fig
