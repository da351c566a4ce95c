"""Issue 15, pairs of library effects: the failures of the benchmark's pair cases
(`benchmarks/diagnose_matrix.py --only pair`), each reproduced first, then fixed.

Seen (seed 47, a base plate and anisotropic supports): after the plate was accepted, the
anisotropy fitted jointly with it scored Delta BIC -14 against the plate alone. Both effects
re-assemble the rig from its YAML, one at a time: in a structure with both, the second
builder started again from the YAML and discarded the plate. Seen (seed 18, a base plate and
an external sensor scale of 1.2-1.6): the scale, Delta BIC 2000 in the second round, was
refused because it "explained" only 2.9 % of the *bare* model's residual, 96 % of which the
plate had already explained.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from rotorcli.config import parse_rig
from rotorcli.diagnose import cases, rank
from rotorcli.diagnose.effects import by_name
from rotorcli.diagnose.residual import Context, Spec, signatures
from rotorcli.fe.assembly import assemble
from rotorcli.sim.truth import (
    BasePlate,
    SupportScale,
    Truth,
    base_plate_rig,
    scaled_supports_rig,
)


@pytest.fixture(scope="module")
def rig():
    d = cases.generated_rig(np.random.default_rng(0), jitter=False)
    text = yaml.safe_dump(d, sort_keys=False)
    r = parse_rig(text)
    return r, text, assemble(r)


def test_plate_and_support_scales_compose_like_the_virtual_rig(rig):
    """The model of a structure with a base plate *and* scaled supports is the virtual
    rig's (base_plate_rig(scaled_supports_rig(rig))), whichever order the effects were
    added in, and differs from either effect alone."""
    r, text, model = rig
    ctx = Context(model=model, records=[], rig_text=text)
    plate, aniso = by_name("base_plate"), by_name("support_anisotropy")
    assert plate.available(ctx)
    ctx.rig = r
    pp, pa = np.array([60.0, 0.02, 60.0]), np.array([1.6, 0.7])
    both = []
    for order in ((plate, pp), (aniso, pa)), ((aniso, pa), (plate, pp)):
        spec = Spec()
        for e, p in order:
            e.apply(ctx, spec, p)
        both.append(ctx.model_for(spec.struct))
    groups = list({"shaft": ["pin_1", "pin_2"]}.items())
    truth = Truth(base_plate=BasePlate(mass=60.0, frequency_hz=60.0, damping_ratio=0.02),
                  supports=[SupportScale(support=n, x=1.6, y=0.7) for _, ns in groups
                            for n in ns])
    ref = assemble(base_plate_rig(scaled_supports_rig(r, truth), truth))
    for m in both:
        np.testing.assert_allclose(m.K, ref.K, rtol=1e-12, atol=1e-6)
        np.testing.assert_allclose(m.M, ref.M, rtol=1e-12, atol=1e-12)
    alone = []
    for e, p in ((plate, pp), (aniso, pa)):
        spec = Spec()
        e.apply(ctx, spec, p)
        alone.append(ctx.model_for(spec.struct))
    assert alone[0].n_dof == ref.n_dof and not np.allclose(alone[0].K, ref.K)
    assert alone[1].n_dof < ref.n_dof  # the anisotropy alone has no plate


def test_a_pair_neither_of_which_fits_alone(rig):
    """A base plate (dominant: most of the bare residual) and an external sensor scale of 1.4
    on every axis: the pair is accepted, the scale within 5 % (noise 0.1 um; nominal model
    as the truth's but for the mesh and modal damping). Failed before the pair step: the plate
    fitted alone slid to a 7 Hz plate that mimics the scale (refused at its bounds), the
    scale alone explained 0.8 % of the residual; fitted jointly both are found."""
    r, text, model = rig
    d = cases.generated_rig(np.random.default_rng(0), refine=2, jitter=False)
    d["truth"] = {"sensors": {"internal": {"noise": cases.NOISE},
                              "external": {"noise": cases.NOISE,
                                           "scale": dict.fromkeys(model.axes, 1.4)}},
                  "modal_damping": 0.008,
                  "base_plate": {"frequency_hz": 55.0, "damping_ratio": 0.02, "mass": 60.0}}
    recs = [cases._measure(d, 3.0, 31, 0.8)]  # one record: the test's CPU budget
    lib = [by_name(n) for n in ("base_plate", "external_sensor_scale")]
    ctx = Context(model=model, records=recs, rig_text=text)
    cur = rank.baseline(ctx)
    sig = signatures(ctx, cur.residuals, cur.preds)
    rd = rank.rank_round(ctx, cur, lib, sig, reference_rss=rank.dynamic_rss(ctx, cur))
    why = [(c["name"], c["rejected_because"]) for c in rd.candidates]
    assert rd.accepted == "base_plate+external_sensor_scale", why
    # neither alone passes: that is the failure the pair step mends
    assert all(c["rejected_because"] for c in rd.candidates if not c.get("pair")), why
    f = rd.fits[rd.accepted]
    assert [e.name for e in f.effects] == ["base_plate", "external_sensor_scale"]
    np.testing.assert_allclose(f.params[1], 1.4, rtol=0.05)
    # the plate's own frequency trades off against its mass on one record (41 Hz, 53 kg
    # here); what the record fixes is a plate mode inside the band, not a 7 Hz one
    assert 20.0 < f.params[0][0] < 100.0, f.params


def test_screen_is_exact_for_an_effect_linear_in_its_parameters(rig):
    """The ranking's screen (issue 21: a structural candidate is fitted only if a
    linearised fit from its start could pass) is Gauss-Newton from the start: for an effect
    whose prediction is linear in its parameters (a sensor gain per channel) its estimate
    is the least-squares optimum itself, which the full fit reaches; a candidate that
    explains nothing is skipped, one that explains most is not."""
    r, text, model = rig
    d = cases.generated_rig(np.random.default_rng(0), jitter=False)
    d["truth"] = {"sensors": {"internal": {"noise": cases.NOISE},
                              "external": {"noise": cases.NOISE,
                                           "scale": dict.fromkeys(model.axes, 1.3)}}}
    recs = [cases._measure(d, 3.0, 41, 0.8)]
    ctx = Context(model=model, records=recs, rig_text=text)
    cur = rank.baseline(ctx)
    N = sum(x.size for x in cur.residuals)
    n_eff = rank.n_effective(ctx, cur)
    b0 = rank.bic(cur.rss, N, n_eff, 0)
    ext, intl = by_name("external_sensor_scale"), by_name("internal_sensor_scale")
    assert ext.available(ctx) and intl.available(ctx)
    s = rank.screen(ctx, cur, ext, np.ones(4), N, n_eff, b0, cur.rss)
    f = rank.fit(ctx, [ext], [[np.ones(4)]], n_eff)
    assert not s["skip"]
    assert cur.rss - s["gain"] == pytest.approx(f.rss, rel=1e-4)
    np.testing.assert_allclose(f.params[0], 1.3, rtol=0.02)
    s2 = rank.screen(ctx, cur, intl, np.ones(4), N, n_eff, b0, cur.rss)
    assert s2["skip"] and s2["gain"] < 0.05 * cur.rss


# ------------------------------------------------------------------------------------------
# the benchmark's failing pairs (seeds 23, 37, 41) and its spurious second sensor scales


def test_plate_damping_at_its_floor_is_not_a_bound(rig):
    """Seen (seed 37, a 52 Hz base plate and an internal sensor scale): the plate fitted to
    53.2 Hz, 59 kg and a damping ratio on its floor (0.002, standard error a factor e^7 in
    ln zeta: the records do not resolve it) was refused "at a bound" in every round, and an
    external sensor scale accepted in its place. The damping floor is a physical limit
    (lighter than the records resolve), and an undetermined parameter is near neither
    bound; a plate frequency on its bound, or a well determined damping at the top of its
    range, or an undetermined frequency (a plate sliding below the band) still is."""
    r, text, model = rig
    ctx = Context(model=model, records=[], rig_text=text)
    plate = by_name("base_plate")
    p = np.array([53.16, 0.002, 59.3])
    assert rank.at_bound(ctx, plate, p, sd_x=np.array([0.02, 7.4, 0.02])) == []
    assert rank.at_bound(ctx, plate, np.array([53.16, 0.0027, 59.3]),
                         sd_x=np.array([0.02, 2.9, 0.02])) == []
    assert rank.at_bound(ctx, plate, np.array([3.0, 0.02, 59.3]),
                         sd_x=np.array([0.02, 0.3, 0.02])) == ["frequency_hz"]
    assert rank.at_bound(ctx, plate, np.array([60.0, 0.29, 59.3]),
                         sd_x=np.array([0.02, 0.05, 0.02])) == ["damping_ratio"]
    assert rank.at_bound(ctx, plate, np.array([6.85, 0.09, 52.8]),
                         sd_x=np.array([22.4, 22.7, 0.17])) == ["frequency_hz"]


@pytest.fixture(scope="module")
def plate_delay(rig):
    """One 0.8 s record of a 43 Hz base plate and a 0.26 ms loop delay (seed 23's pair) on the
    finer, modally damped truth of ``rig``."""
    r, text, model = rig
    d = cases.generated_rig(np.random.default_rng(0), refine=2, jitter=False)
    d["truth"] = {"sensors": {"internal": {"noise": cases.NOISE},
                              "external": {"noise": cases.NOISE}},
                  "modal_damping": 0.008, "amplifier": {"delay_s": 2.6e-4},
                  "base_plate": {"frequency_hz": 43.0, "damping_ratio": 0.02, "mass": 60.0}}
    ctx = Context(model=model, records=[cases._measure(d, 3.0, 31, 0.8)], rig_text=text)
    cur = rank.baseline(ctx)
    return ctx, cur, signatures(ctx, cur.residuals, cur.preds)


def test_pair_partners_ranked_by_their_gain_beside_the_strong_one(plate_delay):
    """Seen (seed 23, a base plate and a loop delay): nothing was chosen. The plate alone
    slid to 7 Hz (refused at its bounds), the delay alone explained nothing (Delta BIC -2,
    sixth), and the pair step paired the plate only with the next candidates by their own
    Delta BIC (a sensor scale, a cross-coupling, an anisotropy). Ranked by the linearised
    RSS of the pair, the plate's partners are the two actuator effects (a delay, or the lag
    that mimics it at low frequency), ahead of a sensor scale that is second alone."""
    ctx, cur, sig = plate_delay
    names = ["external_sensor_scale", "cross_coupling", "internal_sensor_scale",
             "sensor_offset", "loop_delay", "amplifier_lag"]
    lib = {n: by_name(n) for n in names + ["base_plate"]}
    assert lib["base_plate"].available(ctx)
    pairs = rank.pair_candidates(ctx, cur, ["base_plate"], ["base_plate"] + names, {}, lib,
                                 sig, [])
    first = [p for p, _ in pairs][:2]
    assert {b for _, b in first} == {"loop_delay", "amplifier_lag"}, pairs
    assert len(pairs) == rank.PAIR_TOP
    # each pair's start holds one vector per effect, the plate's frequency inside its range
    for (a, _b), st in pairs:
        assert len(st[0]) == 2
        lo, hi = lib[a].bounds(ctx)
        assert np.all(st[0][0] >= lo - 1e-9) and np.all(st[0][0] <= hi + 1e-9)


@pytest.mark.parametrize("amp, right, wrong", [
    ({"bandwidth_hz": 800.0}, "amplifier_lag", "loop_delay"),
    ({"delay_s": 2.0e-4}, "loop_delay", "amplifier_lag")])
def test_lag_and_delay_told_apart_where_they_differ(rig, amp, right, wrong):
    """Seen (seed 41, an amplifier lag of 268 Hz beside a base plate): a loop delay was chosen,
    Delta BIC 1387 against the lag's 1379: at low frequency both are a phase lag that grows
    with frequency, and the time-domain RSS is ruled by the low band's coloured model error.
    They differ in the gain roll-off (|1 / (1 + s / wb)| vs 1) and the phase's growth
    (arctan vs linear) at high frequency, where the residual is small: whitened, every
    band counts by its own noise. Here too the time-domain evidence is within
    ``DELTA_BIC``; the whitened likelihood prefers the true one by more than that, both
    ways, and the round accepts it."""
    r, text, model = rig
    d = cases.generated_rig(np.random.default_rng(0), refine=2, jitter=False)
    d["truth"] = {"sensors": {"internal": {"noise": cases.NOISE},
                              "external": {"noise": cases.NOISE}},
                  "modal_damping": 0.008, "amplifier": amp}
    ctx = Context(model=model, records=[cases._measure(d, 3.0, 31, 0.8)], rig_text=text)
    cur = rank.baseline(ctx)
    sig = signatures(ctx, cur.residuals, cur.preds)
    lib = [by_name(n) for n in ("amplifier_lag", "loop_delay")]
    rd = rank.rank_round(ctx, cur, lib, sig, reference_rss=rank.dynamic_rss(ctx, cur))
    by = {c["name"]: c for c in rd.candidates}
    assert abs(by[right]["delta_bic"] - by[wrong]["delta_bic"]) <= rank.DELTA_BIC
    assert rank.whittle_delta(ctx, rd.fits[right], rd.fits[wrong]) > rank.DELTA_BIC
    assert rank.whittle_delta(ctx, rd.fits[wrong], rd.fits[right]) < -rank.DELTA_BIC
    assert rd.accepted == right, [(c["name"], c["rejected_because"]) for c in rd.candidates]


def test_whitened_likelihood_of_a_fit_against_itself_and_white_noise(rig):
    """whittle_delta is antisymmetric, zero for a fit against itself, and for two white
    residuals of variances 1 and 4 (per channel, 1 s at 2 kHz) it is about the
    log-likelihood ratio 2 sum (|Rb|^2 - |Ra|^2) / v over 999 bins per channel with v the
    pooled PSD: 2 x 999 x (4 - 1) / 2.5 per channel."""
    from rotorcli.records import Record

    r, text, model = rig
    rng = np.random.default_rng(3)
    n, fs, ny = 2000, 2000.0, 2
    t = np.arange(n) / fs
    rec = Record(kind="prbs", sample_rate_hz=fs, bias_current_a=3.0, axes=["x1", "y1"],
                 time=t, current=np.zeros((n, ny)), internal=np.ones((n, ny)), path="white")
    ctx = Context(model=model, records=[rec], rig_text=text)
    np.testing.assert_allclose(ctx.channel_scale(0), 1.0)  # unit weights
    a = rng.standard_normal((n, ny))
    b = 2.0 * rng.standard_normal((n, ny))
    fa = rank.Fit([], [], [], 0.0, [a], [a])
    fb = rank.Fit([], [], [], 0.0, [b], [b])
    assert rank.whittle_delta(ctx, fa, fa) == 0.0
    dab = rank.whittle_delta(ctx, fa, fb)
    assert dab == pytest.approx(-rank.whittle_delta(ctx, fb, fa), rel=1e-12)
    assert dab == pytest.approx(ny * 2 * 999 * 3.0 / 2.5, rel=0.1)


def test_second_sensor_set_scale_is_not_fitted():
    """Seen (seeds 37, 39, 41, 58): an external sensor scale accepted beside an internal one
    (or both on a slowly varying gain, or beside an eccentricity). Both sets scaled is one
    set's scale times a gain common to every sensor, which the actuator's gain (the model's
    ki) or a varying gain also produce: the second set only re-distributes model error onto
    a sensor set, so the ranking does not fit it, and the pair step does not pair the
    two."""
    ext, intl = by_name("external_sensor_scale"), by_name("internal_sensor_scale")
    assert rank.gain_gauge(ext, [intl]) and rank.gain_gauge(intl, [ext])
    assert not rank.gain_gauge(ext, [by_name("base_plate")])
    assert not rank.gain_gauge(by_name("loop_delay"), [intl, ext])
    assert not rank.gain_gauge(ext, [])
