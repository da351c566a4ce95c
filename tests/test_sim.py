"""Time-domain engine and virtual rig: analytic checks first, then the thesis's observations."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rotorcli.config import load_rig, parse_rig
from rotorcli.fe.assembly import assemble
from rotorcli.fe.modal import damped_modes, system_matrices
from rotorcli.fe.response import unbalance_response
from rotorcli.measure import MeasureOptions, measure
from rotorcli.sim import bearing
from rotorcli.sim.analysis import impulse_spectrum, sine_fit, sweep_gains
from rotorcli.sim.engine import (
    Bearings,
    Controller,
    Sensors,
    Touchdown,
    make_plant,
    simulate,
)
from rotorcli.sim.signals import mls, sweep_frequencies
from rotorcli.sim.truth import parse_truth

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "configs" / "thesis_rig.yaml"
TRUTH = ROOT / "configs" / "thesis_rig_truth.yaml"
OFF = Touchdown(enabled=False)

TOY = """
name: toy
materials: {steel: {E: 2.1e+11, density: 7850}}
members:
  - name: rotor
    rotating: true
    material: steel
    node_prefix: R
    elements: [{length: 0.1, od: 0.03, repeat: 6}]
discs: [{name: d, node: R4, mass: 2.0, Id: 0.01, Ip: 0.02}]
supports:
  - {node: R1, k: 1.0e+7}
  - {node: R7, k: 1.0e+7}
speed_range: {max: 100}
"""


@pytest.fixture(scope="module")
def nominal():
    rig, _ = load_rig(NOMINAL)
    return assemble(rig)


@pytest.fixture(scope="module")
def virtual():
    rig, _ = load_rig(TRUTH)
    return rig, parse_truth(rig, str(TRUTH))


# -- eq. 5.9 -> eq. 5.12 ------------------------------------------------------------------
def test_force_law_reproduces_ky_and_ki(nominal):
    """Small motion: dF/dd = -Ky = k0 ib^2/g0^3 and dF/di = Ki = k0 ib/g0^2 (eq. 5.12)."""
    m = nominal
    k0, g0, ib = m.bearing_constant[0], m.gap[0], m.bias_current[0]
    h = 1e-8
    kn = (bearing.force(h, ib, 0, k0, g0) - bearing.force(-h, ib, 0, k0, g0)) / (2 * h)
    ki = (bearing.force(0, ib, 1e-6, k0, g0) - bearing.force(0, ib, -1e-6, k0, g0)) / 2e-6
    assert kn == pytest.approx(m.kn[0], rel=1e-6)
    assert ki == pytest.approx(m.ki[0], rel=1e-6)
    assert -kn == pytest.approx(-4.1e4, rel=0.01)  # configs/thesis_rig.yaml: Ky = -4.1e4 N/m
    assert ki == pytest.approx(9.6, rel=0.01)  # Ki = 9.6 N/A
    # a coil current below zero is clipped: with ic > ib only the + coil pulls
    ip, im = bearing.coil_currents(3.0, 4.0, 6.0)
    assert (ip, im) == (6.0, 0.0)
    assert bearing.force(0.0, 3.0, 4.0, k0, g0, 6.0) == pytest.approx(k0 / 4 * 36 / g0**2)


def test_cubic_part_of_the_force_law(nominal):
    """eq. 5.9 less its linearisation (eq. 5.12) is bearing.cubic_force to third order: the
    remainder is fifth order, below 1e-3 of the cubic part at u = 2 v = 0.01 and 4x that at
    0.02 (the cubic term of identify's small-signal correction and diagnose's prediction)."""
    m = nominal
    k0, g0, ib = m.bearing_constant[0], m.gap[0], m.bias_current[0]
    kn, ki = bearing.linear_gains(ib, k0, g0)
    rel = []
    for s in (0.01, 0.02):
        d, ic = s * g0, 0.5 * s * ib  # u = s, v = s / 2: every cubic term contributes
        cubic = bearing.cubic_force(d, ic, kn, ib, g0)
        rest = bearing.force(d, ib, ic, k0, g0) - kn * d - ki * ic - cubic
        rel.append(abs(rest / cubic))
    assert rel[0] < 1e-3
    assert rel[1] / rel[0] == pytest.approx(4.0, rel=0.1)


def test_engine_force_law_static_equilibrium(nominal):
    """The kernel's law: a small steady current gives the linear static deflection
    (K - Bf kn Bf^T) q = Bf ki i, with the nonlinear and the linear law alike."""
    m = nominal
    plant = make_plant(m)
    i = np.array([0.02, -0.01, 0.015, 0.0])
    M, D, K = system_matrices(m, 0.0)
    q = np.linalg.solve(K, m.Bf @ (m.ki * i))
    target = m.C_internal @ q
    # start from the answer so that only the (slow) residual transient is left
    for law in ("nonlinear", "linear"):
        res = simulate(plant, 0.2, current=np.tile(i, (2000, 1)), bearings=Bearings(law=law),
                       touchdown=OFF, q0=q)
        got = res.internal[-200:].mean(axis=0)
        np.testing.assert_allclose(got, target, rtol=2e-3, atol=1e-3 * np.abs(target).max())


# -- integrator ---------------------------------------------------------------------------
def test_free_decay_conserves_energy():
    """Undamped toy rotor, bearings off: energy is conserved to RK4's own tolerance, i.e. each
    mode's energy changes by exactly |R(i w h)|^(2k) (R the RK4 stability function)."""
    rig = parse_rig(TOY)
    model = assemble(rig)
    plant = make_plant(model, f_max_hz=1000.0)
    q0 = np.linalg.solve(model.K, np.eye(model.n_dof)[:, model.dof("R4", "x")] * 100.0)
    v0 = np.zeros(model.n_dof)
    v0[model.dof("R3", "y")] = 0.05
    res = simulate(plant, 0.5, q0=q0, v0=v0, bearings=Bearings(law="off"), touchdown=OFF,
                   record_state=True, max_wh=0.1)
    w2 = np.diag(plant.basis.Kr)
    E = 0.5 * (res.deta**2 + res.eta**2 * w2).sum(axis=1)
    E0 = E[0]
    assert E0 > 0
    # RK4 on y' = i w y: |R|^2 = 1 - x^6/72 + x^8/576, x = w h
    x = np.sqrt(w2) * res.step_s
    R2 = 1 - x**6 / 72 + x**8 / 576
    k = np.round(res.time / res.step_s)
    Ei0 = 0.5 * (res.deta[0] ** 2 + res.eta[0] ** 2 * w2)
    predicted = (Ei0[None, :] * R2[None, :] ** k[:, None]).sum(axis=1)
    assert np.max(np.abs(E - predicted)) / E0 < 1e-9
    assert np.max(np.abs(E - E0)) / E0 < 1e-5


@pytest.mark.parametrize("law,speed", [("off", 30.0), ("linear", 30.0), ("nonlinear", 60.0)])
def test_steady_unbalance_matches_frequency_response(nominal, law, speed):
    """Steady unbalance response (gyroscopics at speed, bearings as given) equals the phasors
    of rotorcli.fe.response.unbalance_response within 1 % at every sensor."""
    m = nominal
    plant = make_plant(m)
    ub = [("R5", 0.005 * 0.04, 30.0), ("R9", 0.003 * 0.04, 200.0)]
    res = simulate(plant, 10.0, speed_hz=speed, unbalance=ub, bearings=Bearings(law=law),
                   touchdown=OFF, record_rate_hz=2000.0)
    Q = unbalance_response(m, [speed], ub, bearings=law != "off")[0]
    sel = res.time >= 8.0
    for C, y in ((m.C_internal, res.internal), (m.C_external, res.external)):
        want = C @ Q  # y = Re(P e^{j w t})
        A, phi, _ = sine_fit(res.time[sel], y[sel], speed)
        got = A * np.exp(1j * (phi - np.pi / 2))
        assert np.max(np.abs(got - want)) / np.max(np.abs(want)) < 0.01


def test_discrete_controller_slot(nominal):
    """A proportional controller u = -kp y (internal sensors) shifts the rotor mode to the
    closed-loop eigenvalue of K - Bf kn Bf^T + Bf ki kp C_internal (ZOH delay negligible)."""
    m = nominal
    kp = 8000.0  # A/m: ki kp = 7.7e4 N/m > kn = 4.1e4 N/m
    a = len(m.axes)
    ctrl = Controller(np.zeros((0, 0)), np.zeros((0, a)), np.zeros((a, 0)), -kp * np.eye(a))
    M, D, K = system_matrices(m, 0.0)
    Kcl = K + m.Bf @ np.diag(m.ki * kp) @ m.C_internal
    f_cl = damped_modes(M, D, Kcl, 12).frequency_hz
    f_rotor = f_cl[(f_cl > 30) & (f_cl < 80)]
    cur = np.zeros((20000, a))
    cur[1000:1050, 0] = 1.0
    res = simulate(make_plant(m), 2.0, current=cur, controller=ctrl, touchdown=OFF,
                   bearings=Bearings(law="linear"))
    y = res.external[1100:, 0]
    Y = np.abs(np.fft.rfft(y - y.mean(), 16 * len(y)))
    f = np.fft.rfftfreq(16 * len(y), 1e-4)
    s = (f > 30) & (f < 80)
    f_peak = f[s][np.argmax(Y[s])]
    assert f_peak > 48.0  # stiffer than the open-loop 43 Hz and the rotor alone's 46.9 Hz
    assert np.min(np.abs(f_rotor - f_peak)) / f_peak < 0.01


def test_controller_layouts_run_the_state_space_recursion(nominal, monkeypatch):
    """The kernel's controller slot (x[k+1] = Ad x + Bd y, u = Cd x + Dd y) on its own
    internal-sensor samples: with the bearings off (the demands move nothing; the structure
    rings from a deflection of every mode) the recorded demands equal numpy's recursion of
    the same controller on the recorded samples to round-off, in each of the kernel's
    layouts of Ad: 1 x 1 and 2 x 2 blocks (modal form, one pass), blocks of up to 4 (by
    diagonals of half-width 3) and one dense block of 12 (block by block)."""
    from rotorcli.sim import engine, kernel

    m = nominal
    plant = make_plant(m)
    a = len(m.axes)
    rng = np.random.default_rng(7)
    nc = 12
    A = rng.normal(size=(nc, nc))
    A *= 0.97 / np.max(np.abs(np.linalg.eigvals(A)))
    B, C, D = rng.normal(size=(nc, a)), rng.normal(size=(a, nc)), rng.normal(size=(a, a))
    q0 = plant.basis.phi @ (rng.standard_normal(plant.r) * 1e-6)
    modal = engine.modal_controller

    def fours(*args):
        Az, Bz, Cz, blk = modal(*args)
        return Az, Bz, Cz, np.unique(np.append(blk[::2], blk[-1]))

    def dense(Ad, Bd, Cd):
        return Ad, Bd, Cd, np.array([0, nc], dtype=np.int64)

    n = 400
    for layout, rows in ((modal, 3), (fours, 7), (dense, 0)):
        Az, _, _, blk = layout(A, B, C)
        assert kernel.band_of(Az, blk).shape == (rows, nc)  # the path the kernel takes
        monkeypatch.setattr(engine, "modal_controller", layout)
        res = simulate(plant, n * 1e-4, q0=q0, controller=Controller(A, B, C, D),
                       touchdown=OFF, bearings=Bearings(law="off"))
        y = res.internal
        assert np.ptp(y[:, 0]) > 0.1 * np.max(np.abs(y[:, 0]))  # the structure rings
        x = np.zeros(nc)
        want = np.empty((n, a))
        for k in range(n):
            want[k] = C @ x + D @ y[k]
            x = A @ x + B @ y[k]
        np.testing.assert_allclose(res.current, want, rtol=0,
                                   atol=1e-9 * np.max(np.abs(want)), err_msg=layout.__name__)


def test_sensor_effects(nominal):
    """Calibration gain, run-out (1x rotation), ADC step and seeded noise on the readings."""
    plant = make_plant(nominal)
    ro = np.array([[1e-5, 0.0], [1e-5, -np.pi / 2], [0.0, 0.0], [0.0, 0.0]])
    s = Sensors(external_gain=np.array([1.6, 1.7, 1.4, 1.4]), runout_external=ro,
                internal_noise_m=1e-6, adc_lsb_m=1e-7)
    kw = dict(speed_hz=20.0, bearings=Bearings(law="off"), touchdown=OFF, sensors=s)
    r1 = simulate(plant, 0.5, seed=3, **kw)
    r2 = simulate(plant, 0.5, seed=3, **kw)
    np.testing.assert_array_equal(r1.internal, r2.internal)
    assert np.std(r1.internal[:, 0]) == pytest.approx(1e-6, rel=0.1)
    assert np.allclose(r1.internal / 1e-7, np.round(r1.internal / 1e-7))
    A, _, _ = sine_fit(r1.time, r1.external[:, :2], 20.0)
    np.testing.assert_allclose(A, [1.6e-5, 1.7e-5], rtol=0.02)


# -- the virtual thesis rig ---------------------------------------------------------------
def test_impulse_internal_shows_rotor_and_shaft_external_only_rotor(virtual):
    """Figures 7.9, 7.10: the internal sensors see the rotor (~43-47 Hz) and the secondary
    shaft (~100-130 Hz; the virtual rig's shaft 1 x mode, 103 Hz alone in Table 6.2, sits at
    ~97 Hz under the 3 A bias), the external sensors only the rotor."""
    rig, truth = virtual
    rec = measure(rig, truth, MeasureOptions(test="impulse", duration_s=2.0))
    si = impulse_spectrum(rec, "internal")
    se = impulse_spectrum(rec, "external")
    for j in range(4):
        f_r, m_r = si.peak(35, 60, j)
        f_s, m_s = si.peak(92, 135, j)
        assert 43.0 <= f_r <= 47.0
        assert si.is_local_peak(f_s, j) and 94.0 < f_s < 132.0
        assert m_s / m_r > 0.08
        fe_r, me_r = se.peak(35, 60, j)
        assert abs(fe_r - f_r) < 0.5
        me_s = se.magnitude[np.argmin(np.abs(se.freq_hz - f_s)), j]
        assert me_s / me_r < 0.25 * m_s / m_r


def test_bias_study_reproduces_table_6_3_trend(virtual):
    """Table 6.3: the rotor frequency falls as the bias rises 0 -> 5 A (47.7, 47.0, 44.1,
    41.0, 34.7 Hz); the virtual rig follows within 12 % of each ratio to the no-bias value."""
    rig, truth = virtual
    table = {0.0: 47.7, 2.0: 47.0, 3.0: 44.1, 4.0: 41.0, 5.0: 34.7}
    f = {}
    for ib in table:
        rec = measure(rig, truth, MeasureOptions(test="impulse", bias_current_a=ib,
                                                 duration_s=3.0))
        sp = impulse_spectrum(rec, "external")
        f[ib] = np.mean([sp.peak(25, 60, j)[0] for j in range(4)])
    fs = [f[ib] for ib in table]
    assert all(a > b for a, b in zip(fs, fs[1:], strict=False))
    for ib, ft in table.items():
        assert f[ib] / f[0.0] == pytest.approx(ft / table[0.0], abs=0.12)


def test_sweep_gains_peak_at_rotor_mode(virtual):
    """Rotating-force sweep (Section 7.3.1, shortened): the sine-fitted current-to-internal
    gain peaks near the rotor mode at the active end; the idle end's bearing is off."""
    rig, truth = virtual
    rec = measure(rig, truth, MeasureOptions(test="sweep", dwell_s=0.4, sweep_max_hz=60.0,
                                             ends=["1"], amplitude_a=0.1))
    assert set(np.unique(rec.forcing_hz)) <= set(sweep_frequencies(1, 60)) | {0.0}
    assert np.all(rec.current[:, 2:] == 0)
    g = sweep_gains(rec)
    assert g.end == ["1"] * len(g.forcing_hz)
    np.testing.assert_allclose(g.current_amplitude_a, 0.1, rtol=1e-6)
    mag = np.abs(g.internal[:, 0])
    assert 42.0 <= g.forcing_hz[np.argmax(mag)] <= 48.0
    assert mag.max() > 5 * mag[0]


def test_rundown_touches_down_and_records_contacts(nominal):
    """Uncontrolled run-down through the rotor critical with a large unbalance: touchdown
    events (time, speed, end, penetration, force) are recorded near the critical speed, and
    the stiff contact keeps the penetration small."""
    plant = make_plant(nominal)
    speed = np.linspace(50.0, 38.0, 80001)
    res = simulate(plant, 8.0, speed_hz=speed, unbalance=[("R5", 0.004 * 0.04, 0.0)],
                   record_rate_hz=2000.0)
    c = res.contacts
    assert res.touchdown and len(c["time_s"]) > 0
    assert set(c["bearing"]) <= {"1", "2"}
    assert 41.0 < c["speed_hz"][0] < 46.0  # the open-loop rotor critical is 43.4 Hz
    assert np.all(c["speed_hz"] < 46.0)
    assert np.all(c["penetration_m"] >= 0) and c["penetration_m"].max() < 1e-4
    assert np.all(c["force_n"] >= 0)
    assert res.touchdown_time_s == pytest.approx(c["time_s"][0])


@pytest.mark.parametrize("touchdown", [Touchdown(slip_velocity=0.0),
                                       Touchdown(clearance_m=np.array([2e-4, 0.0]))])
def test_touchdown_parameters_the_kernel_divides_by_are_checked(nominal, touchdown):
    """The compiled kernel does not check its divisions (numpy's error model): a zero slip
    velocity or clearance is refused before it runs, not turned into NaN forces."""
    with pytest.raises(ValueError, match="must be > 0"):
        simulate(make_plant(nominal), 0.01, touchdown=touchdown)


def test_rundown_record(virtual):
    rig, truth = virtual
    rec = measure(rig, truth, MeasureOptions(test="rundown", duration_s=2.0,
                                             start_speed_hz=50.0, end_speed_hz=40.0))
    assert rec.speed[0] == pytest.approx(50.0)
    assert rec.speed[-1] == pytest.approx(40.0, abs=0.01)
    assert rec.sample_rate_hz == 2000.0 and rec.n == 4000


def test_prbs_is_maximal_length_and_deterministic(virtual):
    seq = mls(11, 2 * 2047)
    assert np.array_equal(seq[:2047], seq[2047:])
    assert abs(seq[:2047].sum()) == 1  # an m-sequence has one more +1 than -1 (or vice versa)
    rig, truth = virtual
    r1 = measure(rig, truth, MeasureOptions(test="prbs", duration_s=0.5, seed=4))
    r2 = measure(rig, truth, MeasureOptions(test="prbs", duration_s=0.5, seed=4))
    np.testing.assert_array_equal(r1.internal, r2.internal)
    assert set(np.unique(np.round(r1.current, 12))) == {-0.2, 0.2}
    c = np.corrcoef(r1.current.T)
    assert np.max(np.abs(c - np.eye(4))) < 0.3


@pytest.mark.parametrize("bw,delay", [(50.0, 0.0), (None, 5e-4)])
def test_amplifier_lag_and_loop_delay(nominal, bw, delay):
    """A first-order amplifier of bandwidth fb scales the force by 1/(1 + j f/fb); a loop delay
    tau by exp(-j w tau) (small motion, so the nonlinear law acts linearly)."""
    from rotorcli.sim.engine import Amplifier

    plant = make_plant(nominal)
    f = 30.0
    n = 40000
    t = np.arange(n) * 1e-4
    cur = np.zeros((n, 4))
    cur[:, 0] = 0.02 * np.sin(2 * np.pi * f * t)
    kw = dict(current=cur, touchdown=OFF)
    ideal = simulate(plant, 4.0, **kw)
    lagged = simulate(plant, 4.0, amplifier=Amplifier(bw, delay), **kw)
    sel = ideal.time > 3.0

    def ph(r):
        A, p, _ = sine_fit(r.time[sel], r.internal[sel, 0], f)
        return A * np.exp(1j * p)

    ratio = ph(lagged) / ph(ideal)
    want = 1 / (1 + 1j * f / bw) if bw else np.exp(-2j * np.pi * f * delay)
    assert abs(ratio - want) < 0.01


def test_truth_effects_on_the_model(virtual):
    """The truth's support scale factors are the clamps of a rig YAML edited by hand (lateral
    and rotational stiffness x 0.6 / 0.8 in x, x 1.6 in y): the same shaft modes (the x/y and
    end-to-end split of Table 6.2, 111-120 Hz); the bearing eccentricity gives a static
    offset growing faster than ib^2."""
    from rotorcli.fe.assembly import assemble
    from rotorcli.fe.modal import member_modes
    from rotorcli.sim.truth import virtual_rig

    rig, truth = virtual
    vr = virtual_rig(rig, truth)
    scale = {s.support: (s.x, s.y) for s in truth.supports}
    edited = []
    for sp in rig.supports:
        if sp.name in scale:
            fx, fy = scale[sp.name]
            (kxx, _), (_, kyy) = sp.lateral()[0]
            krx, kry = sp.rotational()
            sp = sp.model_copy(update={"k": None, "kxx": kxx * fx, "kyy": kyy * fy,
                                       "kr": None, "krx": krx * fx, "kry": kry * fy})
        edited.append(sp)
    by_hand = assemble(rig.model_copy(update={"supports": edited}))
    nominal = assemble(rig)
    for shaft in ("shaft_1", "shaft_2"):
        f_t = member_modes(vr.model, shaft, 4).frequency_hz
        np.testing.assert_allclose(f_t, member_modes(by_hand, shaft, 4).frequency_hz, rtol=1e-9)
        md = member_modes(vr.model, shaft, 4)
        md0 = member_modes(nominal, shaft, 4)
        by = {p: f for f, p in zip(md.frequency_hz[::-1], md.plane[::-1], strict=True)}
        by0 = {p: f for f, p in zip(md0.frequency_hz[::-1], md0.plane[::-1], strict=True)}
        assert by["x"] < by0["x"] < by["y"]  # softer in x, stiffer in y
    off = []
    for ib in (0.0, 2.0, 4.0):  # at rest the run-out is a constant offset: take it out (0 A)
        rec = measure(rig, truth, MeasureOptions(test="impulse", amplitude_a=0.0, duration_s=1.5,
                                                 bias_current_a=ib))
        off.append(rec.internal[rec.time > 1.0, 0].mean())
    ecc2, ecc4 = off[1] - off[0], off[2] - off[0]
    assert ecc2 > 0  # x1 eccentricity is +1e-5 m: the bearing pulls the rotor towards +x
    assert ecc4 / ecc2 > 4.0


# -- the drive cut at the first touchdown, in the same run (issue 21) ----------------------
def test_cut_at_first_contact_equals_a_run_on_the_cut_profile(nominal):
    """A run cut at its first contact (the period holding it integrated again on the new
    profile) gives the records of a run made on the cut profile from the start: sensors with
    noise, contacts and modal state bit-for-bit, and it is no longer than that profile."""
    plant = make_plant(nominal)
    dt = 1e-4  # the default 10 kHz control rate
    n = 60_000
    t = np.arange(n + 1) * dt
    sweep = 40.0 + 2.0 * t  # through the 43.4 Hz critical, touchdown on the way up
    cuts = []

    def coast(t_c):
        cuts.append(t_c)
        k = int(np.floor(t_c / dt))
        out = sweep[:k + 1 + 15_000].copy()
        out[k + 1:] = sweep[k] - 5.0 * (t[k + 1:k + 1 + 15_000] - t[k])
        return out

    kw = dict(unbalance=[("R5", 0.004 * 0.04, 0.0)], record_rate_hz=2000.0, seed=5,
              sensors=Sensors(internal_noise_m=1e-7), record_state=True)
    cut = simulate(plant, n * dt, speed_hz=sweep, cut=coast, **kw)
    assert len(cuts) == 1 and cut.info["cut_time_s"] == pytest.approx(cuts[0])
    speed = cut.info["speed_profile_hz"]
    ref = simulate(plant, (len(speed) - 1) * dt, speed_hz=speed, **kw)
    assert cut.info["simulated_s"] == pytest.approx((len(speed) - 1) * dt)
    assert len(cut.time) == len(ref.time) < n // 5
    for name in ("internal", "external", "current", "eta", "speed_hz"):
        np.testing.assert_array_equal(getattr(cut, name), getattr(ref, name), err_msg=name)
    for k in ref.contacts:
        np.testing.assert_array_equal(cut.contacts[k], ref.contacts[k], err_msg=k)
    assert cut.contacts["time_s"][0] == pytest.approx(cuts[0], abs=dt)
    # no contact before cut_before_s: the run goes on as it was
    late = simulate(plant, n * dt, speed_hz=sweep, cut=coast, cut_before_s=0.01, **kw)
    assert len(cuts) == 1 and "cut_time_s" not in late.info and len(late.time) == n // 5


def test_modal_controller_keeps_the_transfer_and_falls_back_when_ill_conditioned():
    """The controller in real modal coordinates (block-diagonal Ad) has the same Markov
    parameters C A^k B; a defective (Jordan) Ad keeps its dense form."""
    from rotorcli.sim.engine import modal_controller

    rng = np.random.default_rng(2)
    nc = 12
    A = rng.normal(size=(nc, nc))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)))
    B, C = rng.normal(size=(nc, 3)), rng.normal(size=(2, nc))
    Az, Bz, Cz, blk = modal_controller(A, B, C)
    assert len(blk) > 2 and np.all(np.diff(blk) <= 2)
    inside = np.zeros_like(Az, dtype=bool)
    for b0, b1 in zip(blk[:-1], blk[1:], strict=True):
        inside[b0:b1, b0:b1] = True
    assert np.all(Az[~inside] == 0)
    x, z = B.copy(), Bz.copy()
    for _ in range(30):
        np.testing.assert_allclose(Cz @ z, C @ x, atol=1e-10 * np.abs(C @ B).max())
        x, z = A @ x, Az @ z
    J = np.eye(4) * 0.5 + np.diag(np.ones(3), 1)  # one Jordan block: no eigenvector basis
    Aj, _, _, bj = modal_controller(J, np.ones((4, 1)), np.ones((1, 4)))
    assert list(bj) == [0, 4] and np.array_equal(Aj, J)


def test_mode_blocks_find_the_uncoupled_groups():
    """A block-diagonal matrix with its rows and columns shuffled: the groups come back."""
    from rotorcli.sim.engine import mode_blocks

    rng = np.random.default_rng(0)
    sizes = [3, 1, 4, 2]
    M = np.zeros((10, 10))
    o = 0
    for s in sizes:
        M[o:o + s, o:o + s] = rng.normal(size=(s, s)) + 5 * np.eye(s)
        o += s
    p = rng.permutation(10)
    perm, blk = mode_blocks(M[np.ix_(p, p)], np.zeros((10, 10)), np.zeros((10, 10)))
    assert sorted(np.diff(blk)) == sorted(sizes)
    Q = M[np.ix_(p, p)][np.ix_(perm, perm)]
    for b0, b1 in zip(blk[:-1], blk[1:], strict=True):
        Q[b0:b1, b0:b1] = 0
    assert not np.any(Q)
