"""Sparse shift-invert eigensolvers for the lowest modes of large models.

The dense solvers of :mod:`rotorcli.fe.modal` compute every eigenvalue, O(n^3): fine for the
bundled rigs (100-176 DOFs), minutes for a 1,000-element rotor (4,000 DOFs). Here ARPACK
(Lanczos / Arnoldi) finds only the ``k`` eigenvalues nearest a shift ``sigma`` just below
zero, through one sparse LU factorisation: the undamped pencil K phi = w^2 M phi
(:func:`lowest_undamped`) and the quadratic problem (lambda^2 M + lambda D + K) x = 0 of the
damped, gyroscopic system in its first-order form (:func:`lowest_damped`). The shift sits
below zero so that rigid-body modes (K singular) and statically unstable modes (w^2 < 0,
real lambda > 0) are found like any other mode nearest zero.

Matrices may be dense or scipy.sparse; SI units as in :mod:`rotorcli.fe.assembly`.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl

from ..errors import CheckFailed

#: above this many DOFs the modal analysis uses the sparse solvers of this module
DENSE_MAX_DOF = 200
#: shift of the undamped pencil, relative to the largest diagonal ratio K_ii / M_ii
SHIFT_REL = 1e-12


def csr(A) -> sp.csr_array:
    """``A`` (dense or sparse) as a CSR array."""
    return A.tocsr() if sp.issparse(A) else sp.csr_array(A)


def lambda_max_estimate(M, K) -> float:
    """An estimate of the largest w^2 of K phi = w^2 M phi, (rad/s)^2: max K_ii / M_ii.

    For finite elements it is within a small factor of the largest eigenvalue; it sets the
    round-off floor of the eigenvalues (a rigid-body mode comes out at about eps times it).
    """
    km = np.abs(csr(K).diagonal())
    mm = np.abs(csr(M).diagonal())
    ok = mm > 0
    if not np.any(ok):
        return 1.0
    return float(max(np.max(km[ok] / mm[ok]), 1e-300))


def _factor(A) -> spl.SuperLU | None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # MatrixRankWarning: we test for singularity below
        try:
            lu = spl.splu(sp.csc_array(A))
        except RuntimeError:  # "Factor is exactly singular"
            return None
    diag = lu.U.diagonal()
    if not np.all(np.isfinite(diag)) or np.any(diag == 0):
        return None
    return lu


def shifted_lu(make, shift: float, what: str) -> tuple[spl.SuperLU, float]:
    """LU of ``make(s)`` for s = ``shift``, or a shift 10x, 100x ... larger if it is singular
    (the shift happens to sit on an eigenvalue). Returns (lu, the shift used)."""
    s = shift
    for _ in range(6):
        lu = _factor(make(s))
        if lu is not None:
            return lu, s
        s *= 10.0
    raise CheckFailed(f"{what}: the shifted matrix is singular for every shift tried; the "
                      "model's stiffness or mass matrix is degenerate")


def start_vector(n: int) -> np.ndarray:
    """The Lanczos/Arnoldi start vector (n,): seeded, so that a model's modes do not depend on
    what ARPACK solved before in the same process (its own start vector comes from a
    generator whose state carries over from call to call)."""
    return np.random.default_rng(0).standard_normal(n)


def lowest_undamped(M, K, k: int, shift: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` eigenvalues w^2 (rad/s)^2 of K phi = w^2 M phi nearest -shift, ascending, and
    their M-orthonormal shapes (n, k). ``shift`` > 0 (default SHIFT_REL x lambda_max)."""
    Ms, Ks = csr(M), csr(K)
    n = Ms.shape[0]
    k = min(k, n - 1)
    s0 = shift if shift is not None else SHIFT_REL * lambda_max_estimate(Ms, Ks)
    lu, s = shifted_lu(lambda s: Ks + s * Ms, s0, "undamped modes")
    op = spl.LinearOperator((n, n), matvec=lu.solve, dtype=float)
    try:
        w2, phi = spl.eigsh(Ks, k=k, M=Ms, sigma=-s, which="LM", OPinv=op, tol=0.0,
                            ncv=min(n, max(2 * k + 1, k + 20)), v0=start_vector(n))
    except spl.ArpackError as exc:
        raise CheckFailed(f"undamped modes: the Lanczos iteration did not converge ({exc})"
                          ) from None
    order = np.argsort(w2)
    w2, phi = w2[order], phi[:, order]
    norms = np.sqrt(np.abs(np.einsum("ij,ij->j", phi, Ms @ phi)))
    return w2, phi / norms


def lowest_damped(M, D, K, k: int, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` eigenvalues lambda (rad/s) of (lambda^2 M + lambda D + K) x = 0 nearest the
    real shift ``sigma`` (< 0) and their shapes x (n, k), both conjugates of each pair.

    Shift-invert of the linearisation A z = lambda B z, A = [[0, I], [-K, -D]],
    B = [[I, 0], [0, M]], z = [x, lambda x]: (A - sigma B)^-1 B [a, b] needs one solve with
    P(sigma) = sigma^2 M + sigma D + K, factorised once.
    """
    Ms, Ds, Ks = csr(M), csr(D), csr(K)
    n = Ms.shape[0]
    k = min(k, 2 * n - 2)
    lu, s = shifted_lu(lambda s: (s * s) * Ms - s * Ds + Ks, -sigma, "damped modes")
    sig = -s
    DsM = Ds + sig * Ms

    def matvec(z: np.ndarray) -> np.ndarray:
        z = np.asarray(z).ravel()
        a, b = z[:n], Ms @ z[n:]
        u = -lu.solve(np.asarray(b + DsM @ a, dtype=float)) if np.isrealobj(z) else \
            -(lu.solve(np.real(b + DsM @ a)) + 1j * lu.solve(np.imag(b + DsM @ a)))
        return np.concatenate([u, a + sig * u])

    op = spl.LinearOperator((2 * n, 2 * n), matvec=matvec, dtype=float)
    try:
        nu, Z = spl.eigs(op, k=k, which="LM", tol=0.0, maxiter=300,
                         ncv=min(2 * n, max(2 * k + 1, k + 20)), v0=start_vector(2 * n))
    except spl.ArpackNoConvergence as exc:
        # a cluster of nearly equal real eigenvalues (heavily overdamped modes) can stall the
        # last few: keep the converged ones when they are most of what was asked for
        nu, Z = exc.eigenvalues, exc.eigenvectors
        if len(nu) < k // 2:
            raise CheckFailed(f"damped modes: the Arnoldi iteration did not converge ({exc})"
                              ) from None
    except spl.ArpackError as exc:
        raise CheckFailed(f"damped modes: the Arnoldi iteration failed ({exc})") from None
    lam = sig + 1.0 / nu
    return lam, Z[:n]


def count_below(M, K, shift: float) -> int:
    """Number of eigenvalues w^2 of K phi = w^2 M phi below -``shift`` (Sylvester's law of
    inertia: the negative pivots of an LDL^T factorisation of K + shift M, here SuperLU in
    symmetric mode without pivoting). With a small shift: the statically unstable modes."""
    A = sp.csc_array(csr(K) + shift * csr(M))
    A = (A + A.T) / 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lu = spl.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                      options={"SymmetricMode": True})
    return int(np.sum(lu.U.diagonal() < 0))
