"""Figures of `rotor reduce` (matplotlib, Agg): each function takes data, returns a Figure.

Save with :func:`rotorcli.plots.save_png`.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402


def singular_value_comparison_figure(freqs_hz: np.ndarray, sv_full: np.ndarray,
                                     sv_red: np.ndarray, speeds_hz: np.ndarray,
                                     cutoff_hz: float, band_hz: float = 200.0,
                                     title: str = "Full vs reduced order") -> Figure:
    """Figure 6.3: largest singular value (f,) per speed (s, f), full solid, reduced dashed."""
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, sp in enumerate(np.atleast_1d(speeds_hz)):
        c = colors[k % len(colors)]
        ax.loglog(freqs_hz, sv_full[k], "-", color=c, lw=1.4, label=f"full, {sp:g} Hz speed")
        ax.loglog(freqs_hz, sv_red[k], "--", color=c, lw=1.0, label=f"reduced, {sp:g} Hz speed")
    ax.axvline(cutoff_hz, color="k", lw=0.8, ls=":", label=f"cut-off {cutoff_hz:g} Hz")
    ax.axvline(band_hz, color="0.5", lw=0.8, ls="-.", label=f"band {band_hz:g} Hz")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("max singular value (m/A)")
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3, which="both")
    return fig


def step_comparison_figure(t: np.ndarray, y_full: np.ndarray, y_red: np.ndarray,
                           labels: list[str], axis: str, force_n: float = 1.0,
                           zoom: tuple[float, float] | None = None) -> Figure:
    """Figures 6.4 and 6.5: step-force responses (t, 3) full vs reduced, and a zoom of the
    relative displacement (last column) with the difference."""
    fig, axs = plt.subplots(2, 2, figsize=(10, 6.5))
    scale = 1e6  # m -> um
    for k, ax in enumerate(axs.flat[:3]):
        ax.plot(t, y_full[:, k] * scale, "-", lw=1.3, label="full order")
        ax.plot(t, y_red[:, k] * scale, "--", lw=1.0, label="reduced order")
        ax.set_title(f"{labels[k]} ({axis})", fontsize=10)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("displacement (um)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    ax = axs.flat[3]
    if zoom is None:
        zoom = (0.0, float(t[-1]) * 0.1)
    m = (t >= zoom[0]) & (t <= zoom[1])
    ax.plot(t[m], y_full[m, 2] * scale, "-", lw=1.3, label="full order")
    ax.plot(t[m], y_red[m, 2] * scale, "--", lw=1.0, label="reduced order")
    ax2 = ax.twinx()
    ax2.plot(t[m], (y_red[m, 2] - y_full[m, 2]) * scale, ":", color="tab:red", lw=0.9,
             label="reduced - full")
    ax2.set_ylabel("difference (um)", color="tab:red")
    ax.set_title(f"relative ({axis}), zoom", fontsize=10)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("displacement (um)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    ax2.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"Step force of {force_n:g} N in bearing axis {axis}")
    fig.tight_layout()
    return fig
