"""Figures of a robustness run: histograms of the figures of merit, the zone shares and the
worst sample's sensitivity. Each function takes data and returns a matplotlib Figure."""

from __future__ import annotations

import numpy as np

from .evaluate import ZONES

HIST_FIGURES = (("sensitivity_peak", "max |S| (1)", 1.0),
                ("gain_margin_db", "gain margin (dB)", 1.0),
                ("phase_margin_deg", "phase margin (deg)", 1.0),
                ("unbalance_peak_m", "unbalance response peak (um)", 1e6),
                ("peak_current_a", "peak current demand (A)", 1.0),
                ("max_real_continuous", "max Re(lambda) closed loop (1/s)", 1.0))


def histograms_figure(metrics: dict[str, np.ndarray], title: str):
    """One histogram per entry of :data:`HIST_FIGURES` (finite values)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(2, 3, figsize=(11, 6))
    for ax, (key, label, scale) in zip(axs.ravel(), HIST_FIGURES, strict=True):
        x = np.asarray(metrics.get(key, []), float) * scale
        x = x[np.isfinite(x)]
        if x.size:
            ax.hist(x, bins=min(30, max(5, int(np.sqrt(x.size)) + 1)), color="C0")
        if key == "sensitivity_peak":
            for lim, z in ((3, "A|B"), (4, "B|C"), (5, "C|D")):
                ax.axvline(lim, color="k", lw=0.8, ls="--")
                ax.text(lim, ax.get_ylim()[1] * 0.95, z, ha="center", fontsize=7)
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def zones_figure(counts: np.ndarray, title: str):
    """Bar chart of the share of samples per ISO 14839-3 zone (and unstable)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    counts = np.asarray(counts, float)
    share = counts / max(counts.sum(), 1)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.bar(ZONES, 100 * share, color=["C2", "C0", "C1", "C3", "k"])
    for i, s in enumerate(share):
        ax.text(i, 100 * s, f"{100 * s:.1f} %", ha="center", va="bottom", fontsize=8)
    ax.set_ylabel("share of samples (%)")
    ax.set_xlabel("ISO 14839-3 zone of the sensitivity peak")
    ax.set_title(title)
    fig.tight_layout()
    return fig


def worst_sensitivity_figure(f_hz: np.ndarray, S: np.ndarray, axes: list[str], title: str):
    """|S_ii| (f, a) of the worst sample with the zone limits."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for j, name in enumerate(axes):
        ax.semilogx(f_hz, 20 * np.log10(S[:, j]), label=name)
    for lim, z in ((3, "A"), (4, "B"), (5, "C")):
        ax.axhline(20 * np.log10(lim), color="k", lw=0.7, ls="--")
        ax.text(f_hz[0], 20 * np.log10(lim), f" zone {z} limit", va="bottom", fontsize=7)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|S| (dB)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig
