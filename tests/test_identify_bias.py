"""Issue 16: kn and ki at several bias currents (eq. 5.12, Table 6.3).

The thesis's Table 6.3 measures the rig's natural frequencies against the bias current: the
rotor mode falls from 47.7 Hz (no bias) through 47.0 (2 A) and 44.1 (3 A) to 34.7 Hz (5 A),
the secondary shaft's from 114.8 to 108.5 Hz, because the bearing's negative stiffness grows
as the square of the bias, eq. 5.11-5.12: kn = k0 ib^2 / g0^3, ki = k0 ib / g0^2. Here the
identified model's kn and ki at the records' biases are checked against that law and against
the truth's, with kn and ki fitted freely per bias (``bearings_per_bias``), on the one-bearing
rig of tests/rigs.py (its truth: the bearing constant per axis, the shaft damping and the
clamps' stiffness off nominal; records at the model's 2.5 A and at 1.5 A). Then item 3: an
external sensor's gain error against ki (the optional ``sensor_scale`` factor).
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from rigs import TINY
from test_identify_honest import NOISE, PARAMS_7, prbs, tiny, truth_rig

from rotorcli.config import parse_rig
from rotorcli.identify import (
    _residual_time,
    bearing_constants,
    identified_model,
    identify,
    param_system,
    prepare,
    reduced_system,
)
from rotorcli.identify.params import parse_params

PER_BIAS = PARAMS_7.replace("small_signal: false", "small_signal: false\nbearings_per_bias: true")


@pytest.fixture(scope="module")
def fitted():
    trig, true = truth_rig(np.random.default_rng(7), spread=0.1)
    rig, model = tiny()
    recs = [("at_2.5A", prbs(trig, 1)), ("at_1.5A", prbs(trig, 2, bias=1.5))]
    ident = identify(model, rig, parse_params(PER_BIAS), recs)
    return ident, model, true


def test_kn_and_ki_per_bias_follow_eq_5_12_and_the_truth(fitted):
    """Fitted freely at 2.5 A and at 1.5 A, the factors (each on the eq. 5.12 law-scaled
    nominal) agree between the biases, so the identified kn(1.5) / kn(2.5) = (1.5 / 2.5)^2 and
    ki(1.5) / ki(2.5) = 1.5 / 2.5 within 1.5 %, and both are the truth's within 2 % (measured:
    0.5 % and 0.3 %)."""
    ident, model, true = fitted
    th = dict(zip(ident.names, ident.theta, strict=True))
    assert {"kn_x1@1.5A", "ki_y1@1.5A"} <= set(th)
    for ax in ("x1", "y1"):
        for kind in ("kn", "ki"):
            base, other = th[f"{kind}_{ax}"], th[f"{kind}_{ax}@1.5A"]
            assert other / base == pytest.approx(1.0, abs=0.015), (kind, ax)
            for v in (base, other):
                assert v == pytest.approx(true[f"{kind}_{ax}"], rel=0.02), (kind, ax)
    # the identified model keeps the model-bias factors
    m_id = identified_model(model, ident.system, ident.theta)
    j = model.axes.index("x1")
    assert m_id.kn[j] == pytest.approx(th["kn_x1"] * model.kn[j], rel=1e-12)


def test_k0_and_gap_from_kn_and_ki_together(fitted):
    """k0 = ib ki^3 / kn^2 and g0 = ib ki / kn (eq. 5.12 solved for both) per axis and bias:
    the truth's k0 (nominal x its constant scale) within 3 % and the nominal gap within 1 %
    (the truth scales k0 only), at both biases, with a standard error (measured: 1.4 % and
    0.5 % at worst)."""
    ident, model, true = fitted
    rows = bearing_constants(ident, model)
    assert {(r["axis"], r["bias_a"]) for r in rows} == {(a, b) for a in ("x1", "y1")
                                                        for b in (1.5, 2.5)}
    for r in rows:
        j = model.axes.index(r["axis"])
        assert r["k0"] == pytest.approx(model.bearing_constant[j] * true[f"kn_{r['axis']}"],
                                        rel=0.03), r
        assert r["g0_m"] == pytest.approx(model.gap[j], rel=0.01), r
        assert r["k0_stderr"] is not None and 0 < r["k0_stderr"] < 0.1 * r["k0"]


# -- sensor gain against ki (issue 16, item 3) --------------------------------------------
SCALE = PARAMS_7 + """  - {name: ext_x1, kind: sensor_scale, sensor: external, axes: [x1]}
  - {name: ext_y1, kind: sensor_scale, sensor: external, axes: [y1]}
"""
K0_SCALE = {"x1": 0.95, "y1": 1.04}  # truth: bearing constant per axis (kn and ki follow)
EXT_SCALE = {"x1": 1.08, "y1": 0.94}  # truth: external sensor gains, undeclared in the model


@pytest.fixture(scope="module")
def scaled():
    d = yaml.safe_load(yaml.safe_dump(TINY))
    d["truth"] = {"bearings": {"constant_scale": K0_SCALE},
                  "sensors": {"internal": {"noise": NOISE},
                              "external": {"noise": NOISE, "scale": EXT_SCALE}}}
    trig = parse_rig(yaml.safe_dump(d, sort_keys=False))
    rig, model = tiny()
    return rig, model, [("at_2.5A", prbs(trig, 1)), ("at_1.5A", prbs(trig, 2, bias=1.5))]


def test_sensor_scale_separates_the_external_gain_from_ki(scaled):
    """An external sensor's gain is a row of the MIMO response, ki a column: with the
    internal sensors calibrated they separate. Without a sensor_scale factor the 8 % / -6 %
    gains end up in ki (measured 3.5 % and 3 % off); with one per axis, ki and the gains are
    both the truth's within 1 % (measured 0.15 % and 0.1 %)."""
    rig, model, recs = scaled
    plain = identify(model, rig, parse_params(PARAMS_7), recs)
    th = dict(zip(plain.names, plain.theta, strict=True))
    assert any(abs(th[f"ki_{a}"] / K0_SCALE[a] - 1) > 0.02 for a in K0_SCALE)
    ident = identify(model, rig, parse_params(SCALE), recs)
    th = dict(zip(ident.names, ident.theta, strict=True))
    for a in K0_SCALE:
        assert th[f"ki_{a}"] == pytest.approx(K0_SCALE[a], rel=0.01), a
        assert th[f"kn_{a}"] == pytest.approx(K0_SCALE[a], rel=0.01), a
        assert th[f"ext_{a}"] == pytest.approx(EXT_SCALE[a], rel=0.01), a
        assert ident.status(f"ext_{a}") == "estimated"
    # the identified model's external sensor row carries the gain
    m_id = identified_model(model, ident.system, ident.theta)
    np.testing.assert_allclose(m_id.C_external[0], model.C_external[0] * th["ext_x1"])


def test_ki_with_both_sensor_gains_free_is_not_identifiable(scaled):
    """ki x c with both sensor gains of that axis / c leaves every output of the plane
    unchanged (a column and all its rows scaled back): the cost is flat along it to rounding
    (while ki alone rises), and identify reports those factors as not identifiable."""
    rig, model, recs = scaled
    text = SCALE + "  - {name: int_x1, kind: sensor_scale, sensor: internal, axes: [x1]}\n"
    params = parse_params(text)
    ident = identify(model, rig, params, recs, require_convergence=False)
    assert {"ki_x1", "ext_x1", "int_x1"} & set(ident.undetermined)
    assert ident.identifiable("ki_y1") and ident.identifiable("ext_y1")
    ps = param_system(model, rig, params)
    rs = reduced_system(ps, ident.theta, 2500.0)
    data = prepare(recs, model, any_bias=True)
    i, j, k = (ident.names.index(n) for n in ("ki_x1", "int_x1", "ext_x1"))

    def cost(c: float, compensate: bool) -> float:
        th = ident.theta.copy()
        th[i] *= c
        if compensate:
            th[j] /= c
            th[k] /= c
        return float(np.sum(_residual_time(rs, th, data) ** 2))

    c0 = cost(1.0, False)
    assert cost(1.05, True) == pytest.approx(c0, rel=1e-9)
    assert cost(1.05, False) > 1.1 * c0  # ki alone: +20 % at +5 % (measured)
