"""Issue 16 on the bundled truth rig: configs/thesis_rig.yaml identified from the virtual rig
configs/thesis_rig_truth.yaml, with the small-amplitude PRBS records of
pipelines/thesis_rig.mk (prbs_id.h5 at the model's 3 A, prbs_id_2A.h5 at 2 A: the same
`rotor measure` options through :func:`rotorcli.measure.measure`).

The truth's bearings are nominal (its ``bearings`` section declares eccentricity and loss
damping, no constant scale), so every kn and ki factor's truth is 1. Its external sensors have
Table 4.5's gain errors (x 1.6, 1.7, 1.4, 1.4), which the bundled params file has no factor
for (the diagnose stage finds them downstream): these tests use the bundled file plus one
``sensor_scale`` factor per external axis, so that the gains do not leak into ki.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rotorcli.config import load_rig
from rotorcli.fe.assembly import assemble
from rotorcli.identify import identify
from rotorcli.identify.params import parse_params
from rotorcli.measure import MeasureOptions, measure
from rotorcli.sim.truth import parse_truth

ROOT = Path(__file__).resolve().parents[1]
AXES = ("x1", "y1", "x2", "y2")
BEARING = [f"{k}_{a}" for k in ("kn", "ki") for a in AXES]
SENSORS = "".join(f"  - {{name: ext_{a}, kind: sensor_scale, sensor: external, axes: [{a}]}}\n"
                  for a in AXES)
TOL = 0.05  # issue 16: the bearing parameters within 5 % of the truth


def params_text() -> str:
    """configs/thesis_rig_params.yaml + the 4 external sensor_scale factors."""
    return (ROOT / "configs" / "thesis_rig_params.yaml").read_text().rstrip("\n") + "\n" + SENSORS


def record(trig, seed: int, bias: float | None = None):
    """pipelines/thesis_rig.mk's prbs_id.h5 (seed 21, 3 A) / prbs_id_2A.h5 (seed 24, 2 A):
    --duration 2 --amplitude 0.02 --sample-rate 4000 --control-rate 8000."""
    return measure(trig, parse_truth(trig), MeasureOptions(
        test="prbs", seed=seed, duration_s=2.0, amplitude_a=0.02, sample_rate_hz=4000.0,
        control_rate_hz=8000.0, bias_current_a=bias))


@pytest.fixture(scope="module")
def rig_records():
    rig, _ = load_rig(ROOT / "configs" / "thesis_rig.yaml")
    trig, _ = load_rig(ROOT / "configs" / "thesis_rig_truth.yaml")
    assert "constant_scale" not in (ROOT / "configs" / "thesis_rig_truth.yaml").read_text()
    return rig, assemble(rig), [("prbs_id", record(trig, 21)),
                                ("prbs_id_2A", record(trig, 24, 2.0))]


@pytest.fixture(scope="module")
def joint(rig_records):
    """Both records identified jointly (kn ~ ib^2, ki ~ ib, eq. 5.12)."""
    rig, model, recs = rig_records
    return identify(model, rig, parse_params(params_text()), recs)


@pytest.mark.slow
def test_bearings_within_5_percent_from_both_biases_jointly(joint):
    """prbs_id (3 A) and prbs_id_2A (2 A) identified jointly: every kn and ki factor is
    reported identifiable and within 5 % of the truth's 1 (measured: kn 0.972-1.029, ki
    0.954-0.986), and the external gains come out near Table 4.5's (the staged widths may
    hold one a little short, on a bound: within 3 %). Their intervals are not checked
    here: the truth's undeclared effects (bearing loss damping, amplifier, clamps beyond
    the stage widths) bias kn_x1 4 standard errors (0.972 +- 0.006, measured)."""
    th = dict(zip(joint.names, joint.theta, strict=True))
    assert joint.fit_after["overall"] < joint.fit_before["overall"] / 3
    for n in BEARING:
        assert joint.identifiable(n), (n, joint.status(n))
        assert th[n] == pytest.approx(1.0, abs=TOL), (n, th[n])
    for a, g in {"x1": 1.6, "y1": 1.7, "x2": 1.4, "y2": 1.4}.items():
        assert th[f"ext_{a}"] == pytest.approx(g, rel=0.03), (a, th[f"ext_{a}"])


@pytest.mark.slow
def test_table_6_3_trend_from_the_identified_model(rig_records, joint):
    """Table 6.3: the rotor mode falls as the bias rises (47.0 Hz at 2 A, 44.1 at 3 A on the
    thesis's rig), because the bearing's negative stiffness grows as ib^2. The jointly
    identified model, rescaled to 2 A as `rotor bias-study` does (eq. 5.12: kn(2 A) /
    kn(3 A) = (2/3)^2, ki(2 A) / ki(3 A) = 2/3), has the truth model's rotor-mode frequency
    at 2 A and 3 A within 0.5 % and its fall from 2 A to 3 A within 10 % (measured: 45.47 /
    43.37 Hz, fall 2.101 against 2.097 Hz). The fall grows 1.25 x as fast as kn: the same
    model with kn 10 % high fails it (checked here)."""
    from dataclasses import replace

    from rotorcli.bias_study import model_frequencies
    from rotorcli.identify import identified_model
    from rotorcli.reduce import bearing_gains
    from rotorcli.sim.truth import virtual_rig

    _, model, _ = rig_records
    trig, _ = load_rig(ROOT / "configs" / "thesis_rig_truth.yaml")
    m_true = virtual_rig(trig, parse_truth(trig)).model
    m_id = identified_model(model, joint.system, joint.theta)
    kn2, ki2 = bearing_gains(m_id.kn, m_id.ki, m_id.bias_current, m_id.bearing_constant,
                             m_id.gap, 2.0)
    np.testing.assert_allclose(kn2 / m_id.kn, (2 / 3) ** 2, rtol=1e-12)
    np.testing.assert_allclose(ki2 / m_id.ki, 2 / 3, rtol=1e-12)

    def rotor_mode(m) -> dict[float, float]:
        return {b: model_frequencies(m, b)[0] for b in (2.0, 3.0)}

    def follows(f: dict[float, float], ref: dict[float, float]) -> bool:
        fall, fall_ref = f[2.0] - f[3.0], ref[2.0] - ref[3.0]
        return (fall_ref > 0 and all(abs(f[b] / ref[b] - 1) <= 0.005 for b in ref)
                and abs(fall / fall_ref - 1) <= 0.1)

    f_true, f_id = rotor_mode(m_true), rotor_mode(m_id)
    assert follows(f_id, f_true), (f_id, f_true)
    assert not follows(rotor_mode(replace(m_id, kn=1.1 * m_id.kn)), f_true)


@pytest.mark.slow
def test_kn_from_one_bias_holds_the_truth_or_says_why_not(rig_records):
    """From the 3 A record alone each kn is reported either with a 2-sigma interval that
    contains the truth, or not identifiable from these records, naming the record that
    would determine it (a second bias current). Measured: kn_x1 0.981 +- 0.003 and kn_x2
    1.019 +- 0.027 are tied (r = +0.995, 0.994) to their end's rolling-bearing stiffness,
    frozen as not identifiable on a stage bound (x 1.2; truth 1): reported not
    identifiable; kn_y1 0.980 +- 0.033 and kn_y2 1.029 +- 0.034 hold the truth."""
    rig, model, recs = rig_records
    ident = identify(model, rig, parse_params(params_text()), recs[:1])
    reported = 0
    for i, n in enumerate(ident.names):
        if not n.startswith("kn_"):
            continue
        if ident.identifiable(n):
            reported += 1
            assert abs(ident.theta[i] - 1.0) <= 2 * ident.stderr[i], (n, ident.theta[i],
                                                                      ident.stderr[i])
        else:
            assert "second bias current" in (ident.undetermined.get(n, "")
                                              + ident.frozen.get(n, "")), n
    assert reported >= 2
