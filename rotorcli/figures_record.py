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
        mag = 1e6 * sp.magnitude  # m s = m/Hz -> um/Hz
        for j, ax in enumerate(rec.axes):
            a.semilogy(sp.freq_hz, mag[:, j], lw=0.9, label=ax)
        a.set_xlim(0, 250)
        band = mag[(sp.freq_hz > 1) & (sp.freq_hz < 250)]
        a.set_ylim(band.max() * 1e-4, band.max() * 3)
        a.set_xlabel("frequency (Hz)")
        a.set_ylabel("amplitude spectrum (um/Hz)")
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


def _ends(axes: list[str]) -> list[str]:
    return [e for e in dict.fromkeys(a[1:] for a in axes)
            if f"x{e}" in axes and f"y{e}" in axes]


def rundown_analysis(rec: Record, clearance_m: dict[str, float] | None = None
                     ) -> dict[str, Figure]:
    """The run-down analysis of a record with a speed channel (a measured or virtual
    run-down): cascade of spectra with 1x/2x lines, 1x Bode and polar plots per probe
    (order tracked; the half-power AF of each probe's 1x peak, API 684) and orbits at the
    1x peak, the top and the lowest speed with keyphasor, whirl and clearance circle.
    External (absolute) sensors where the record has them, else internal; the orbits use
    the internal (relative: the clearance is between rotor and shaft) ones;
    ``clearance_m``: end ('1', '2') -> touchdown clearance, m, drawn as a circle."""
    from .api684 import half_power
    from .order_tracking import cascade, orbit_at, rotor_angle, track_orders, whirl_of_orbit
    from .rundown_figures import bode_figure, cascade_figure, orbits_figure, polar_figure

    if rec.speed is None:
        raise ValueError("a run-down analysis needs the record's /speed")
    signal, y = ("external", rec.external) if rec.external is not None else (
        "internal", rec.internal)
    theta = rotor_angle(rec.time, rec.speed)
    tr = track_orders(rec.time, rec.speed, y, theta=theta)
    crit = []
    order = np.argsort(tr.speed_hz)
    amp = tr.amplitude(1.0)[order]
    for j in range(y.shape[1]):
        i = int(np.argmax(amp[:, j])) if len(amp) else 0
        crit.append(half_power(tr.speed_hz[order], amp[:, j], i) if len(amp) > 2 else None)
    figs = {"cascade": cascade_figure(cascade(rec.time, rec.speed, y), rec.axes, signal),
            "bode": bode_figure(tr, rec.axes, signal, crit),
            "polar": polar_figure(tr, rec.axes, signal)}
    peak = float(tr.speed_hz[order][int(np.argmax(amp.max(axis=1)))]) if len(amp) else float(
        rec.speed.mean())
    orbits = []
    for sp in sorted(dict.fromkeys((peak, float(rec.speed.max()), float(rec.speed.min()))),
                     reverse=True):
        for e in _ends(rec.axes):
            ix, iy = rec.axes.index(f"x{e}"), rec.axes.index(f"y{e}")
            x, yy, keys, mean = orbit_at(rec.time, rec.speed, rec.internal[:, ix],
                                         rec.internal[:, iy], sp, theta=theta)
            orbits.append((e, mean, x, yy, keys, whirl_of_orbit(x, yy),
                           (clearance_m or {}).get(e)))
    if orbits:
        figs["orbits"] = orbits_figure(orbits, "internal")
    return figs


def rundown_artifact_figures(path: str | Path, outdir: str | Path,
                             clearance_m: dict[str, float] | None = None) -> list[Path]:
    """The run-down analysis (:func:`rundown_analysis`) of the coast-down of a `rotor
    rundown` artifact: ``<stem>_cascade.png``, ``_bode``, ``_polar``, ``_orbits``."""
    from .artifacts import Artifact

    with Artifact(path, "rotor-rundown") as art:
        t = art.array("series/time", (None,), kind="real", allow_empty=False)
        n = len(t)
        speed = art.array("series/speed_hz", (n,), kind="real")
        axes = [str(a) for a in art.array("axes", (None,), kind="text")]
        ext_axes = [str(a) for a in art.array("external_axes", (None,), kind="text")]
        internal = art.array("series/internal", (n, len(axes)), kind="real").astype(float)
        external = art.array("series/external", (n, len(ext_axes)), kind="real").astype(float)
        current = art.array("series/current", (n, len(axes)), kind="real").astype(float)
        cut = float(art.attr("cut_time_s", float, default=float(t[0])))
        controller = str(art.attr("controller", str, default=""))
    keep = t >= cut if np.count_nonzero(t >= cut) > 16 else np.ones(n, dtype=bool)
    ext = external[:, [ext_axes.index(a) for a in axes]] if sorted(ext_axes) == sorted(
        axes) else None
    rec = Record(kind="rundown", sample_rate_hz=1.0 / float(np.median(np.diff(t))),
                 bias_current_a=0.0, axes=axes, time=t[keep], current=current[keep],
                 internal=internal[keep], external=None if ext is None else ext[keep],
                 speed=speed[keep], description=f"coast-down, controller {controller}",
                 path=str(path))
    stem = Path(path).stem
    return [save_png(fig, Path(outdir) / f"{stem}_{name}.png")
            for name, fig in rundown_analysis(rec, clearance_m).items()]


def record_figures(path: str | Path, outdir: str | Path,
                   clearance_m: dict[str, float] | None = None) -> list[Path]:
    """Write the figure of a record (by its kind) as ``<stem>.png`` in ``outdir``; a
    run-down record (or any with a speed that changes by more than 20 %) gets its run-down
    analysis as ``<stem>_cascade.png``, ``_bode``, ``_polar``, ``_orbits``."""
    rec = read_record(path)
    stem = Path(path).stem
    out: list[Path] = []
    fn = FIGURES.get(rec.kind)
    if fn is not None:
        out.append(save_png(fn(rec), Path(outdir) / f"{stem}.png"))
    if rec.speed is not None and (rec.kind == "rundown" or (
            rec.speed.max() > 1.2 * max(rec.speed.min(), 1e-9))):
        for name, fig in rundown_analysis(rec, clearance_m).items():
            out.append(save_png(fig, Path(outdir) / f"{stem}_{name}.png"))
    return out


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
            x, y = sp.freq_hz, 1e6 * sp.magnitude  # um/Hz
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
    axs[0][0].set_ylabel("amplitude spectrum (um/Hz)" if kind == "impulse" else "gain (um/A)")
    if kind == "impulse":
        for a in axs[0]:
            lines = [ln.get_ydata() for ln in a.get_lines()]
            top = max(float(np.max(v)) for v in lines)
            a.set_ylim(top * 1e-4, top * 3)
    return fig
