"""Modal analysis: natural frequencies, damping, mode shapes, whirl, Campbell data.

All speeds and frequencies are in Hz (rev/s); internally Omega = 2 pi speed_hz in rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..errors import CheckFailed
from .assembly import PHI, THETA, Model, X, Y
from .sparse import DENSE_MAX_DOF, lowest_damped, lowest_undamped

Couplings = Literal["active", "all", "none"]
Method = Literal["auto", "dense", "sparse"]
TWO_PI = 2.0 * np.pi
NO_ROTOR = 0.01  # below this share of kinetic energy in the rotor a mode has no whirl
EPS = np.finfo(float).eps
RIGID_REL = 3e-5  # |lambda| below this fraction of the largest one found: rigid body, 0 Hz
ACCURATE = 1e-6  # estimated relative eigenvalue error above which the dense result is redone
TRUNCATION_TOL = 2e-7  # Campbell basis: largest relative change of an eigenvalue to the next


def _dense(A) -> np.ndarray:
    return A.toarray() if sp.issparse(A) else np.asarray(A)


def _sub(A, rows, cols):
    """A[rows][:, cols] for a dense or sparse A (index arrays or slices)."""
    if sp.issparse(A):
        return A.tocsr()[rows][:, cols]
    if isinstance(rows, slice) and isinstance(cols, slice):
        return A[rows, cols]
    return A[np.ix_(np.arange(A.shape[0])[rows], np.arange(A.shape[1])[cols])]


def _any(A) -> bool:
    return bool(A.count_nonzero()) if sp.issparse(A) else bool(np.any(A))


def _use_sparse(n: int, n_modes: int | None, method: Method) -> bool:
    """The sparse shift-invert solvers for ``n_modes`` of an n-DOF problem?"""
    if method == "dense" or n_modes is None or n_modes + 5 >= n:
        return False
    return method == "sparse" or n > DENSE_MAX_DOF


def system_matrices(
    model: Model,
    speed_hz: float = 0.0,
    *,
    couplings: Couplings = "active",
    bearings: bool = True,
    bias_scale: float = 1.0,
    sparse: bool | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, D, K) of M q'' + D q' + K q = f at rotor speed ``speed_hz``, each (n, n).

    D = C - Omega G (eq. 3.14 with damping). ``couplings``: which couplings of eq. 3.19 are on.
    ``bearings``: include the magnetic bearings' open-loop negative stiffness (eq. 5.12), with
    the bias current scaled by ``bias_scale`` (Ky grows as ib^2). ``sparse``: CSR arrays
    (default: as the model holds them).
    """
    if sparse is None:
        sparse = model.is_sparse
    if sparse:
        return _system_sparse(model, speed_hz, couplings, bearings, bias_scale)
    K = model.dense("K").copy()
    C = model.dense("C").copy()
    if couplings in ("active", "all"):
        K += model.dense("K_active")
        C += model.dense("C_active")
    if couplings == "all":
        K += model.dense("K_inactive")
        C += model.dense("C_inactive")
    if bearings and model.Bf.shape[1]:
        K -= model.Bf @ np.diag(model.kn * bias_scale**2) @ model.Bf.T
    D = C - TWO_PI * speed_hz * model.dense("G")
    return model.dense("M"), D, K


def _system_sparse(model: Model, speed_hz: float, couplings: Couplings, bearings: bool,
                   bias_scale: float) -> tuple[sp.csr_array, sp.csr_array, sp.csr_array]:
    K, C = model.sparse("K"), model.sparse("C")
    if couplings in ("active", "all"):
        K, C = K + model.sparse("K_active"), C + model.sparse("C_active")
    if couplings == "all":
        K, C = K + model.sparse("K_inactive"), C + model.sparse("C_inactive")
    if bearings and model.Bf.shape[1]:
        Bf = sp.csr_array(model.Bf)
        K = K - Bf @ sp.diags_array(model.kn * bias_scale**2) @ Bf.T
    D = C - TWO_PI * speed_hz * model.sparse("G")
    return model.sparse("M"), D.tocsr(), K.tocsr()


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
    error: np.ndarray | None = None  # (k,) estimated relative error of each eigenvalue

    @property
    def rigid(self) -> np.ndarray:
        """(k,) mask of rigid-body modes (eigenvalue exactly 0: 0 Hz, no stiffness)."""
        return self.eigenvalues == 0

    @property
    def unstable(self) -> np.ndarray:
        """(k,) mask of modes that grow (Re lambda > 0); real ones are static divergence."""
        lam = self.eigenvalues
        return lam.real > 1e-9 * np.maximum(np.abs(lam), 1.0)

    @property
    def oscillatory(self) -> np.ndarray:
        """(k,) mask of the modes with a natural frequency: complex, decaying or neutral, or
        rigid-body (0 Hz). Real eigenvalues (overdamped or divergent) have none."""
        lam = self.eigenvalues
        return ((np.abs(lam.imag) > 0) & ~self.unstable) | self.rigid


def _planes(model_like_n: int) -> tuple[np.ndarray, np.ndarray]:
    idx = np.arange(model_like_n)
    xz = np.where((idx % 4 == X) | (idx % 4 == PHI))[0]
    yz = np.where((idx % 4 == Y) | (idx % 4 == THETA))[0]
    return xz, yz


def _classify(shapes: np.ndarray, K: np.ndarray, rotor_rows: int) -> tuple[list[str], list[str]]:
    n = shapes.shape[0]
    xz, yz = _planes(n)
    Kx, Ky = _sub(K, xz, xz), _sub(K, yz, yz)
    planes, whirls = [], []
    for k in range(shapes.shape[1]):
        v = shapes[:, k]
        ex = float(np.abs(np.vdot(v[xz], Kx @ v[xz])))
        ey = float(np.abs(np.vdot(v[yz], Ky @ v[yz])))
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


def _planes_coupled(*mats) -> bool:
    n = mats[0].shape[0]
    xz, yz = _planes(n)
    return any(_any(_sub(A, xz, yz)) or _any(_sub(A, yz, xz)) for A in mats)


def undamped_modes(M: np.ndarray, K: np.ndarray, n_modes: int | None = None,
                   method: Method = "auto") -> Modes:
    """Symmetric eigenproblem K phi = w^2 M phi; rigid-body modes come out at 0 Hz.

    When the x-z and y-z planes are uncoupled the planes are solved apart so that each mode
    belongs to one plane even where x and y frequencies coincide. ``method``: 'dense' solves
    for every mode; 'sparse' for the ``n_modes`` lowest by shift-invert Lanczos
    (:mod:`rotorcli.fe.sparse`); 'auto' takes 'sparse' above DENSE_MAX_DOF DOFs.
    """
    n = M.shape[0]
    xz, yz = _planes(n)
    groups = [np.arange(n)] if _planes_coupled(K, M) else [xz, yz]
    w2_all, shapes_all = [], []
    sparse_used = False
    for g in groups:
        Mg, Kg = _sub(M, g, g), _sub(K, g, g)
        if _use_sparse(len(g), n_modes, method):
            assert n_modes is not None
            sparse_used = True
            w2, phi = lowest_undamped(Mg, Kg, n_modes + 4)
        else:
            w2, phi = sla.eigh(_dense(Kg), _dense(Mg))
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
    rigid = np.abs(w2) < 1e-9 * max(np.abs(w2).max(initial=0.0), 1.0)
    if sparse_used and n > DENSE_MAX_DOF:  # a fine mesh: judge by the eigenvalue's accuracy
        rigid |= _rigid_undamped(M, K, w2, phi)[0]
    w[rigid] = 0.0
    # w^2 < 0: statically unstable (divergence), lambda = +sqrt(-w^2) real, 0 Hz
    grows = (w2 < 0) & ~rigid
    lam = np.where(grows, np.sqrt(np.abs(w2)) + 0j, 1j * w)
    planes, _ = _classify(phi.astype(complex), K, n)
    whirls = ["planar"] * len(w)  # undamped, non-rotating: no whirl direction
    return Modes(w / TWO_PI, np.where(grows, -1.0, 0.0), lam, phi.astype(complex), planes,
                 whirls)


def _mode_order(lam: np.ndarray) -> np.ndarray:
    """Sorting order of eigenvalues: growing ones first, whatever their size (so that a
    cut to n_modes never hides an instability), then by |lambda|, then |Im lambda|."""
    grows = lam.real > 1e-9 * np.maximum(np.abs(lam), 1.0)
    return np.lexsort((np.abs(lam.imag), np.abs(lam), ~grows))


def _one_of_each_pair(lam: np.ndarray, V: np.ndarray, n_modes: int | None,
                      scale: float | np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues with Im > 0 and the real ones (Im set to 0), sorted by |lambda|. Real:
    |Im| <= 1e-9 ``scale`` (default the largest |lambda|, right when all are known)."""
    if scale is None:
        scale = max(np.abs(lam).max(), 1.0)
    keep = lam.imag > 1e-9 * scale
    real = np.abs(lam.imag) <= 1e-9 * scale
    lam_k = np.concatenate([lam[keep], lam[real].real + 0j])
    V_k = np.concatenate([V[:, keep], V[:, real]], axis=1)
    order = _mode_order(lam_k)
    if n_modes is not None:
        order = order[:n_modes]
    return lam_k[order], V_k[:, order]


def _damped_sparse(M, D, K, n_modes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The ``n_modes`` eigenvalues of smallest |lambda| (one of each pair), shapes (n, k) and,
    when projected, their estimated relative errors (k,), else None (:func:`verified`
    estimates them from the full residual): up to DENSE_MAX_DOF DOFs (the re-solve of an
    inaccurate dense solution) by shift-invert Arnoldi on the full problem
    (:func:`_damped_arnoldi`), above by projection (:func:`_damped_projected`)."""
    if M.shape[0] <= DENSE_MAX_DOF:
        lam, V = _damped_arnoldi(M, D, K, n_modes)
        return lam, V, None
    return _damped_projected(M, D, K, n_modes)


def _damped_arnoldi(M, D, K, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """Shift-invert Arnoldi on the full problem, the shift a tenth of the lowest undamped
    frequency below zero; where that stalls, the problem is solved in the basis of its lowest
    undamped modes, whose accuracy the residual check of :func:`verified` then measures."""
    Ksym = (K + K.T) / 2
    nb = min(max(4 * n_modes, 40), M.shape[0] - 2)
    w2, phi = lowest_undamped(M, Ksym, nb)
    w = np.sqrt(np.abs(w2))
    w = w[w > RIGID_REL * w.max()] if w.max() > 0 else w
    sigma = -0.1 * (w.min() if w.size and w.min() > 0 else 1.0)
    k = min(2 * n_modes + 8, 2 * M.shape[0] - 2)
    try:
        lam, V = lowest_damped(M, D, K, k, sigma)
    except CheckFailed:
        Mr, Dr, Kr = (phi.T @ A @ phi for A in (M, D, K))
        lam_r, V_r = sla.eig(state_matrix(Mr, Dr, Kr), check_finite=False)
        lam_k, V_k = _one_of_each_pair(lam_r, V_r[:nb], n_modes)
        return lam_k, phi @ V_k
    # the largest |lambda| found can be near-infinite (massless DOFs): judge each
    # eigenvalue against its own size
    return _one_of_each_pair(lam, V, n_modes, np.maximum(np.abs(lam), 1e-300))


def _damped_projected(M, D, K, n_modes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``n_modes`` eigenvalues of smallest |lambda| (one of each pair), shapes (n, k) and
    estimated relative errors (k,), in the basis of the lowest undamped modes.

    Shift-invert Arnoldi on the full first-order problem stalls on a fine mesh
    (stiffness-proportional damping puts hundreds of nearly equal overdamped eigenvalues
    near -1/beta), so the damped problem is projected onto the nb2 = 2 nb1 lowest undamped
    modes of (M, (K + K^T)/2) (nb1 = max(4 n_modes, 40)) and solved dense there. The error
    estimate of each eigenvalue is projection-aware (the componentwise residual of the full
    problem would be dominated by the truncation of the basis, amplified by the mesh's
    conditioning, ~(length / element)^4): the sum of
    * the truncation error, |lambda(nb1) - lambda(nb2)| / |lambda(nb2)| (the nb1 solution's
      error, an over-estimate of the reported nb2 one's);
    * the round-off of the projected problem (:func:`eigen_errors` of the reduced matrices);
    * the round-off of the undamped basis mode that dominates the mode
      (:func:`eigen_errors` of the undamped pencil, the mesh's conditioning included)."""
    n = M.shape[0]
    Ksym = (K + K.T) / 2
    nb1 = min(max(4 * n_modes, 40), n - 2)
    nb2 = min(2 * nb1, n - 2)
    w2, phi = lowest_undamped(M, Ksym, nb2)
    rigid, base = _rigid_undamped(M, Ksym, w2, phi)
    base[rigid] = 0.0
    found = []
    for nb in (nb1, nb2):
        P = phi[:, :nb]
        Mr, Dr, Kr = (P.T @ (A @ P) for A in (M, D, K))
        Kr[rigid[:nb], :] = 0.0
        Kr[:, rigid[:nb]] = 0.0
        Mr = (Mr + Mr.T) / 2
        lam_r, V_r = sla.eig(state_matrix(Mr, Dr, Kr), check_finite=False)
        lam_k, Y = _one_of_each_pair(lam_r, V_r[:nb], min(n_modes + 4, nb))
        found.append((lam_k, Y, Mr, Dr, Kr))
    (lam1, _, _, _, _), (lam, Y, Mr, Dr, Kr) = found
    lam, Y = lam[:n_modes], Y[:, :n_modes]
    Y = Y / np.linalg.norm(Y, axis=0, keepdims=True)
    near = np.abs(lam1[None, :] - lam[:, None]).min(axis=1) if lam1.size else np.abs(lam)
    trunc = near / np.maximum(np.abs(lam), 1e-300)
    red = eigen_errors(Mr, Dr, Kr, Modes(np.zeros(len(lam)), np.zeros(len(lam)), lam, Y,
                                         [], []))
    dominant = np.argmax(np.abs(Y), axis=0)
    err = trunc + red + base[dominant]
    err = np.where(np.abs(lam) == 0, 0.0, err)
    return lam, phi[:, :nb2] @ Y, err


def _rigid_undamped(M, K, w2: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((k,) mask of rigid-body modes, (k,) estimated relative errors) of undamped modes
    found by the sparse solver, which sees only the lowest. On a fine mesh the round-off
    floor of w^2 is far above the 1e-9 x the largest w^2 found that tells a rigid-body mode
    for the dense solver (free-free 1,000 elements: 0.09 Hz): a mode is rigid when its
    eigenvalue is not resolved from 0 (estimated relative error >= 1, :func:`eigen_errors`;
    a genuine soft-supported mode of the same mesh is resolved to ~1e-2 or better) and its
    w^2 is at most 1e-6 of the largest found."""
    k = len(w2)
    lam = np.where(w2 < 0, np.sqrt(np.abs(w2)) + 0j, 1j * np.sqrt(np.abs(w2)))
    err = eigen_errors(M, None, K, Modes(np.zeros(k), np.zeros(k), lam, phi.astype(complex),
                                         [], []))
    top = max(np.abs(w2).max(initial=0.0), 1.0)
    return (err >= 1.0) & (np.abs(w2) <= 1e-6 * top), err


def _rigid_mask(lam: np.ndarray, V: np.ndarray, K) -> np.ndarray:
    """(k,) rigid-body modes: no strain energy beyond round-off (|v^H K v| <= 1e3 eps
    |v|^T |K| |v|) and |lambda| below RIGID_REL of the largest oscillatory one."""
    if lam.size == 0:
        return np.zeros(0, dtype=bool)
    A = np.abs(V)
    e_abs = np.sum(A * (abs(K) @ A), axis=0)
    e = np.abs(np.sum(V.conj() * (K @ V), axis=0))
    complex_ = np.abs(lam.imag) > 0
    ref = np.abs(lam[complex_]).max() if complex_.any() else max(np.abs(lam).max(), 1.0)
    return (e <= 1e3 * EPS * e_abs) & (np.abs(lam) <= RIGID_REL * ref)


def damped_modes(M: np.ndarray, D: np.ndarray, K: np.ndarray, n_modes: int | None = None,
                 rotor_rows: int | None = None, method: Method = "auto") -> Modes:
    """Modes of the state matrix of eq. 3.21 (damping and gyroscopics included).

    One eigenvalue of each conjugate pair (Im > 0) is kept, with real (overdamped, divergent
    or rigid) eigenvalues reported at 0 Hz damped frequency; rigid-body eigenvalues (below
    RIGID_REL of the largest found) are set to exactly 0. Sorted by |lambda| (undamped
    natural frequency), so heavily damped high modes do not come first. ``method`` as for
    :func:`undamped_modes`.
    """
    n = M.shape[0]
    err = None
    if _use_sparse(n, n_modes, method):
        assert n_modes is not None
        lam_k, V_k, err = _damped_sparse(M, D, K, n_modes)
    else:
        A = state_matrix(_dense(M), _dense(D), _dense(K))
        lam, V = sla.eig(A, check_finite=False)
        lam_k, V_k = _one_of_each_pair(lam, V[:n], n_modes)
    V_k = V_k / np.linalg.norm(V_k, axis=0, keepdims=True)
    lam_k = np.where(_rigid_mask(lam_k, V_k, K), 0j, lam_k)
    if err is not None:
        err = np.where(lam_k == 0, 0.0, err)
    mag = np.abs(lam_k)
    zeta = np.where(mag > 0, -lam_k.real / np.where(mag > 0, mag, 1.0), 0.0)
    nr = rotor_rows if rotor_rows is not None else n
    planes, whirls = _classify(V_k, K, nr)
    frac = rotor_fraction(V_k, M, nr)
    whirls = [w if f >= NO_ROTOR else "none" for w, f in zip(whirls, frac, strict=True)]
    return Modes(np.abs(lam_k.imag) / TWO_PI, zeta, lam_k, V_k, planes, whirls, frac, err)


def rotor_fraction(V: np.ndarray, M: np.ndarray, rotor_rows: int) -> np.ndarray:
    """Share of each mode's kinetic energy v^H M v carried by the first ``rotor_rows`` DOFs."""
    r = slice(0, rotor_rows)
    total = np.real(np.sum(V.conj() * (M @ V), axis=0))
    rot = np.real(np.sum(V[r].conj() * (_sub(M, r, r) @ V[r]), axis=0))
    return np.where(total > 0, rot / np.where(total > 0, total, 1.0), 0.0)


def member_matrices(model: Model, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, C, K) of one member alone: its elements, discs, supports; no couplings, no bearings.
    Dense for a dense model, CSR for a sparse one."""
    s = model.member(name).dofs
    return _sub(model.M, s, s), _sub(model.C, s, s), _sub(model.K, s, s)


def member_modes(model: Model, name: str, n_modes: int = 12, method: Method = "auto") -> Modes:
    """Natural frequencies of one member alone at Omega = 0, checked (:func:`verified`)."""
    M, C, K = member_matrices(model, name)
    if not _any(C):
        return verified(lambda m: undamped_modes(M, K, n_modes, m), M, None, K, method)
    return verified(lambda m: planar_damped_modes(M, C, K, n_modes, method=m), M, C, K, method)


def planar_damped_modes(M: np.ndarray, D: np.ndarray, K: np.ndarray, n_modes: int,
                        rotor_rows: int | None = None, method: Method = "auto") -> Modes:
    """Damped modes, solving the x-z and y-z planes apart when nothing couples them.

    With the planes uncoupled (no gyroscopics, no cross-coupled supports) every mode then
    lies in one plane, as Table 6.2 lists them, even where x and y frequencies coincide.
    """
    n = M.shape[0]
    xz, yz = _planes(n)
    if _planes_coupled(M, D, K):
        return damped_modes(M, D, K, n_modes, rotor_rows, method)
    parts = []
    for g in (xz, yz):
        m = damped_modes(_sub(M, g, g), _sub(D, g, g), _sub(K, g, g), n_modes, method=method)
        full = np.zeros((n, m.shapes.shape[1]), dtype=complex)
        full[g] = m.shapes
        parts.append((m, full, "x" if g is xz else "y"))
    lam = np.concatenate([p[0].eigenvalues for p in parts])
    V = np.concatenate([p[1] for p in parts], axis=1)
    order = _mode_order(lam)[:n_modes]
    lam, V = lam[order], V[:, order]
    err = None
    if all(p[0].error is not None for p in parts):
        err = np.concatenate([p[0].error for p in parts])[order]
    planes = [p for m, _, p in parts for _ in m.eigenvalues]
    planes = [planes[i] for i in order]
    nr = rotor_rows if rotor_rows is not None else n
    mag = np.abs(lam)
    zeta = np.where(mag > 0, -lam.real / np.where(mag > 0, mag, 1.0), 0.0)
    return Modes(np.abs(lam.imag) / TWO_PI, zeta, lam, V, planes, ["planar"] * len(lam),
                 rotor_fraction(V, M, nr), err)


def _symmetric(A) -> bool:
    return A is None or not _any(A - A.T)


def _left_vectors(M, D, K, lam: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(n, k) left eigenvectors y (y^H P(lambda) = 0) of a nonsymmetric problem, by one step
    of inverse iteration: P(lambda)^H y = x (nearly singular: y is then the null vector)."""
    Y = np.zeros_like(X, dtype=complex)
    large = sp.issparse(K)
    for j, lj in enumerate(lam):
        P = K + lj**2 * M if D is None else K + lj * D + lj**2 * M
        PH = P.conj().T
        for rel in (0.0, 1e-12, 1e-9):
            shift = rel * max(abs(lj), 1.0)
            try:
                if large:
                    y = sp.linalg.splu(sp.csc_array(PH + shift * sp.eye_array(
                        PH.shape[0], format="csr"))).solve(X[:, j].astype(complex))
                else:
                    y = np.linalg.solve(_dense(PH) + shift * np.eye(PH.shape[0]), X[:, j])
            except (np.linalg.LinAlgError, RuntimeError):
                continue
            if np.all(np.isfinite(y)) and np.any(y):
                Y[:, j] = y / np.linalg.norm(y)
                break
        else:
            Y[:, j] = X[:, j].conj()  # fall back to the symmetric guess
    return Y


def eigen_errors(M, D, K, modes: Modes) -> np.ndarray:
    """(k,) estimated relative error of each eigenvalue lambda of (lambda^2 M + lambda D + K)
    x = 0 (``D`` None: undamped), from its residual and its componentwise condition.

    kappa = |y|^T (|K| + |lambda| |D| + |lambda|^2 |M|) |x| / |lambda y^H P'(lambda) x| is how
    much a relative perturbation of every matrix entry (round-off: eps) moves lambda, y the
    left eigenvector (conj(x) when M, D and K are symmetric, else computed:
    :func:`_left_vectors`); the residual eta = sum_i |x_i| |(P(lambda) x)_i| / (|x|^T (...)
    |x|) is the solver's backward error. The estimate is (eps + eta) kappa; 0 for rigid-body
    modes (lambda = 0). For a fine mesh kappa grows as (rotor length / shortest element)^4.
    """
    lam, X = modes.eigenvalues, modes.shapes
    A = np.abs(X)
    MX, KX = M @ X, K @ X
    symmetric = _symmetric(M) and _symmetric(D) and _symmetric(K)
    # Y^T stands for y^H: Y = conj(y) = x for complex-symmetric P
    Y = X if symmetric else _left_vectors(M, D, K, lam, X).conj()
    B = np.abs(Y)
    scale = np.sum(A * (abs(K) @ A), axis=0) + np.abs(lam) ** 2 * np.sum(A * (abs(M) @ A),
                                                                          axis=0)
    scale_y = np.sum(B * (abs(K) @ A), axis=0) + np.abs(lam) ** 2 * np.sum(B * (abs(M) @ A),
                                                                            axis=0)
    R = KX + lam**2 * MX
    dP = 2 * lam * np.sum(Y * MX, axis=0)
    if D is not None:
        DX = D @ X
        scale = scale + np.abs(lam) * np.sum(A * (abs(D) @ A), axis=0)
        scale_y = scale_y + np.abs(lam) * np.sum(B * (abs(D) @ A), axis=0)
        R = R + lam * DX
        dP = dP + np.sum(Y * DX, axis=0)
    eta = np.sum(A * np.abs(R), axis=0) / np.where(scale > 0, scale, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        err = (EPS + eta) * scale_y / np.abs(lam * dP)
    return np.where(lam == 0, 0.0, np.where(np.isfinite(err), err, np.inf))


def verified(solve, M, D, K, method: Method = "auto") -> Modes:
    """``solve(method)`` with the estimated error of each mode (:func:`eigen_errors`) stored.

    When a dense solution is not accurate (any error above ACCURATE), the sparse
    shift-invert solution is computed too and the more accurate one kept: for ill-conditioned
    matrices (a near-singular mass matrix, stiffnesses of very different size) the dense
    first-order eigenproblem loses digits that shift-invert keeps.
    """
    modes = solve(method)
    if modes.error is None:  # else set by the solver (projected: :func:`_damped_sparse`)
        modes.error = eigen_errors(M, D, K, modes)
    n, k = M.shape[0], len(modes.eigenvalues)
    worst = modes.error.max(initial=0.0)
    if _use_sparse(n, k, method) or not _use_sparse(n, k, "sparse") or worst <= ACCURATE:
        return modes
    try:
        other = solve("sparse")
    except CheckFailed:
        return modes  # keep the dense solution, with its error estimate
    if other.error is None:
        other.error = eigen_errors(M, D, K, other)
    return other if other.error.max(initial=0.0) < worst else modes


def coupled_modes(model: Model, speed_hz: float = 0.0, n_modes: int = 12,
                  couplings: Couplings = "active", bearings: bool = True,
                  method: Method = "auto") -> Modes:
    """Modes of the whole system at ``speed_hz``, bearings' negative stiffness included,
    checked (:func:`verified`)."""
    M, D, K = system_matrices(model, speed_hz, couplings=couplings, bearings=bearings,
                              sparse=model.is_sparse or _use_sparse(model.n_dof, n_modes,
                                                                    method))
    nr = model.rotor.n_dof
    if speed_hz == 0 and not _any(D):
        return verified(lambda m: undamped_modes(M, K, n_modes, m), M, None, K, method)
    if speed_hz == 0:
        return verified(lambda m: planar_damped_modes(M, D, K, n_modes, rotor_rows=nr,
                                                      method=m), M, D, K, method)
    return verified(lambda m: damped_modes(M, D, K, n_modes, rotor_rows=nr, method=m),
                    M, D, K, method)


@dataclass
class Campbell:
    """Campbell diagram data: frequencies (s, k) against speeds (s,), whirl labels (s, k)."""

    speeds_hz: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    whirl: np.ndarray  # (s, k) of str
    rotor_fraction: np.ndarray | None = None  # (s, k) share of kinetic energy in the rotor
    # estimated relative truncation error of the projected eigenvalues (the change at the
    # top speed from the basis used to the next larger one; None: not estimated)
    truncation_error: float | None = None

    def critical_speeds(self, order: float = 1.0, min_rotor_fraction: float = 0.1
                        ) -> list[tuple[float, str]]:
        """Speeds where a rotor mode crosses the ``order`` x speed line, with its whirl.

        Modes with less than ``min_rotor_fraction`` of their kinetic energy in the rotor
        (a secondary shaft's own modes) are not critical speeds of the rotor, and a mode at
        0 Hz meeting the line at zero speed is none either: rigid-body modes, and real
        eigenvalues (overdamped, or statically unstable: see :attr:`Modes.unstable`).
        """
        f_zero = 1e-9 * max(float(np.max(self.speeds_hz, initial=0.0)), 1.0)
        out = []
        for k in range(self.frequency_hz.shape[1]):
            g = self.frequency_hz[:, k] - order * self.speeds_hz
            f = self.frequency_hz[:, k]
            for i in range(len(g) - 1):
                # the k-th column is the k-th mode by |lambda|: where the number of 0 Hz
                # modes (rigid, overdamped) changes with speed, it jumps to another mode
                # (a free rotor: 0.15 Hz -> 1104 Hz): no crossing of one mode's branch
                lo, hi = min(f[i], f[i + 1]), max(f[i], f[i + 1])
                if lo <= 0 or hi - lo > 0.5 * hi:
                    continue
                if g[i] == 0 or g[i] * g[i + 1] < 0:
                    t = g[i] / (g[i] - g[i + 1]) if g[i] != g[i + 1] else 0.0
                    j = i if t < 0.5 else i + 1
                    if (self.rotor_fraction is not None
                            and self.rotor_fraction[j, k] < min_rotor_fraction):
                        continue
                    sp = self.speeds_hz[i] + t * (self.speeds_hz[i + 1] - self.speeds_hz[i])
                    if sp <= f_zero:
                        continue  # a 0 Hz mode (rigid body, divergent, overdamped) at rest
                    out.append((float(sp), str(self.whirl[j, k])))
        return sorted(out)


def modal_basis(M: np.ndarray, K: np.ndarray, n_basis: int, method: Method = "auto"
                ) -> np.ndarray:
    """The ``n_basis`` lowest undamped modes (n, n_basis), M-orthonormal. With the sparse
    solver the basis is widened by the rest of a degenerate pair it would cut in two."""
    return _modal_basis(M, K, n_basis, method)[1]


def _modal_basis(M, K, n_basis: int, method: Method = "auto") -> tuple[np.ndarray, np.ndarray]:
    n = M.shape[0]
    nb = min(n, n_basis)
    if not _use_sparse(n, nb, method):
        w2, phi = sla.eigh(_dense(K), _dense(M), subset_by_index=[0, nb - 1])
        return w2, phi
    w2, phi = lowest_undamped(M, (K + K.T) / 2, nb + 2)
    while nb < len(w2) and abs(w2[nb] - w2[nb - 1]) <= 1e-8 * max(abs(w2[nb]), 1e-300):
        nb += 1
    return w2[:nb], phi[:, :nb]


def _factor_shifted(M, K, sigma: float):
    """A solver x = (K - sigma M)^-1 b for b (n, c): dense LU or sparse LU."""
    A = K - sigma * M
    if sp.issparse(A):
        lu = sp.linalg.splu(sp.csc_array(A))
        return lu.solve
    lu = sla.lu_factor(_dense(A), check_finite=False)
    return lambda b: sla.lu_solve(lu, b, check_finite=False)


#: augmentation directions of the Campbell basis whose M-norm, after projection out of the
#: basis so far, is below this share of their own are dropped (their effect on a Ritz
#: eigenvalue is of second order, ~1e-8)
NEW_DIRECTION = 1e-6


def _m_orthonormal(M, W: np.ndarray, T: np.ndarray, tol: float | None = None
                   ) -> np.ndarray:
    """The part of ``W`` (n, c) M-orthogonal to the M-orthonormal ``T`` (n, r), itself
    M-orthonormalised: each column scaled to unit M-norm, projected and orthonormalised
    twice (through the eigenvectors of its Gram matrix); directions whose M-norm falls
    below ``tol`` in the first pass (1e-7 in the second) are dropped."""
    tol = NEW_DIRECTION if tol is None else tol
    norms = np.sqrt(np.abs(np.sum(W * (M @ W), axis=0)))
    W = W[:, norms > 0] / norms[norms > 0]
    for floor in (tol, 1e-7):
        W = W - T @ (T.T @ (M @ W))
        gram = W.T @ (M @ W)
        e, U = np.linalg.eigh((gram + gram.T) / 2)
        keep = e > floor**2 * max(e.max(initial=0.0), 1.0 if floor == tol else 1e-300)
        W = W @ (U[:, keep] / np.sqrt(e[keep]))
    return W


def _ritz(M, K, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``T`` rotated to the Ritz modes of (K, M), and their w^2 (rigid: exactly 0)."""
    Kt, Mt = T.T @ (K @ T), T.T @ (M @ T)
    s, U = sla.eigh((Kt + Kt.T) / 2, (Mt + Mt.T) / 2)
    s = np.where(np.abs(s) <= 1e-9 * max(np.abs(s).max(initial=0.0), 1.0), 0.0, s)
    return T @ U, s


def _ritz_levels(M, K, D0, G, n_rest: int, method: Method = "auto"):
    """Successive Campbell bases (T (n, r), s (r,)) of :func:`campbell_basis` for levels
    0, 1, 2, ...: each level adds the static responses to the gyroscopic (and damping)
    forces of the previous level's new vectors; ends when nothing new is added."""
    w2, phi = _modal_basis(M, K, n_rest, method)
    yield _ritz(M, K, phi)
    elastic = w2[w2 > 1e-6 * max(np.abs(w2).max(initial=0.0), 1e-300)]
    sigma = -0.1 * (elastic.min() if elastic.size else 1.0)
    solve = _factor_shifted(M, K, sigma)
    T, last = phi, phi
    while T.shape[1] < M.shape[0]:
        forces = solve(np.concatenate([G @ last] + ([D0 @ last] if _any(D0) else []),
                                      axis=1))
        last = _m_orthonormal(M, forces, T)
        if last.shape[1] == 0:  # nothing above NEW_DIRECTION: take the small ones too
            last = _m_orthonormal(M, forces, T, tol=1e-7)
        if last.shape[1] == 0:
            return
        T = np.concatenate([T, last], axis=1)
        yield _ritz(M, K, T)


def campbell_basis(M, K, D0, G, n_rest: int, method: Method = "auto", levels: int = 2
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Ritz basis T (n, r) and its stiffnesses s (r,), (rad/s)^2, for the Campbell problem
    M q'' + (D0 - Omega G) q' + K q = 0: T^T M T = I and T^T K T = diag(s).

    The ``n_rest`` lowest undamped modes at rest, augmented ``levels`` times with static
    responses to the gyroscopic (and damping) forces, (K - sigma M)^-1 [G V, D0 V] for the
    vectors V added last (the rest modes first; sigma a tenth of the lowest elastic w^2
    below zero, so that rigid-body modes do not make it singular): a Krylov space of
    (K - sigma M)^-1 G, in which the change of a mode with speed lies to high order, where
    more rest modes converge only slowly (case study, 12 modes, 150 Hz: 48 rest modes,
    5e-5 relative; 24 rest modes and 1 level, 32 vectors, 2e-8). The basis is rotated to the
    Ritz modes of (K, M); rigid-body ones (|s| <= 1e-9 max |s|) get s = 0 exactly."""
    basis = None
    for level, basis in enumerate(_ritz_levels(M, K, D0, G, n_rest, method)):  # noqa: B007
        if level == levels:
            break
    assert basis is not None
    return basis


def _basis_modes(s: np.ndarray, Dr: np.ndarray, Gr: np.ndarray, speeds_hz: np.ndarray,
                 n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """(eigenvalues (p, k), basis shapes (p, r, k)) in a Ritz basis: the batched Hermitian
    path for an undamped, statically stable basis, else the batched first-order one."""
    if not np.any(Dr) and np.all(s > 0):
        return _gyroscopic_modes(s, Gr, speeds_hz, n_modes)
    return _damped_batch(s, Dr, Gr, speeds_hz, n_modes)


def _level_change(a: np.ndarray, b: np.ndarray) -> float:
    """Largest relative change of the eigenvalues (1, k) between two bases (0 Hz ones and
    modes found in one basis only count as a change of 1)."""
    a, b = a.ravel(), b.ravel()
    k = min(len(a), len(b))
    if len(a) != len(b):
        return 1.0
    big = np.maximum(np.abs(a[:k]), np.abs(b[:k]))
    d = np.abs(a[:k] - b[:k]) / np.where(big > 0, big, 1.0)
    return float(d.max(initial=0.0))


def adaptive_campbell_basis(M, K, D0, G, n_rest: int, top_speed_hz: float, n_modes: int,
                            tol: float = TRUNCATION_TOL, method: Method = "auto"
                            ) -> tuple[np.ndarray, np.ndarray, float]:
    """The smallest basis of :func:`campbell_basis` (level >= 1) whose ``n_modes``
    eigenvalues at ``top_speed_hz`` (where the gyroscopic terms are largest) move by at
    most ``tol`` relative when the next level is added: (T, s, that change: the estimated
    truncation error). When no level passes, the last (largest) basis is returned with
    its last change, or 0 when it spans every DOF (the projection is then exact)."""
    speed = np.array([float(top_speed_hz)])
    prev, lam_prev, change = None, None, np.inf
    for level, (T, s) in enumerate(_ritz_levels(M, K, D0, G, n_rest, method)):
        Gr, Dr = T.T @ (G @ T), T.T @ (D0 @ T)
        lam = _basis_modes(s, Dr, Gr, speed, n_modes)[0]
        if prev is not None and level >= 2:
            change = _level_change(lam_prev, lam)
            if change <= tol:
                return prev[0], prev[1], change
        prev, lam_prev = (T, s), lam
    assert prev is not None
    exact = prev[0].shape[1] >= M.shape[0] or not np.isfinite(change)
    return prev[0], prev[1], (0.0 if exact else change)


def _gyroscopic_modes(s: np.ndarray, Gr: np.ndarray, speeds_hz: np.ndarray, n_modes: int
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Undamped gyroscopic modes in a Ritz basis (T^T M T = I, T^T K T = diag(s), s > 0):
    (eigenvalues (p, k) j w, w > 0 ascending, rad/s; shapes z (p, r, k) in the basis) at each
    of the p speeds, k = min(n_modes, r).

    With u = sqrt(s) z and v = z' the equations z'' - Omega Gr z' + diag(s) z = 0 read
    x' = A x, A = [[0, S], [-S, Omega Gr]] with S = diag(sqrt(s)): real skew-symmetric, so
    j A is Hermitian and its eigenvalues mu = j lambda are real, in +- pairs; only the k
    negative ones nearest 0 are computed (LAPACK zheevx, speed by speed: with threaded BLAS
    on a loaded machine the batched numpy.linalg.eigh was up to 100x slower). lambda =
    -j mu, Im lambda > 0 for mu < 0."""
    r = len(s)
    k = min(n_modes, r)
    Sq = np.sqrt(s)
    Gs = (Gr - Gr.T) / 2
    H = np.zeros((len(speeds_hz), 2 * r, 2 * r), dtype=complex)
    H[:, :r, r:] = 1j * np.diag(Sq)
    H[:, r:, :r] = -1j * np.diag(Sq)
    H[:, r:, r:] = 1j * TWO_PI * speeds_hz[:, None, None] * Gs[None]
    w = np.zeros((len(speeds_hz), k))
    Z = np.zeros((len(speeds_hz), r, k), dtype=complex)
    for i, h in enumerate(H):
        # ascending, the spectrum is +-symmetric: the k negative ones nearest 0 are r-k..r-1
        mu, V = sla.eigh(h, subset_by_index=[r - k, r - 1], driver="evx",
                         check_finite=False)
        w[i] = -mu[::-1]
        Z[i] = V[:r, ::-1] / Sq[:, None]
    return 1j * w, Z


def _damped_batch(s: np.ndarray, Dr: np.ndarray, Gr: np.ndarray, speeds_hz: np.ndarray,
                  n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """Damped (or rigid, or unstable) modes in a Ritz basis (T^T M T = I, T^T K T = diag(s)):
    eigenvalues (p, n_modes) rad/s and basis shapes (p, r, n_modes), as
    :func:`damped_modes` selects, sorts and zeroes them (one of each pair, rigid-body ones
    exactly 0), every speed's first-order matrix [[0, I], [-diag(s), -(Dr - Omega Gr)]]
    solved in one batched call; columns past the modes found are 0."""
    r = len(s)
    A = np.zeros((len(speeds_hz), 2 * r, 2 * r))
    A[:, :r, r:] = np.eye(r)
    A[:, r:, :r] = -np.diag(s)
    A[:, r:, r:] = -(Dr[None] - TWO_PI * speeds_hz[:, None, None] * Gr[None])
    lam_all, V_all = np.linalg.eig(A)
    Kr = np.diag(s)
    lam = np.zeros((len(speeds_hz), n_modes), dtype=complex)
    Z = np.zeros((len(speeds_hz), r, n_modes), dtype=complex)
    for i in range(len(speeds_hz)):
        lk, Vk = _one_of_each_pair(lam_all[i], V_all[i, :r], n_modes)
        Vk = Vk / np.linalg.norm(Vk, axis=0, keepdims=True)
        lam[i, :len(lk)] = np.where(_rigid_mask(lk, Vk, Kr), 0j, lk)
        Z[i, :, :len(lk)] = Vk
    return lam, Z


def _whirl_labels(V: np.ndarray, tol: float = 0.1) -> np.ndarray:
    """:func:`whirl_direction` of each rotor shape V[..., :, j] (4 DOF per node), (..., k)."""
    Xc, Yc = V[..., X::4, :], V[..., Y::4, :]
    rf = np.sum(np.abs(Xc + 1j * Yc) ** 2, axis=-2)
    rb = np.sum(np.abs(Xc - 1j * Yc) ** 2, axis=-2)
    tot = rf + rb
    sgn = np.where(tot > 0, (rf - rb) / np.where(tot > 0, tot, 1.0), 0.0)
    return np.where(sgn > tol, "forward", np.where(sgn < -tol, "backward", "planar"))


def campbell(model: Model, speeds_hz: np.ndarray, n_modes: int = 12,
             couplings: Couplings = "active", bearings: bool = True,
             n_basis: int | None = None, method: Method = "auto") -> Campbell:
    """Damped natural frequencies of the coupled system at each speed (Campbell diagram).

    By default (``n_basis`` None) the speed-dependent eigenproblem is solved in the Ritz
    basis of :func:`campbell_basis` (2 n_modes rest modes and their static gyroscopic and
    damping corrections), into which M, C, G and K are projected once. The basis grows
    level by level until the eigenvalues at the top speed change by at most
    TRUNCATION_TOL (:func:`adaptive_campbell_basis`; the change is kept as
    ``truncation_error``). All speeds are then solved in one batched call: as a Hermitian
    problem for an undamped model whose basis stiffnesses are all positive
    (:func:`_gyroscopic_modes`), else as the first-order problem (:func:`_damped_batch`).
    ``n_basis`` > 0: the basis of the ``n_basis`` lowest rest modes alone (slower to
    converge), solved speed by speed; ``n_basis=0`` solves the full problem at each speed.
    Rigid-body basis modes keep exactly zero stiffness in the projection, so they stay at
    0 Hz.
    tests/test_modal.py checks the projected frequencies against the full ones (1e-6)."""
    speeds_hz = np.asarray(speeds_hz, dtype=float)
    n = model.n_dof
    n_rest = min(n, 2 * n_modes)
    nb = n if n_basis == 0 else min(n, n_basis or n_rest)
    large = model.is_sparse or _use_sparse(n, nb, method)
    M, D0, K = system_matrices(model, 0.0, couplings=couplings, bearings=bearings,
                               sparse=large)
    G = model.sparse("G") if large else model.dense("G")
    nr = model.rotor.n_dof
    if n_basis is None and n_rest < n and len(speeds_hz):
        top = float(np.abs(speeds_hz).max())
        phi, s, change = adaptive_campbell_basis(M, K, D0, G, n_rest, top, n_modes,
                                                 method=method)
        Gr, Dr = phi.T @ (G @ phi), phi.T @ (D0 @ phi)
        Mrot = phi[:nr].T @ (_sub(M, slice(0, nr), slice(0, nr)) @ phi[:nr])
        lam, Z = _basis_modes(s, Dr, Gr, speeds_hz, n_modes)
        out = _campbell_result(speeds_hz, n_modes, lam, Z, phi[:nr], Mrot)
        out.truncation_error = change
        return out
    if nb < n:
        w2, phi = _modal_basis(M, K, nb, method)
        Mr, Kr, Dr, Gr = (phi.T @ X @ phi for X in (M, K, D0, G))
        rigid = np.abs(w2) < 1e-9 * max(np.abs(w2).max(), 1.0)
        Kr[rigid, :] = 0.0
        Kr[:, rigid] = 0.0
        Mrot = phi[:nr].T @ _sub(M, slice(0, nr), slice(0, nr)) @ phi[:nr]
    else:
        phi, Mr, Kr, Dr, Gr = np.eye(n), _dense(M), _dense(K), _dense(D0), _dense(G)
        Mrot = phi[:nr].T @ _sub(M, slice(0, nr), slice(0, nr)) @ phi[:nr]
    F = np.zeros((len(speeds_hz), n_modes))
    Z = np.zeros_like(F)
    R = np.zeros_like(F)
    W = np.full(F.shape, "planar", dtype=object)
    for i, sp_ in enumerate(speeds_hz):
        m = damped_modes(Mr, Dr - TWO_PI * sp_ * Gr, Kr, n_modes, method="dense")
        rotor_shapes = phi[:nr] @ m.shapes
        k = len(m.frequency_hz)
        F[i, :k], Z[i, :k] = m.frequency_hz, m.damping_ratio
        W[i, :k] = [whirl_direction(rotor_shapes[:, j]) for j in range(k)]
        q = m.shapes
        total = np.real(np.sum(q.conj() * (Mr @ q), axis=0))
        R[i, :k] = np.real(np.sum(q.conj() * (Mrot @ q), axis=0)) / total
        W[i, :k][R[i, :k] < NO_ROTOR] = "none"
    return Campbell(speeds_hz, F, Z, W.astype(str), R)


def _campbell_result(speeds_hz: np.ndarray, n_modes: int, lam: np.ndarray, Z: np.ndarray,
                     phi_rotor: np.ndarray, Mrot: np.ndarray) -> Campbell:
    """Campbell data from eigenvalues lam (p, k) rad/s and M-normalisable basis shapes
    Z (p, r, k) (the basis M-orthonormal): frequencies, damping ratios, whirl of the rotor
    part phi_rotor @ z, and the rotor's share of kinetic energy z^H Mrot z / z^H z."""
    p, k = lam.shape
    F = np.zeros((p, n_modes))
    zeta = np.zeros_like(F)
    R = np.zeros_like(F)
    F[:, :k] = np.abs(lam.imag) / TWO_PI
    mag = np.abs(lam)
    zeta[:, :k] = np.where(mag > 0, -lam.real / np.where(mag > 0, mag, 1.0), 0.0)
    total = np.real(np.sum(Z.conj() * Z, axis=1))
    found = total > 0  # columns past the modes found stay 0 Hz, 'planar'
    R[:, :k] = np.real(np.sum(Z.conj() * (Mrot @ Z), axis=1)) / np.where(found, total, 1.0)
    W = np.full(F.shape, "planar", dtype=object)
    W[:, :k] = np.where(found, _whirl_labels(phi_rotor @ Z), "planar")
    W[:, :k][found & (R[:, :k] < NO_ROTOR)] = "none"
    return Campbell(speeds_hz, F, zeta, W.astype(str), R)
