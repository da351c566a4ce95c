"""Test signals of the thesis (Sections 6.3, 6.5.1, 7.3.1), sampled at the control instants.

All return current demands in A, shape (n, a) for n time samples ``t`` (s) and ``a`` axes,
or speed profiles in Hz.
"""

from __future__ import annotations

import numpy as np

#: feedback taps (1-based, Fibonacci form) of maximal-length LFSRs by register length
LFSR_TAPS = {7: (7, 6), 9: (9, 5), 10: (10, 7), 11: (11, 9), 13: (13, 12, 11, 8),
             15: (15, 14), 17: (17, 14)}


def mls(order: int, n_bits: int, seed: int = 1) -> np.ndarray:
    """``n_bits`` of the maximal-length sequence of a ``order``-bit LFSR, as +/-1 (n_bits,).

    The period is 2^order - 1; ``seed`` picks the (non-zero) start state, i.e. a shift.
    """
    taps = LFSR_TAPS[order]
    state = (seed % (2**order - 1)) + 1
    out = np.empty(n_bits)
    for k in range(n_bits):
        bit = 0
        for tp in taps:
            bit ^= (state >> (tp - 1)) & 1
        out[k] = 1.0 if state & 1 else -1.0
        state = ((state << 1) | bit) & ((1 << order) - 1)
    return out


def prbs(t: np.ndarray, n_axes: int, amplitude: float, *, clock_hz: float = 400.0,
         order: int = 11, seed: int = 0) -> np.ndarray:
    """Pseudo-random binary sequence per axis, +/- ``amplitude`` A, held for 1/clock_hz s.

    Its power spectrum is (sin(pi f/fc)/(pi f/fc))^2: flat at low frequency, falling to the
    first null at fc = ``clock_hz``, i.e. 0-400 Hz content weighted towards low frequencies
    (Section 6.3, Figure 6.6). Each axis gets a different shift of the sequence (offsets a
    quarter period apart, plus the seed), so the axes are uncorrelated.
    """
    period = 2**order - 1
    n_bits = int(np.floor(t[-1] * clock_hz)) + 2
    out = np.empty((len(t), n_axes))
    k = np.floor(t * clock_hz + 1e-9).astype(int)
    rng = np.random.default_rng(seed)
    base = int(rng.integers(0, period))
    seq = mls(order, n_bits + period, seed=base)
    for j in range(n_axes):
        shift = (j * period) // max(n_axes, 1)
        out[:, j] = amplitude * seq[shift + k]
    return out


def impulse(t: np.ndarray, n_axes: int, amplitude: float, *, start_s: float = 0.1,
            width_s: float = 0.005, axes: list[int] | None = None) -> np.ndarray:
    """A current burst of ``amplitude`` A for ``width_s`` s from ``start_s`` on ``axes``."""
    out = np.zeros((len(t), n_axes))
    on = (t >= start_s - 1e-12) & (t < start_s + width_s - 1e-12)
    for j in axes if axes is not None else range(n_axes):
        out[on, j] = amplitude
    return out


def sweep_frequencies(f_lo: float = 1.0, f_hi: float = 150.0, coarse_to: float = 30.0,
                      coarse_step: float = 5.0, fine_step: float = 1.0) -> np.ndarray:
    """Forcing frequencies of Section 7.3.1: 1, 5, 10, ..., 30 Hz, then 31, 32, ..., 150 Hz."""
    coarse = np.arange(coarse_step, coarse_to + 1e-9, coarse_step)
    fine = np.arange(coarse_to + fine_step, f_hi + 1e-9, fine_step)
    f = np.concatenate([[f_lo], coarse[coarse > f_lo], fine])
    return f[(f >= f_lo) & (f <= f_hi)]


def rotating_sweep(t: np.ndarray, axes: list[str], freqs_hz: np.ndarray, dwell_s: float,
                   amplitude: float, ends: list[str]) -> tuple[np.ndarray, np.ndarray,
                                                               np.ndarray]:
    """Rotating-force sweep (Section 7.3.1), one end at a time.

    At each frequency f for ``dwell_s`` s the active end's x and y coils get A cos(phi) and
    A sin(phi) (phi = integral of 2 pi f, continuous across steps): a force rotating from x to
    y. ``ends`` e.g. ['1', '2'] run in turn. Returns current (n, a) A, forcing_hz (n,), and
    the active end index per sample (n,) (-1 after the schedule).
    """
    n_f = len(freqs_hz)
    seg = np.floor(t / dwell_s + 1e-9).astype(int)
    total = n_f * len(ends)
    valid = seg < total
    seg_c = np.minimum(seg, total - 1)
    f = np.where(valid, freqs_hz[seg_c % n_f], 0.0)
    end_idx = np.where(valid, seg_c // n_f, -1)
    dt = np.diff(t, prepend=t[0])
    phase = 2 * np.pi * np.cumsum(f * dt)
    out = np.zeros((len(t), len(axes)))
    for e_i, e in enumerate(ends):
        on = end_idx == e_i
        jx, jy = axes.index("x" + e), axes.index("y" + e)
        out[on, jx] = amplitude * np.cos(phase[on])
        out[on, jy] = amplitude * np.sin(phase[on])
    return out, f, end_idx


def linear_speed(t: np.ndarray, start_hz: float, end_hz: float, duration_s: float
                 ) -> np.ndarray:
    """Speed falling (or rising) linearly from ``start_hz`` to ``end_hz`` over ``duration_s``."""
    frac = np.clip(t / duration_s, 0.0, 1.0)
    return start_hz + (end_hz - start_hz) * frac
