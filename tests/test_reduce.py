"""Model-order reduction (Section 6.2, eq. 6.1-6.17) on small rigs where the answer is known."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from rotorcli import reduce as R
from rotorcli.config import parse_rig
from rotorcli.errors import CheckFailed, InputError
from rotorcli.fe.assembly import assemble

TOY = """
name: toy
materials: {{steel: {{E: 2.1e+11, density: 7850}}}}
members:
  - name: rotor
    rotating: true
    material: steel
    node_prefix: R
    damping: {{stiffness: 2.0e-5}}
    elements: [{{length: 0.15, od: 0.06, id: 0.04, repeat: 4}}]
  - name: shaft_1
    material: steel
    node_prefix: S
    damping: {{stiffness: 2.0e-5}}
    elements: [{{length: 0.1, od: 0.02, repeat: 2}}]
  - name: shaft_2
    material: steel
    node_prefix: T
    z0: 0.4
    damping: {{stiffness: 2.0e-5}}
    elements: [{{length: 0.1, od: 0.02, repeat: 2}}]
discs:
  - {{name: turbine, node: R3, mass: 2.0, diameter: 0.15, thickness: 0.03}}
supports:
  - {{node: R1, k: 1.0e+8, kr: 10}}
  - {{node: R5, k: 1.0e+8, kr: 10}}
  - {{node: S1, k: 5.0e+5, kr: 1.0e+5, c: 20}}
  - {{node: T3, k: 5.0e+5, kr: 1.0e+5, c: 20}}
{couplings}
magnetic_bearings:
  - {{name: mb_1, rotor_node: R2, shaft_node: S3, axes: [x1, y1], turns: 120,
     pole_area: 0.866e-4, gap: 0.7e-3, bias_current: 3.0, current_limit: 8.0, clearance: 0.4e-3}}
  - {{name: mb_2, rotor_node: R4, shaft_node: T1, axes: [x2, y2], turns: 120,
     pole_area: 0.866e-4, gap: 0.7e-3, bias_current: 3.0, current_limit: 8.0, clearance: 0.4e-3}}
sensors:
  internal:
    - {{name: i1, rotor_node: R2, shaft_node: S2, axes: [x1, y1]}}
    - {{name: i2, rotor_node: R4, shaft_node: T2, axes: [x2, y2]}}
  external:
    - {{name: e1, rotor_node: R2, axes: [x1, y1]}}
    - {{name: e2, rotor_node: R4, axes: [x2, y2]}}
speed_range: {{min: 0, max: 100}}
"""
CUT = 2000.0  # Hz: keeps 14 of the toy's 44 undamped modes
FAST = dict(n_freq=301, n_sv=60, step_points=400)  # small validation grids


def toy_text(couplings: str = "") -> str:
    return TOY.format(couplings=couplings)


@pytest.fixture(scope="module")
def toy():
    return assemble(parse_rig(toy_text()))


@pytest.fixture(scope="module")
def reduced(toy):
    return {m: R.reduce(toy, m, CUT) for m in R.METHODS}


def _H(red, freqs, speed=0.0, bias=None):
    return R.ss_frequency_response(*R.reduced_state_space(red, speed, bias), freqs)


def _direct_peak_error(Hf, Hr, red):
    e = R.channel_errors(Hf, Hr, R._direct(red))["peak"]
    return float(e[R._direct(red)].max())


def test_second_order_dc_gain_exact_at_every_speed_and_bias(toy, reduced):
    """Static correction: (K - Bf kn Bf^T)^-1 Bf lies in span(T) for every kn (Woodbury), so the
    Galerkin model's DC gain is exact for any bias; G multiplies q' so speed cannot change it."""
    red = reduced["second-order"]
    for speed in (0.0, 37.0, 100.0):
        for bias in (0.5, 3.0, 6.0):
            H0 = R.full_frequency_response(toy, [0.0], speed, bias)[0]
            assert R.dc_gain_error(H0, _H(red, [0.0], speed, bias)[0]) < 1e-9
    # without the static vectors (modes only) the DC gain is visibly wrong: the test can fail
    modes_only = R.reduce(toy, "second-order", CUT)
    k = len(modes_only.kept_hz)
    for name in ("M", "C", "G", "K0"):
        setattr(modes_only, name, getattr(modes_only, name)[:k, :k])
    modes_only.Bf, modes_only.Cy = modes_only.Bf[:k], modes_only.Cy[:, :k]
    H0 = R.full_frequency_response(toy, [0.0])[0]
    assert R.dc_gain_error(H0, _H(modes_only, [0.0])[0]) > 1e-3


def test_second_order_is_affine_in_speed_and_a_projection(toy, reduced):
    """A(Omega) = A0 + Omega A1 in reduced coordinates (eq. 3.21 with D = C - Omega G), with
    Mr, Gr the projections T^T M T, T^T G T of the full matrices."""
    red = reduced["second-order"]
    T = red.basis
    assert np.allclose(red.G, T.T @ toy.G @ T, atol=1e-12 * np.abs(red.G).max())
    assert np.allclose(red.M, np.eye(T.shape[1]), atol=1e-9)  # Ritz basis, M-orthonormal
    A0, A50, A100 = (R.reduced_state_space(red, s)[0] for s in (0.0, 50.0, 100.0))
    assert np.allclose(A100 - A0, 2 * (A50 - A0), rtol=0, atol=1e-9 * np.abs(A0).max())
    assert np.abs(A100 - A0).max() > 0  # the rotor's gyroscopics are there
    # kept: the 14 structure modes below the cut-off + 4 static vectors -> 36 states
    assert len(red.kept_hz) == 14 and red.states == 36 and red.states_full == 88


def test_second_order_matches_full_over_band_at_all_speeds(toy, reduced):
    """Direct channels within 2% of their peak over 0-200 Hz at 0, 50, 100 Hz speed; the small
    gyroscopic cross-plane channels (1e-5 of the matrix's peak: below the metric's floor, so
    judged here on their own peaks) need the gyroscopic correction vectors to get there."""
    from rotorcli.normalise import channel_scale

    red = reduced["second-order"]
    gyro = R.reduce(toy, "second-order", CUT, gyro_correction=True)
    f = np.linspace(0, 200, 801)
    for speed in (0.0, 50.0, 100.0):
        Hf = R.full_frequency_response(toy, f, speed)
        assert _direct_peak_error(Hf, _H(red, f, speed), red) < 0.02
        assert R.channel_errors(Hf, _H(gyro, f, speed))["peak"].max() < 0.02
        if speed > 0:
            own = channel_scale(np.abs(Hf).max(axis=0), 0.0)
            e_gyro = np.abs(_H(gyro, f, speed) - Hf).max(axis=0) / own
            e_plain = np.abs(_H(red, f, speed) - Hf).max(axis=0) / own
            assert e_gyro.max() < 0.02 < e_plain.max()
    assert gyro.states == red.states + 8


def test_modal_eigenvalues_blocks_and_left_right_form(toy, reduced):
    """Modal truncation (eq. 6.2-6.8): the reduced eigenvalues are the kept full ones; each
    conjugate pair is one real 2x2 block [[a, -s], [s, a]] (eq. 6.15 without cropping);
    Vl^T = Vr^-1 and Vl^T A Vr = Lambda (eq. 6.16-6.17)."""
    red = reduced["modal"]
    A = R.full_state_space(toy, 0.0)[0]
    lam = np.linalg.eigvals(A)
    kept_full = lam[(np.abs(lam) / (2 * np.pi) <= CUT) & (lam.imag >= 0)]
    assert len(kept_full) == len(red.kept_eigenvalues) == 14
    lam_r = np.linalg.eigvals(R.reduced_state_space(red, 0.0)[0])
    assert R.eigenvalue_match(lam_r, kept_full) < 1e-6
    assert R.eigenvalue_match(kept_full, lam_r[lam_r.imag >= 0]) < 1e-6
    assert red.states == 2 * len(kept_full)  # 28: one 2x2 block per pair
    Ar = red.A_ref
    for k in range(0, red.states, 2):
        a, s = red.kept_eigenvalues[k // 2].real, red.kept_eigenvalues[k // 2].imag
        assert np.allclose(Ar[k:k + 2, k:k + 2], [[a, -s], [s, a]])
        off = Ar[k:k + 2].copy()
        off[:, k:k + 2] = 0
        assert not off.any()
    Vl, Vr = red.eig_left, red.eig_right
    assert np.allclose(Vl @ A @ Vr, np.diag(red.kept_eigenvalues), atol=1e-6 * np.abs(lam).max())
    assert np.allclose(red.left @ red.basis, np.eye(red.states), atol=1e-8)


def test_modal_steady_state_correction_eq_6_11(toy, reduced):
    """With D^ = D - C Vh Lh^-1 Bh (eq. 6.11) the reduced DC gain is the full one (eq. 6.9);
    without it (eq. 6.10) it is not."""
    red = reduced["modal"]
    H0 = R.full_frequency_response(toy, [0.0])[0]
    assert R.dc_gain_error(H0, _H(red, [0.0])[0]) < 1e-9
    A, B, C, D = R.reduced_state_space(red, 0.0)
    H0_no_d = C @ np.linalg.solve(-A, B)
    assert R.dc_gain_error(H0, H0_no_d) > 1e-3
    # and DC stays exact at other speeds (D recomputed from the speed-independent G0)
    H0 = R.full_frequency_response(toy, [0.0], 100.0)[0]
    assert R.dc_gain_error(H0, _H(red, [0.0], 100.0)[0]) < 1e-9


def test_three_methods_agree_below_the_first_mode(toy, reduced):
    """Well below the first mode (136 Hz coupled) the responses are quasi-static: all three
    reduced models and the full model agree on the direct channels."""
    f = np.linspace(0.0, 40.0, 41)
    Hf = R.full_frequency_response(toy, f)
    Hs = {m: _H(r, f) for m, r in reduced.items()}
    d = R._direct(reduced["modal"])
    for m, H in Hs.items():
        rel = np.abs(H - Hf)[:, d] / np.abs(Hf)[:, d]
        assert rel.max() < (0.002 if m != "balanced" else 0.02), m
    assert np.abs(Hs["modal"] - Hs["second-order"])[:, d].max() < 0.01 * np.abs(Hf[:, d]).min()


def test_bias_rebuild_without_reducing_again(toy, reduced):
    """kn = k0 ib^2/g0^3, ki = k0 ib/g0^2 (eq. 5.12) rebuilt in reduced coordinates: the
    reduced plant at 5 A matches the full plant at 5 A."""
    f = np.linspace(0, 200, 401)
    Hf = R.full_frequency_response(toy, f, 50.0, 5.0)
    for m, red in reduced.items():
        Hr = _H(red, f, 50.0, 5.0)
        assert R.dc_gain_error(Hf[0], Hr[0]) < 1e-8, m
        assert _direct_peak_error(Hf, Hr, red) < (0.02 if m != "balanced" else 0.2), m
    kn, ki = R.bearing_gains(toy.kn, toy.ki, toy.bias_current, toy.bearing_constant, toy.gap, 5.0)
    k0, g0 = toy.bearing_constant, toy.gap
    assert np.allclose(kn, k0 * 25 / g0**3) and np.allclose(ki, k0 * 5 / g0**2)
    with pytest.raises(InputError, match="bias"):
        R.reduced_state_space(reduced["modal"], 0.0, -1.0)


def test_unstable_bias_is_kept_by_every_method(toy, reduced):
    """At 8 A the bearings' negative stiffness (eq. 5.12) beats the shafts' supports: the
    open-loop plant has a real unstable pole, which the reduced models reproduce."""
    A = R.full_state_space(toy, 0.0, 8.0)[0]
    lam = np.linalg.eigvals(A)
    p = lam[np.argmax(lam.real)]
    assert p.real > 100
    for m in ("second-order", "modal"):
        lr = np.linalg.eigvals(R.reduced_state_space(reduced[m], 0.0, 8.0)[0])
        assert abs(lr[np.argmax(lr.real)] - p) < 1e-3 * abs(p), m
    mod = R.reduce_modal(toy, CUT, 0.0, bias_current=8.0)  # decomposed at the unstable point
    assert mod.n_unstable == int(np.sum(lam.real > 0)) == 4  # x, y at both bearings
    assert R.eigenvalue_match(np.linalg.eigvals(R.reduced_state_space(mod, 0.0, 8.0)[0]),
                              mod.kept_eigenvalues) < 1e-6


def test_balanced_splits_off_an_unstable_structure(toy):
    """Balanced truncation needs a stable system: with a negative-stiffness structure the
    unstable part is split off (ordered Schur + Sylvester) and kept whole; the second-order
    method (which needs a definite K) refuses with an InputError."""
    import copy

    bad = copy.deepcopy(toy)
    kn8, _ = R.bearing_gains(toy.kn, toy.ki, toy.bias_current, toy.bearing_constant, toy.gap,
                             8.0)
    bad.K_active = bad.K_active - bad.Bf @ np.diag(kn8) @ bad.Bf.T
    bad.kn = np.zeros_like(toy.kn)  # the bearing is now part of the structure
    bad.bias_current = np.zeros_like(toy.bias_current)
    bad.bearing_constant = np.zeros_like(toy.bearing_constant)
    bad.ki = toy.ki.copy()
    red = R.reduce(bad, "balanced", CUT)
    assert red.n_unstable >= 1
    lam = np.linalg.eigvals(R.full_state_space(bad, 0.0)[0])
    lr = np.linalg.eigvals(R.reduced_state_space(red, 0.0)[0])
    for p in lam[lam.real > 0]:
        assert np.min(np.abs(lr - p)) < 1e-6 * abs(p)
    H0 = R.full_frequency_response(bad, [0.0])[0]
    assert R.dc_gain_error(H0, _H(red, [0.0])[0]) < 1e-8
    with pytest.raises(InputError, match="--method"):
        R.reduce(bad, "second-order", CUT)
    with pytest.raises(CheckFailed):
        R.reduce_balanced(bad, CUT, order=1)


def test_balanced_truncation_agrees_with_python_control(toy):
    """Own square-root balanced truncation = python-control/slycot balred (ab09ad) and hsvd."""
    import control

    A, _, B, Call, _ = R._first_order_full(toy, 0.0, np.zeros_like(toy.kn))
    Te, Tei = R._energy_coordinates(toy)
    Ae, Be, Ce = Tei @ A @ Te, Tei @ B, Call @ Te
    T, Ti, hsv = R.balanced_truncation(Ae, Be, Ce, 20)
    sys = control.ss(Ae, Be, Ce, 0)
    assert np.allclose(hsv[:20], np.real(control.hsvd(sys))[:20], rtol=1e-5)
    ref = control.balred(sys, 20, method="truncate")
    f = np.linspace(0, 1000, 201)
    D0 = np.zeros((Ce.shape[0], Be.shape[1]))
    H1 = R.ss_frequency_response(Ti @ Ae @ T, Ti @ Be, Ce @ T, D0, f)
    H2 = R.ss_frequency_response(ref.A, ref.B, ref.C, ref.D, f)
    assert np.abs(H1 - H2).max() < 1e-6 * np.abs(H2).max()


def test_cutoff_outside_the_modes_is_an_input_error(toy):
    for method in R.METHODS:
        with pytest.raises(InputError, match="--cutoff-hz.*below the first mode"):
            R.reduce(toy, method, 10.0)
        with pytest.raises(InputError, match="--cutoff-hz.*above every mode"):
            R.reduce(toy, method, 1e12)
    with pytest.raises(InputError, match="--method"):
        R.reduce(toy, "pod", CUT)


def test_validation_step_and_errors(toy, reduced):
    """Figures 6.3-6.5 data: singular values and step responses of full and reduced agree."""
    red = reduced["second-order"]
    val = R.validate(toy, red, [0.0, 100.0], **FAST)
    assert val.err_band.shape == (2, 8, 4) and val.dc_error.max() < 1e-9
    assert val.step_full.shape == val.step_red.shape == (FAST["step_points"], 3)
    peak = np.abs(val.step_full).max(axis=0)
    assert np.all(np.abs(val.step_red - val.step_full).max(axis=0) < 0.02 * peak)
    # relative = rotor - shaft, and a bearing force moves rotor and shaft apart
    assert np.allclose(val.step_full[:, 0] - val.step_full[:, 1], val.step_full[:, 2])
    assert val.step_full[-1, 0] > 0 > val.step_full[-1, 1]
    band = val.sv_freqs_hz <= 200
    assert np.all(np.abs(val.sv_red[:, band] / val.sv_full[:, band] - 1) < 0.02)
    assert val.reference_check < 1e-6


def _with_roundoff(full_frf, level: float, seed: int = 0):
    """A stand-in for R._full_frf_modal whose structurally-zero channels (computed size below
    1e-9 of the largest peak) carry complex noise of up to ``level`` x the largest peak
    (uniform magnitude and phase), as another BLAS's round-off would."""
    rng = np.random.default_rng(seed)

    def frf(model, freqs_hz, speed_hz, *args, **kwargs):
        H, chk = full_frf(model, freqs_hz, speed_hz, *args, **kwargs)
        peak = np.abs(H).max(axis=0)
        zero = peak < 1e-9 * peak.max()
        noise = rng.uniform(0, 1, H.shape) * np.exp(2j * np.pi * rng.uniform(0, 1, H.shape))
        return H + np.where(zero[None], level * peak.max() * noise, 0.0), chk

    return frf


@pytest.mark.parametrize("level", [1e-9, 1e-8, 1e-7])
def test_roundoff_cross_channels_do_not_read_as_errors(toy, reduced, monkeypatch, level):
    """Issue 14: at standstill the x -> y channels are structurally zero; computed, they are
    round-off (1e-9 of the direct peak on some machines). Divided by their own size they read
    ~100 %; measured against 1e-3 of the matrix's peak they read the true error, and the
    reported figure is that of the real channels (0.23 %, the reduction's own error)."""
    red = reduced["second-order"]
    clean = R.validate(toy, red, [0.0], **FAST)
    monkeypatch.setattr(R, "_full_frf_modal", _with_roundoff(R._full_frf_modal, level))
    val = R.validate(toy, red, [0.0], **FAST)
    zero = val.negligible[0]
    assert zero.sum() == 16  # x -> y and y -> x of the 8 x 4 matrix
    assert np.all(zero == clean.negligible[0])
    # the round-off channels read at most level / 1e-3; the real ones are untouched
    assert val.err_band[0][zero].max() <= level / 1e-3 * (1 + 1e-6)
    assert np.array_equal(val.err_band[0][~zero], clean.err_band[0][~zero])
    assert val.err_band.max() == clean.err_band.max() < 0.01
    assert val.pw_band.max() == clean.pw_band.max() < 0.02  # not on the round-off channels
    s = R.summary(red, val)
    assert s["max_rel_error_0_200hz"] == [float(clean.err_band.max())]
    assert s["negligible_channels"] == [16]
    # the naive figure, each channel / its own peak, is what the issue saw: ~100 %
    f = np.linspace(0.0, 200.0, FAST["n_freq"])
    H_noisy, _ = R._full_frf_modal(toy, f, 0.0)  # the patched one: with round-off
    Hr = _H(red, f)
    naive = np.abs(Hr - H_noisy).max(axis=0) / np.abs(H_noisy).max(axis=0)
    assert naive[zero].max() > 0.5


def test_wrong_cross_channel_is_still_caught(toy, reduced):
    """The floor never hides a real error: a cross channel wrong by 10 % of the matrix's peak
    reads >= 10 % (here 100x: against 1e-3 of the peak), a small real channel (0.65 % of the
    peak) wrong by 10 % of its own peak reads 10 %; the same at DC."""
    red = reduced["second-order"]
    f = np.linspace(0.0, 200.0, 401)
    Hf = R.full_frequency_response(toy, f)
    Hr = _H(red, f)
    P = np.abs(Hf).max()
    base = R.channel_errors(Hf, Hr)
    assert base["peak"].max() < 0.01 and base["negligible"][0, 1] and not base["negligible"][0, 2]
    shape = Hf[:, 0, 0] / np.abs(Hf[:, 0, 0]).max()  # a resonance-shaped error, peak 1
    bad = Hr.copy()
    bad[:, 0, 1] += 0.1 * P * shape  # x1 -> y1: structurally zero in the full model
    e = R.channel_errors(Hf, bad)["peak"]
    assert e[0, 1] >= 0.1 and e[0, 1] == pytest.approx(0.1 / 1e-3, rel=1e-6)
    small = np.abs(Hf[:, 0, 2]).max()
    bad = Hr.copy()
    bad[:, 0, 2] += 0.1 * small * shape  # x2 -> x1: small but real
    e = R.channel_errors(Hf, bad)["peak"]
    assert e[0, 2] == pytest.approx(0.1, abs=0.01)
    H0 = R.full_frequency_response(toy, [0.0])[0]
    rng = np.random.default_rng(1)
    noisy = H0 + np.where(np.abs(H0) < 1e-9 * np.abs(H0).max(),
                          1e-7 * np.abs(H0).max() * rng.standard_normal(H0.shape), 0.0)
    H0r = _H(red, [0.0])[0]
    assert R.dc_gain_error(noisy, H0r) < 1e-3  # round-off in the reference: <= 1e-4
    wrong = H0r.copy()
    wrong[1, 0] += 0.1 * np.abs(H0).max()
    assert R.dc_gain_error(H0, wrong) >= 0.1


def test_figures_return_figures(toy, reduced):
    from matplotlib.figure import Figure

    from rotorcli.reduce_figures import singular_value_comparison_figure, step_comparison_figure

    val = R.validate(toy, reduced["modal"], [0.0], **FAST)
    assert isinstance(singular_value_comparison_figure(val.sv_freqs_hz, val.sv_full, val.sv_red,
                                                       val.speeds_hz, CUT), Figure)
    assert isinstance(step_comparison_figure(val.step_t, val.step_full, val.step_red,
                                             val.step_labels, val.step_axis), Figure)


def test_thesis_rig_acceptance(thesis_rig):
    """Issue 3 acceptance on configs/thesis_rig.yaml (200 states): default method within 2% of
    each channel's peak over 0-200 Hz at 0, 75, 150 Hz speed, DC within 0.1%; modal
    eigenvalues = the kept full-order ones to 1e-6."""
    _, model = thesis_rig
    red = R.reduce(model, "second-order", 1000.0)
    assert red.states_full == 200 and len(red.kept_hz) == 12 and red.states == 32
    val = R.validate(model, red, R.validation_speeds(0.0, 150.0), n_freq=1001, n_sv=40,
                     step_points=200)
    assert list(val.speeds_hz) == [0.0, 75.0, 150.0]
    assert val.err_band.max() < 0.02 and val.dc_error.max() < 1e-3
    assert val.pw_direct_band.max() < 0.02  # even pointwise, nothing excluded, direct channels
    mod = R.reduce(model, "modal", 1000.0)
    assert mod.states == 24
    lam_r = np.linalg.eigvals(R.reduced_state_space(mod, 0.0)[0])
    assert R.eigenvalue_match(lam_r, mod.kept_eigenvalues) < 1e-6
    lam = np.linalg.eigvals(R.full_state_space(model, 0.0)[0])
    full_kept = lam[(np.abs(lam) <= 2 * np.pi * 1000) & (lam.imag >= 0)]
    assert R.eigenvalue_match(mod.kept_eigenvalues, full_kept) < 1e-6


# ---------------------------------------------------------------------------------------------
# command line


@pytest.fixture(scope="module")
def toy_artifact(tmp_path_factory, toy):
    from conftest import write_model_artifact

    return write_model_artifact(tmp_path_factory.mktemp("reduce") / "toy.h5", toy_text(), toy)


def _run(args):
    from typer.testing import CliRunner

    from rotorcli.cli import app

    res = CliRunner().invoke(app, [str(a) for a in args])
    err = getattr(res, "stderr", "") if res.stderr_bytes is not None else ""
    return res.exit_code, res.stdout, (res.output or "") + (err or "")


def test_cli_reduce_writes_artifact_figures_and_json(toy_artifact, tmp_path):
    from rotorcli.artifacts import Artifact, sha256_file

    out = tmp_path / "toy_red.h5"
    code, stdout, msg = _run(["reduce", toy_artifact, "-o", out, "--cutoff-hz", CUT,
                              "--method", "modal", "--json"])
    assert code == 0, msg
    s = json.loads(stdout.strip().splitlines()[-1])
    assert s["states_full"] == 88 and s["states_reduced"] == 28 and s["method"] == "modal"
    assert len(s["max_rel_error_0_200hz"]) == 3 and s["dc_gain_rel_error"] < 1e-9
    assert (tmp_path / "toy_red.sv.png").stat().st_size > 0
    assert (tmp_path / "toy_red.step.png").stat().st_size > 0
    with Artifact(out, "rotor-reduced") as art:
        inputs = json.loads(art.attrs()["inputs"])
        assert inputs[0]["sha256"] == sha256_file(toy_artifact)
        loaded = R.load_reduced(art)
        assert "validation/singular_values/full" in art.f
    orig = R.reduce(R_load(toy_artifact), "modal", CUT)
    for a, b in zip(R.reduced_state_space(loaded, 60.0, 4.0),
                    R.reduced_state_space(orig, 60.0, 4.0), strict=True):
        assert np.allclose(a, b, rtol=1e-10, atol=1e-14)


def R_load(path):
    from rotorcli.artifacts import Artifact
    from rotorcli.fe.model_io import load_model

    with Artifact(path, "rotor-model") as art:
        return load_model(art)


@pytest.mark.parametrize("case", ["text", "truncated", "wrong_format", "cut_low", "cut_high",
                                  "method"])
def test_cli_bad_input_exit_2_and_no_output(case, toy_artifact, tmp_path):
    src = toy_artifact
    extra: list = []
    if case == "text":
        src = tmp_path / "model.h5"
        src.write_text("not a model\n")
    elif case == "truncated":
        src = tmp_path / "model.h5"
        src.write_bytes(toy_artifact.read_bytes()[:3000])
    elif case == "wrong_format":
        src = tmp_path / "other.h5"
        with h5py.File(src, "w") as f:
            f.attrs["format"] = "rotor-reduced"
            f.attrs["format_version"] = 1
    elif case == "cut_low":
        extra = ["--cutoff-hz", "5"]
    elif case == "cut_high":
        extra = ["--cutoff-hz", "1e12"]
    else:
        extra = ["--method", "pod"]
    out = tmp_path / "out.h5"
    code, _, msg = _run(["reduce", src, "-o", out, *extra])
    assert code == 2, msg
    named = {"cut_low": "--cutoff-hz", "cut_high": "--cutoff-hz", "method": "--method"}
    assert named.get(case, str(src)) in msg
    assert not out.exists() and not list(tmp_path.glob("out*.png"))
