"""Truth effect `support_clearance` (issue 15): a support whose lateral spring acts only beyond
a gap (a dead band), force -k (|u| - gap) sign(u) per plane, simulated in the kernel.

Checks: schema errors name the field; the static equilibrium under a load at the support node
follows the analytic piecewise-linear law (soft inside the gap, stiffening beyond it); free
vibration of the mode that uses the support is at the soft structure's frequency at low
amplitude and approaches the linear (spring engaged) one at a large amplitude.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rotorcli.config import parse_rig
from rotorcli.errors import InputError
from rotorcli.sim.engine import Bearings, Touchdown, make_plant, simulate
from rotorcli.sim.truth import parse_truth, virtual_rig

RIG = (Path(__file__).resolve().parents[1] / "configs" / "thesis_rig.yaml").read_text()
GAP = 2.0e-5
RATE = 10_000.0


def truth(section: str):
    rig = parse_rig(RIG + "\ntruth:\n" + section)
    return rig, parse_truth(rig)


def clearance(support: str = "clamp_1a", gap: float = GAP, planes: str = "[x]"):
    return virtual_rig(*truth(f"  support_clearance: [{{support: {support}, gap: {gap!r}, "
                              f"planes: {planes}}}]\n"))


@pytest.mark.parametrize("section, field", [
    ("  support_clearance: [{support: nowhere, gap: 1.0e-5}]\n", "support_clearance[0].support"),
    ("  support_clearance: [{support: clamp_1a, gap: -1.0e-5}]\n",
     "truth.support_clearance[0].gap"),
    ("  support_clearance: [{support: clamp_1a, gap: 1.0e-5, planes: [z]}]\n",
     "truth.support_clearance[0].planes"),
    ("  support_clearance: [{support: clamp_1a, gap: 1.0e-5, planes: [x, x]}]\n",
     "support_clearance[0].planes"),
    ("  support_clearance: [{support: clamp_1a, gap: 1.0e-5}, {support: clamp_1a, gap: 2.0e-5}]"
     "\n", "support_clearance[1].support"),
    ("  support_clearance: [{support: clamp_1a}]\n", "truth.support_clearance[0].gap"),
])
def test_schema_errors_name_the_field(section, field):
    with pytest.raises(InputError) as e:
        truth(section)
    assert field in str(e.value), str(e.value)


def test_no_clearance_is_the_linear_truth():
    vr = virtual_rig(*truth("  {}\n"))
    assert vr.dead_band is None and vr.plant_K is vr.K
    vc = clearance(planes="[x, y]")
    db = vc.dead_band
    assert db.rows.shape == (2, vc.model.n_dof) and np.all(db.gap == GAP)
    k = 1.0e8  # clamp_1a's lateral stiffness in configs/thesis_rig.yaml
    np.testing.assert_allclose(db.stiffness, [k, k])
    np.testing.assert_allclose(vc.K, vr.K)  # the linear truth keeps the spring
    np.testing.assert_allclose(vc.K - vc.plant_K, db.engaged_K())  # the engine's plant lacks it


def _static_run(vr, plant, load_n: float, q0: np.ndarray, duration_s: float = 0.02):
    """Displacement u (N,) m at the clearance (plane x) from q0 under a static load at the
    support node's x DOF; bearings and touchdown off, no rotation."""
    row = vr.dead_band.rows[0]
    res = simulate(plant, duration_s, control_rate_hz=RATE, static_load=load_n * row,
                   bearings=Bearings(law="off"), touchdown=Touchdown(enabled=False),
                   q0=q0, record_state=True, dead_band=vr.dead_band)
    return (res.eta @ plant.basis.phi.T) @ row


def test_static_equilibrium_follows_the_piecewise_linear_law():
    """u(F) at the support: u = c F inside the gap (c the soft structure's compliance there, on
    the engine's basis); beyond it u = c (F - k (u - gap)), i.e. u = c (F + k gap) / (1 + c k).
    Started at that equilibrium the state stays (to 1e-6 of u); started at the equilibrium of
    the spring without the gap (the linear law) it does not."""
    vr = clearance()
    plant = make_plant(vr.model, K=vr.plant_K)
    row, k = vr.dead_band.rows[0], float(vr.dead_band.stiffness[0])
    phi, Kr = plant.basis.phi, plant.basis.Kr
    ps = row @ phi
    c = float(ps @ np.linalg.solve(Kr, ps))  # m/N
    f_gap = GAP / c  # the load that closes the gap
    for ratio in (0.4, 0.9, 1.5, 4.0, 20.0):
        F = ratio * f_gap
        u = c * F if ratio <= 1.0 else c * (F + k * GAP) / (1.0 + c * k)
        spring = 0.0 if abs(u) <= GAP else -k * (u - GAP)  # the analytic piecewise force
        eta = np.linalg.solve(Kr, ps * (F + spring))
        got = _static_run(vr, plant, F, phi @ eta)
        assert np.max(np.abs(got - u)) < 1e-6 * abs(u), (ratio, got[-1], u)
        if ratio > 1.0:  # the linear law's equilibrium is not one: the state moves off it
            u_lin = c * F / (1.0 + c * k)
            eta_lin = np.linalg.solve(Kr, ps * (F - k * u_lin))
            moved = _static_run(vr, plant, F, phi @ eta_lin)
            assert np.max(np.abs(moved - u_lin)) > 1e-2 * abs(u_lin - u)


def _peak_hz(x: np.ndarray, rate: float) -> float:
    """Frequency Hz of the largest spectral peak of x (Hann window, parabolic interpolation of
    the log magnitude)."""
    n = len(x)
    spec = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(n), 8 * n))
    i = int(np.argmax(spec[1:])) + 1
    a, b, g = np.log(spec[i - 1:i + 2])
    return (i + 0.5 * (a - g) / (a - 2 * b + g)) * rate / (8 * n)


def test_low_amplitude_is_the_soft_support_and_large_approaches_the_linear_one():
    """Free vibration started in the shape of the lowest mode that moves the clearance (about
    113 Hz soft, 116 Hz with the spring, the nominal rig): at 0.1 x the gap at the support its
    frequency is the soft structure's, at 300 x the gap it is near the linear one (a dead band's
    describing function: k (1 - 4 gap / (pi A)) for A >> gap)."""
    vr = clearance()
    soft = make_plant(vr.model, K=vr.plant_K)
    lin = make_plant(vr.model, K=vr.K)
    row = vr.dead_band.rows[0]
    ps = row @ soft.basis.phi
    j = int(np.argmax(np.abs(ps) > 0.02 * np.max(np.abs(ps))))  # lowest mode using it
    f_soft = float(soft.basis.freq_hz[j])
    mac = (soft.basis.phi[:, j] @ vr.model.M @ lin.basis.phi) ** 2  # M-orthonormal shapes
    jl = int(np.argmax(mac))  # the same mode with the spring engaged
    assert mac[jl] > 0.99
    f_lin = float(lin.basis.freq_hz[jl])
    assert f_lin > 1.02 * f_soft  # the support matters for this mode
    shape = soft.basis.phi[:, j]
    dof = int(np.argmax(np.abs(shape)))
    got = {}
    for amp in (0.1, 300.0):
        q0 = shape * (amp * GAP / abs(ps[j]))
        res = simulate(soft, 0.3, control_rate_hz=RATE, bearings=Bearings(law="off"),
                       touchdown=Touchdown(enabled=False), q0=q0, record_state=True,
                       dead_band=vr.dead_band)
        got[amp] = _peak_hz(res.eta @ soft.basis.phi[dof], RATE)
    assert got[0.1] == pytest.approx(f_soft, rel=2e-3), (got, f_soft, f_lin)
    assert got[0.1] < got[300.0]
    assert abs(got[300.0] - f_lin) < 0.15 * (f_lin - f_soft), (got, f_soft, f_lin)
