"""The analytic output Jacobian of the reduced test system (rotorcli/identify/sensitivity.py)
against central differences, and the pieces of `rotor identify`'s speed-up (issue 21) that
must not change a number: the threaded finite differences, the lazy U of the thin SVD, the
H-only Welch estimate."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from rotorcli.config import load_rig
from rotorcli.fe.assembly import assemble
from rotorcli.identify import fit
from rotorcli.identify.data import RecordData, modal_run, simulate, welch_frf, welch_h
from rotorcli.identify.model import param_system, per_bias_system, reduced_system
from rotorcli.identify.params import load_params, parse_params
from rotorcli.identify.sensitivity import output_jacobian, time_residual_jacobian

ROOT = Path(__file__).resolve().parents[1]
FS = 4000.0


@pytest.fixture(scope="module")
def rig_model():
    rig, _ = load_rig(ROOT / "configs" / "thesis_rig.yaml")
    return rig, assemble(rig)


def _prbs(n: int, axes: int, hold: int, seed: int) -> np.ndarray:
    """A held random +-0.02 A current (n, axes), a new level every ``hold`` samples."""
    rng = np.random.default_rng(seed)
    levels = rng.choice([-0.02, 0.02], size=(n // hold + 1, axes))
    return np.repeat(levels, hold, axis=0)[:n]


def _record(model, n: int = 1600, edge: bool = False, bias_scale: float | None = None
            ) -> RecordData:
    u = _prbs(n, len(model.axes), 10, seed=3)
    e = None
    if edge:  # every switch half a sample before the recorded step (a 5 kHz PRBS record)
        e = np.ones(n - 1)
        e[np.nonzero(np.any(np.diff(u, axis=0) != 0, axis=1))[0]] = 0.5
    ny = len(model.axes) + len(model.external_axes)
    bs = None if bias_scale is None else np.full(len(model.axes), bias_scale)
    ib = float(np.max(model.bias_current))
    return RecordData("synthetic", u, np.zeros((n, ny)), FS, np.full(ny, 1e-6), edge=e,
                      bias_a=ib * (bias_scale or 1.0), bias_scale=bs)


def _central(rs, theta, d, p, actuator=True, rel=1e-6):
    h = rel * abs(theta[p])
    tp, tm = theta.copy(), theta.copy()
    tp[p] += h
    tm[p] -= h
    return (simulate(rs, tp, d, actuator) - simulate(rs, tm, d, actuator)) / (2 * h)


def _check(rs, theta, d, actuator=True, tol=1e-4):
    run = modal_run(rs, theta, d, actuator)
    np.testing.assert_array_equal(run.y, simulate(rs, theta, d, actuator))
    idx = np.arange(len(theta))
    dy = output_jacobian(rs, theta, run, idx, actuator)
    assert dy.shape == (len(idx), len(d.u), rs.Cy.shape[0])
    for p in idx:
        fd = _central(rs, theta, d, p, actuator)
        if not np.any(fd):  # a per-bias factor of another bias: no effect on this record
            assert not np.any(dy[p]), rs.ps.names[p]
            continue
        err = np.linalg.norm(dy[p] - fd) / np.linalg.norm(fd)
        assert err < tol, (rs.ps.names[p], err)


def test_output_jacobian_matches_central_differences(rig_model):
    """The bundled rig's 23 factors at a point off nominal (and at nominal, where the round
    shafts' x and y modes share an eigenvalue exactly): each column within 1e-4 (relative,
    the 2-norm over the record) of central differences (measured: 1e-8 to 3e-5, the
    differences' own error)."""
    rig, model = rig_model
    params, _ = load_params(ROOT / "configs" / "thesis_rig_params.yaml")
    ps = param_system(model, rig, params)
    P = len(ps.names)
    rs = reduced_system(ps, np.ones(P), params.basis_max_hz)
    d = _record(model)
    lam = rs.eigen(np.ones(P))[0]
    gaps = np.abs(lam[:, None] - lam[None, :])[~np.eye(len(lam), dtype=bool)]
    assert np.min(gaps) < 1e-12 * np.max(np.abs(lam))  # a repeated eigenvalue is tested
    _check(rs, np.ones(P), d)
    theta = 1.0 + 0.1 * np.random.default_rng(1).standard_normal(P)
    _check(rs, theta, d)


def test_output_jacobian_with_actuator_edges_bias_and_sensor_gain(rig_model):
    """The other branches of the simulation: an amplifier lag (its states in A, the gain ki
    in A's lag column) and delay, switches inside the sample interval, a record at another
    bias (kn ~ ib^2, ki ~ ib), per-bias bearing factors and a sensor_scale factor."""
    rig, model = rig_model
    model = replace(model, amplifier_bandwidth_hz=2000.0, loop_delay_s=2.6e-4)
    params = parse_params("""
basis_max_hz: 2500
stages: [{domain: time}]
parameters:
  - {name: kn_x1, kind: bearing_kn, axes: [x1]}
  - {name: ki_y2, kind: bearing_ki, axes: [y2]}
  - {name: rotor_damping, kind: member_damping, member: rotor}
  - {name: clamp_1_x, kind: support_lateral, supports: [clamp_1a, clamp_1b], planes: [x]}
  - {name: ext_y1, kind: sensor_scale, sensor: external, axes: [y1]}
""")
    ps = param_system(model, rig, params)
    ib = float(np.max(model.bias_current))
    ps, _ = per_bias_system(ps, [ib, 2.0 / 3.0 * ib], ib)
    P = len(ps.names)
    assert P == 7  # kn_x1, ki_y2 copied for the second bias
    theta = 1.0 + 0.1 * np.random.default_rng(2).standard_normal(P)
    rs = reduced_system(ps, np.ones(P), params.basis_max_hz)
    for d in (_record(model, edge=True), _record(model, edge=True, bias_scale=2.0 / 3.0)):
        _check(rs, theta, d)
    _check(rs, theta, _record(model), actuator=False)


def test_time_residual_jacobian_is_the_residuals(rig_model):
    """Stacked over records, offset-free and scaled as the fit's time residual: it matches
    forward differences of fit._residual_time (to their O(h) error)."""
    rig, model = rig_model
    params, _ = load_params(ROOT / "configs" / "thesis_rig_params.yaml")
    ps = param_system(model, rig, params)
    P = len(ps.names)
    rs = reduced_system(ps, np.ones(P), params.basis_max_hz)
    data = [_record(model, 800), replace(_record(model, 1200), scale=np.linspace(1, 2, 8) * 1e-6)]
    theta = np.full(P, 1.05)
    idx = np.array([0, 4, 8, 19])
    J = time_residual_jacobian(rs, theta, data, idx)
    r0 = fit._residual_time(rs, theta, data)
    assert J.shape == (len(r0), len(idx))
    for c, p in enumerate(idx):
        tp = theta.copy()
        tp[p] += 1e-6
        fd = (fit._residual_time(rs, tp, data) - r0) / 1e-6
        assert np.linalg.norm(J[:, c] - fd) / np.linalg.norm(fd) < 1e-4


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


def test_zoh_gain_and_its_derivative_for_small_and_large_poles():
    """g = (e^{lambda tau} - 1) / lambda and g' against the closed form and a central
    difference in lambda, across |lambda tau| from 1e-8 (the series) to 3, complex too."""
    from rotorcli.identify.sensitivity import zoh_gain_derivative

    tau = 2.5e-4
    x = np.array([1e-8, 3e-5, 5e-4, 2e-3, 0.3, 3.0])
    lam = np.concatenate([-x / tau, (-0.05 + 1j) * x / tau])
    g, dg = zoh_gain_derivative(lam, tau)
    # g is the simulation's own (e^x - 1) / lambda, which cancels to ~eps / |x| at tiny x
    np.testing.assert_allclose(g, np.expm1(lam * tau) / lam, rtol=1e-7)
    # reference: g' = tau^2 sum_{n>=2} (n - 1) x^(n-2) / n! (12 terms) at |x| < 0.01, else
    # the closed form (tau lambda e^x - expm1(x)) / lambda^2 (its cancellation < 1e-11 there)
    xs = lam * tau
    series = tau**2 * sum((n - 1) * xs ** (n - 2) / float(np.prod(np.arange(1, n + 1)))
                 for n in range(2, 14))
    closed = (tau * lam * np.exp(xs) - np.expm1(xs)) / lam**2
    ref = np.where(np.abs(xs) < 0.01, series, closed)
    np.testing.assert_allclose(dg, ref, rtol=1e-9)
    assert zoh_gain_derivative(np.array([0.0]), tau)[0][0] == tau
