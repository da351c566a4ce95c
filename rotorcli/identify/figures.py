"""Figures of `rotor identify` (Figures 6.7-6.9): measured, nominal and identified responses.

Data in, Figure out; nothing computes here.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .. import plots  # noqa: F401  (selects the Agg backend)


def fit_figure(t: np.ndarray, u: np.ndarray, y: np.ndarray, y_nom: np.ndarray,
               y_id: np.ndarray, labels: list[str], fit_before: dict[str, float],
               fit_after: dict[str, float], window_s: float = 0.25) -> Figure:
    """One panel per channel over the first ``window_s`` s: measured, nominal-model and
    identified-model response (m -> um), the excitation (A) scaled in the background.

    t (N,) s; u (N, a) A; y, y_nom, y_id (N, ny) m; labels (ny,).
    """
    import matplotlib.pyplot as plt

    k = t - t[0] <= window_s
    ny = y.shape[1]
    cols = 2
    rows = int(np.ceil(ny / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(11, 2.2 * rows), sharex=True, squeeze=False)
    for j in range(ny):
        ax = axes[j // cols][j % cols]
        scale = np.max(np.abs(y[k, j])) or 1.0
        ua = u[k, j % u.shape[1]]
        ax.fill_between(t[k], 0, ua / (np.max(np.abs(ua)) or 1.0) * scale * 1e6 * 0.3,
                        color="0.9", step="post", label="excitation (scaled)")
        ax.plot(t[k], y[k, j] * 1e6, "k", lw=1.0, label="measured")
        ax.plot(t[k], y_nom[k, j] * 1e6, "tab:blue", lw=0.8, label="nominal")
        ax.plot(t[k], y_id[k, j] * 1e6, "tab:red", lw=0.8, ls="--", label="identified")
        ax.set_title(f"{labels[j]}: NRMSE {fit_before[labels[j]]:.3f} -> "
                     f"{fit_after[labels[j]]:.3f}", fontsize=9)
        ax.set_ylabel("um")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    axes[0][0].legend(fontsize=7, loc="upper right")
    fig.suptitle("PRBS response: measured, nominal and identified model (Figures 6.7-6.9)")
    # fixed margins (room for the panel titles and the left column's tick labels) rather
    # than tight_layout, whose layout pass is a third drawing of every text (the saved
    # figure is cropped to its content anyway)
    top = 1.0 - 0.6 / (2.2 * rows)  # the suptitle: about 0.6 in
    fig.subplots_adjust(left=0.07, right=0.985, bottom=0.45 / (2.2 * rows) + 0.02,
                        top=top, hspace=0.36, wspace=0.14)
    return fig
