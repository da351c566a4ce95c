"""Analysis of test records: sine fits of sweep records, spectra of impulse records.

Section 7.3.1 fits A sin(w t + phi) at the known forcing frequency to each signal of each
sweep step; here that fit is linear least squares on [sin, cos, 1]. Impulse records are
Fourier-analysed after the burst (Figures 7.9, 7.10; Table 6.3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..records import Record


def sine_fit(t: np.ndarray, y: np.ndarray, f_hz: float) -> tuple[np.ndarray, np.ndarray,
                                                                  np.ndarray]:
    """Least-squares y ~ A sin(2 pi f t + phi) + c at a known frequency.

    t (N,) s; y (N,) or (N, k). Returns (A, phi rad, c), each () or (k,). The complex phasor
    of the signal (y = Re(P e^{j w t})) is A e^{j (phi - pi/2)}.
    """
    w = 2 * np.pi * f_hz
    X = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    a, b, c = coef[0], coef[1], coef[2]
    return np.hypot(a, b), np.arctan2(b, a), c


def phasor(t: np.ndarray, y: np.ndarray, f_hz: float) -> np.ndarray:
    """Complex amplitude P with y ~ Re(P e^{j 2 pi f t}) (+ offset); (k,) for y (N, k)."""
    A, phi, _ = sine_fit(t, y, f_hz)
    return A * np.exp(1j * (phi - np.pi / 2))


@dataclass
class SweepGains:
    """Per sweep step s: forcing_hz (s,), end (s,) active end name, and the complex gains
    (s, a) m/A of each axis's displacement phasor over the phasor of the active end's x current
    (the y current lags it by 90 degrees), internal and external (None if not recorded)."""

    forcing_hz: np.ndarray
    end: list[str]
    current_amplitude_a: np.ndarray  # (s,)
    internal: np.ndarray
    external: np.ndarray | None
    axes: list[str]

    def magnitude(self, which: str = "internal") -> np.ndarray:
        g = getattr(self, which)
        return np.abs(g)


def sweep_gains(rec: Record, skip_fraction: float = 0.5) -> SweepGains:
    """Sine-fit each step of a sweep record (contiguous samples of one forcing frequency).

    The first ``skip_fraction`` of each step is left out (the transient after the step).
    """
    if rec.forcing_hz is None:
        raise ValueError("not a sweep record: no /forcing_hz")
    f = rec.forcing_hz
    edges = np.concatenate([[0], np.nonzero(np.diff(f) != 0)[0] + 1, [len(f)]])
    freqs, ends, amps, gi, ge = [], [], [], [], []
    for s0, s1 in zip(edges[:-1], edges[1:], strict=True):
        if f[s0] <= 0:
            continue
        k0 = s0 + int(skip_fraction * (s1 - s0))
        t = rec.time[k0:s1]
        if len(t) < 8:
            continue
        cur = phasor(t, rec.current[k0:s1], f[s0])
        jx = int(np.argmax(np.abs(cur)))
        end = rec.axes[jx][1:]
        ix = rec.axes.index("x" + end) if ("x" + end) in rec.axes else jx
        ref = cur[ix]
        freqs.append(f[s0])
        ends.append(end)
        amps.append(abs(ref))
        gi.append(phasor(t, rec.internal[k0:s1], f[s0]) / ref)
        if rec.external is not None:
            ge.append(phasor(t, rec.external[k0:s1], f[s0]) / ref)
    return SweepGains(np.array(freqs), ends, np.array(amps), np.array(gi),
                      np.array(ge) if ge else None, list(rec.axes))


@dataclass
class Spectrum:
    """Amplitude spectrum: freq_hz (F,), magnitude (F, k) (units of the signal x s)."""

    freq_hz: np.ndarray
    magnitude: np.ndarray

    def peak(self, lo_hz: float, hi_hz: float, column: int = 0) -> tuple[float, float]:
        """(frequency Hz, magnitude) of the largest peak in [lo, hi], parabolic-interpolated."""
        s = np.nonzero((self.freq_hz >= lo_hz) & (self.freq_hz <= hi_hz))[0]
        m = self.magnitude[s, column]
        i = int(np.argmax(m))
        k = s[i]
        if 0 < i < len(s) - 1:
            y0, y1, y2 = np.log(self.magnitude[k - 1:k + 2, column] + 1e-300)
            den = y0 - 2 * y1 + y2
            dk = 0.5 * (y0 - y2) / den if den != 0 else 0.0
            df = self.freq_hz[1] - self.freq_hz[0]
            return float(self.freq_hz[k] + dk * df), float(m[i])
        return float(self.freq_hz[k]), float(m[i])

    def is_local_peak(self, f_hz: float, column: int = 0) -> bool:
        k = int(np.argmin(np.abs(self.freq_hz - f_hz)))
        m = self.magnitude[:, column]
        return 0 < k < len(m) - 1 and m[k] >= m[k - 1] and m[k] >= m[k + 1]


def impulse_spectrum(rec: Record, signal: str = "internal", *, start_s: float | None = None,
                     pad: int = 8, window: str = "none") -> Spectrum:
    """|FFT| of ``signal`` ('internal' or 'external') after the burst, mean removed.

    ``start_s``: where the analysis starts (default: the end of the burst from the record's
    ``impulse_start_s`` + ``impulse_width_s`` attributes, else the last sample with a non-zero
    demand in the first half of the record). ``pad``: zero
    padding factor for a finer frequency grid. ``window``: 'none' (rectangular: the response
    decays within the record, and a taper would hide its start, where the faster-decaying
    shaft modes are) or 'hann'.
    """
    y = getattr(rec, signal)
    if y is None:
        raise ValueError(f"the record has no /{signal} data")
    if start_s is None and "impulse_start_s" in rec.attrs and "impulse_width_s" in rec.attrs:
        # the burst's own timing: in closed loop /current also carries the controller's demand
        start_s = float(rec.attrs["impulse_start_s"]) + float(rec.attrs["impulse_width_s"])
    if start_s is None:
        half = rec.n // 2
        on = np.nonzero(np.any(rec.current[:half] != 0, axis=1))[0]
        k0 = int(on[-1]) + 1 if len(on) else 0
    else:
        k0 = int(np.searchsorted(rec.time, rec.time[0] + start_s))
    seg = y[k0:] - y[k0:].mean(axis=0)
    n = len(seg)
    w = np.hanning(n) if window == "hann" else np.ones(n)
    nfft = pad * n
    Y = np.abs(np.fft.rfft(seg * w[:, None], nfft, axis=0)) * 2 / w.sum()
    return Spectrum(np.fft.rfftfreq(nfft, 1.0 / rec.sample_rate_hz), Y)
