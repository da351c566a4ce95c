"""Frequency sweeps of a large model in a reduced basis, checked against the full equations.

A 4,000-DOF model's unbalance response over 1,000 speeds, solved directly, is 1,000 sparse
LU factorisations per coupling state; its receptance singular values over 600 frequencies
need the receptance's largest singular value at each. Here both are solved by Galerkin
projection on a basis V (n, r), r ~ 50-150, that holds the rest modes up to a few times the
sweep's top frequency and exact solutions at a few frequencies, enriched until every point
of the sweep passes its check:

* unbalance response q(w) = Z(w)^-1 w^2 f, Z(w) = K + j w C - j w^2 G - w^2 M (synchronous:
  Omega = w): the residual r = Z V y - w^2 f of every speed is computed exactly (through a
  QR factorisation of [K V, C V, G V, M V, f], not by squaring) and the normwise backward
  error ||r|| / (||Z|| ||V y|| + ||w^2 f||) must be <= ``tol`` (1e-12): the reduced solution
  then solves the model's equations as closely as a direct solve, up to that factor;
* singular values: the Galerkin receptance's largest singular value s_r and its force
  direction g are checked at a few dozen frequencies against the exact gain ||E Z^-1 g||
  (a lower bound of the true value, exact to second order in the error of g); where they
  differ by more than ``tol`` the exact response to g is added to the basis. Between the
  check frequencies the values are not checked one by one.

Units: M kg, C N s/m, G (x Omega) N s/m, K N/m, forces N, responses m; w in rad/s.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spl

from ..errors import CheckFailed
from .sparse import csr, lowest_undamped

MAX_BASIS = 400


def rest_basis(M, K, w_max: float, n_min: int = 48) -> np.ndarray:
    """Euclidean-orthonormal basis (n, r) of the lowest undamped modes, at least ``n_min``
    and up to 4 ``w_max`` rad/s (MAX_BASIS at most)."""
    n = M.shape[0]
    k = min(n_min, n - 2)
    while True:
        w2, phi = lowest_undamped(M, (K + K.T) / 2, k)
        if np.sqrt(max(w2[-1], 0.0)) >= 4 * w_max or k >= min(MAX_BASIS, n - 2):
            return np.linalg.qr(phi)[0]
        k = min(2 * k, MAX_BASIS, n - 2)


def _extend(V: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """V with the real and imaginary parts of ``cols`` (n, c) appended, orthonormalised
    twice (classical Gram-Schmidt); directions already in V are dropped."""
    new = np.concatenate([cols.real, cols.imag], axis=1)
    size = np.linalg.norm(new, axis=0)
    new = new[:, size > 0] / size[size > 0]
    for _ in range(2):
        new = new - V @ (V.T @ new)
    q, r = np.linalg.qr(new)
    q = q[:, np.abs(np.diag(r)) > 1e-13]  # drop what V (or the other columns) already spans
    if q.shape[1] == 0:
        return V
    q = q - V @ (V.T @ q)
    return np.concatenate([V, np.linalg.qr(q)[0]], axis=1)


class Sweep:
    """Z(w) = K + j w C - j w^2 ``g_scale`` G - w^2 M and its Galerkin projections.

    ``g_scale``: 1 for synchronous forcing (the spin speed is the forcing frequency), 0 when
    the spin speed is fixed and already in C (``C`` then holds C - Omega G)."""

    def __init__(self, M, C, G, K, g_scale: float):
        self.M, self.C, self.G, self.K = (csr(A) for A in (M, C, G, K))
        self.g = g_scale
        self.norms = [spl.norm(A, 1) for A in (self.K, self.C, self.G, self.M)]

    def Z(self, w: float) -> sp.csc_array:
        return (self.K + 1j * w * self.C - 1j * w * w * self.g * self.G
                - w * w * self.M).tocsc()

    def solve(self, w: float, rhs: np.ndarray) -> np.ndarray:
        """Exact Z(w)^-1 rhs (n,) or (n, c)."""
        return spl.splu(self.Z(w)).solve(np.asarray(rhs, dtype=complex))

    def reduced(self, V: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Zr(w) = V^T Z(w) V for every w, (s, r, r) complex."""
        Kr, Cr, Gr, Mr = (V.T @ (A @ V) for A in (self.K, self.C, self.G, self.M))
        w = w[:, None, None]
        return Kr[None] + 1j * w * Cr[None] - 1j * w**2 * self.g * Gr[None] - w**2 * Mr[None]

    def z_norm(self, w: np.ndarray) -> np.ndarray:
        nk, nc, ng, nm = self.norms
        return nk + w * nc + w**2 * self.g * ng + w**2 * nm


def unbalance(sweep: Sweep, f: np.ndarray, w: np.ndarray, V0: np.ndarray,
              tol: float = 1e-12, max_iter: int = 30) -> np.ndarray:
    """Responses q(w) = Z(w)^-1 w^2 f, (s, n) complex m, each with backward error <= ``tol``.

    ``f`` (n,) complex force per unit w^2 (N s^2); ``V0`` (n, r) starting basis."""
    w = np.asarray(w, dtype=float)
    live = w > 0  # at w = 0 the force m e w^2 is 0 and so is the response
    out = np.zeros((len(w), len(f)), dtype=complex)
    if not live.any():
        return out
    wl = w[live]
    picks = np.unique(np.quantile(np.arange(len(wl)), [0.0, 0.5, 1.0]).astype(int))
    V = _extend(V0, np.stack([sweep.solve(wl[i], f) for i in picks], axis=1))
    for _ in range(max_iter):
        Y = np.linalg.solve(sweep.reduced(V, wl), (V.T @ f)[None, :, None] * wl[:, None, None]**2)
        Y = Y[..., 0]  # (s, r)
        eta = _backward_errors(sweep, V, f, wl, Y)
        if eta.max() <= tol:
            out[live] = Y @ V.T
            return out
        worst = _worst(eta, 3)
        V = _extend(V, np.stack([sweep.solve(wl[i], f) for i in worst], axis=1))
        if V.shape[1] > MAX_BASIS + 100:
            break
    raise CheckFailed(f"unbalance response: the reduced basis did not converge (backward "
                      f"error {eta.max():.1e} > {tol:.0e} with {V.shape[1]} vectors)")


def _backward_errors(sweep: Sweep, V, f, w, Y) -> np.ndarray:
    """||Z V y - w^2 f|| / (||Z|| ||y|| + w^2 ||f||) for every speed, exactly: the residual is
    W c(w) with W = [K V, C V, G V, M V, Re f, Im f] real, and ||W c|| = ||T c||, W = Q T."""
    W = np.concatenate([sweep.K @ V, sweep.C @ V, sweep.G @ V, sweep.M @ V,
                        f.real[:, None], f.imag[:, None]], axis=1)
    T = sla.qr(W, mode="r", overwrite_a=True)[0][: W.shape[1]]
    w_ = w[:, None]
    c = np.concatenate([Y, 1j * w_ * Y, -1j * w_**2 * sweep.g * Y, -(w_**2) * Y,
                        -(w_**2), -1j * w_**2], axis=1)  # (s, 4 r + 2)
    resid = np.linalg.norm(c @ T.T, axis=1)
    denom = sweep.z_norm(w) * np.linalg.norm(Y, axis=1) + w**2 * np.linalg.norm(f)
    return resid / denom


def _worst(err: np.ndarray, k: int) -> list[int]:
    """Up to ``k`` indices of the largest errors, each a separate peak (not neighbours)."""
    out: list[int] = []
    for i in np.argsort(err)[::-1]:
        if err[i] <= 0 or len(out) == k:
            break
        if all(abs(int(i) - j) > 2 for j in out):
            out.append(int(i))
    return out


def max_singular(sweep: Sweep, rows: np.ndarray, w: np.ndarray, V0: np.ndarray,
                 tol: float = 1e-8, n_check: int = 24, max_iter: int = 4,
                 per_iter: int = 4) -> tuple[np.ndarray, float]:
    """(largest singular value of the rows ``rows`` of Z(w)^-1 at each w (f,), the largest
    relative gap found at the check frequencies).

    From the Galerkin receptance in the basis V0, checked at ``n_check`` frequencies spread
    over the sweep and at its peak: there the exact gain ||E Z^-1 g|| of the reduced
    singular direction g (a lower bound of the true value, exact to second order in the
    error of g) must agree within ``tol``; where it does not, Z^-1 g of the ``per_iter``
    worst joins the basis and all is redone, ``max_iter`` times at most."""
    w = np.asarray(w, dtype=float)
    V = V0
    s_r, _ = _reduced_sv(sweep, V, rows, w)
    spread = np.linspace(0, len(w) - 1, n_check).astype(int)
    for it in range(max_iter):
        # the check frequencies, and the sweep's peak: only they are solved in the loop
        check = np.unique(np.concatenate([spread, [int(np.argmax(s_r))]]))
        s_c, d_c = _reduced_sv(sweep, V, rows, w[check])
        exact = {int(i): sweep.solve(w[i], V @ d_c[j]) for j, i in enumerate(check)}
        gain = np.array([np.linalg.norm(exact[int(i)][rows]) for i in check])
        gap = np.abs(1.0 - s_c / gain)
        if gap.max() <= tol or it == max_iter - 1:
            break
        bad = [int(check[j]) for j in _worst(np.where(gap > tol, gap, 0.0), per_iter)]
        V = _extend(V, np.stack([exact[i] for i in bad], axis=1))
        s_r, _ = _reduced_sv(sweep, V, rows, w)
    return s_r, float(gap.max())


def _reduced_sv(sweep: Sweep, V, rows, w) -> tuple[np.ndarray, np.ndarray]:
    """(largest singular value of E V Zr(w)^-1 V^T, (f,); its unit force direction in the
    basis, d (f, r): the force is V d)."""
    Q, R = np.linalg.qr(V[rows])  # E V = Q R; sigma(E V Zr^-1 V^T) = sigma(R Zr^-1)
    Zr = sweep.reduced(V, w)
    H = R[None] @ np.linalg.inv(Zr)  # (f, r, r)
    _, s, vh = np.linalg.svd(H)
    return s[:, 0], vh[:, 0, :].conj()
