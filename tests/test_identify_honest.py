"""Issue 16: `rotor identify`'s reporting (at bound, identifiability), its uncertainties
(coverage), records at several bias currents, the parameters derived from the model, and the
one record-error definition.

Most of it runs on ``TINY``, a one-bearing rig built here (not the thesis's): a hollow rotor on
soft end mounts with a disc, a secondary shaft clamped at one end by two clamps, one magnetic
bearing (x1, y1) between them; modes at 23, 53, 224 Hz and 1 kHz. Its truths differ from the
nominal model in the bearing constant per axis (kn and ki together), the shaft's damping and
the clamps' lateral stiffness per plane.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from rigs import TINY
from typer.testing import CliRunner

from rotorcli.cli import app
from rotorcli.config import parse_rig
from rotorcli.fe.assembly import assemble
from rotorcli.identify import (
    identify,
    param_system,
    prepare,
    record_error,
    reduced_system,
    simulate,
)
from rotorcli.identify.artifact import parameter_line, summary
from rotorcli.identify.defaults import default_params, frequency_band
from rotorcli.identify.error import fit_table
from rotorcli.identify.fit import Identification, StageResult
from rotorcli.identify.params import parse_params
from rotorcli.identify.stats import covariance, final_at_bound
from rotorcli.measure import MeasureOptions, measure
from rotorcli.records import write_record
from rotorcli.sim.truth import parse_truth

runner = CliRunner()

NOISE = 1e-7  # m RMS: 2-10 % of the 0.02 A PRBS response

PARAMS_7 = """
max_extra_stages: 0
small_signal: false
frequency: {f_min_hz: 8, f_max_hz: 360, segment_s: 0.2}
stages: [{domain: frequency}, {domain: time}]
parameters:
  - {name: kn_x1, kind: bearing_kn, axes: [x1]}
  - {name: kn_y1, kind: bearing_kn, axes: [y1]}
  - {name: ki_x1, kind: bearing_ki, axes: [x1]}
  - {name: ki_y1, kind: bearing_ki, axes: [y1]}
  - {name: shaft_damping, kind: member_damping, member: shaft}
  - {name: clamp_x, kind: support_lateral, supports: [clamp_a, clamp_b], planes: [x]}
  - {name: clamp_y, kind: support_lateral, supports: [clamp_a, clamp_b], planes: [y]}
"""


def tiny(d: dict | None = None):
    rig = parse_rig(yaml.safe_dump(d or TINY, sort_keys=False))
    return rig, assemble(rig)


def truth_rig(rng: np.random.Generator, spread: float = 0.15, noise: float = NOISE):
    """A deviated TINY (factors uniform in 1 +- spread) and its true factors."""
    d = yaml.safe_load(yaml.safe_dump(TINY))
    f = {"shaft_damping": float(rng.uniform(1 - spread, 1 + spread))}
    d["members"][1]["damping"]["stiffness"] *= f["shaft_damping"]
    f["clamp_x"], f["clamp_y"] = (float(v) for v in rng.uniform(1 - spread, 1 + spread, 2))
    for s in d["supports"]:
        if s["name"].startswith("clamp"):
            k = s.pop("k")
            s["kxx"], s["kyy"] = k * f["clamp_x"], k * f["clamp_y"]
    ks = {ax: float(rng.uniform(1 - spread, 1 + spread)) for ax in ("x1", "y1")}
    for ax, v in ks.items():
        f[f"kn_{ax}"] = f[f"ki_{ax}"] = v
    d["truth"] = {"bearings": {"constant_scale": ks},
                  "sensors": {"internal": {"noise": noise}, "external": {"noise": noise}}}
    return parse_rig(yaml.safe_dump(d, sort_keys=False)), f


def prbs(trig, seed: int, duration: float = 0.4, bias: float | None = None):
    return measure(trig, parse_truth(trig), MeasureOptions(
        test="prbs", seed=seed, duration_s=duration, sample_rate_hz=2000.0,
        control_rate_hz=4000.0, amplitude_a=0.02, prbs_clock_hz=400.0, bias_current_a=bias))


# -- item 5: one error definition --------------------------------------------------------
def test_record_error_definition():
    """Offsets removed per record, per-channel scale floored at 1e-3 of the largest, total =
    RMS over channels; pooled records sum their squares; fit_table reports exactly it."""
    t = np.linspace(0, 1, 1000, endpoint=False)
    y = np.column_stack([np.sin(2 * np.pi * 5 * t), 0.5 * np.cos(2 * np.pi * 3 * t),
                         np.zeros_like(t)])
    err = 0.01 * np.column_stack([np.sin(2 * np.pi * 40 * t)] * 3)
    sim = y + err + np.array([1.0, -2.0, 3.0])  # static offsets: not dynamics
    e = record_error(sim, y)
    s = np.linalg.norm(y - y.mean(0), axis=0)
    expect = np.linalg.norm(err - err.mean(0), axis=0) / np.maximum(s, 1e-3 * s.max())
    np.testing.assert_allclose(e.channels, expect, rtol=1e-12)
    assert e.total == pytest.approx(np.sqrt(np.mean(expect**2)), rel=1e-12)
    # the dead channel (exact zeros) is judged against 1e-3 of the largest, not itself
    assert e.channels[2] == pytest.approx(0.01 * np.sqrt(500) / (1e-3 * s[0]), rel=1e-9)
    # with offsets kept the error includes them
    assert record_error(sim, y, remove_offset=False).channels[0] > 10 * e.channels[0]
    # two records pooled = sums of squares of both
    e2 = record_error([sim, sim[:500]], [y, y[:500]])
    num = (np.linalg.norm(err - err.mean(0), axis=0) ** 2
           + np.linalg.norm(err[:500] - err[:500].mean(0), axis=0) ** 2)
    den = s**2 + np.linalg.norm(y[:500] - y[:500].mean(0), axis=0) ** 2
    np.testing.assert_allclose(e2.channels, np.sqrt(num) / np.maximum(np.sqrt(den), 1e-3 *
                                                                       np.sqrt(den).max()))
    # identify's fit table is this number
    rig, model = tiny()
    trig, _ = truth_rig(np.random.default_rng(1))
    rec = prbs(trig, 1, 0.2)
    params = parse_params(PARAMS_7)
    ps = param_system(model, rig, params)
    rs = reduced_system(ps, np.ones(len(ps.names)), params.basis_max_hz)
    data = prepare([("r", rec)], model)
    tab, sims = fit_table(rs, np.ones(len(ps.names)), data)
    ref = record_error(sims[0], data[0].y)
    assert tab["overall"] == ref.total
    assert [tab[k] for k in ps.output_labels] == ref.channels.tolist()


# -- item 1: at bound --------------------------------------------------------------------
def _stage(i, theta, lower, upper, free):
    P = len(theta)
    return StageResult(i, "time", np.ones(P), np.array(theta), np.array(lower),
                       np.array(upper), np.array(free), [], 0.0, 1, 1, 0.0, 0.0, "")


def test_at_bound_of_any_stage():
    """A factor that ended on stage 1's bound and was then held (or ended there again) is at
    that bound; one that ended on a bound and moved on later is not; nor is one on no bound."""
    names = ["a", "b", "c", "d"]
    s1 = _stage(1, [1.2, 0.8, 1.05, 1.2], [0.8] * 4, [1.2] * 4, [True] * 4)
    s2 = _stage(2, [1.2, 0.9, 1.06, 1.44], [0.96, 0.64, 0.84, 0.96],
                [1.44, 0.96, 1.26, 1.44], [False, True, True, True])
    final = np.array([1.2, 0.9, 1.06, 1.44])
    assert final_at_bound([s1, s2], final, names) == {"a": 1.2, "d": 1.44}
    ident = Identification(
        names=names, kinds=["bearing_kn"] * 4, theta=final, stderr=np.full(4, 0.01),
        correlation=np.eye(4), at_bound=["a", "d"], stages=[s1, s2], fit_before={},
        fit_after={}, output_labels=[], bound_values={"a": 1.2, "d": 1.44})
    assert parameter_line(ident, 0) == "at bound (x 1.20): not estimated"
    assert "+-" not in parameter_line(ident, 0) and "+-" in parameter_line(ident, 1)
    assert ident.status("a") == "at_bound" and not ident.identifiable("a")
    assert ident.identifiable("b")


# -- item 2: the covariance estimator ----------------------------------------------------
def test_sandwich_covariance_holds_for_a_coloured_residual():
    """Linear least squares y = X b + e with AR(1) noise (phi = 0.9, tau = 19 samples): over
    400 realisations the textbook standard error is ~ 4 x too small, the sandwich estimate
    is within 20 % of the realised spread; for white noise both agree with it."""
    rng = np.random.default_rng(0)
    n, P = 2000, 2
    t = np.arange(n)
    X = np.column_stack([np.sin(2 * np.pi * t / 200), np.cos(2 * np.pi * t / 130)])
    for phi, ratio_text in ((0.9, (0.15, 0.45)), (0.0, (0.8, 1.2))):
        est, se_t, se_s = [], [], []
        for _ in range(400):
            w = rng.standard_normal(n)
            e = np.empty(n)
            e[0] = w[0]
            for k in range(1, n):
                e[k] = phi * e[k - 1] + w[k]
            b = np.linalg.lstsq(X, e, rcond=None)[0]
            r = e - X @ b
            est.append(b)
            J = -X  # residual r = y - X b: J = dr/db
            se_t.append(np.sqrt(np.diag(covariance(J, r, np.ones(P, bool))[0])))
            se_s.append(np.sqrt(np.diag(covariance(J, r, np.ones(P, bool), [(n, 1)])[0])))
        spread = np.std(est, axis=0)
        lo, hi = ratio_text
        assert np.all((np.mean(se_t, 0) / spread > lo) & (np.mean(se_t, 0) / spread < hi))
        assert np.allclose(np.mean(se_s, 0) / spread, 1.0, atol=0.2), (phi, se_s, spread)


def test_bartlett_long_run_by_fft_is_the_lag_sum():
    from rotorcli.identify.stats import bartlett_long_run

    rng = np.random.default_rng(0)
    g = rng.standard_normal((300, 3))
    g[:, 1] += np.convolve(g[:, 0], np.ones(5), "same")
    for L in (0, 1, 17, 299):
        B = g.T @ g
        for lg in range(1, L + 1):
            G = g[lg:].T @ g[:-lg]
            B += (1 - lg / (L + 1)) * (G + G.T)
        np.testing.assert_allclose(bartlett_long_run(g, L), B, atol=1e-10 * np.abs(B).max())


def test_polish_reaches_the_least_squares_minimum():
    """The final Gauss-Newton steps: a linear residual reaches lstsq's solution in one step
    (then stops: the predicted decrease is below the tolerance); a nonlinear one (decaying
    exponential with noise) started 3 standard errors off reaches scipy's tightly converged
    minimum within 0.05 standard errors with the starting point's Jacobian (the chord
    method's fixed point, J0^T r = 0, is off the minimum by (J - J0)^T r: measured 0.02
    standard errors); a bound holds
    (the clipped step still lowers the cost); a fixed factor does not move."""
    from scipy.optimize import least_squares

    from rotorcli.identify.stats import _jacobian, polish

    rng = np.random.default_rng(3)
    X = rng.standard_normal((400, 3))
    y = X @ np.array([1.0, -2.0, 0.5]) + 0.1 * rng.standard_normal(400)
    best = np.linalg.lstsq(X, y, rcond=None)[0]
    free, lo, hi = np.ones(3, bool), np.full(3, -10.0), np.full(3, 10.0)
    th0 = best + np.array([0.05, -0.03, 0.02])
    th, r, n = polish(lambda t: X @ t - y, th0, X, X @ th0 - y, free, lo, hi)
    np.testing.assert_allclose(th, best, atol=1e-12)
    np.testing.assert_allclose(r, X @ best - y, atol=1e-12)
    assert n == 1
    th, _, _ = polish(lambda t: X @ t - y, th0, X, X @ th0 - y, free, lo,
                      np.array([10.0, 10.0, best[2] - 0.01]))
    assert th[2] == pytest.approx(best[2] - 0.01, abs=1e-15)
    assert np.sum((X @ th - y) ** 2) < np.sum((X @ th0 - y) ** 2)
    th, _, _ = polish(lambda t: X @ t - y, th0, X, X @ th0 - y,
                      np.array([True, False, True]), lo, hi)
    assert th[1] == th0[1]

    t = np.linspace(0, 3, 300)
    y = 2.0 * np.exp(-1.3 * t) + 0.02 * rng.standard_normal(len(t))

    def fun(p):
        return p[0] * np.exp(-p[1] * t) - y

    ref = least_squares(fun, [2.0, 1.3], xtol=1e-15, ftol=1e-15, gtol=1e-15).x
    Jr = _jacobian(fun, ref, np.arange(2), fun(ref), central=True)
    se = np.sqrt(np.diag(np.linalg.inv(Jr.T @ Jr)) * np.sum(fun(ref) ** 2) / (len(t) - 2))
    th0 = ref + 3 * se
    J0 = _jacobian(fun, th0, np.arange(2), fun(th0), central=True)
    th, _, n = polish(fun, th0, J0, fun(th0), np.ones(2, bool), np.zeros(2), np.full(2, 9.0))
    assert n >= 1 and np.all(np.abs(th - ref) <= 0.05 * se), ((th - ref) / se, n)


def test_bound_shift_is_what_the_held_factor_holds_back():
    """Linear least squares with factor 2 held at a wrong value (a stage bound) and the
    others fitted given it: bound_shift is exactly the free factors' move to the minimum
    with all three free (and 0 for the held one); nothing held, nothing moves."""
    from rotorcli.identify.stats import bound_shift

    rng = np.random.default_rng(4)
    X = rng.standard_normal((300, 3))
    X[:, 2] += 0.8 * X[:, 0]  # correlated with factor 0: holding it biases factor 0
    y = X @ np.array([1.0, 2.0, 3.0]) + 0.05 * rng.standard_normal(300)
    best = np.linalg.lstsq(X, y, rcond=None)[0]
    th = np.array([0.0, 0.0, 2.9])  # factor 2 held 0.1 below its minimum
    th[:2] = np.linalg.lstsq(X[:, :2], y - X[:, 2] * th[2], rcond=None)[0]
    free, held = np.array([True, True, False]), np.array([False, False, True])
    d = bound_shift(X, X @ th - y, free, held)
    np.testing.assert_allclose(d[:2], best[:2] - th[:2], atol=1e-12)
    assert d[2] == 0.0 and abs(d[0]) > 0.05
    np.testing.assert_allclose(bound_shift(X, X @ th - y, free, ~free & False), 0.0,
                               atol=1e-12)


def test_a_factor_tied_to_a_fixed_one_is_not_determined():
    """set_by_fixed: a free factor with |r| = 0.995 against a fixed one (frozen, or held on a
    bound) is named, with that factor and its value; one at 0.9 is not; nor is the kept
    partner of a pair frozen for that correlation (it stands for the pair)."""
    from rotorcli.identify.stats import set_by_fixed

    names = ["kn_x1", "ki_x1", "rb_x", "clamp_kr", "clamp_k"]
    corr = np.eye(5)
    corr[0, 2] = corr[2, 0] = 0.995  # kn_x1 - rb_x (fixed)
    corr[1, 2] = corr[2, 1] = -0.9  # ki_x1 - rb_x: below 0.99
    corr[3, 4] = corr[4, 3] = 0.999  # clamp_kr kept for clamp_k, which was frozen for it
    free = np.array([True, True, False, True, False])
    theta = np.array([0.98, 1.0, 1.2, 1.5, 0.8])
    out = set_by_fixed(names, corr, free, ~free, theta, 0.99, frozenset({(3, 4)}))
    assert list(out) == ["kn_x1"] and "rb_x" in out["kn_x1"] and "x 1.2" in out["kn_x1"]
    assert "clamp_kr" in set_by_fixed(names, corr, free, ~free, theta, 0.99)


@pytest.mark.slow
def test_coverage_of_two_sigma_intervals():
    """Over 24 random truths (factors uniform in 1 +- 15 %) and noise seeds on TINY, the
    2-sigma interval of EACH factor reported identifiable (kn, ki per axis, shaft damping,
    clamp x / y) contains the truth in >= 85 % of the truths where it was so reported, for
    every factor reported in >= 20 of them (issue 16; all 7 must be); pooled >= 85 %
    (measured: every factor >= 0.957, pooled 0.988; the shaft damping at a bound once).

    Two causes of the under-coverage measured before (benchmarks/bench_identify.py: clamp_x
    0.60, ki_x1 0.80): the staged solver stopping 2-4 standard errors short of the minimum
    (now :func:`rotorcli.identify.stats.polish`), and factors fitted conditional on one held
    on a stage bound short of its truth (now :func:`rotorcli.identify.stats.bound_shift` in
    their uncertainty). What is left is the test system's own deterministic difference from
    the virtual rig: noise-free, ki and the clamps come out 2-3e-4 low and the shaft damping
    3e-3 high, 0.2-0.45 of their standard errors (measured).
    ``small_signal: false``: on this rig the first-order nonlinearity correction moves kn
    1-2 sigma away from the truth (measured: kn coverage 0.70 with it on, the fitted,
    uncorrected kn within 0.3 sigma on average)."""
    rig, model = tiny()
    params = parse_params(PARAMS_7)
    hits: dict[str, list[bool]] = {}
    for k in range(24):
        trig, truth = truth_rig(np.random.default_rng(300 + k))
        ident = identify(model, rig, params, [("r", prbs(trig, k))])
        assert ident.fit_after["overall"] < ident.fit_before["overall"] / 3
        for i, n in enumerate(ident.names):
            if ident.identifiable(n):
                hits.setdefault(n, []).append(abs(ident.theta[i] - truth[n])
                                              <= 2 * ident.stderr[i])
    cover = {n: float(np.mean(h)) for n, h in hits.items()}
    assert len(cover) == 7 and all(len(h) >= 20 for h in hits.values()), hits
    pooled = float(np.mean([x for h in hits.values() for x in h]))
    assert pooled >= 0.85, (pooled, cover)
    low = {n: c for n, c in cover.items() if c < 0.85}
    assert not low, (low, cover)


# -- item 3: records at several bias currents ---------------------------------------------
def test_bias_scaling_is_eq_5_12():
    """A record at 1.5 A simulated by the 2.5 A model with kn ~ ib^2, ki ~ ib equals the one
    simulated by the model assembled at 1.5 A (same k0, g0): exactly the eq. 5.12 law."""
    rig, model = tiny()
    d = yaml.safe_load(yaml.safe_dump(TINY))
    d["magnetic_bearings"][0]["bias_current"] = 1.5
    rig15, model15 = tiny(d)
    np.testing.assert_allclose(model15.kn, model.kn * 0.6**2, rtol=1e-12)
    np.testing.assert_allclose(model15.ki, model.ki * 0.6, rtol=1e-12)
    trig, _ = truth_rig(np.random.default_rng(2))
    rec = prbs(trig, 3, 0.2, bias=1.5)
    params = parse_params(PARAMS_7)
    with pytest.raises(Exception, match="bias"):
        prepare([("r", rec)], model)  # diagnose's filter: at the model's bias only
    data = prepare([("r", rec)], model, any_bias=True)
    assert data[0].bias_scale == pytest.approx([0.6, 0.6])
    th = np.ones(len(params.parameters))
    y = simulate(reduced_system(param_system(model, rig, params), th, 2500.0), th, data[0])
    d15 = dataclasses.replace(prepare([("r", rec)], model15)[0])
    y15 = simulate(reduced_system(param_system(model15, rig15, params), th, 2500.0), th, d15)
    np.testing.assert_allclose(y, y15, atol=1e-6 * np.abs(y15).max())


def test_two_bias_records_are_fitted_jointly():
    """Records at 2.5 A and 1.5 A on a deviated TINY: one set of factors explains both
    (NRMSE down >= 3x: the truth is 8 % off, the rest is sensor noise), kn and ki within 2 %
    and inside their 2-sigma intervals; from the 1.5 A record alone kn's interval holds the
    truth too."""
    rig, model = tiny()
    trig, truth = truth_rig(np.random.default_rng(7))
    recs = [("a", prbs(trig, 1, 0.4)), ("b", prbs(trig, 2, 0.4, bias=1.5))]
    ident = identify(model, rig, parse_params(PARAMS_7), recs)
    assert ident.fit_before["overall"] / ident.fit_after["overall"] >= 3
    for i, n in enumerate(ident.names):
        if n.startswith(("kn", "ki")):
            assert ident.identifiable(n)
            assert ident.theta[i] == pytest.approx(truth[n], rel=0.02), n
            assert abs(ident.theta[i] - truth[n]) <= 2 * ident.stderr[i], n
    # one bias only (the 1.5 A record): kn still reported with an interval holding the truth
    one = identify(model, rig, parse_params(PARAMS_7), recs[1:])
    for i, n in enumerate(one.names):
        if n.startswith("kn"):
            assert one.identifiable(n) and abs(one.theta[i] - truth[n]) <= 2 * one.stderr[i]


# -- item 4: parameters derived from the model -------------------------------------------
def test_default_params_of_a_rig():
    """Per bearing axis kn, ki; each damped member; supports grouped per member end (the
    shaft's two clamps share factors, the rotor's two end mounts do not); rotational terms
    where non-zero; an undamped member and an unnamed support are left out, with a note."""
    d = yaml.safe_load(yaml.safe_dump(TINY))
    d["members"][0]["damping"] = {}
    d["supports"][1]["kr"] = 0
    d["supports"].append({"node": "R4", "k": 1e3})
    rig, model = tiny(d)
    dp = default_params(model, rig, "tiny.h5", frequency_band(2000.0, 0.4, 400.0, 2))
    got = {p.name: (p.kind, tuple(p.supports), tuple(p.planes)) for p in dp.params.parameters}
    assert set(got) == {"kn_x1", "ki_x1", "kn_y1", "ki_y1", "shaft_damping",
                        "end_a_x", "end_a_y", "end_a_torsional_x", "end_a_torsional_y",
                        "end_b_x", "end_b_y", "clamp_x", "clamp_y", "clamp_torsional_x",
                        "clamp_torsional_y"}
    assert got["clamp_x"] == ("support_lateral", ("clamp_a", "clamp_b"), ("x",))
    assert got["end_a_torsional_y"] == ("support_rotational", ("end_a",), ("y",))
    assert any("R4" in n for n in dp.notes)
    assert dp.params.frequency.f_max_hz == pytest.approx(360.0)  # 0.9 x the PRBS clock
    # the bundled rig: the same clamp groups as its hand-written file
    from rotorcli.config import load_rig
    root = Path(__file__).resolve().parents[1]
    trig, _ = load_rig(root / "configs" / "thesis_rig.yaml")
    names = {p.name for p in default_params(assemble(trig), trig).params.parameters}
    assert {"clamp_1_x", "clamp_2_torsional_y", "kn_y2", "shaft_2_damping"} <= names


def test_write_params_and_errors_name_the_file(tmp_path):
    """--write-params writes the derived set (it parses and is accepted by identify's
    checks); a params file naming an axis the rig lacks exits 2 naming that file."""
    rig, _ = tiny()
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(TINY, sort_keys=False))
    r = runner.invoke(app, ["build", str(tmp_path / "tiny.yaml"), "-o",
                            str(tmp_path / "m.h5")])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["identify", str(tmp_path / "m.h5"), "--write-params",
                            str(tmp_path / "p.yaml"), "--json"])
    assert r.exit_code == 0, r.output
    names = json.loads(r.stdout.strip().splitlines()[-1])["parameters"]
    p = parse_params((tmp_path / "p.yaml").read_text())
    assert [q.name for q in p.parameters] == names and "clamp_x" in names
    trig, _ = truth_rig(np.random.default_rng(0))
    write_record(tmp_path / "r.h5", prbs(trig, 1, 0.2), {})
    bad = tmp_path / "bad.yaml"
    bad.write_text("parameters: [{name: a, kind: bearing_kn, axes: [x2]}]\n")
    r = runner.invoke(app, ["identify", str(tmp_path / "m.h5"), str(tmp_path / "r.h5"),
                            "--params", str(bad), "-o", str(tmp_path / "x.h5")])
    assert r.exit_code == 2 and "bad.yaml" in r.output and "x2" in r.output, r.output
    assert "Traceback" not in r.output


@pytest.mark.slow
def test_identify_without_params_on_a_new_rig(tmp_path):
    """No --params on a rig without a params file: identify derives the set, says so, and
    fits a deviated rig (NRMSE down >= 5x); every factor reported identifiable is within 2 %
    of its truth, and no at-bound or unidentifiable factor carries a standard error in the
    table. (Coverage of the intervals is test_coverage_of_two_sigma_intervals' job: with the
    derived set, whose poorly determined rotor damping is frozen at a wrong value, end_b_y
    came out 1.0010 +- 0.00023 against 1: 4 sigma, measured.)"""
    d = yaml.safe_load(yaml.safe_dump(TINY))
    for s in d["supports"]:
        s.pop("kr")  # fewer derived factors: a quicker test
    (tmp_path / "t.yaml").write_text(yaml.safe_dump(d, sort_keys=False))
    assert runner.invoke(app, ["build", str(tmp_path / "t.yaml"), "-o",
                               str(tmp_path / "m.h5")]).exit_code == 0
    d2 = yaml.safe_load(yaml.safe_dump(d))
    d2["members"][1]["damping"]["stiffness"] *= 1.1
    for s in d2["supports"]:
        if s["name"].startswith("clamp"):
            s["kxx"], s["kyy"] = s.pop("k") * 0.9, 1e7 * 1.08
    d2["truth"] = {"bearings": {"constant_scale": {"x1": 1.08, "y1": 0.93}},
                   "sensors": {"internal": {"noise": NOISE}, "external": {"noise": NOISE}}}
    trig = parse_rig(yaml.safe_dump(d2, sort_keys=False))
    write_record(tmp_path / "r.h5", prbs(trig, 4, 0.6), {})
    r = runner.invoke(app, ["identify", str(tmp_path / "m.h5"), str(tmp_path / "r.h5"),
                            "-o", str(tmp_path / "id.h5"), "--json"])
    assert r.exit_code == 0, r.output
    assert "derived from the model" in r.output
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["params_source"].startswith("derived")
    assert s["fit_before"]["overall"] / s["fit_after"]["overall"] >= 5
    truth = {"kn_x1": 1.08, "ki_x1": 1.08, "kn_y1": 0.93, "ki_y1": 0.93,
             "shaft_damping": 1.1, "clamp_x": 0.9, "clamp_y": 1.08, "rotor_damping": 1.0,
             "end_a_x": 1.0, "end_a_y": 1.0, "end_b_x": 1.0, "end_b_y": 1.0}
    assert set(s["parameters"]) == set(truth)
    for n, p in s["parameters"].items():
        if p["identifiable"]:
            assert p["factor"] == pytest.approx(truth[n], rel=0.02), (n, p)
        if p["at_bound"]:
            assert p["factor_stderr"] is None and p["stderr"] is None
    table = r.stdout
    for n, p in s["parameters"].items():
        line = next(ln for ln in table.splitlines() if ln.strip().startswith(n + " "))
        assert ("+-" in line) == (p["status"] == "estimated"), line


def test_summary_reports_undetermined_without_claiming_identifiable():
    """The JSON of a factor with a 2-sigma interval wider than its range: identifiable false,
    the reason names the record that would determine it."""
    from rotorcli.identify.fit import undetermined_factors

    names = ["kn_x1", "clamp_x"]
    out = undetermined_factors(names, ["bearing_kn", "support_lateral"],
                               np.array([0.5, 0.01]), np.eye(2), np.diag([0.25, 1e-4]),
                               np.array([True, True]), np.array([0.5, 0.5]),
                               np.array([2.0, 2.0]), 0.99)
    assert list(out) == ["kn_x1"] and "second bias current" in out["kn_x1"]
    rig, model = tiny()
    params = parse_params(PARAMS_7)
    ps = param_system(model, rig, params)
    P = len(ps.names)
    ident = Identification(
        names=ps.names, kinds=ps.kinds, theta=np.ones(P), stderr=np.full(P, 0.01),
        correlation=np.eye(P), at_bound=[], stages=[], fit_before={"overall": 1.0},
        fit_after={"overall": 0.1}, output_labels=ps.output_labels,
        undetermined={"kn_x1": out["kn_x1"]})
    js = summary(ident, model, ps, {})["parameters"]
    assert js["kn_x1"]["identifiable"] is False and js["kn_x1"]["status"] == "undetermined"
    assert "bias" in js["kn_x1"]["reason"] and js["ki_x1"]["identifiable"] is True


def test_progress_reports_evaluations_and_cost(monkeypatch):
    """Issue 17 item 5: a stage's progress moves with the fit (residual evaluations out of the
    stage's budget, and the cost), not 0/1 -> 1/1; the last report of each stage is its
    final cost as least_squares returns it."""
    import rotorcli.identify.fit as fit_mod

    monkeypatch.setattr(fit_mod, "REPORT_EVERY_S", 0.0)
    rig, model = tiny()
    trig, _ = truth_rig(np.random.default_rng(7))
    calls = []
    ident = identify(model, rig, parse_params(PARAMS_7), [("a", prbs(trig, 1, 0.4))],
                     progress=lambda stage, done, total, **info: calls.append(
                         (stage, done, total, info)))
    for st in ident.stages:
        mine = [c for c in calls if c[0].startswith(f"stage {st.index} ")]
        inside = [c for c in mine if "nfev" in c[3] and c[1] < c[2]]
        assert len(inside) >= 3, mine[:3]
        done = [c[1] for c in inside]
        assert done == sorted(done) and done[-1] > done[0]
        assert mine[-1][1] == mine[-1][2]
        assert mine[-1][3]["cost"] == pytest.approx(st.cost, rel=1e-12)
