"""Issue 21: the diagnosis's faster paths give the results of the slow ones.

* :func:`rotorcli.diagnose.residual._dsim` runs the sampled state recursion as one compiled
  first-order filter per mode (Phi's eigenvector basis) instead of N Python steps: checked
  against a closed form, against the stepped recursion on a lightly damped MIMO plant with a
  fractional input delay, and on a defective Phi (a Jordan block), where it must step.
* Its modes are filtered in one compiled call (:func:`rotorcli.diagnose.modal_filter.
  modal_filter`): bit for bit what scipy.signal.lfilter gives mode by mode.
* :func:`rotorcli.diagnose.rank.fit_ftol` stops a fit once a step is worth less than a tenth
  of a standard error: the parameters it returns are within 0.1 of their standard error of
  the fit run to least_squares' default 1e-8.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from rotorcli.diagnose import rank
from rotorcli.diagnose.modal_filter import modal_filter
from rotorcli.diagnose.residual import _dsim, _dsim_loop, _zoh_delay


def test_dsim_matches_the_closed_form_of_a_scalar_recursion():
    """x[k+1] = lam x[k] + u[k], u a unit step from k = 0: x[k] = (1 - lam^k) / (1 - lam)."""
    lam, n = 0.97, 400
    x = _dsim(np.array([[lam]]), np.array([[1.0]]), np.zeros((1, 1)), 0, np.ones((n, 1)))
    k = np.arange(n)
    assert np.allclose(x[:, 0], (1 - lam**k) / (1 - lam), rtol=1e-12, atol=1e-12)


def _plant(seed: int = 3):
    """A lightly damped 3-mode, 2-input, 3-output plant (continuous A, B, C) with one
    unstable real pole (a magnetic bearing's negative stiffness), at 2 kHz."""
    rng = np.random.default_rng(seed)
    blocks = []
    for f, z in ((40.0, 0.01), (150.0, 0.02), (420.0, 0.005)):
        w = 2 * np.pi * f
        blocks.append(np.array([[0.0, 1.0], [-w * w, -2 * z * w]]))
    blocks.append(np.array([[30.0]]))
    A = sla.block_diag(*blocks)
    B = rng.normal(size=(A.shape[0], 2)) * 50.0
    C = rng.normal(size=(3, A.shape[0]))
    return A, B, C


@pytest.mark.parametrize("delay", [0.0, 1.3e-4, 7.7e-4])
def test_dsim_modal_equals_the_stepped_recursion(delay):
    A, B, C = _plant()
    Phi, Ga, Gb, m = _zoh_delay(A, B, 1 / 2000.0, delay)
    u = np.random.default_rng(4).choice([-0.05, 0.05], size=(1500, 2))
    ref = _dsim_loop(Phi, Ga, Gb, m, u)
    x = _dsim(Phi, Ga, Gb, m, u)
    y = _dsim(Phi, Ga, Gb, m, u, C)
    scale = np.abs(ref).max()
    assert np.abs(x - ref).max() <= 1e-10 * scale
    assert np.abs(y - ref @ C.T).max() <= 1e-10 * np.abs(ref @ C.T).max()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_modal_filter_is_lfilter_bit_for_bit(seed):
    """Each row z_j = lfilter([0, 1], [1, -lam_j], q_j) (its real part's filter for a real
    lam_j), the same doubles: complex and real eigenvalues, growing (|lam| > 1) and
    decaying ones."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    r, n = 12, 3000
    lam = rng.uniform(0.5, 1.001, r) * np.exp(1j * rng.uniform(0.0, np.pi, r))
    lam[::4] = rng.uniform(-0.999, 1.0005, len(lam[::4]))  # real ones (exactly 0j)
    q = rng.standard_normal((r, n)) + 1j * rng.standard_normal((r, n))
    z = modal_filter(lam, q)
    for j in range(r):
        ref = (lfilter([0.0, 1.0], [1.0, -lam[j].real], q[j].real) if lam[j].imag == 0.0
               else lfilter([0.0, 1.0], [1.0, -lam[j]], q[j]))
        assert np.array_equal(z[j], ref), j
        assert z[j, 0] == 0.0
    assert np.all(z[::4].imag == 0.0)


def test_dsim_steps_a_defective_matrix():
    """A Jordan block has no eigenvector basis (cond(V) ~ 1e16): the stepped recursion is
    used, exact."""
    Phi = np.array([[0.9, 1.0], [0.0, 0.9]])
    u = np.ones((50, 1))
    Ga = np.array([[0.0], [1.0]])
    x = _dsim(Phi, Ga, np.zeros((2, 1)), 0, u)
    assert np.allclose(x, _dsim_loop(Phi, Ga, np.zeros((2, 1)), 0, u), rtol=0, atol=1e-12)
    k = np.arange(50)
    assert np.allclose(x[:, 1], (1 - 0.9**k) / 0.1, rtol=1e-12)


def test_fit_tolerance_is_a_tenth_of_a_standard_error():
    assert rank.fit_ftol(417.0, 17) == pytest.approx(0.1**2 / 400.0)
    assert rank.fit_ftol(1e9, 3) == 1e-8      # never tighter than least_squares' default
    assert rank.fit_ftol(5.0, 4) == 1e-3      # nor looser than 1e-3


def test_noise_matched_stop_lands_within_a_tenth_of_a_standard_error(monkeypatch):
    """A two-record diagnosis fit (the nominal thesis rig, an amplifier lag and a loop delay
    fitted jointly: a correlated pair, the slow kind) with the noise-matched tolerance and
    with least_squares' default: the parameters agree to 0.1 standard errors, the RSS to
    0.1^2 RSS / (n_eff - k) (what a tenth of a standard error is worth)."""
    from rotorcli.config import load_rig
    from rotorcli.diagnose.effects import library
    from rotorcli.diagnose.residual import Context, signatures
    from rotorcli.fe.assembly import assemble
    from rotorcli.measure import MeasureOptions, measure
    from rotorcli.sim.truth import parse_truth
    from tests.test_diagnose import CONFIGS, NOISE

    rig, text = load_rig(CONFIGS / "thesis_rig.yaml")
    r = rig.model_copy(update={"truth": {"sensors": dict(NOISE),
                                         "amplifier": {"bandwidth_hz": 900.0}}})
    tr = parse_truth(r)
    recs = [measure(r, tr, MeasureOptions(test="prbs", duration_s=1.0, sample_rate_hz=2000.0,
                                          seed=s, bias_current_a=b, amplitude_a=0.05))
            for s, b in ((1, 3.0), (2, 2.0))]
    ctx = Context(model=assemble(rig), records=recs, rig_text=text)
    by = {e.name: e for e in library()}
    effs = [by["amplifier_lag"], by["loop_delay"]]
    for e in effs:
        assert e.available(ctx)
    base = rank.baseline(ctx)
    n_eff = rank.n_effective(ctx, base)
    sig = signatures(ctx, base.residuals, base.preds)
    start = [[np.asarray(e.initial(ctx, sig)[0], float) for e in effs]]
    fast = rank.fit(ctx, effs, start, n_eff)
    monkeypatch.setattr(rank, "fit_ftol", lambda n_eff, k: 1e-8)
    tight = rank.fit(ctx, effs, start, n_eff, max_nfev=200)
    for pf, pt, sd in zip(np.concatenate(fast.params), np.concatenate(tight.params),
                          np.concatenate(tight.sd), strict=True):
        assert abs(pf - pt) <= 0.1 * sd, (pf, pt, sd)
    assert tight.rss <= fast.rss + 1e-9 * tight.rss
    assert fast.rss - tight.rss <= 0.1**2 * tight.rss / (n_eff - tight.k)
