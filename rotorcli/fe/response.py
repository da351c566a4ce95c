"""Frequency-domain responses: steady unbalance response (eq. 3.20) and receptance singular
values (Section 3.2.1, steps 1-5).
"""

from __future__ import annotations

import numpy as np

from .assembly import Model, X, Y, unbalance_vector
from .modal import TWO_PI, Couplings, system_matrices


def receptance(M: np.ndarray, D: np.ndarray, K: np.ndarray, omega: float) -> np.ndarray:
    """Receptance (K - w^2 M + j w D)^-1 at ``omega`` rad/s (eq. 3.20 with D = C - Omega G)."""
    return np.linalg.inv(K - omega**2 * M + 1j * omega * D)


def unbalance_response(
    model: Model,
    speeds_hz: np.ndarray,
    unbalances: list[tuple[str, float, float]],
    *,
    couplings: Couplings = "active",
    bearings: bool = True,
) -> np.ndarray:
    """Steady synchronous response phasors Q (s, n), m, to unbalance at each speed.

    ``unbalances``: (node, m e in kg m, phase in degrees). Forcing frequency = speed.
    """
    speeds_hz = np.asarray(speeds_hz, dtype=float)
    M, D0, K = system_matrices(model, 0.0, couplings=couplings, bearings=bearings)
    f1 = sum((unbalance_vector(model, n, me, ph) for n, me, ph in unbalances),
             start=np.zeros(model.n_dof, dtype=complex))
    out = np.zeros((len(speeds_hz), model.n_dof), dtype=complex)
    for i, sp in enumerate(speeds_hz):
        w = TWO_PI * sp
        D = D0 - w * model.G
        out[i] = np.linalg.solve(K - w**2 * M + 1j * w * D, w**2 * f1)
    return out


def orbit_radii(Q: np.ndarray, first_dofs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(major semi-axis, forward radius), m, of the orbits at nodes ``first_dofs`` for phasors Q.

    Q (..., n). Per node x + j y = r_f e^{jwt} + r_b e^{-jwt}; major semi-axis r_f + r_b.
    """
    Xc = Q[..., first_dofs + X]
    Yc = Q[..., first_dofs + Y]
    rf = np.abs(Xc + 1j * Yc) / 2
    rb = np.abs(Xc - 1j * Yc) / 2
    return rf + rb, rf


def rms_over_nodes(Q: np.ndarray, model: Model, member: str | None = None) -> np.ndarray:
    """RMS over a member's nodes (default the rotor) of the orbit major semi-axis, (s,) m."""
    info = model.member(member) if member else model.rotor
    first = info.first_dof + 4 * np.arange(len(info.nodes))
    major, _ = orbit_radii(Q, first)
    return np.sqrt(np.mean(major**2, axis=-1))


def max_singular_value(
    model: Model,
    freqs_hz: np.ndarray,
    speed_hz: float,
    *,
    rotor_alone: bool,
    couplings: Couplings = "active",
    bearings: bool = True,
    chunk: int = 64,
) -> np.ndarray:
    """Largest singular value of the rotor rows of the receptance, (f,), m/N (Section 3.2.1).

    ``rotor_alone``: the rotor's own receptance (its supports only); otherwise the rotor rows
    of the whole coupled system's receptance (all columns).
    """
    M, D, K = system_matrices(model, speed_hz, couplings=couplings, bearings=bearings)
    r = model.rotor.dofs
    if rotor_alone:
        M, D, K = M[r, r], model.C[r, r] - TWO_PI * speed_hz * model.G[r, r], model.K[r, r]
    nr = model.rotor.n_dof
    w = TWO_PI * np.asarray(freqs_hz, dtype=float)
    out = np.zeros(len(w))
    for s in range(0, len(w), chunk):
        ww = w[s:s + chunk, None, None]
        Z = K[None] - ww**2 * M[None] + 1j * ww * D[None]
        H = np.linalg.inv(Z)[:, :nr, :]
        out[s:s + chunk] = np.linalg.svd(H, compute_uv=False)[:, 0]
    return out
