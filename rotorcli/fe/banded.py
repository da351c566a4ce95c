"""Direct solves of a frequency sweep Z(w) q = b with Z(w) = sum_i c_i(w) A_i, in band form.

A finite-element model's matrices are banded once its DOFs are ordered along the shafts:
each element couples two neighbouring nodes (8 DOFs), couplings and bearings join a rotor
node to a shaft node near it. The reverse Cuthill-McKee ordering of the matrices' joint
pattern finds such an ordering; Z(w) is then factored by LAPACK's banded LU with partial
pivoting (zgbsv) at O(n b^2) per frequency (b the bandwidth, ~8-16 for the bundled rigs)
instead of O(n^3) for a dense LU: 1000 frequencies of the 176-DOF case study in tens of
milliseconds. The solution is a direct, backward-stable solve, as accurate as the dense one.

Units are the caller's: the A_i as assembled (SI), the coefficients c_i(w) (e.g. 1, j w,
-w^2), right-hand sides in N; solutions in m.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg.lapack as lapack
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ..errors import CheckFailed

#: above this bandwidth share (kl + ku) / n a dense LU is about as fast (4 n b^2 against
#: 2 n^3 / 3 flop for kl = ku = b)
MAX_BAND_SHARE = 0.5


def _pattern(mats) -> sp.csr_array:
    """Joint sparsity pattern (n, n) of the matrices, symmetrised, as a 0/1 CSR array."""
    total = None
    for A in mats:
        P = sp.csr_array(abs(sp.csr_array(A)) > 0, dtype=float)
        total = P if total is None else total + P
    assert total is not None
    return sp.csr_array((total + total.T) > 0, dtype=float)


def ordering(mats) -> tuple[np.ndarray, int, int]:
    """(permutation (n,), lower bandwidth kl, upper bandwidth ku) of the matrices' joint
    pattern in reverse Cuthill-McKee order: A[perm][:, perm] is banded."""
    P = _pattern(mats)
    perm = np.asarray(reverse_cuthill_mckee(P, symmetric_mode=True), dtype=np.int64)
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    c = P.tocoo()
    d = inv[c.row] - inv[c.col]
    kl = int(max(d.max(initial=0), 0))
    ku = int(max(-d.min(initial=0), 0))
    return perm, kl, ku


def to_band(A, perm: np.ndarray, kl: int, ku: int) -> np.ndarray:
    """A[perm][:, perm] in LAPACK gbsv storage (2 kl + ku + 1, n): row kl + ku + i - j,
    column j holds entry (i, j); the top kl rows are the LU's fill-in space."""
    c = sp.coo_array(sp.csr_array(A)[perm][:, perm])
    nz = c.data != 0  # stored zeros may lie outside the band of the pattern
    c = sp.coo_array((c.data[nz], (c.row[nz], c.col[nz])), shape=c.shape)
    n = A.shape[0]
    ab = np.zeros((2 * kl + ku + 1, n), dtype=np.result_type(c.data.dtype, float))
    ab[kl + ku + c.row - c.col, c.col] = c.data
    return ab


class BandedSweep:
    """Z(w) = sum_i c_i A_i for many coefficient sets, solved in band form.

    ``mats``: the A_i (n, n), dense or sparse. :attr:`useful` is False when the reordered
    bandwidth is too wide for the band form to pay (callers then solve densely)."""

    def __init__(self, mats) -> None:
        self.n = mats[0].shape[0]
        self.perm, self.kl, self.ku = ordering(mats)
        self.inv = np.empty_like(self.perm)
        self.inv[self.perm] = np.arange(self.n)
        self.bands = np.stack([to_band(A, self.perm, self.kl, self.ku).astype(complex)
                               for A in mats])  # (m, 2 kl + ku + 1, n)

    def cost(self) -> float:
        """n kl (kl + ku): the multiply-adds of one banded LU, roughly."""
        return float(self.n * max(self.kl, 1) * (self.kl + self.ku + 1))

    @property
    def useful(self) -> bool:
        return self.kl + self.ku <= MAX_BAND_SHARE * self.n

    def solve(self, coefs: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Solutions q (s, n) of (sum_i coefs[k, i] A_i) q = rhs[k] for each of the s rows;
        ``coefs`` (s, m), ``rhs`` (s, n). CheckFailed where Z is exactly singular."""
        coefs = np.asarray(coefs, dtype=complex)
        rhs = np.asarray(rhs, dtype=complex)[:, self.perm]
        out = np.empty((len(coefs), self.n), dtype=complex)
        for k in range(len(coefs)):  # Z(w) in band form, then one banded LU each
            # elementwise (a BLAS product here is slow with threaded BLAS on a busy machine)
            ab = coefs[k, 0] * self.bands[0]
            for i in range(1, len(self.bands)):
                ab += coefs[k, i] * self.bands[i]
            _, _, x, info = lapack.zgbsv(self.kl, self.ku, ab, rhs[k][:, None],
                                         overwrite_ab=1, overwrite_b=1)
            if info != 0:
                raise CheckFailed(f"banded solve: the dynamic stiffness is singular "
                                  f"(LAPACK zgbsv info {info})")
            out[k] = x[:, 0]
        return out[:, self.inv]
