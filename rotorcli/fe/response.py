"""Frequency-domain responses: steady unbalance response (eq. 3.20) and receptance singular
values (Section 3.2.1, steps 1-5).
"""

from __future__ import annotations

import numpy as np

from . import sweep as rb
from .assembly import Model, X, Y, unbalance_vector
from .banded import BandedSweep
from .modal import TWO_PI, Couplings, system_matrices
from .sparse import DENSE_MAX_DOF

#: largest n kl (kl + ku) of a banded LU that 'auto' prefers to the reduced basis of a large
#: model (about the cost of one dense solve of a 100-vector reduced problem)
BANDED_MAX_COST = 4e5


def _large(model: Model, method: str) -> bool:
    """Solve in a checked reduced basis (:mod:`rotorcli.fe.sweep`) rather than densely?"""
    if method == "dense":
        return False
    return method == "reduced" or model.is_sparse or model.n_dof > DENSE_MAX_DOF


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
    method: str = "auto",
) -> np.ndarray:
    """Steady synchronous response phasors Q (s, n), m, to unbalance at each speed.

    ``unbalances``: (node, m e in kg m, phase in degrees). Forcing frequency = speed. At
    zero speed the force m e Omega^2 and so the response are 0 (also for a free-free rotor,
    whose static problem is singular). ``method``: 'dense' solves every speed directly,
    'reduced' in a checked reduced basis (:func:`rotorcli.fe.sweep.unbalance`), 'auto' the
    latter above DENSE_MAX_DOF DOFs; 'auto' solves directly in band form instead
    (:func:`_unbalance_banded`, as accurate as 'dense' and ~50 times faster on the case
    study) whenever the reordered bandwidth is narrow: always below DENSE_MAX_DOF DOFs,
    above when a banded LU costs less than BANDED_MAX_COST.
    """
    speeds_hz = np.asarray(speeds_hz, dtype=float)
    large = _large(model, method)
    M, D0, K = system_matrices(model, 0.0, couplings=couplings, bearings=bearings,
                               sparse=large)
    f1 = sum((unbalance_vector(model, n, me, ph) for n, me, ph in unbalances),
             start=np.zeros(model.n_dof, dtype=complex))
    G = model.sparse("G") if large else model.dense("G")
    w = TWO_PI * speeds_hz
    if method != "dense" and method != "reduced":
        bs = BandedSweep([K, D0, G, M])
        if bs.useful and (not large or bs.cost() <= BANDED_MAX_COST):
            return _unbalance_banded(bs, f1, w)
    if large:
        s = rb.Sweep(M, D0, G, K, g_scale=1.0)
        V0 = rb.rest_basis(M, K, float(w.max(initial=0.0)))
        return rb.unbalance(s, f1, w, V0)
    out = np.zeros((len(speeds_hz), model.n_dof), dtype=complex)
    for i, sp in enumerate(speeds_hz):
        w = TWO_PI * sp
        if w == 0:
            continue  # no force, no response
        D = D0 - w * G
        out[i] = np.linalg.solve(K - w**2 * M + 1j * w * D, w**2 * f1)
    return out


def _unbalance_banded(bs: BandedSweep, f1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Q (s, n) of Z(w) q = w^2 f1, Z(w) = K + j w D0 - j w^2 G - w^2 M (synchronous: the
    spin speed is the forcing frequency), w (s,) rad/s, by banded LU in reverse
    Cuthill-McKee order; ``bs`` holds [K, D0, G, M] (:class:`rotorcli.fe.banded.BandedSweep`).
    0 at w = 0 (no force)."""
    out = np.zeros((len(w), len(f1)), dtype=complex)
    live = w != 0  # no force, no response
    wl = w[live]
    coefs = np.stack([np.ones_like(wl), 1j * wl, -1j * wl**2, -(wl**2)], axis=1)
    out[live] = bs.solve(coefs, (wl**2)[:, None] * f1[None, :])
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


def probe_responses(model: Model, Q: np.ndarray, fallback_nodes: list[str] | tuple = ()
                    ) -> tuple[list[str], np.ndarray]:
    """The steady response at each sensor of phasors Q (s, n): labels and phasors (s, p), m.

    External (absolute rotor) sensors first ('ext x1'), then internal (rotor minus shaft,
    'int x1'); a model without sensors gets x and y at ``fallback_nodes`` ('R9 x'). The
    amplitude is |phasor| and the phase angle(phasor) (the response leads the unbalance
    force's reference by it; x and y in the convention of the README)."""
    labels: list[str] = []
    cols: list[np.ndarray] = []
    for tag, C, axes in (("ext", model.C_external, model.external_axes),
                         ("int", model.C_internal, model.axes)):
        if C.shape[0]:
            cols.append(Q @ np.asarray(C).T)
            labels += [f"{tag} {a}" for a in axes[:C.shape[0]]]
    if not cols:
        for node in fallback_nodes:
            i = model.node_index[node]
            cols.append(Q[:, [i + X, i + Y]])
            labels += [f"{node} x", f"{node} y"]
    if not cols:
        return [], np.zeros((Q.shape[0], 0), dtype=complex)
    return labels, np.concatenate(cols, axis=1)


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
    method: str = "auto",
    notes: list[str] | None = None,
) -> np.ndarray:
    """Largest singular value of the rotor rows of the receptance, (f,), m/N (Section 3.2.1).

    ``rotor_alone``: the rotor's own receptance (its supports only); otherwise the rotor rows
    of the whole coupled system's receptance (all columns). ``method`` as for
    :func:`unbalance_response` (:func:`rotorcli.fe.sweep.max_singular`); ``notes``: gets a
    line when the reduced values are checked to worse than 1e-6 relative.
    """
    large = _large(model, method)
    M, D, K = system_matrices(model, speed_hz, couplings=couplings, bearings=bearings,
                              sparse=large)
    r = model.rotor.dofs
    if large:
        sv, gap = _max_sv_reduced(model, M, D, K, freqs_hz, speed_hz, rotor_alone)
        if gap > 1e-6 and notes is not None:
            notes.append(f"{'rotor-alone' if rotor_alone else 'coupled'} singular values "
                         f"(reduced basis) agree with the exact receptance to {gap:.1e} "
                         "relative at the check frequencies")
        return sv
    if rotor_alone:
        C, G, Kd = model.dense("C"), model.dense("G"), model.dense("K")
        M, D, K = M[r, r], C[r, r] - TWO_PI * speed_hz * G[r, r], Kd[r, r]
    nr = model.rotor.n_dof
    w = TWO_PI * np.asarray(freqs_hz, dtype=float)
    out = np.zeros(len(w))
    for s in range(0, len(w), chunk):
        ww = w[s:s + chunk, None, None]
        Z = K[None] - ww**2 * M[None] + 1j * ww * D[None]
        H = np.linalg.inv(Z)[:, :nr, :]
        out[s:s + chunk] = np.linalg.svd(H, compute_uv=False)[:, 0]
    return out


def _max_sv_reduced(model: Model, M, D, K, freqs_hz, speed_hz: float, rotor_alone: bool
                    ) -> tuple[np.ndarray, float]:
    r = model.rotor.dofs
    if rotor_alone:
        M, K = model.sparse("M")[r][:, r], model.sparse("K")[r][:, r]
        D = (model.sparse("C") - TWO_PI * speed_hz * model.sparse("G"))[r][:, r]
    w = TWO_PI * np.asarray(freqs_hz, dtype=float)
    s = rb.Sweep(M, D, 0 * M, K, g_scale=0.0)
    V0 = rb.rest_basis(M, K, float(w.max(initial=0.0)), n_min=24)
    return rb.max_singular(s, np.arange(model.rotor.n_dof), w, V0)
