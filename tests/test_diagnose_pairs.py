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
