"""Figures of a diagnosis: residual amplitude spectra before and after, per record."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..plots import plt, save_png
from .residual import spectrum
from .stage import Diagnosis


def spectra_figure(d: Diagnosis):
    """One row per record: RMS over the internal (left) and external (right) channels of the
    residual amplitude spectral density, m/sqrt(Hz), before and after the added effects."""
    n = len(d.ctx.records)
    fig, axs = plt.subplots(n, 2, figsize=(10, 2.8 * n), squeeze=False, sharex=True)
    for i in range(n):
        rec = d.ctx.records[i]
        chans = d.ctx.channels(i)
        f, Pb = spectrum(d.before.residuals[i], rec.sample_rate_hz)
        _, Pa = spectrum(d.after.residuals[i], rec.sample_rate_hz)
        for j, group in enumerate(("internal", "external")):
            cols = [k for k, c in enumerate(chans) if c.startswith(group)]
            ax = axs[i, j]
            if not cols:
                ax.set_visible(False)
                continue
            ax.semilogy(f, np.sqrt(Pb[:, cols].mean(1)), color="tab:red", label="before")
            ax.semilogy(f, np.sqrt(Pa[:, cols].mean(1)), color="tab:blue", label="after")
            ax.set_title(f"{Path(rec.path).name}: {group} residual", fontsize=9)
            ax.set_ylabel("m/sqrt(Hz)")
            ax.grid(True, which="both", alpha=0.3)
    axs[0, 0].legend(fontsize=8)
    for ax in axs[-1]:
        ax.set_xlabel("frequency (Hz)")
    names = ", ".join(c["name"] for c in d.chosen) or "nothing added"
    fig.suptitle(f"residual spectra: {names}", fontsize=10)
    return fig


def write_figures(d: Diagnosis, artifact: str | Path) -> list[Path]:
    """PNG(s) beside the artifact: <stem>_residual_spectra.png."""
    p = Path(artifact)
    return [save_png(spectra_figure(d), p.with_name(f"{p.stem}_residual_spectra.png"))]
