"""The denominator of a per-channel relative error, shared by every stage.

A relative error ``e_k = error_k / size_k`` divides by the size of channel k's reference: a
transfer function's peak over a band, a static gain, a measured signal's RMS. A channel whose
reference is zero or round-off then reads its own round-off as a 100 % error: the x -> y
channels of an isotropic rotor at standstill are exact zeros, or 1e-11 .. 1e-9 of the direct
peak depending on the BLAS, and ``|0 - 1e-9| / 1e-9 = 1``. So every stage divides by

    scale_k = max(size_k, floor * max_j size_j)

the larger of the channel's own size and a stated fraction ``floor`` of the largest channel's
(of the same matrix or record). A channel of at least ``floor`` x the largest is judged on its
own size, as before; a smaller one (structurally zero, or too small to matter) has its error
measured against ``floor`` x the largest. Either way an error of ``x`` times the largest
channel's size reads as at least ``x`` (a wrong channel is never hidden), and round-off of
``eps`` times the largest reads as at most ``eps / floor``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

# Transfer matrices (frequency responses, static gains): 1e-3 of the matrix's largest peak.
# The full-order reference itself is trusted to 1e-6 of that peak (reduce's check of the
# eigenvector FRF against direct solves; it agrees to ~1e-8): reference noise at that level
# reads as <= 0.1 %, 20 x below the 2 % reduction acceptance, while any channel carrying
# >= 0.1 % of the matrix's response is still judged on its own peak.
TRANSFER_FLOOR = 1e-3

# Records (per-channel RMS of measured or simulated signals): 1e-3 of the largest channel's
# RMS. Every excited channel of a rig record is far above it (the thesis rig's PRBS records:
# all eight within a factor 1.6 of each other; sensor noise 5e-8 m is 2 % of them), so only a
# dead channel (a disconnected sensor, an all-zero or round-off signal) is floored; its fit
# weight is then at most 1000 x the largest channel's instead of 1e12 - 1e300 x.
RECORD_FLOOR = 1e-3


def channel_scale(sizes: ArrayLike, floor: float) -> np.ndarray:
    """Denominators of per-channel relative errors: ``max(size_k, floor * max_j size_j)``.

    ``sizes``: non-negative sizes of the channels' references, any shape (e.g. (ny, nu) peaks
    of a transfer matrix in m/A, or (ny,) RMS of a record's channels in m), all of one matrix
    or record; ``floor``: the fraction of the largest size below which a channel is measured
    against it (:data:`TRANSFER_FLOOR`, :data:`RECORD_FLOOR`). Returns an array of the shape
    and units of ``sizes``, every element > 0 (the smallest positive float if all sizes are 0,
    so that a zero error on an all-zero reference reads 0).
    """
    s = np.abs(np.asarray(sizes, dtype=float))
    largest = float(s.max()) if s.size else 0.0
    return np.maximum(s, max(floor * largest, np.finfo(float).tiny))


def significant(sizes: ArrayLike, floor: float) -> np.ndarray:
    """Boolean mask (shape of ``sizes``) of the channels judged on their own size: those of at
    least ``floor`` x the largest (and > 0). A pointwise (per-frequency or per-sample) relative
    error means something only on these; on the others it divides round-off by round-off."""
    s = np.abs(np.asarray(sizes, dtype=float))
    largest = float(s.max()) if s.size else 0.0
    return (s >= floor * largest) & (s > 0)


def rms(y: ArrayLike, axis: int = 0) -> np.ndarray:
    """Root mean square of ``y`` along ``axis`` (per channel of an (N, ny) record), units of y."""
    a = np.asarray(y, dtype=float)
    return np.sqrt(np.mean(a**2, axis=axis))
