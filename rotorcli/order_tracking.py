"""Run-down signal analysis a vibration analyst uses: order tracking (1x, 2x vectors against
speed), cascade spectra against speed, and orbits with keyphasor and whirl direction.

Pure functions on arrays, SI (s, Hz, rad, m). The phase reference is the rotor angle
integrated from the record's speed (0 at its first sample): the "keyphasor" is where that
angle passes a whole turn. A record from a rig with a once-per-turn pulse gives the same
phases up to one constant offset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def rotor_angle(time: np.ndarray, speed_hz: np.ndarray) -> np.ndarray:
    """Rotor angle (N,) rad from speeds (N,) Hz at times (N,) s: trapezoidal integral, 0 at
    the first sample."""
    om = 2 * np.pi * np.asarray(speed_hz, dtype=float)
    dt = np.diff(np.asarray(time, dtype=float))
    return np.concatenate([[0.0], np.cumsum(0.5 * (om[:-1] + om[1:]) * dt)])


@dataclass
class OrderTrack:
    """Order vectors against speed: for block b, order n and channel k the phasor P with
    y ~ Re(P exp(j n theta)) over the block, i.e. amplitude |P| (units of y) and phase
    angle(P) (rad, the response leads the keyphasor by it). speed_hz (B,) and time_s (B,)
    are the block means; phasors (B, n_orders, k)."""

    orders: tuple[float, ...]
    speed_hz: np.ndarray
    time_s: np.ndarray
    phasors: np.ndarray

    def amplitude(self, order: float = 1.0) -> np.ndarray:
        """(B, k) amplitudes of ``order``."""
        return np.abs(self.phasors[:, self.orders.index(order)])

    def phase_deg(self, order: float = 1.0) -> np.ndarray:
        """(B, k) phases of ``order``, deg, unwrapped along the blocks."""
        return np.degrees(np.unwrap(np.angle(self.phasors[:, self.orders.index(order)]),
                                    axis=0))


def track_orders(time: np.ndarray, speed_hz: np.ndarray, y: np.ndarray,
                 orders: tuple[float, ...] = (1.0, 2.0), revs: int = 4,
                 theta: np.ndarray | None = None) -> OrderTrack:
    """Order tracking in the angle domain: the record is cut into blocks of ``revs`` whole
    revolutions and, in each, the cosine and sine of n theta for every order n (and a
    constant) are fitted to y (N, k) by least squares. A signal that is exactly a sum of
    orders with amplitudes constant over a block is recovered exactly, whatever the speed
    does inside the block. Blocks with fewer than 8 samples per revolution of the highest
    order are left out (aliased)."""
    t = np.asarray(time, dtype=float)
    s = np.asarray(speed_hz, dtype=float)
    y = np.asarray(y, dtype=float).reshape(len(t), -1)
    th = rotor_angle(t, s) if theta is None else np.asarray(theta, dtype=float)
    turn = np.floor(np.abs(th) / (2 * np.pi)).astype(int)
    edges = np.flatnonzero(np.diff(turn) != 0) + 1  # first sample of each new turn
    rows_s, rows_t, rows_p = [], [], []
    for b in range(0, len(edges) - revs, revs):
        i0, i1 = edges[b], edges[b + revs]
        if i1 - i0 < 8 * max(orders) * revs:
            continue
        tb = th[i0:i1]
        cols = [np.ones_like(tb)]
        for n in orders:
            cols += [np.cos(n * tb), np.sin(n * tb)]
        coef = np.linalg.lstsq(np.column_stack(cols), y[i0:i1], rcond=None)[0]
        rows_p.append([coef[1 + 2 * j] - 1j * coef[2 + 2 * j] for j in range(len(orders))])
        rows_s.append(float(np.mean(s[i0:i1])))
        rows_t.append(float(np.mean(t[i0:i1])))
    k = y.shape[1]
    P = np.array(rows_p, dtype=complex).reshape(len(rows_p), len(orders), k)
    return OrderTrack(tuple(orders), np.array(rows_s), np.array(rows_t), P)


@dataclass
class Cascade:
    """Amplitude spectra against speed: speed_hz (B,), freq_hz (F,), amplitude (B, F, k) in
    the units of the signal (peak amplitude of a sinusoid, Hann window corrected)."""

    speed_hz: np.ndarray
    freq_hz: np.ndarray
    amplitude: np.ndarray


def cascade(time: np.ndarray, speed_hz: np.ndarray, y: np.ndarray, n_spectra: int = 40,
            nfft: int | None = None) -> Cascade:
    """``n_spectra`` Hann-windowed amplitude spectra of y (N, k) over consecutive blocks,
    each with the block's mean speed. The block length is N / n_spectra samples (at
    most ``nfft`` when given); a sinusoid of amplitude A shows a peak of A."""
    t = np.asarray(time, dtype=float)
    y = np.asarray(y, dtype=float).reshape(len(t), -1)
    fs = 1.0 / float(np.median(np.diff(t)))
    m = max(16, len(t) // max(n_spectra, 1))
    if nfft is not None:
        m = min(m, nfft)
    w = np.hanning(m)
    starts = np.linspace(0, len(t) - m, max(min(n_spectra, len(t) // m), 1)).astype(int)
    freq = np.fft.rfftfreq(m, 1 / fs)
    amps = np.empty((len(starts), len(freq), y.shape[1]))
    speeds = np.empty(len(starts))
    for b, i0 in enumerate(starts):
        seg = y[i0:i0 + m] - y[i0:i0 + m].mean(axis=0)
        amps[b] = 2 * np.abs(np.fft.rfft(seg * w[:, None], axis=0)) / w.sum()
        speeds[b] = float(np.mean(speed_hz[i0:i0 + m]))
    return Cascade(speeds, freq, amps)


def whirl_of_orbit(x: np.ndarray, y: np.ndarray) -> str:
    """'forward' when the orbit (x, y) turns from x towards y (the spin direction:
    positive signed area), 'backward' otherwise; 'none' for a line."""
    area = 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))
    scale = float(np.ptp(x) * np.ptp(y)) or 1.0
    if abs(area) < 1e-6 * scale:
        return "none"
    return "forward" if area > 0 else "backward"


def orbit_at(time: np.ndarray, speed_hz: np.ndarray, x: np.ndarray, y: np.ndarray,
             at_hz: float, revs: int = 2, theta: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The orbit of ``revs`` whole revolutions nearest to speed ``at_hz``: (x, y) samples,
    the indices (into them) of the keyphasor (each whole turn), and the mean speed."""
    t = np.asarray(time, dtype=float)
    th = rotor_angle(t, speed_hz) if theta is None else np.asarray(theta, dtype=float)
    turn = np.floor(np.abs(th) / (2 * np.pi)).astype(int)
    edges = np.flatnonzero(np.diff(turn) != 0) + 1
    if len(edges) <= revs:
        return x, y, np.zeros(0, dtype=int), float(np.mean(speed_hz))
    mids = [(edges[i], edges[i + revs]) for i in range(len(edges) - revs)]
    sp = np.array([np.mean(speed_hz[a:b]) for a, b in mids])
    a, b = mids[int(np.argmin(np.abs(sp - at_hz)))]
    keys = edges[(edges >= a) & (edges <= b)] - a
    return x[a:b + 1], y[a:b + 1], keys, float(np.mean(speed_hz[a:b]))
