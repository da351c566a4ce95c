"""Modal analysis: natural frequencies, damping, mode shapes, whirl, Campbell data.

All speeds and frequencies are in Hz (rev/s); internally Omega = 2 pi speed_hz in rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg as sla

from .assembly import PHI, THETA, Model, X, Y

Couplings = Literal["active", "all", "none"]
TWO_PI = 2.0 * np.pi
NO_ROTOR = 0.01  # below this share of kinetic energy in the rotor a mode has no whirl


def system_matrices(
    model: Model,
    speed_hz: float = 0.0,
    *,
    couplings: Couplings = "active",
    bearings: bool = True,
    bias_scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, D, K) of M q'' + D q' + K q = f at rotor speed ``speed_hz``.

    D = C - Omega G (eq. 3.14 with damping). ``couplings``: which couplings of eq. 3.19 are on.
    ``bearings``: include the magnetic bearings' open-loop negative stiffness (eq. 5.12), with
    the bias current scaled by ``bias_scale`` (Ky grows as ib^2).
    """
    K = model.K.copy()
    C = model.C.copy()
    if couplings in ("active", "all"):
        K += model.K_active
        C += model.C_active
    if couplings == "all":
        K += model.K_inactive
        C += model.C_inactive
    if bearings and model.Bf.shape[1]:
        K -= model.Bf @ np.diag(model.kn * bias_scale**2) @ model.Bf.T
    D = C - TWO_PI * speed_hz * model.G
    return model.M, D, K


def state_matrix(M: np.ndarray, D: np.ndarray, K: np.ndarray) -> np.ndarray:
    """First-order system matrix A (2n, 2n) of eq. 3.21 for states [q, q']."""
    n = M.shape[0]
    MinvK = np.linalg.solve(M, K)
    MinvD = np.linalg.solve(M, D)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-MinvK, -MinvD]])


@dataclass
class Modes:
    """Modes sorted by frequency; ``shapes`` columns are DOF vectors (n, k), complex."""

    frequency_hz: np.ndarray  # (k,) damped natural frequency |Im lambda| / 2 pi
    damping_ratio: np.ndarray  # (k,) -Re lambda / |lambda|
    eigenvalues: np.ndarray  # (k,) rad/s, Im >= 0
    shapes: np.ndarray  # (n, k)
    plane: list[str]  # 'x', 'y' or 'xy': where the mode's strain energy lies
    whirl: list[str]  # 'forward', 'backward', 'planar' (rotor motion) or 'none' (no rotor)
    rotor_fraction: np.ndarray | None = None  # (k,) share of kinetic energy in the rotor


def _planes(model_like_n: int) -> tuple[np.ndarray, np.ndarray]:
    idx = np.arange(model_like_n)
    xz = np.where((idx % 4 == X) | (idx % 4 == PHI))[0]
    yz = np.where((idx % 4 == Y) | (idx % 4 == THETA))[0]
    return xz, yz


def _classify(shapes: np.ndarray, K: np.ndarray, rotor_rows: int) -> tuple[list[str], list[str]]:
    n = shapes.shape[0]
    xz, yz = _planes(n)
    planes, whirls = [], []
    for k in range(shapes.shape[1]):
        v = shapes[:, k]
        ex = float(np.abs(np.vdot(v[xz], K[np.ix_(xz, xz)] @ v[xz])))
        ey = float(np.abs(np.vdot(v[yz], K[np.ix_(yz, yz)] @ v[yz])))
        if ex + ey == 0:  # rigid-body: use displacement
            ex, ey = float(np.sum(np.abs(v[xz]) ** 2)), float(np.sum(np.abs(v[yz]) ** 2))
        fx = ex / (ex + ey) if ex + ey > 0 else 0.5
        planes.append("x" if fx > 0.95 else "y" if fx < 0.05 else "xy")
        whirls.append(whirl_direction(v[:rotor_rows]))
    return planes, whirls


def whirl_direction(v: np.ndarray, tol: float = 0.1) -> str:
    """'forward' when the orbit of a rotor mode shape ``v`` (4 DOF per node) turns with the spin.

    Per node the orbit x + j y = r_f e^{j w t} + r_b e^{-j w t} with r_f = |X + jY|/2 and
    r_b = |X - jY|/2; summed over the nodes, forward if r_f^2 dominates, 'planar' within ``tol``.
    """
    Xc, Yc = v[X::4], v[Y::4]
    rf = float(np.sum(np.abs(Xc + 1j * Yc) ** 2))
    rb = float(np.sum(np.abs(Xc - 1j * Yc) ** 2))
    if rf + rb == 0:
        return "planar"
    s = (rf - rb) / (rf + rb)
    return "forward" if s > tol else "backward" if s < -tol else "planar"


def undamped_modes(M: np.ndarray, K: np.ndarray, n_modes: int | None = None) -> Modes:
    """Symmetric eigenproblem K phi = w^2 M phi; rigid-body modes come out at 0 Hz.

    When the x-z and y-z planes are uncoupled the planes are solved apart so that each mode
    belongs to one plane even where x and y frequencies coincide.
    """
    n = M.shape[0]
    xz, yz = _planes(n)
    coupled = (np.abs(K[np.ix_(xz, yz)]).max(initial=0) > 0
               or np.abs(M[np.ix_(xz, yz)]).max(initial=0) > 0)
    groups = [np.arange(n)] if coupled else [xz, yz]
    w2_all, shapes_all = [], []
    for g in groups:
        w2, phi = sla.eigh(K[np.ix_(g, g)], M[np.ix_(g, g)])
        full = np.zeros((n, len(w2)))
        full[g, :] = phi
        w2_all.append(w2)
        shapes_all.append(full)
    w2 = np.concatenate(w2_all)
    phi = np.concatenate(shapes_all, axis=1)
    order = np.argsort(w2)
    if n_modes is not None:
        order = order[:n_modes]
    w2, phi = w2[order], phi[:, order]
    w = np.sqrt(np.clip(w2, 0.0, None))
    # rigid-body modes: w^2 at round-off level relative to the largest
    w[np.abs(w2) < 1e-9 * max(np.abs(w2).max(), 1.0)] = 0.0
    planes, _ = _classify(phi.astype(complex), K, n)
    whirls = ["planar"] * len(w)  # undamped, non-rotating: no whirl direction
    return Modes(w / TWO_PI, np.zeros_like(w), 1j * w, phi.astype(complex), planes, whirls)


def damped_modes(M: np.ndarray, D: np.ndarray, K: np.ndarray, n_modes: int | None = None,
                 rotor_rows: int | None = None) -> Modes:
    """Modes of the state matrix of eq. 3.21 (damping and gyroscopics included).

    One eigenvalue of each conjugate pair (Im > 0) is kept, with real (overdamped or rigid)
    eigenvalues reported at 0 Hz damped frequency. Sorted by |lambda| (undamped natural
    frequency), so heavily damped high modes do not come first.
    """
    n = M.shape[0]
    A = state_matrix(M, D, K)
    lam, V = sla.eig(A, check_finite=False)
    scale = max(np.abs(lam).max(), 1.0)
    keep = lam.imag > 1e-9 * scale
    real = np.abs(lam.imag) <= 1e-9 * scale
    lam_k = np.concatenate([lam[keep], lam[real]])
    V_k = np.concatenate([V[:n, keep], V[:n, real]], axis=1)
    order = np.lexsort((np.abs(lam_k.imag), np.abs(lam_k)))
    if n_modes is not None:
        order = order[:n_modes]
    lam_k, V_k = lam_k[order], V_k[:, order]
    V_k = V_k / np.linalg.norm(V_k, axis=0, keepdims=True)
    mag = np.abs(lam_k)
    zeta = np.where(mag > 0, -lam_k.real / np.where(mag > 0, mag, 1.0), 0.0)
    nr = rotor_rows if rotor_rows is not None else n
    planes, whirls = _classify(V_k, K, nr)
    frac = rotor_fraction(V_k, M, nr)
    whirls = [w if f >= NO_ROTOR else "none" for w, f in zip(whirls, frac, strict=True)]
    return Modes(np.abs(lam_k.imag) / TWO_PI, zeta, lam_k, V_k, planes, whirls, frac)


def rotor_fraction(V: np.ndarray, M: np.ndarray, rotor_rows: int) -> np.ndarray:
    """Share of each mode's kinetic energy v^H M v carried by the first ``rotor_rows`` DOFs."""
    r = slice(0, rotor_rows)
    total = np.real(np.sum(V.conj() * (M @ V), axis=0))
    rot = np.real(np.sum(V[r].conj() * (M[r, r] @ V[r]), axis=0))
    return np.where(total > 0, rot / np.where(total > 0, total, 1.0), 0.0)


def member_matrices(model: Model, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, C, K) of one member alone: its elements, discs, supports; no couplings, no bearings."""
    s = model.member(name).dofs
    return model.M[s, s], model.C[s, s], model.K[s, s]


def member_modes(model: Model, name: str, n_modes: int = 12) -> Modes:
    """Natural frequencies of one member alone at Omega = 0."""
    M, C, K = member_matrices(model, name)
    if not np.any(C):
        return undamped_modes(M, K, n_modes)
    return planar_damped_modes(M, C, K, n_modes)


def planar_damped_modes(M: np.ndarray, D: np.ndarray, K: np.ndarray, n_modes: int,
                        rotor_rows: int | None = None) -> Modes:
    """Damped modes, solving the x-z and y-z planes apart when nothing couples them.

    With the planes uncoupled (no gyroscopics, no cross-coupled supports) every mode then
    lies in one plane, as Table 6.2 lists them, even where x and y frequencies coincide.
    """
    n = M.shape[0]
    xz, yz = _planes(n)
    coupled = any(np.abs(A[np.ix_(xz, yz)]).max(initial=0) > 0 or
                  np.abs(A[np.ix_(yz, xz)]).max(initial=0) > 0 for A in (M, D, K))
    if coupled:
        return damped_modes(M, D, K, n_modes, rotor_rows)
    parts = []
    for g in (xz, yz):
        m = damped_modes(M[np.ix_(g, g)], D[np.ix_(g, g)], K[np.ix_(g, g)], n_modes)
        full = np.zeros((n, m.shapes.shape[1]), dtype=complex)
        full[g] = m.shapes
        parts.append((m, full, "x" if g is xz else "y"))
    lam = np.concatenate([p[0].eigenvalues for p in parts])
    V = np.concatenate([p[1] for p in parts], axis=1)
    order = np.lexsort((np.abs(lam.imag), np.abs(lam)))[:n_modes]
    lam, V = lam[order], V[:, order]
    planes = [p for m, _, p in parts for _ in m.eigenvalues]
    planes = [planes[i] for i in order]
    nr = rotor_rows if rotor_rows is not None else n
    mag = np.abs(lam)
    zeta = np.where(mag > 0, -lam.real / np.where(mag > 0, mag, 1.0), 0.0)
    return Modes(np.abs(lam.imag) / TWO_PI, zeta, lam, V, planes, ["planar"] * len(lam),
                 rotor_fraction(V, M, nr))


def coupled_modes(model: Model, speed_hz: float = 0.0, n_modes: int = 12,
                  couplings: Couplings = "active", bearings: bool = True) -> Modes:
    """Modes of the whole system at ``speed_hz``, bearings' negative stiffness included."""
    M, D, K = system_matrices(model, speed_hz, couplings=couplings, bearings=bearings)
    if speed_hz == 0 and not np.any(D):
        return undamped_modes(M, K, n_modes)
    if speed_hz == 0:
        return planar_damped_modes(M, D, K, n_modes, rotor_rows=model.rotor.n_dof)
    return damped_modes(M, D, K, n_modes, rotor_rows=model.rotor.n_dof)


@dataclass
class Campbell:
    """Campbell diagram data: frequencies (s, k) against speeds (s,), whirl labels (s, k)."""

    speeds_hz: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    whirl: np.ndarray  # (s, k) of str
    rotor_fraction: np.ndarray | None = None  # (s, k) share of kinetic energy in the rotor

    def critical_speeds(self, order: float = 1.0, min_rotor_fraction: float = 0.1
                        ) -> list[tuple[float, str]]:
        """Speeds where a rotor mode crosses the ``order`` x speed line, with its whirl.

        Modes with less than ``min_rotor_fraction`` of their kinetic energy in the rotor
        (a secondary shaft's own modes) are not critical speeds of the rotor.
        """
        out = []
        for k in range(self.frequency_hz.shape[1]):
            g = self.frequency_hz[:, k] - order * self.speeds_hz
            for i in range(len(g) - 1):
                if g[i] == 0 or g[i] * g[i + 1] < 0:
                    t = g[i] / (g[i] - g[i + 1]) if g[i] != g[i + 1] else 0.0
                    j = i if t < 0.5 else i + 1
                    if (self.rotor_fraction is not None
                            and self.rotor_fraction[j, k] < min_rotor_fraction):
                        continue
                    sp = self.speeds_hz[i] + t * (self.speeds_hz[i + 1] - self.speeds_hz[i])
                    out.append((float(sp), str(self.whirl[j, k])))
        return sorted(out)


def modal_basis(M: np.ndarray, K: np.ndarray, n_basis: int) -> np.ndarray:
    """The ``n_basis`` lowest undamped modes (n, n_basis), M-orthonormal."""
    n = M.shape[0]
    nb = min(n, n_basis)
    _, phi = sla.eigh(K, M, subset_by_index=[0, nb - 1])
    return phi


def campbell(model: Model, speeds_hz: np.ndarray, n_modes: int = 12,
             couplings: Couplings = "active", bearings: bool = True,
             n_basis: int | None = None) -> Campbell:
    """Damped natural frequencies of the coupled system at each speed (Campbell diagram).

    The speed-dependent eigenproblem is solved in the basis of the ``n_basis`` lowest
    undamped modes at rest (default max(4 n_modes, 40), or every DOF if fewer), into which
    M, C, G and K are projected exactly; ``n_basis=0`` solves the full problem at each speed.
    tests/test_modal.py checks the projected frequencies against the full ones.
    """
    speeds_hz = np.asarray(speeds_hz, dtype=float)
    M, D0, K = system_matrices(model, 0.0, couplings=couplings, bearings=bearings)
    n = M.shape[0]
    nb = n if n_basis == 0 else min(n, n_basis or max(4 * n_modes, 40))
    if nb < n:
        phi = modal_basis(M, K, nb)
        Mr, Kr, Dr, Gr = (phi.T @ X @ phi for X in (M, K, D0, model.G))
    else:
        phi, Mr, Kr, Dr, Gr = np.eye(n), M, K, D0, model.G
    F = np.zeros((len(speeds_hz), n_modes))
    Z = np.zeros_like(F)
    R = np.zeros_like(F)
    W = np.full(F.shape, "planar", dtype=object)
    nr = model.rotor.n_dof
    Mrot = phi[:nr].T @ M[:nr, :nr] @ phi[:nr]  # rotor kinetic-energy form in the basis
    for i, sp in enumerate(speeds_hz):
        m = damped_modes(Mr, Dr - TWO_PI * sp * Gr, Kr, n_modes)
        rotor_shapes = phi[:nr] @ m.shapes
        k = len(m.frequency_hz)
        F[i, :k], Z[i, :k] = m.frequency_hz, m.damping_ratio
        W[i, :k] = [whirl_direction(rotor_shapes[:, j]) for j in range(k)]
        q = m.shapes
        total = np.real(np.sum(q.conj() * (Mr @ q), axis=0))
        R[i, :k] = np.real(np.sum(q.conj() * (Mrot @ q), axis=0)) / total
        W[i, :k][R[i, :k] < NO_ROTOR] = "none"
    return Campbell(speeds_hz, F, Z, W.astype(str), R)
