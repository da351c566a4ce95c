"""Magnetic-bearing force law (thesis eq. 5.7-5.12), one opposed coil pair per axis.

Along one bearing axis, with ``d`` = rotor minus shaft displacement (m) and the "+" coil on
the + side of the gap, coil currents ``i_plus = ib + ic`` and ``i_minus = ib - ic`` (Section
7.1, zone D), each clipped to [0, current limit] (a coil current cannot go below zero, eq. 5.8
remark; the amplifiers saturate), the force on the rotor is

    F = k0/4 * [ i_plus^2 / (g0 - d)^2 - i_minus^2 / (g0 + d)^2 ]      (eq. 5.9 / 5.13)

with k0 = N^2 Ag mu0 (N m^2/A^2). The shaft feels -F. Linearised about d = 0, ic = 0:
F = kn d + ki ic with kn = k0 ib^2/g0^3 = -Ky and ki = k0 ib/g0^2 (eq. 5.12).
"""

from __future__ import annotations

import numpy as np


def coil_currents(ib: np.ndarray | float, ic: np.ndarray | float,
                  limit: np.ndarray | float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """(i_plus, i_minus), A: ib + ic and ib - ic, each clipped to [0, limit]."""
    ib = np.asarray(ib, dtype=float)
    ic = np.asarray(ic, dtype=float)
    return np.clip(ib + ic, 0.0, limit), np.clip(ib - ic, 0.0, limit)


def force(d: np.ndarray | float, ib: np.ndarray | float, ic: np.ndarray | float,
          k0: np.ndarray | float, g0: np.ndarray | float,
          limit: np.ndarray | float = np.inf) -> np.ndarray:
    """Force on the rotor, N, along each axis (eq. 5.9); arguments broadcast.

    ``d`` m relative displacement rotor - shaft, ``ib`` bias current A, ``ic`` control current
    A, ``k0`` N m^2/A^2, ``g0`` nominal gap m, ``limit`` coil current limit A.
    """
    ip, im = coil_currents(ib, ic, limit)
    d = np.asarray(d, dtype=float)
    return np.asarray(k0) / 4.0 * (ip**2 / (g0 - d) ** 2 - im**2 / (g0 + d) ** 2)


def linear_gains(ib: np.ndarray | float, k0: np.ndarray | float,
                 g0: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """(kn = -Ky N/m, ki N/A) of eq. 5.12 at bias ``ib`` A."""
    ib = np.asarray(ib, dtype=float)
    return np.asarray(k0) * ib**2 / np.asarray(g0) ** 3, np.asarray(k0) * ib / np.asarray(g0) ** 2


def cubic_force(d: np.ndarray | float, ic: np.ndarray | float, kn: np.ndarray | float,
                ib: np.ndarray | float, g0: np.ndarray | float) -> np.ndarray:
    """The third-order part of eq. 5.9 about d = 0, ic = 0, N: with u = d / g0 and
    v = ic / ib, F = kn g0 (u + v + 2 u^3 + u v^2 + 3 u^2 v + ...) (kn = k0 ib^2 / g0^3);
    this returns kn g0 (2 u^3 + u v^2 + 3 u^2 v), what a linearised model (eq. 5.12)
    leaves out to first order. Arguments broadcast; ib and g0 > 0."""
    u = np.asarray(d, dtype=float) / g0
    v = np.asarray(ic, dtype=float) / ib
    return np.asarray(kn) * g0 * (2 * u**3 + u * v**2 + 3 * u**2 * v)
