"""Modal basis of the mechanical structure for the time-domain engine.

The undamped modes of (K, M) of the structure alone (members, supports, active couplings; no
magnetic bearings, whose nonlinear forces act through ``Bf``) are found separately for each
uncoupled block of DOFs (each member's x-z and y-z planes when nothing couples them), so that
degenerate modes (x and y, shaft 1 and shaft 2) do not mix and the projected damping and
gyroscopic matrices stay sparse. Modes are M-orthonormal: Phi^T M Phi = I.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

TWO_PI = 2.0 * np.pi


@dataclass
class ModalBasis:
    """Retained modes and the projected matrices (r = number of modes).

    phi (n, r) M-orthonormal shapes; freq_hz (r,) undamped natural frequencies; Kr, Cr, Gr
    (r, r) = Phi^T {K, C, G} Phi (Kr diagonal unless K is not symmetric).
    """

    phi: np.ndarray
    freq_hz: np.ndarray
    Kr: np.ndarray
    Cr: np.ndarray
    Gr: np.ndarray

    @property
    def r(self) -> int:
        return self.phi.shape[1]


def blocks(M: np.ndarray, K: np.ndarray, C: np.ndarray, G: np.ndarray) -> list[np.ndarray]:
    """Groups of DOFs that M, K and C do not couple (G may couple them: it is projected)."""
    pattern = (np.abs(M) + np.abs(K) + np.abs(K.T) + np.abs(C) + np.abs(C.T)) > 0
    n_comp, labels = connected_components(csr_matrix(pattern), directed=False)
    return [np.where(labels == c)[0] for c in range(n_comp)]


def modal_basis(M: np.ndarray, K: np.ndarray, C: np.ndarray, G: np.ndarray, *,
                f_max_hz: float | None = 3000.0, n_modes: int | None = None) -> ModalBasis:
    """The undamped modes of (sym(K), M) below ``f_max_hz`` (all if None), lowest first.

    ``n_modes`` caps the count. K, C, G (n, n) are projected as they are (a non-symmetric K,
    e.g. cross-coupled stiffness, gives a non-diagonal Kr).
    """
    n = M.shape[0]
    Ks = 0.5 * (K + K.T)
    w2_all, phi_all = [], []
    for g in blocks(M, K, C, G):
        w2, ph = sla.eigh(Ks[np.ix_(g, g)], M[np.ix_(g, g)])
        full = np.zeros((n, len(w2)))
        full[g] = ph
        w2_all.append(w2)
        phi_all.append(full)
    w2 = np.concatenate(w2_all)
    phi = np.concatenate(phi_all, axis=1)
    f = np.sqrt(np.clip(w2, 0.0, None)) / TWO_PI
    order = np.argsort(f, kind="stable")
    if f_max_hz is not None:
        order = order[f[order] <= f_max_hz]
    if n_modes is not None:
        order = order[:n_modes]
    if len(order) == 0:
        raise ValueError(f"no mode below f_max_hz = {f_max_hz} Hz")
    phi = phi[:, order]
    # a sign convention so that results do not depend on the eigensolver's choice
    big = np.argmax(np.abs(phi), axis=0)
    phi = phi * np.sign(phi[big, np.arange(phi.shape[1])])

    def proj(X: np.ndarray) -> np.ndarray:
        P = phi.T @ X @ phi
        P[np.abs(P) < 1e-12 * max(np.abs(P).max(), 1e-300)] = 0.0
        return P

    # Phi^T sym(K) Phi = diag(w^2) exactly; only a non-symmetric part adds off-diagonal terms
    Kr = np.diag(np.clip(w2[order], 0.0, None))
    if np.any(K != K.T):
        Kr = Kr + proj(K - Ks)
    return ModalBasis(phi, f[order], Kr, proj(C), proj(G))
