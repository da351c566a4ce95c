"""Figures of a test record: PRBS (Figure 6.6), impulse spectra (Figures 7.9, 7.10), sweep
current-to-displacement gains (Figures 7.12, 7.13), balance orbits (Figure 6.14)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from scipy.signal import welch  # noqa: E402

from .plots import save_png  # noqa: E402
from .records import Record, read_record  # noqa: E402
from .sim.analysis import impulse_spectrum, sweep_gains  # noqa: E402


def prbs_figure(rec: Record) -> Figure:
    """Figure 6.6: power spectral density of the PRBS current demand, and a stretch of it."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    f, p = welch(rec.current, fs=rec.sample_rate_hz, nperseg=min(4096, rec.n), axis=0)
    for j, ax in enumerate(rec.axes):
        if np.any(rec.current[:, j]):
            a1.semilogy(f, p[:, j], label=ax)
    a1.set_xlim(0, 600)
    a1.set_xlabel("frequency (Hz)")
    a1.set_ylabel("PSD (A^2/Hz)")
    a1.set_title("PRBS current demand: power spectral density")
    a1.legend()
    k = min(rec.n, int(0.2 * rec.sample_rate_hz))
    a2.plot(rec.time[:k], rec.current[:k, 0], label=f"current {rec.axes[0]} (A)")
    a2b = a2.twinx()
    a2b.plot(rec.time[:k], 1e6 * rec.internal[:k, 0], "tab:orange", lw=0.8,
             label=f"internal {rec.axes[0]} (um)")
    a2.set_xlabel("time (s)")
    a2.set_title("first 0.2 s")
    a2.legend(loc="upper left")
    a2b.legend(loc="upper right")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    return fig


def impulse_figure(rec: Record) -> Figure:
    """Figures 7.9 / 7.10: amplitude spectra of internal and external sensors after the burst."""
    sets = [("internal", "internal sensors (relative)")]
    if rec.external is not None:
        sets.append(("external", "external sensors (absolute rotor)"))
    fig, axs = plt.subplots(1, len(sets), figsize=(5.5 * len(sets), 4), squeeze=False)
    for a, (sig, title) in zip(axs[0], sets, strict=True):
        sp = impulse_spectrum(rec, sig)
        for j, ax in enumerate(rec.axes):
            a.semilogy(sp.freq_hz, sp.magnitude[:, j], lw=0.9, label=ax)
        a.set_xlim(0, 250)
        band = sp.magnitude[(sp.freq_hz > 1) & (sp.freq_hz < 250)]
        a.set_ylim(band.max() * 1e-4, band.max() * 3)
        a.set_xlabel("frequency (Hz)")
        a.set_ylabel("amplitude (m s)")
        a.set_title(f"impulse response: {title}")
        a.legend()
        a.grid(alpha=0.3, which="both")
    return fig


def sweep_figure(rec: Record) -> Figure:
    """Figures 7.12 / 7.13: current-to-displacement gain per axis from the sine fits."""
    g = sweep_gains(rec)
    sets = [("internal", "internal sensors")]
    if g.external is not None:
        sets.append(("external", "external sensors"))
    fig, axs = plt.subplots(1, len(sets), figsize=(5.5 * len(sets), 4), squeeze=False)
    for a, (which, title) in zip(axs[0], sets, strict=True):
        mag = g.magnitude(which)
        for end in sorted(set(g.end)):
            sel = np.array([e == end for e in g.end])
            for j, ax in enumerate(g.axes):
                if ax[1:] == end:
                    a.semilogy(g.forcing_hz[sel], 1e6 * mag[sel, j], "-o", ms=2, label=ax)
        a.set_xlabel("forcing frequency (Hz)")
        a.set_ylabel("gain (um/A)")
        a.set_title(f"rotating-force sweep: {title}")
        a.legend()
        a.grid(alpha=0.3, which="both")
    return fig


def orbit_figure(rec: Record) -> Figure:
    """Figure 6.14: the rotor orbits (external sensors, or internal) of a balance run."""
    y = rec.external if rec.external is not None else rec.internal
    fig, axs = plt.subplots(1, 2, figsize=(9, 4.5))
    for a, end in zip(axs, ("1", "2"), strict=True):
        if f"x{end}" in rec.axes and f"y{end}" in rec.axes:
            ix, iy = rec.axes.index(f"x{end}"), rec.axes.index(f"y{end}")
            a.plot(1e6 * y[:, ix], 1e6 * y[:, iy], lw=0.5)
        a.set_aspect("equal")
        a.set_xlabel(f"x{end} (um)")
        a.set_ylabel(f"y{end} (um)")
        t = rec.trial or {}
        a.set_title(f"end {end}: trial {1e3 * float(t.get('trial_mass_kg', 0)):.1f} g at "
                    f"{float(t.get('trial_angle_deg', 0)):.0f} deg")
        a.grid(alpha=0.3)
    return fig


FIGURES = {"prbs": prbs_figure, "impulse": impulse_figure, "sweep": sweep_figure,
           "balance": orbit_figure}


def record_figures(path: str | Path, outdir: str | Path) -> list[Path]:
    """Write the figure of a record (by its kind) as ``<stem>.png`` in ``outdir``."""
    rec = read_record(path)
    fn = FIGURES.get(rec.kind)
    if fn is None:
        return []
    return [save_png(fn(rec), Path(outdir) / f"{Path(path).stem}.png")]


def compare_figure(records: dict[str, Record], signal: str = "external") -> Figure:
    """Figures 7.18 / 7.25 (impulse) and 7.19 / 7.26 (sweep): the same test uncontrolled and
    with each controller, axis by axis: impulse amplitude spectra or sweep gains."""
    kinds = {r.kind for r in records.values()}
    if len(kinds) != 1 or next(iter(kinds)) not in ("impulse", "sweep"):
        raise ValueError(f"compare needs records of one kind, impulse or sweep; got {kinds}")
    kind = next(iter(kinds))
    first = next(iter(records.values()))
    fig, axs = plt.subplots(1, len(first.axes), figsize=(4.2 * len(first.axes), 3.8),
                            squeeze=False)
    for label, rec in records.items():
        if kind == "impulse":
            sp = impulse_spectrum(rec, signal)
            x, y = sp.freq_hz, sp.magnitude
        else:
            g = sweep_gains(rec)
            x, y = g.forcing_hz, 1e6 * g.magnitude(signal)
        for j, a in enumerate(axs[0]):
            if kind == "sweep":
                sel = np.array([e == first.axes[j][1:] for e in sweep_gains(rec).end])
                a.semilogy(x[sel], y[sel, j], "-o", ms=2, label=label)
            else:
                a.semilogy(x, y[:, j], lw=0.9, label=label)
    for j, a in enumerate(axs[0]):
        a.set_title(f"{kind}: {signal} {first.axes[j]}")
        a.set_xlabel("frequency (Hz)")
        a.set_xlim(0, 200 if kind == "impulse" else None)
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=8)
    axs[0][0].set_ylabel("amplitude (m s)" if kind == "impulse" else "gain (um/A)")
    if kind == "impulse":
        for a in axs[0]:
            lines = [ln.get_ydata() for ln in a.get_lines()]
            top = max(float(np.max(v)) for v in lines)
            a.set_ylim(top * 1e-4, top * 3)
    return fig
