"""The pieces of `rotor identify`'s speed-up (issue 21) that must not change a number: the
threaded finite-difference columns, the lazy U of the thin SVD, the H-only Welch estimate."""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from rotorcli.identify import fit
from rotorcli.identify.data import welch_frf, welch_h

FS = 4000.0


def _prbs(n: int, axes: int, hold: int, seed: int) -> np.ndarray:
    """A held random +-0.02 A current (n, axes), a new level every ``hold`` samples."""
    rng = np.random.default_rng(seed)
    levels = rng.choice([-0.02, 0.02], size=(n // hold + 1, axes))
    return np.repeat(levels, hold, axis=0)[:n]


def test_threaded_differences_give_the_same_fit(monkeypatch):
    """The finite-difference columns on threads (fit._fd_map): the same solution, bit for
    bit, as in series."""
    t = np.linspace(0, 1, 200)
    y = 2.0 * np.exp(-1.3 * t) + 0.01 * np.sin(40 * t)

    def fun(x):
        return x[0] * np.exp(-x[1] * t) - y

    out = []
    for n in (1, 2):
        monkeypatch.setattr(fit, "MAX_FD_WORKERS", n)
        monkeypatch.setattr(fit.os, "sched_getaffinity", lambda _: set(range(4)),
                            raising=False)
        with fit._fd_map() as workers:
            assert ("workers" in workers) == (n > 1 and "workers" in
                                              fit.inspect.signature(least_squares).parameters)
            out.append(least_squares(fun, [1.0, 1.0], bounds=([0, 0], [5, 5]),
                                     diff_step=1e-4, **workers).x)
    np.testing.assert_array_equal(out[0], out[1])


def test_lazy_u_of_the_thin_svd():
    """U.T.dot(f) of the lazy U is U^T f of the formed U (to rounding), and s, V are the
    same: the trust-region step does not change."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((4000, 12)) @ np.diag(np.logspace(0, 3, 12))
    f = rng.standard_normal(4000)
    U, s, Vt = fit.thin_svd(a)
    L, s2, Vt2 = fit.thin_svd(a, lazy=True)
    np.testing.assert_array_equal(s, s2)
    np.testing.assert_array_equal(Vt, Vt2)
    np.testing.assert_allclose(L.T.dot(f), U.T @ f, rtol=1e-10, atol=1e-12 * np.abs(f).sum())
    np.testing.assert_allclose(np.asarray(L), U, rtol=0, atol=1e-14)


def test_welch_h_is_welch_frf_h():
    rng = np.random.default_rng(4)
    u = _prbs(6000, 2, 10, seed=5)
    y = np.column_stack([np.convolve(u[:, 0], rng.standard_normal(20), "same"),
                         np.convolve(u[:, 1], rng.standard_normal(20), "same"),
                         rng.standard_normal(6000) * 1e-3])
    np.testing.assert_array_equal(welch_h(u, y, FS, 0.25, 5, 450),
                                  welch_frf(u, y, FS, 0.25, 5, 450).H)
