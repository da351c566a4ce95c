"""One first-order recursion per mode, compiled: the inner loop of the diagnosis' record
simulations (:func:`rotorcli.diagnose.residual._dsim`).

In the eigenvector basis of a sampled system x[k+1] = Phi x[k] + w[k], each mode j is the
scalar recursion z_j[k+1] = lam_j z_j[k] + q_j[k], z_j[0] = 0. :func:`modal_filter` runs
all the modes in one compiled call (numba, cached on disk); it does, number for number,
what ``scipy.signal.lfilter([0, 1], [1, -lam_j], q_j)`` does for each mode (the direct
form II transposed with b0 = 0, b1 = 1, a1 = -lam_j: y[k] = s, s = q[k] + lam_j y[k]), in
real arithmetic for a real lam_j, so the results are the same bit for bit without a
Python call per mode.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def modal_filter(lam: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(r, N) complex: z[j, 0] = 0, z[j, k] = lam[j] z[j, k-1] + q[j, k-1], for each of the
    r modes' eigenvalues ``lam`` (r,) complex and inputs ``q`` (r, N) complex; a real
    lam[j] (zero imaginary part) uses q[j].real and gives a real row."""
    r, n = q.shape
    z = np.empty((r, n), dtype=np.complex128)
    for j in range(r):
        lj = lam[j]
        if lj.imag == 0.0:
            lr = lj.real
            yr = 0.0
            for k in range(n):
                z[j, k] = yr
                yr = q[j, k].real + lr * yr
        else:
            y = 0j
            for k in range(n):
                z[j, k] = y
                y = q[j, k] + lj * y
    return z
