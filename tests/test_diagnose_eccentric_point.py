"""Issue 15 (7): a bearing eccentricity changes the bearing's stiffness at its offset point.

The virtual rig's law (eq. 5.9, :mod:`rotorcli.sim.bearing`) sees d + e: a static force and,
linearised at the offset point, kn and ki raised by (e / g0)^2 terms. Checked here:

- :func:`~rotorcli.diagnose.effects.offset_point_gains` and ``offset_force_ratio`` against
  central differences of the nonlinear law; the static point (``static_gap_offset``) against
  a Newton solve of the reduced model's nonlinear static equilibrium (error O(u^2));
- the library effect at the truth's eccentricity predicts the eccentric records as well as
  the nominal model predicts the same rig's clean records (same seeds: the same PRBS and
  noise), DC and dynamics, and the fitted eccentricity is within its standard error of the
  truth: on the thesis rig (5-10 um, u = e / g0 <= 0.014) and on the generated rig of
  :mod:`rotorcli.diagnose.cases` (40-70 um, u <= 0.1), the latter's model given the truth's
  modal damping (otherwise half the clean residual is that damping error, which says nothing
  about the eccentricity model: see docs/diagnose.md).
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from rotorcli.config import load_rig, parse_rig
from rotorcli.diagnose import cases, rank
from rotorcli.diagnose.effects import (
    by_name,
    offset_force_ratio,
    offset_point_gains,
    static_gap_offset,
)
from rotorcli.diagnose.residual import Context, Spec, predict, signatures
from rotorcli.fe.assembly import assemble
from rotorcli.measure import MeasureOptions, measure
from rotorcli.reduce import reduce
from rotorcli.sim.bearing import force, linear_gains
from rotorcli.sim.truth import modal_damping_matrix, parse_truth

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
K0, G0 = 2.0e-5, 0.7e-3  # N m^2/A^2, m


@pytest.mark.parametrize("ib", [2.0, 3.0])
def test_offset_point_gains_are_the_laws_derivatives(ib):
    e = np.linspace(-0.25, 0.25, 11) * G0
    kn0, ki0 = linear_gains(ib, K0, G0)
    kn, ki = offset_point_gains(kn0, ki0, e, G0)
    hd, hi = 1e-6 * G0, 1e-5 * ib
    kn_fd = (force(e + hd, ib, 0.0, K0, G0) - force(e - hd, ib, 0.0, K0, G0)) / (2 * hd)
    ki_fd = (force(e, ib, hi, K0, G0) - force(e, ib, -hi, K0, G0)) / (2 * hi)
    np.testing.assert_allclose(kn, kn_fd, rtol=1e-7)
    np.testing.assert_allclose(ki, ki_fd, rtol=1e-7)
    np.testing.assert_allclose(force(e, ib, 0.0, K0, G0), kn0 * e * offset_force_ratio(e, G0),
                               rtol=1e-12)
    # even in e, the centre's gains at e = 0, 1 + 6 u^2 and 1 + 3 u^2 to second order
    np.testing.assert_allclose(kn, kn[::-1], rtol=1e-12)
    assert kn[5] == pytest.approx(kn0) and ki[5] == pytest.approx(ki0)
    u = 1e-3
    rn, ri = offset_point_gains(1.0, 1.0, u * G0, G0)
    assert rn - 1 == pytest.approx(6 * u**2, rel=1e-3)
    assert ri - 1 == pytest.approx(3 * u**2, rel=1e-3)


def _exact_static_gap(red, e: np.ndarray) -> np.ndarray:
    """(a,) m: gap displacement d of the reduced model's nonlinear static equilibrium
    K0 q = Bf F(Bf^T q + e) (eq. 5.9, ic = 0, the model's bias), by Newton."""
    q = np.zeros(red.K0.shape[0])
    for _ in range(50):
        d = red.Bf.T @ q
        F = force(d + e, red.bias_current, 0.0, red.k0, red.gap)
        kn, _ = offset_point_gains(red.kn, red.ki, d + e, red.gap)
        dq = np.linalg.solve(red.K0 - red.Bf @ np.diag(kn) @ red.Bf.T, red.Bf @ F - red.K0 @ q)
        q = q + dq
        if np.max(np.abs(dq)) < 1e-16:
            break
    return red.Bf.T @ q


def test_static_gap_offset_is_the_first_order_static_point():
    rig, _ = load_rig(CONFIGS / "thesis_rig.yaml")
    red = reduce(assemble(rig))
    sign = np.array([1.0, -0.8, -0.6, 0.9])
    errs = []
    for u in (0.01, 0.05, 0.1):
        e = u * red.gap * sign
        d_lin, d = static_gap_offset(red, e), _exact_static_gap(red, e)
        assert np.all(np.sign(d) == np.sign(e))  # the negative stiffness pulls further off
        errs.append(np.max(np.abs(d_lin - d) / np.abs(d)))
    assert errs[0] < 2e-3
    assert errs[2] < 0.15
    assert 3.0 < errs[2] / errs[1] < 5.5  # O(u^2)


# ------------------------------------------------------------------------------------------
# the library effect at the truth's eccentricity, against the clean records


def _thesis():
    rig, text = load_rig(CONFIGS / "thesis_rig.yaml")
    noise = {"internal": {"noise": 0.1e-6}, "external": {"noise": 0.1e-6}}

    def recs(truth: dict) -> list:
        r = rig.model_copy(update={"truth": {"sensors": noise, **truth}})
        tr = parse_truth(r)
        return [measure(r, tr, MeasureOptions(test="prbs", duration_s=1.5,
                                              sample_rate_hz=2000.0, seed=s,
                                              bias_current_a=b, amplitude_a=0.05))
                for s, b in zip((1, 2), (3.0, 2.0), strict=True)]

    ecc = {"x1": 1.0e-5, "y1": -6.0e-6, "x2": -5.0e-6, "y2": 8.0e-6}
    return assemble(rig), text, ecc, recs


def _generated():
    d = cases.generated_rig(np.random.default_rng(0), jitter=False)
    text = yaml.safe_dump(d, sort_keys=False)
    model = assemble(parse_rig(text))
    model.C = modal_damping_matrix(model.M, model.K, model.C, 0.01)  # the truth's damping

    def recs(truth: dict) -> list:
        t = copy.deepcopy(d)
        t["truth"] = {"sensors": {"internal": {"noise": cases.NOISE},
                                  "external": {"noise": cases.NOISE}},
                      "modal_damping": 0.01, **truth}
        return [cases._measure(t, b, 11 + k, 0.8) for k, b in enumerate((3.0, 2.0))]

    ecc = {"x1": 6e-5, "y1": -5e-5, "x2": -4e-5, "y2": 7e-5}
    return model, "", ecc, recs


def _split_rss(ctx: Context, res: list[np.ndarray]) -> tuple[float, float]:
    """(DC, dynamic) parts of the weighted RSS: each record's mean and the rest."""
    w = rank.weights(ctx)
    dc = sum(float(np.sum((wi * r.mean(0)) ** 2)) * r.shape[0]
             for r, wi in zip(res, w, strict=True))
    dyn = sum(float(np.sum((wi * (r - r.mean(0))) ** 2)) for r, wi in zip(res, w, strict=True))
    return dc, dyn


@pytest.mark.parametrize("which", ["thesis", "generated"])
def test_eccentricity_at_its_truth_predicts_the_records(which):
    model, text, ecc, recs = _thesis() if which == "thesis" else _generated()
    e_true = np.array([ecc[a] for a in model.axes])
    clean, eccentric = recs({}), recs({"bearings": {"eccentricity": ecc}})
    ctx = Context(model=model, records=eccentric, rig_text=text)
    cctx = Context(model=model, records=clean, rig_text=text)
    eff = by_name("bearing_eccentricity")
    assert eff.available(ctx)
    # the model at the truth: the static force and the bearings linearised at the true e
    spec = rank.build_spec(ctx, [dataclasses.replace(eff, point=tuple(e_true))], [e_true])
    res = [ctx.measured(i) - predict(ctx, i, spec) for i in range(len(eccentric))]
    res0 = [cctx.measured(i) - predict(cctx, i, Spec()) for i in range(len(clean))]
    dc, dyn = _split_rss(ctx, res)  # both with the eccentric records' weights
    dc0, dyn0 = _split_rss(ctx, res0)
    assert dc + dyn <= 1.01 * (dc0 + dyn0), (dc, dyn, dc0, dyn0)
    assert dyn <= 1.01 * dyn0, (dyn, dyn0)
    assert dc <= 1.5 * dc0 + 1e-3 * (dc0 + dyn0), (dc, dc0)
    base = rank.baseline(ctx)
    sig = signatures(ctx, base.residuals, base.preds)
    # the library's fit: the bearings linearised at its fixed point, not at the truth
    f = rank.fit(ctx, [eff], [[s] for s in eff.initial(ctx, sig)], rank.n_effective(ctx, base))
    err = f.params[0] - e_true
    assert np.all(np.abs(err) <= 2.0 * f.sd[0]), (err / e_true, f.sd[0] / np.abs(e_true))
    assert np.all(np.abs(err) <= 0.02 * np.abs(e_true)), err / e_true
