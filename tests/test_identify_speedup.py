"""The pieces of `rotor identify`'s speed-up (issue 21) that must not change a number: the
threaded finite-difference columns, the stages' least-squares problem compressed to n + 1
residuals, the H-only Welch estimate."""

from __future__ import annotations

import numpy as np
import pytest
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


def test_stacked_r_is_the_r_of_f_and_j():
    """stacked_r: upper triangular with R[0, 0] = |f| and R^T R = [f J]^T [f J], from the
    Gram matrix and, for a rank-deficient J (a repeated column) or an ill-conditioned one
    (a column 1e-7 from another: the Gram's R would be 2 % off in its last rows), from
    Householder QR: then it is that R."""
    rng = np.random.default_rng(0)
    J = rng.standard_normal((3000, 6)) @ np.diag(np.logspace(0, 3, 6))
    f = rng.standard_normal(3000)
    near = np.column_stack([J, J[:, 2] * (1 + 1e-7 * rng.standard_normal(3000))])
    for Jc in (J, np.column_stack([J, J[:, 2]]), near):
        Jt = np.ascontiguousarray(Jc.T)  # fd_jacobian's layout: J is a transposed array
        R = fit.stacked_r(f, Jt.T)
        A = np.column_stack([f, Jc])
        assert R.shape == (Jc.shape[1] + 1,) * 2
        np.testing.assert_array_equal(R, np.triu(R))
        assert np.all(np.diag(R) >= 0)
        assert R[0, 0] == pytest.approx(np.linalg.norm(f), rel=1e-14)
        np.testing.assert_allclose(R.T @ R, A.T @ A, rtol=0, atol=1e-12 * np.abs(A.T @ A).max())
    # the ill-conditioned one's smallest singular values (the steps along them) are right
    s_ref = np.linalg.svd(np.column_stack([f, near]), compute_uv=False)
    s_r = np.linalg.svd(fit.stacked_r(f, np.ascontiguousarray(near.T).T), compute_uv=False)
    np.testing.assert_allclose(s_r, s_ref, rtol=1e-6)


def _bounded_problem():
    """A bounded fit of 4 factors to 2000 residuals whose solution has one factor on a
    bound: (fun, x0, lower, upper)."""
    t = np.linspace(0, 1, 2000)
    y = (2.0 * np.exp(-1.3 * t) * np.cos(7 * t) + 0.3 * t
         + 0.01 * np.random.default_rng(1).standard_normal(t.size))

    def fun(x):
        return x[0] * np.exp(-x[1] * t) * np.cos(x[2] * t) + x[3] * t - y

    return fun, np.array([1.0, 1.0, 6.0, 0.1]), np.array([0.0, 0.0, 1.0, 0.0]), \
        np.array([5.0, 1.2, 7.5, 1.0])


def test_compressed_fit_is_the_full_fit():
    """The stage's least-squares problem compressed to n + 1 residuals (fit._Compressed):
    the same iterates (nfev, status) and solution as the full m-residual problem with the
    same Jacobian, the same cost, and the full residual and Jacobian at the solution."""
    fun, x0, lo, hi = _bounded_problem()
    kw = dict(bounds=(lo, hi), x_scale="jac", xtol=1e-10, ftol=1e-12, gtol=1e-10)
    last, jac = fit.fd_jacobian(fun, lo, hi, 1e-4)
    full = least_squares(last, x0, jac=jac, **kw)
    cp = fit._Compressed(*fit.fd_jacobian(fun, lo, hi, 1e-4))
    comp = least_squares(cp.fun, x0, jac=cp.jac, **kw)
    assert comp.fun.shape == (5,) and comp.jac.shape == (5, 4)
    assert comp.nfev == full.nfev and comp.njev == full.njev and comp.status == full.status
    np.testing.assert_allclose(comp.x, full.x, rtol=1e-9, atol=0)
    assert comp.cost == pytest.approx(full.cost, rel=1e-12)
    assert full.x[1] == pytest.approx(1.2)  # it ends on a bound: the reflective steps too
    f, J = cp.full(comp.x)
    np.testing.assert_array_equal(f, fun(comp.x))
    np.testing.assert_allclose(J, jac(comp.x), rtol=1e-6, atol=1e-9)
    # the compressed problem's gradient is the full one's (what the solver steps along)
    np.testing.assert_allclose(comp.jac.T @ comp.fun, J.T @ f, rtol=1e-9,
                               atol=1e-12 * np.abs(J.T @ f).max())


def test_welch_h_is_welch_frf_h():
    rng = np.random.default_rng(4)
    u = _prbs(6000, 2, 10, seed=5)
    y = np.column_stack([np.convolve(u[:, 0], rng.standard_normal(20), "same"),
                         np.convolve(u[:, 1], rng.standard_normal(20), "same"),
                         rng.standard_normal(6000) * 1e-3])
    np.testing.assert_array_equal(welch_h(u, y, FS, 0.25, 5, 450),
                                  welch_frf(u, y, FS, 0.25, 5, 450).H)


def test_threaded_jacobian_columns_are_the_serial_ones():
    """stats._jacobian's columns on a thread pool (the final covariance Jacobian of
    identify): the same matrix, bit for bit, forward and central."""
    from concurrent.futures import ThreadPoolExecutor

    from rotorcli.identify.stats import _jacobian

    t = np.linspace(0, 1, 300)

    def fun(x):
        return x[0] * np.exp(-x[1] * t) * np.cos(x[2] * t) - 0.3 * x[3] ** 2 * t

    x = np.array([1.2, 0.7, 9.0, 1.1])
    r0 = fun(x)
    with ThreadPoolExecutor(3) as pool:
        for central in (False, True):
            serial = _jacobian(fun, x, np.arange(4), r0, central=central)
            threaded = _jacobian(fun, x, np.arange(4), r0, central=central, mapper=pool.map)
            np.testing.assert_array_equal(serial, threaded)
    # and it is the derivative: d/dx3 of -0.3 x3^2 t is -0.6 x3 t
    np.testing.assert_allclose(serial[:, 3], -0.6 * x[3] * t, rtol=1e-8, atol=1e-12)


def _tiny_records():
    """TINY's reduced test system at the nominal factors and one record of it at other
    factors (plus noise), prepared as identify prepares it, with its measured FRF."""
    from test_identify_honest import PARAMS_7, tiny

    from rotorcli.identify.data import RecordData, simulate, welch_frf
    from rotorcli.identify.model import param_system, reduced_system
    from rotorcli.identify.params import parse_params
    from rotorcli.normalise import RECORD_FLOOR, channel_scale

    rig, model = tiny()
    prm = parse_params(PARAMS_7)
    ps = param_system(model, rig, prm)
    P = len(ps.names)
    rs = reduced_system(ps, np.ones(P), prm.basis_max_hz)
    u = _prbs(3000, len(model.axes), 10, seed=3)
    d = RecordData("r", u, np.zeros((len(u), rs.Cy.shape[0])), FS, np.ones(rs.Cy.shape[0]))
    rng = np.random.default_rng(8)
    y = simulate(rs, 1 + 0.05 * rng.standard_normal(P), d)
    y = y + 1e-3 * np.std(y) * rng.standard_normal(y.shape)
    d = RecordData("r", u, y, FS, channel_scale(np.std(y, axis=0), RECORD_FLOOR))
    fo = prm.frequency
    d.frf = welch_frf(u, y, FS, fo.segment_s, fo.f_min_hz, fo.f_max_hz)
    d.frf.model_weight = np.abs(welch_frf(u, simulate(rs, np.ones(P), d), FS, fo.segment_s,
                                          fo.f_min_hz, fo.f_max_hz).H) / d.frf.sigma
    return rs, [d], fo, P


def test_stage_residuals_are_their_definitions():
    """The time residual built in place is offset_free(sim - y) / scale / sqrt(N), bit for
    bit; the frequency residual with its per-stage targets is the one without; and both
    are zero-mean / finite with the time residual's cost the NRMSE^2 sum it stands for."""
    from rotorcli.identify.data import simulate
    from rotorcli.identify.error import offset_free, record_error

    rs, data, fo, P = _tiny_records()
    d = data[0]
    rng = np.random.default_rng(2)
    for _ in range(2):
        th = 1 + 0.08 * rng.standard_normal(P)
        sim = simulate(rs, th, d)
        ref = (offset_free(sim - d.y) / d.scale).ravel() / np.sqrt(len(d.y))
        r = fit._residual_time(rs, th, data)
        np.testing.assert_array_equal(r, ref)
        # sum r^2 = sum_c NRMSE_c^2 (scale = the channel's RMS, here above the floor)
        e = record_error(sim, d.y).channels
        np.testing.assert_allclose(np.sum(r**2), np.sum(e**2), rtol=1e-10)
        targets = [fit._freq_target(x) for x in data]
        np.testing.assert_array_equal(fit._residual_freq(rs, th, data, fo, targets),
                                      fit._residual_freq(rs, th, data, fo))


def test_in_thread_differences_are_scipys_2_point():
    """fit.fd_jacobian (the columns differenced on the threads that evaluate them): the
    same Jacobian as scipy's '2-point' with the same diff_step and bounds (steps flipped
    at an upper bound included), and so the same bounded fit, bit for bit."""
    from concurrent.futures import ThreadPoolExecutor

    from scipy.optimize._numdiff import approx_derivative

    t = np.linspace(0, 1, 400)
    y = 2.0 * np.exp(-1.3 * t) * np.cos(7 * t) + 0.01 * np.sin(40 * t)

    def fun(x):
        return x[0] * np.exp(-x[1] * t) * np.cos(x[2] * t) - y

    lo, hi = np.array([0.0, 0.0, 1.0]), np.array([5.0, 1.2, 7.00001])
    fd = fit.fd_jacobian(fun, lo, hi, 1e-4)
    assert fd is not None
    last, jac = fd
    for x in (np.array([1.5, 0.8, 6.0]), np.array([1.5, 1.2, 7.0])):  # inside; on bounds
        f0 = last(x)
        ref = approx_derivative(fun, x, method="2-point", rel_step=1e-4, f0=f0,
                                bounds=(lo, hi))
        J = jac(x)
        np.testing.assert_array_equal(J, ref)
        assert J.flags.f_contiguous == ref.flags.f_contiguous
    with ThreadPoolExecutor(2) as pool:
        last, jac = fit.fd_jacobian(fun, lo, hi, 1e-4, pool.map)
        a = least_squares(last, [1.0, 1.0, 5.0], jac=jac, bounds=(lo, hi), x_scale="jac")
    b = least_squares(fun, [1.0, 1.0, 5.0], jac="2-point", diff_step=1e-4, bounds=(lo, hi),
                      x_scale="jac")
    np.testing.assert_array_equal(a.x, b.x)
    assert a.nfev == b.nfev and a.status == b.status
    assert b.x[1] == pytest.approx(1.2)  # the fit ends on a bound: the flipped steps
