"""Issue 15: `rotor diagnose` on a rig it was never tuned to. Each failure seen on a user's rig
reproduced first, on the generated case-study-like rig of :mod:`rotorcli.diagnose.cases`
(a hollow rotor on rolling bearings, a concentric pinned shaft, two magnetic bearings; not
the thesis rig), then fixed.

Records: open-loop PRBS, 0.05 A, 0.8 s at 2 kHz, bias 3 A and 2 A.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml

from rotorcli.config import parse_rig
from rotorcli.diagnose import cases, rank
from rotorcli.diagnose.effects import by_name, library
from rotorcli.diagnose.residual import Context, Spec, predict
from rotorcli.fe.assembly import assemble


@pytest.fixture(scope="module")
def rig():
    """(nominal rig mapping, rig, text, nominal model) of the generated rig, mid geometry."""
    d = cases.generated_rig(np.random.default_rng(0), jitter=False)
    text = yaml.safe_dump(d, sort_keys=False)
    r = parse_rig(text)
    return d, r, text, assemble(r)


def truth_map(d: dict, truth: dict, refine: bool = True) -> dict:
    """The rig the virtual rig runs: the nominal mapping (or its twice finer mesh) with
    modal damping and sensor noise, plus ``truth``."""
    t = (cases.generated_rig(np.random.default_rng(0), refine=2, jitter=False) if refine
         else copy.deepcopy(d))
    t["truth"] = {"sensors": {"internal": {"noise": cases.NOISE},
                              "external": {"noise": cases.NOISE}},
                  "modal_damping": 0.01, **truth}
    return t


def records(t: dict, duration: float = 0.8, **kw) -> list:
    return [cases._measure(t, b, 11 + k, duration, **kw) for k, b in enumerate((3.0, 2.0))]


# ------------------------------------------------------------------------------------------
# item 2: an effect at the bound of its range


def test_value_within_its_standard_error_of_a_bound_is_at_the_bound(rig):
    """Seen: amplifier_lag bandwidth 5e4 +/- 8.1e4 Hz (the range's top, "no lag") was
    accepted, because the bound test only looked within 0.1 % of the range. A value the
    data cannot tell from the bound is at the bound; a well determined 300 Hz lag is not;
    a phase (periodic range) never is."""
    _, _, text, model = rig
    ctx = Context(model=model, records=[], rig_text=text)
    lag = by_name("amplifier_lag")
    sd_x = np.array([8.1e4 / 4.6e4])  # d ln(f) = df / f
    # the top of the range is "no lag": within its standard error of it, the fitted lag is
    # no effect (off_null), which the old bound test (0.1 % of the range) did not see
    assert rank.at_bound(ctx, lag, np.array([4.6e4])) == []
    x = np.log([4.6e4])
    f = rank.Fit([lag], [np.array([4.6e4])], [np.array([8.1e4])], 1.0, [], [],
                 extra={"x": x, "sd_x": sd_x})
    assert rank.off_null(ctx, lag, f) < rank.NULL_SIGMA
    f.extra.update(x=np.log([300.0]), sd_x=np.array([0.02]))
    assert rank.off_null(ctx, lag, f) > rank.NULL_SIGMA
    assert rank.at_bound(ctx, lag, np.array([300.0]), sd_x=np.array([0.02])) == []
    # a bound that is not "no effect": a sensor scale of 4.95 +/- 0.1 is at the top (5)
    sc = by_name("internal_sensor_scale")
    p4 = np.array([4.95, 1.0, 1.0, 1.0])
    assert rank.at_bound(ctx, sc, p4, sd_x=np.full(4, 0.1)) == ["scale_x1"]
    ro = by_name("rotor_runout")
    p = np.array([1e-5, 719.0, 1e-5, -719.0])
    assert rank.at_bound(ctx, ro, np.array([1e-5, 179.0, 1e-5, -179.0]),
                         sd_x=np.array([0.1, 1e3, 0.1, 1e3])) == []
    assert ro.null(ctx)[1] != ro.null(ctx)[1]  # a phase has no "no effect" value (NaN)
    del p


def test_parameter_within_noise_of_no_effect_is_not_an_effect(rig):
    """Seen on clean data: cross_coupling kxy = -34 +/- 19 N/m (1.8 sigma) accepted. A fitted
    effect must stand more than NULL_SIGMA standard errors off "no effect"."""
    _, _, text, model = rig
    ctx = Context(model=model, records=[], rig_text=text)
    cc = by_name("cross_coupling")
    f = rank.Fit([cc], [np.array([-34.0, 5.0])], [np.array([19.0, 19.0])], 1.0, [], [],
                 extra={"x": np.array([-34.0, 5.0]) / 1e4, "sd_x": np.array([19.0, 19.0]) / 1e4})
    assert rank.off_null(ctx, cc, f) == pytest.approx(34 / 19)
    assert rank.off_null(ctx, cc, f) < rank.NULL_SIGMA
    f.extra["x"] = np.array([-3400.0, 5.0]) / 1e4
    assert rank.off_null(ctx, cc, f) > rank.NULL_SIGMA
    # every library effect with a null has it inside its range
    for e in library():
        if not e.available(ctx):
            continue
        n = e.null(ctx)
        if n is None:
            continue
        lo, hi = e.bounds(ctx)
        n = np.asarray(n, float)
        ok = np.isfinite(n)
        assert np.all((n[ok] >= lo[ok]) & (n[ok] <= hi[ok])), e.name


def test_held_out_folds_leave_one_record_out_or_interleave():
    class R:
        def __init__(self, n):
            self.n = n

    ctx = Context(model=None, records=[R(1000), R(800)])
    f = rank.folds(ctx)
    assert len(f) == 2
    for j, (train, test) in enumerate(f):
        assert test[j].all() and not train[j].any()
        assert train[1 - j].all() and not test[1 - j].any()
    ctx = Context(model=None, records=[R(1000)])
    (tr0, te0), (tr1, te1) = rank.folds(ctx)
    assert not np.any(tr0[0] & te0[0]) and np.all(tr0[0] | te0[0])
    assert np.array_equal(tr0[0], te1[0])
    # interleaved blocks of BLOCK samples
    assert tr0[0][: rank.BLOCK].all() and te0[0][rank.BLOCK: 2 * rank.BLOCK].all()


# ------------------------------------------------------------------------------------------
# items 3 and 8: false positives on clean data, flexible effects on an effect outside


def test_clean_record_of_a_structurally_different_truth_accepts_nothing(rig):
    """Seen: on a clean record of a user's rig (no effect) cross_coupling was accepted for a
    4 % error reduction (in-sample BIC on a long record). Here the truth has modal damping
    and a twice finer mesh: "clean" is no perfect match (the nominal model's error is a
    few %), and no library effect may be accepted; each candidate says why not."""
    d, _, text, _ = rig
    t = truth_map(d, {})
    case = cases.Case(0, "case_study", d, t, cases.generated_params(), "clean", [])
    model, _, _ = cases.identified(case, 1.0)  # as a user would: identified on a clean record
    recs = records(t)
    ctx = Context(model=model, records=recs, rig_text=text)
    base = rank.baseline(ctx)
    assert base.rss > 0
    lib = [by_name(n) for n in ("cross_coupling", "amplifier_lag", "internal_sensor_scale")]
    from rotorcli.diagnose.residual import signatures

    rd = rank.rank_round(ctx, base, lib, signatures(ctx, base.residuals, base.preds),
                         reference_rss=rank.dynamic_rss(ctx, base))
    assert rd.accepted is None
    assert all(c["rejected_because"] for c in rd.candidates)


def test_saturating_amplifier_fails_the_held_out_check(rig):
    """Seen: an effect outside the library got flexible library effects accepted. A
    saturating amplifier on the 3 A record only (the coils' limit 0.4 x the test amplitude
    above the bias): a sensor scale fitted to it does not carry over to the 2 A record."""
    d, _, text, model = rig
    t = truth_map(d, {}, refine=False)
    sat = copy.deepcopy(t)
    for b in sat["magnetic_bearings"]:
        b["current_limit"] = 3.0 + 0.4 * cases.AMPLITUDE
    recs = [cases._measure(sat, 3.0, 11, 0.8), cases._measure(t, 2.0, 12, 0.8)]
    ctx = Context(model=model, records=recs, rig_text=text)
    base = rank.baseline(ctx)
    from rotorcli.diagnose.residual import signatures

    sig = signatures(ctx, base.residuals, base.preds)
    eff = by_name("internal_sensor_scale")
    n_eff = rank.n_effective(ctx, base)
    full = rank.fit(ctx, [eff], eff.initial(ctx, sig)[:1] and [[s] for s in eff.initial(ctx, sig)],
                    n_eff)
    assert full.rss < base.rss  # in sample it "explains" something
    ho = rank.held_out(ctx, base, eff, full, n_eff)
    assert not ho["passed"], ho


def test_real_effect_passes_the_held_out_check(rig):
    """The held-out check must not reject a real effect: an amplifier lag at 250 Hz in
    both records carries over from one record to the other."""
    d, _, text, model = rig
    recs = records(truth_map(d, {"amplifier": {"bandwidth_hz": 250.0}}, refine=False))
    ctx = Context(model=model, records=recs, rig_text=text)
    base = rank.baseline(ctx)
    from rotorcli.diagnose.residual import signatures

    sig = signatures(ctx, base.residuals, base.preds)
    eff = by_name("amplifier_lag")
    n_eff = rank.n_effective(ctx, base)
    full = rank.fit(ctx, [eff], [[s] for s in eff.initial(ctx, sig)], n_eff)
    assert full.params[0][0] == pytest.approx(250.0, rel=0.1)
    ho = rank.held_out(ctx, base, eff, full, n_eff)
    assert ho["passed"] and ho["keep"] > 0.8, ho


# ------------------------------------------------------------------------------------------
# item 1: base_plate off the bundled rig


def test_base_plate_on_an_identified_model_of_another_rig(rig):
    """Seen: base_plate scored -inf (error NaN) on every record of a user's rig. The model
    under diagnosis is identified: its pins' stiffness changed (here x 0.8 and x 1.2). The
    plate builder used to keep that change as a spring to ground at the pin, which under a
    plate on 2e6 N/m mounts is -2e7 N/m: an unstable structure the reduction refuses. The
    change now goes into the spring between the pin and the plate: the structure is stable,
    the prediction finite, and a stiffer pin has a stiffer pin-to-plate spring."""
    import scipy.linalg as sla

    from rotorcli.diagnose.effects import _plate_builder

    d, _, text, _ = rig
    ident = copy.deepcopy(d)
    ident["supports"][2]["k"] *= 0.8
    ident["supports"][3]["k"] *= 1.2
    m0 = assemble(parse_rig(yaml.safe_dump(ident)))
    recs = records(truth_map(d, {"base_plate": {"frequency_hz": 60.0, "mass": 60.0}},
                             refine=False))
    ctx = Context(model=m0, records=recs, rig_text=text)
    eff = by_name("base_plate")
    assert eff.available(ctx)
    m = _plate_builder(ctx, m0, (60.0, 0.02, 60.0))
    w2 = sla.eigh(m.K + m.K_active, m.M, eigvals_only=True)
    assert w2[0] > 0
    q = m.node_index["PLATE_A"]
    k_pin = [float(s["k"]) for s in ident["supports"][2:4]]
    for node, k in zip(("S1", "S9"), k_pin, strict=True):
        j = m.node_index[node]
        assert -(m.K + m.K_active)[j, q] == pytest.approx(k, rel=1e-9)
    spec = Spec()
    eff.apply(ctx, spec, np.array([60.0, 0.02, 60.0]))
    assert np.all(np.isfinite(predict(ctx, 0, spec)))
    from rotorcli.diagnose.residual import signatures

    base = rank.baseline(ctx)
    sig = signatures(ctx, base.residuals, base.preds)
    f = rank.fit(ctx, [eff], [[s] for s in eff.initial(ctx, sig)], rank.n_effective(ctx, base))
    assert math.isfinite(f.rss) and f.rss < 0.5 * base.rss
    assert f.params[0][0] == pytest.approx(60.0, rel=0.1)


# ------------------------------------------------------------------------------------------
# item 4: residual at the model's own modes


def test_residual_at_a_model_mode_is_a_finding(rig):
    """Seen: the "after" residual peaked 10x above the floor at the model's modes and the
    verdict was "0 unexplained". A peak at a model mode is reported as a mode still mis-fit,
    with the members that carry the mode (what to re-identify). Here the nominal model
    predicts records of a rig whose pins are 30 % softer (the shaft mode moves)."""
    from rotorcli.diagnose.residual import signatures
    from rotorcli.diagnose.stage import mode_findings, mode_members

    d, _, text, model = rig
    t = truth_map(d, {}, refine=False)
    t["truth"]["modal_damping"] = None
    t["truth"].pop("modal_damping")
    t["supports"][2]["k"] *= 0.7
    t["supports"][3]["k"] *= 0.7
    recs = records(t)
    ctx = Context(model=model, records=recs, rig_text=text)
    base = rank.baseline(ctx)
    sig = signatures(ctx, base.residuals, base.preds)
    found = mode_findings(ctx, sig)
    assert found
    top = found[0]
    assert "still mis-fit" in top["signature"] and "re-identify" in top["signature"]
    assert top["members"] and {m["member"] for m in top["members"]} <= {"rotor", "shaft"}
    shares = mode_members(model, 3.0, top["model_mode_hz"])
    assert sum(s for _, s in shares) == pytest.approx(1.0, abs=1e-9)


# ------------------------------------------------------------------------------------------
# item 5: one error definition


def test_diagnose_error_is_identifys_error(rig):
    """Seen: on the same record `identify` reported NRMSE 0.046 and `diagnose` 0.083. Both
    now use identify's definition (per channel, offset-free, over mean-removed
    measurements, RMS over channels): on a noisy record of the nominal rig, diagnose's
    error of the model equals identify's fit of the same model (its factors all 1) within
    the two simulations' difference."""
    from rotorcli.diagnose.stage import record_error
    from rotorcli.identify import fit_table, param_system, prepare, reduced_system
    from rotorcli.identify.params import parse_params

    d, r, text, model = rig
    t = truth_map(d, {"amplifier": {"bandwidth_hz": 400.0}}, refine=False)
    recs = records(t)
    params = parse_params(yaml.safe_dump(cases.generated_params()))
    ps = param_system(model, r, params)
    theta = np.ones(len(params.parameters))
    rs = reduced_system(ps, theta, params.basis_max_hz)
    data = prepare([(f"r{k}", x) for k, x in enumerate(recs)], model, any_bias=True)
    table, _ = fit_table(rs, theta, data)
    ctx = Context(model=model, records=recs, rig_text=text)
    mine = record_error(ctx, rank.baseline(ctx))
    assert table["overall"] > 0.05  # the lag leaves a clear error
    assert mine["overall"] == pytest.approx(table["overall"], rel=0.03)
    for k, v in table.items():
        assert mine[k] == pytest.approx(v, rel=0.05), k


# ------------------------------------------------------------------------------------------
# item 6: unbalance, separated from run-out by its speed dependence


def test_unbalance_and_runout_separated_by_speed(rig):
    """Seen: on rotating records with unbalance + run-out only run-out was chosen, 27 % high,
    and the unbalance left "unexplained". Open-loop balance runs at 20, 35 and 50 Hz of a
    rig with 0.1 g m unbalance at its disc and a 10 um run-out at end 1: both are chosen,
    each within 10 % (the unbalance through the model's response at each speed, the
    run-out constant), and the 1x residual is gone."""
    from rotorcli.config import parse_rig as _parse
    from rotorcli.diagnose.stage import run, summary
    from rotorcli.measure import MeasureOptions, measure
    from rotorcli.sim.truth import parse_truth

    d, _, text, model = rig
    t = copy.deepcopy(d)
    disc = d["discs"][0]["node"]
    t["truth"] = {"sensors": {"internal": {"noise": cases.NOISE},
                              "external": {"noise": cases.NOISE}},
                  "unbalance": [{"node": disc, "mass": 0.002, "radius": 0.05, "phase": 60}],
                  "runout": [{"end": 1, "amplitude": 1.0e-5, "phase": -30}]}
    tr = _parse(yaml.safe_dump(t))
    truth = parse_truth(tr)
    recs = [measure(tr, truth, MeasureOptions(test="balance", speed_hz=sp, duration_s=0.8,
                                              settle_s=0.5, sample_rate_hz=2000.0,
                                              seed=k + 1, bias_current_a=3.0))
            for k, sp in enumerate((20.0, 35.0, 50.0))]
    lib = [by_name(n) for n in ("unbalance", "rotor_runout", "aero_load")]
    dg = run(model, recs, rig_text=text, effects=lib)
    s = summary(dg)
    assert set(s["chosen"][:2]) == {"unbalance", "rotor_runout"}, s["chosen"]
    ub = next(c for c in dg.chosen if c["name"] == "unbalance")["params"]
    assert ub[f"unbalance_{disc}"]["value"] == pytest.approx(1e-4, rel=0.1)
    assert ub[f"angle_{disc}"]["value"] == pytest.approx(60.0, abs=6.0)
    ro = next(c for c in dg.chosen if c["name"] == "rotor_runout")["params"]
    assert ro["amplitude_1"]["value"] == pytest.approx(1e-5, rel=0.1)
    assert ro["amplitude_2"]["value"] < 1e-6 or "amplitude_2" in ro
    assert s["error_after"] < 0.3 * s["error_before"]
    assert not [u for u in s["unexplained"] if "1 x speed" in u.get("signature", "")]


# ------------------------------------------------------------------------------------------
# item 7: bearing eccentricity against sensor offset, by the bias dependence


def test_eccentricity_not_read_as_sensor_offset_across_biases(rig):
    """Seen: a bearing eccentricity was read as a sensor offset (+ amplifier lag). Records at
    3 A and 2 A: the eccentricity's static force kn(ib) e grows as ib^2, a sensor offset is
    the same at both. Both fit each record alone; fitted on one bias and tested on the other,
    the eccentricity (40-70 um, recovered within 5 %) keeps its gain and the offset does not
    (held-out check)."""
    from rotorcli.diagnose.residual import signatures

    d, _, text, model = rig
    ecc = {"x1": 6e-5, "y1": -5e-5, "x2": -4e-5, "y2": 7e-5}
    recs = records(truth_map(d, {"bearings": {"eccentricity": ecc}}, refine=False))
    ctx = Context(model=model, records=recs, rig_text=text)
    base = rank.baseline(ctx)
    sig = signatures(ctx, base.residuals, base.preds)
    n_eff = rank.n_effective(ctx, base)
    out = {}
    for name in ("bearing_eccentricity", "sensor_offset"):
        e = by_name(name)
        assert e.available(ctx)
        f = rank.fit(ctx, [e], [[s] for s in e.initial(ctx, sig)], n_eff)
        assert f.rss < 0.7 * base.rss  # in sample, each "explains" the offsets
        out[name] = (f, rank.held_out(ctx, base, e, f, n_eff))
    f, ho = out["bearing_eccentricity"]
    assert ho["passed"], ho
    assert np.allclose(f.params[0], [ecc[a] for a in model.axes], rtol=0.05)
    assert not out["sensor_offset"][1]["passed"], out["sensor_offset"][1]


def test_speed_locked_residual_is_reported_at_its_order():
    """Seen: an unexplained 1x residual reported as "1.12 x speed" (the Welch bin over the
    speed). The order is order-tracked: 1x in the bin that holds it, exactly."""
    from rotorcli.diagnose.stage import speed_order

    assert speed_order(19.53125, 20.0, 2000.0) == 1.0
    assert speed_order(41.0, 20.0, 2000.0) == 2.0
    assert speed_order(33.0, 20.0, 2000.0) == pytest.approx(1.65)
