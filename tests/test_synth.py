"""`rotor synth`: PD (Table 7.1) and H-inf controller 2 (Figure 7.6), verified on the full
model; closed-loop poles checked against independent interconnections; ill-posed weights and
failed verifications exit with the documented codes."""

from __future__ import annotations

import json
import time
import types
from pathlib import Path

import control
import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from rotorcli.cli import app

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
runner = CliRunner()


def _json(result) -> dict:
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def model_path(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "model.h5"
    r = runner.invoke(app, ["build", str(CONFIGS / "thesis_rig.yaml"), "-o", str(out)])
    assert r.exit_code == 0, r.output
    return out


@pytest.fixture(scope="module")
def model(model_path):
    from rotorcli.artifacts import Artifact
    from rotorcli.fe.model_io import load_model

    with Artifact(model_path, "rotor-model") as art:
        return load_model(art)


@pytest.fixture(scope="module")
def hinf_run(model_path):
    out = model_path.parent / "hinf.h5"
    r = runner.invoke(app, ["synth", "hinf", str(model_path), "-o", str(out), "--json",
                            "--weights", str(CONFIGS / "thesis_rig_weights.yaml")])
    assert r.exit_code == 0, r.output
    return out, _json(r)


@pytest.fixture(scope="module")
def pd_run(model_path):
    out = model_path.parent / "pd.h5"
    r = runner.invoke(app, ["synth", "pd", str(model_path), "-o", str(out), "--json",
                            "--kp", "10 N/mm", "--kd", "0.012 N s/mm",
                            "--derivative-corner-hz", "1650 rad/s"])  # Table 7.1, with units
    assert r.exit_code == 0, r.output
    return out, _json(r)


JSON_KEYS = {"kind", "order", "gamma", "stable_all_speeds", "sensitivity_peak",
             "iso14839_zone"}


# ------------------------------------------------------------------------------------------
# PD


def _hand_pd_poles(model, kp: float, kd: float, n: float) -> np.ndarray:
    """Closed-loop poles written out by hand: the second-order model with the PD force
    F = -(kp y + kd N (y - N xf)), xf' = -N xf + y, y = C_int q acting through Bf."""
    M = model.M
    Cd = model.C + model.C_active
    Kb = model.K + model.K_active - model.Bf @ np.diag(model.kn) @ model.Bf.T
    nd, a = M.shape[0], model.Bf.shape[1]
    Minv = np.linalg.inv(M)
    Ci = model.C_internal
    A = np.zeros((2 * nd + a, 2 * nd + a))
    A[:nd, nd:2 * nd] = np.eye(nd)
    A[nd:2 * nd, :nd] = -Minv @ (Kb + model.Bf @ ((kp + kd * n) * Ci))
    A[nd:2 * nd, nd:2 * nd] = -Minv @ Cd
    A[nd:2 * nd, 2 * nd:] = Minv @ model.Bf * (kd * n * n)
    A[2 * nd:, :nd] = Ci
    A[2 * nd:, 2 * nd:] = -n * np.eye(a)
    return np.linalg.eigvals(A)


def _match(a: np.ndarray, b: np.ndarray) -> float:
    """Largest relative distance from each pole of a to the nearest pole of b (both ways)."""
    d1 = max(np.min(np.abs(b - x)) / max(abs(x), 1.0) for x in a)
    d2 = max(np.min(np.abs(a - x)) / max(abs(x), 1.0) for x in b)
    return float(max(d1, d2))


def test_pd_table_gains_against_hand_interconnection(model):
    from rotorcli.control.pd import PDGains, pd_state_space
    from rotorcli.control.verify import closed_loop_matrix, full_plant

    g = PDGains()
    assert (g.kp, g.kd, g.n) == (1.0e4, 12.0, 1650.0)  # Table 7.1 in SI
    A, B, C, D = pd_state_space(g, model.ki)
    lam = np.linalg.eigvals(closed_loop_matrix(full_plant(model, 0.0), A, B, C, D))
    ref = _hand_pd_poles(model, g.kp, g.kd, g.n)
    assert _match(lam, ref) < 1e-7
    # what Table 7.1 does on this model: kp (1e4) < kn (4.1e4), the rotor mode rises by < 1 Hz
    up = ref[ref.imag > 1]
    f = np.sort(np.abs(up)) / (2 * np.pi)
    assert 43.9 < f[0] < 44.5  # open loop 43.4 Hz
    assert np.max(ref.real) < 0


def test_pd_cli(pd_run, model):
    from rotorcli.synth import load_controller

    out, s = pd_run
    assert JSON_KEYS <= set(s)
    assert s["kind"] == "pd" and s["order"] == 4 and s["gamma"] is None
    assert s["stable_all_speeds"] is True
    assert s["pd_consistency"]["overcomes_negative_stiffness"] is False
    assert s["pd_consistency"]["kp_from_text_n_per_m"] == pytest.approx(1e5)
    rm = s["rotor_mode"]
    assert rm["open_hz"] == pytest.approx(43.38, abs=0.05)
    assert 0.3 < rm["closed_hz"] - rm["open_hz"] < 1.5  # far from the thesis's ~10 Hz
    assert any("inconsistent" in n for n in s["notes"])  # the thesis rig only
    assert s["gains"]["kp_n_per_m"] == pytest.approx(1e4, rel=1e-12)
    assert s["gains"]["derivative_corner_hz"] == pytest.approx(1650 / (2 * np.pi), rel=1e-12)
    assert s["gains"]["source"] == "given"
    c = load_controller(out)
    assert c.kind == "pd" and c.verified
    np.testing.assert_allclose(c.current_limit, model.current_limit)
    # the PD's static gain: -(kp + 0) / Ki per axis, A/m
    dc = -c.Kc.C @ np.linalg.solve(c.Kc.A, c.Kc.B) + c.Kc.D
    np.testing.assert_allclose(np.diag(dc), -1e4 / model.ki, rtol=1e-12)


def test_failed_verification_written_and_refused(model_path, tmp_path):
    from rotorcli.errors import InputError
    from rotorcli.synth import load_controller

    r = runner.invoke(app, ["synth", "pd", str(model_path), "-o", str(tmp_path / "bad.h5"),
                            "--kd", "-20", "--json"])
    assert r.exit_code == 1, r.output
    out = tmp_path / "bad.failed.h5"  # a failed result never takes the output's name
    assert not (tmp_path / "bad.h5").exists()
    s = _json(r)
    assert s["stable_all_speeds"] is False and s["verified"] is False
    with h5py.File(out, "r") as f:
        assert not bool(f.attrs["verified"])
        assert "unstable" in str(f.attrs["reasons"])
    with pytest.raises(InputError, match="failed verification"):
        load_controller(out)
    assert load_controller(out, force=True).verified is False


def test_bad_input_exit_2(tmp_path):
    txt = tmp_path / "model.h5"
    txt.write_text("not a model")
    r = runner.invoke(app, ["synth", "pd", str(txt), "-o", str(tmp_path / "o.h5")])
    assert r.exit_code == 2 and "not an HDF5 file" in r.output
    r = runner.invoke(app, ["synth", "hinf", str(tmp_path / "missing.h5"), "-o",
                            str(tmp_path / "o.h5")])
    assert r.exit_code == 2 and "does not exist" in r.output
    assert not (tmp_path / "o.h5").exists()


# ------------------------------------------------------------------------------------------
# H-inf


def test_hinf_default(hinf_run, model):
    from rotorcli.synth import load_controller

    out, s = hinf_run
    assert JSON_KEYS <= set(s)
    assert s["kind"] == "hinf" and s["stable_all_speeds"] is True
    assert s["order_before_freqsep"] == 52 and s["order"] < 52 + 4
    assert np.isfinite(s["gamma"]) and s["gamma"] >= s["gamma_optimal"]
    assert s["iso14839_zone"] in "ABC"
    assert set(s["sensitivity_peak"]) == {"x1", "y1", "x2", "y2"}
    c = load_controller(out)
    assert c.model_states == 2 * model.n_dof
    c.check_model(2 * model.n_dof, c.model_config_sha256)
    with h5py.File(out, "r") as f:
        r = f["verification/response"]
        fr = r["frequency_hz"][()]
        band = (fr > 38) & (fr < 50)
        ol, cl = r["open_abs_d"][()][band].max(0), r["closed_abs_d"][()][band].max(0)
        assert np.all(cl < 0.2 * ol)  # acts at the rotor mode (thesis: 45 Hz peak cut)
        shaft = (fr > 100) & (fr < 130)
        for key in ("abs_d", "rel_u"):
            o, c2 = r[f"open_{key}"][()][shaft].max(0), r[f"closed_{key}"][()][shaft].max(0)
            assert np.all((c2 > 0.5 * o) & (c2 < 1.5 * o)), key  # shaft peaks little changed
        u = f["verification/unbalance"]
        assert u["closed"][()].max() < 0.2 * u["open"][()].max()
        assert "weights" in f and "W_UNBAL" in f["weights"][()].decode()
        assert f.attrs["format"] == "rotor-controller"
        assert json.loads(f.attrs["inputs"])[0]["sha256"]


def test_hinf_gamma_and_poles_independent(hinf_run, model):
    """gamma_post is the true H-inf norm (python-control's norm on python-control's own
    interconnection); full-model closed-loop poles match python-control's feedback, the
    sampled loop matches a c2d/ZOH + one-delay interconnection."""
    from rotorcli.control import hinf as H
    from rotorcli.control.verify import (
        closed_loop_matrix,
        digital_loop_matrix,
        full_plant,
        reduced_plant,
    )
    from rotorcli.control.weights import load_weights
    from rotorcli.reduce import reduce
    from rotorcli.synth import load_controller

    out, s = hinf_run
    c = load_controller(out)
    red = reduce(model, "second-order", 1000.0)
    aug = H.augmented_plant(reduced_plant(red, model, 0.0), load_weights(), model.axes,
                            model.external_axes)
    P = control.ss(aug.P.A, aug.P.B, aug.P.C, aug.P.D)
    K = control.ss(c.Kc.A, c.Kc.B, c.Kc.C, c.Kc.D)
    CL = P.lft(K, ny=4, nu=4)  # Skogestad's F_l(P, K) = P11 + P12 K (I - P22 K)^-1 P21
    assert float(control.norm(CL, "inf")) == pytest.approx(s["gamma_post"], rel=1e-3)
    pl = full_plant(model, 150.0)
    G = control.ss(pl.A, pl.Bu, pl.Crel, np.zeros((4, 4)))
    lam_ref = control.poles(control.feedback(G, K, sign=+1))
    lam = np.linalg.eigvals(closed_loop_matrix(pl, c.Kc.A, c.Kc.B, c.Kc.C, c.Kc.D))
    assert _match(lam, lam_ref) < 1e-6
    dt = c.Kd.dt
    Gd = control.c2d(G, dt, "zoh")
    Kd = control.ss(c.Kd.A, c.Kd.B, c.Kd.C, c.Kd.D, dt)
    delay = control.ss(np.zeros((4, 4)), np.eye(4), np.eye(4), np.zeros((4, 4)), dt)
    lam_d_ref = control.poles(control.feedback(Gd, delay * Kd, sign=+1))
    lam_d = np.linalg.eigvals(digital_loop_matrix(pl, dt, c.Kd.A, c.Kd.B, c.Kd.C, c.Kd.D))
    assert _match(lam_d, lam_d_ref) < 1e-6
    assert np.abs(lam_d).max() < 1


ILL_POSED = {
    # strictly proper W_ACT: D12 = 0 (mixsyn-like W2 = None with a strictly proper G)
    "actuator": ("actuator: {num: [100, 700], den: [1, 7000]}",
                 "actuator: {num: [700], den: [1, 7000]}", "D12"),
    # W_NOISE with a zero at s = 0 where W_UNBAL has its s^2: P21 loses rank at w = 0
    "noise": ("      - {num: [1], den: [1, 1.0e+5]}\n      - {gain: 1.0e-5}",
              "      - {num: [1.0e-5, 0], den: [1, 1]}", "P21"),
}


@pytest.mark.parametrize("case", sorted(ILL_POSED))
def test_ill_posed_weights_fail_fast(model_path, tmp_path, case):
    from rotorcli.control.weights import default_weights_text

    old, new, what = ILL_POSED[case]
    text = default_weights_text()
    assert old in text
    wfile = tmp_path / "w.yaml"
    wfile.write_text(text.replace(old, new))
    t0 = time.perf_counter()
    r = runner.invoke(app, ["synth", "hinf", str(model_path), "-o", str(tmp_path / "o.h5"),
                            "--weights", str(wfile)])
    assert time.perf_counter() - t0 < 10
    assert r.exit_code == 2, r.output
    assert what in r.output
    assert not (tmp_path / "o.h5").exists()


def test_weights_file_errors(tmp_path):
    from rotorcli.control.weights import load_weights, parse_weights
    from rotorcli.errors import InputError

    w = load_weights()
    assert w.tfs["sensor"](1j) == pytest.approx(3.7e3)
    assert abs(w.tfs["rotor"](0.0)) == pytest.approx(60 / (1.73e-7 * 900))  # 1/target(0)
    assert w.tfs["noise"](0.0) == pytest.approx(1e-5 + 1e-5)
    assert w.freqsep_rad_s == 1e4
    with pytest.raises(InputError, match="unknown weights"):
        parse_weights("weights: {foo: {gain: 1}}")
    with pytest.raises(InputError, match="right half-plane"):
        parse_weights(w.text.replace("den: [1, 7000]", "den: [1, -7000]"))
    with pytest.raises(InputError, match="improper"):
        parse_weights(w.text.replace("{num: [100, 700], den: [1, 7000]}",
                                     "{num: [1, 0, 0], den: [1, 7000]}"))


def test_freqsep_and_zeros():
    from rotorcli.control import hinf as H

    rng = np.random.default_rng(1)
    lam = [-10.0, -300.0, -2e4, -5e5]
    V = rng.standard_normal((4, 4))
    A = V @ np.diag(lam) @ np.linalg.inv(V)
    K = H.SS(A, rng.standard_normal((4, 2)), rng.standard_normal((2, 4)),
             rng.standard_normal((2, 2)))
    slow, fast, info = H.freqsep(K, 1e4)
    assert info["removed"] == 2 and slow.n == 2
    np.testing.assert_allclose(slow.dcgain(), K.dcgain(), rtol=1e-9, atol=1e-12)
    s = np.array([3j, 700j, 5e4j])
    from rotorcli.control.verify import ss_frf

    tot = ss_frf(slow.A, slow.B, slow.C, slow.D, s) + ss_frf(fast.A, fast.B, fast.C, fast.D, s)
    np.testing.assert_allclose(tot, ss_frf(K.A, K.B, K.C, K.D, s), rtol=1e-8, atol=1e-10)
    # (s + 2) / ((s + 1)(s + 3)): one zero at -2
    z = H.invariant_zeros(np.array([[-1.0, 0], [0, -3]]), np.array([[1.0], [1.0]]),
                          np.array([[0.5, 0.5]]), np.zeros((1, 1)))
    np.testing.assert_allclose(z, [-2.0], atol=1e-9)


# ------------------------------------------------------------------------------------------
# defaults from the plant (issue 17): a rig that is not the thesis's


@pytest.fixture(scope="module")
def stiff(tmp_path_factory):
    from test_control_interop import stiff_rig_text

    d = tmp_path_factory.mktemp("stiff")
    (d / "rig.yaml").write_text(stiff_rig_text())
    r = runner.invoke(app, ["build", str(d / "rig.yaml"), "-o", str(d / "m.h5")])
    assert r.exit_code == 0, r.output
    from rotorcli.fe.model_io import read_model_artifact

    return d / "m.h5", read_model_artifact(d / "m.h5")[0]


def test_plant_pd_gains_damp_the_rotor_mode(stiff):
    """On a rig whose rotor mode is ~3x the thesis's, the plant-derived PD cancels the
    negative stiffness (kp > kn, computed) and damps the rotor mode more than the open
    loop (by half again at least) and more than Table 7.1's gains on the same rig (measured
    when written: zeta 0.028 against 0.015 with Table 7.1, 0.0145 open loop)."""
    from rotorcli.control import hinf as H
    from rotorcli.control.pd import PDGains, pd_state_space, plant_pd_gains
    from rotorcli.control.verify import rotor_mode
    from rotorcli.synth import rotor_mode_shift

    _, m = stiff
    assert rotor_mode(m).hz > 120  # the thesis rig's is ~43 Hz
    g = plant_pd_gains(m)
    assert g.kp == pytest.approx(1.2 * float(np.max(m.kn)), rel=1e-12) and g.kp > m.kn.max()
    assert "from the plant" in g.rule and f"{g.kp:.4g}" in g.rule
    z = {}
    for name, gains in (("plant", g), ("table", PDGains())):
        K = H.SS(*pd_state_space(gains, m.ki))
        z[name] = rotor_mode_shift(m, K)["closed_zeta"]
    open_z = rotor_mode_shift(m, H.SS(*pd_state_space(PDGains(0.0, 0.0, 1000.0), m.ki)))
    assert z["plant"] > 1.5 * open_z["open_zeta"]
    assert z["plant"] > z["table"]


def test_no_authority_fails_verification(stiff, tmp_path):
    """A PD a thousand times too weak changes neither |S| nor the unbalance response: exit
    1 with a message that says so, nothing at the output path."""
    path, _ = stiff
    out = tmp_path / "weak.h5"
    r = runner.invoke(app, ["synth", "pd", str(path), "-o", str(out), "--kp", "10",
                            "--kd", "0.01", "--derivative-corner-hz", "300",
                            "--speed-step", "150", "--json"])
    assert r.exit_code == 1, r.output
    assert "no authority" in r.output and not out.exists()
    s = _json(r)
    assert s["unbalance_peak_m"]["closed"] > 0.95 * s["unbalance_peak_m"]["open"]


def test_hinf_sigma_and_figures(hinf_run, tmp_path):
    """The stored weighted-channel singular values respect the design's bound
    (|W_z| sigma |W_w| <= gamma_post on every channel) and the largest channel carries at
    least gamma_post / sqrt(6) (||H|| <= sqrt(sum of the six block norms^2)); the sigma
    figure draws them (the other loop figures: tests/test_controller_figures.py)."""
    out, s = hinf_run
    with h5py.File(out) as f:
        g = f["design_sigma"]
        keys = [k[:-6] for k in g if k.endswith("_sigma")]
        assert len(keys) == 6
        gam = float(g.attrs["gamma"])
        worst = 0.0
        for k in keys:
            ratio = g[f"{k}_sigma"][()] / g[f"{k}_bound"][()]  # = weighted sigma / gamma
            assert np.nanmax(ratio) <= 1 + 1e-6
            worst = max(worst, float(np.nanmax(ratio)))
    assert gam == pytest.approx(s["gamma_post"], rel=1e-12)
    assert worst >= 1 / np.sqrt(6) * 0.98  # 2 % for the frequency grid
    from rotorcli.figures_controller import sigma_figure
    from rotorcli.plots import save_png

    with h5py.File(out) as f:
        g = f["design_sigma"]
        ch = {k: (g[f"{k}_sigma"][()], g[f"{k}_bound"][()], k) for k in keys}
        png = save_png(sigma_figure(g["frequency_hz"][()], ch, gam), tmp_path / "s.png")
    assert png.stat().st_size > 10_000


# ------------------------------------------------------------------------------------------
# derived weights: the relaxation retries catch only the errors they expect


#: the model the relaxation tests pass (their designs are stubs): the retries read only its
#: declared unbalance set, for the weights derived from the plant
STUB_MODEL = types.SimpleNamespace(unbalance=())


def _relax_setup(monkeypatch, retry_error: BaseException):
    """synth_hinf with a stubbed first design that fails verification on derived weights
    and retries that raise ``retry_error``; returns (call counter, first controller)."""
    import rotorcli.control.weights as W
    import rotorcli.synth as S

    first = S.Controller("hinf", ["x1"], None, None, "tustin", np.ones(1), np.ones(1), 2,
                         "", "", verified=False, reasons=["stub failure"])
    calls = {"n": 0}

    def once(*args, **kw):  # the first design
        calls["n"] += 1
        return first

    def design(*args, **kw):  # every relaxed retry (its plant, before the synthesis)
        calls["n"] += 1
        raise retry_error

    monkeypatch.setattr(S, "_synth_hinf_once", once)
    monkeypatch.setattr(S, "_prepare_hinf", design)
    monkeypatch.setattr(W, "plant_weights", lambda *a, **k: object())
    w = W.Weights("", W.DERIVED_SOURCE, {}, None, None,
                  {"derived_from_plant": {"rules": {"rotor_target_dc_per_static": 1.2}}})
    return S, w, calls, first


@pytest.mark.parametrize("make", [
    lambda: __import__("rotorcli.errors", fromlist=["x"]).CheckFailed("no gamma"),
    lambda: __import__("rotorcli.errors", fromlist=["x"]).InputError("ill-posed"),
    lambda: np.linalg.LinAlgError("schur did not converge"),
    lambda: __import__("slycot.exceptions", fromlist=["x"]).SlycotArithmeticError("sb10fd", 2),
])
def test_relaxation_skips_expected_retry_errors(monkeypatch, make):
    S, w, calls, first = _relax_setup(monkeypatch, make())
    out = S.synth_hinf(STUB_MODEL, "", w, np.array([0.0, 100.0]))
    assert out is first and not out.verified
    assert calls["n"] == 1 + S.RELAX_MAX  # every retry was tried, each failure skipped
    assert "did not give a design that passes" in out.notes[-1]


@pytest.mark.parametrize("exc", [ZeroDivisionError("bug"), KeyError("bug"),
                                 TypeError("bug")])
def test_relaxation_propagates_unexpected_errors(monkeypatch, exc):
    S, w, calls, _ = _relax_setup(monkeypatch, exc)
    with pytest.raises(type(exc)):
        S.synth_hinf(STUB_MODEL, "", w, np.array([0.0, 100.0]))
    assert calls["n"] == 2  # the first design, then the first retry raised


# ------------------------------------------------------------------------------------------
# the synthesis child process (issue 21): time limit, work beside it, errors


def _fake_bisection():
    from rotorcli.control import hinf as H

    K = H.SS(-np.eye(1), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)))
    return H.Bisection(K, 2.0, 2.0, 1.0, [(2.0, 2.0)], 0.0)


def test_synthesise_time_limit_stops_a_hung_child(monkeypatch):
    """A child that never finishes (a hung SLICOT call, here a sleep) is stopped at the
    time limit with CheckFailed, and work done beside it counts towards the limit."""
    import multiprocessing as mp

    from rotorcli.control import hinf as H
    from rotorcli.errors import CheckFailed

    monkeypatch.setattr(H, "bisect_gamma", lambda *a, **k: time.sleep(60))
    t = time.monotonic()
    with pytest.raises(CheckFailed, match="did not finish within 0.5 s"):
        H.synthesise(None, timeout_s=0.5)
    assert time.monotonic() - t < 10
    t = time.monotonic()
    with pytest.raises(CheckFailed, match="did not finish within 0.3 s"):
        H.synthesise(None, timeout_s=0.3, while_waiting=lambda: time.sleep(0.6))
    assert 0.6 <= time.monotonic() - t < 10  # the limit had passed: no further wait
    # a result reached after the limit, while this process was busy, is past the limit too
    monkeypatch.setattr(H, "bisect_gamma", lambda *a, **k: (time.sleep(0.5),
                                                            _fake_bisection())[1])
    with pytest.raises(CheckFailed, match="did not finish within 0.2 s"):
        H.synthesise(None, timeout_s=0.2, while_waiting=lambda: time.sleep(1.0))
    assert H.synthesise(None, timeout_s=5, while_waiting=lambda: time.sleep(1.0)).gamma == 2
    assert not mp.active_children()  # the hung children were ended


def test_synthesise_result_work_beside_and_errors(monkeypatch):
    """The child's result comes back (pickled), the work beside it ran in this process,
    its error propagates (the child ended), the child's own error is re-raised here."""
    import multiprocessing as mp

    from rotorcli.control import hinf as H
    from rotorcli.errors import CheckFailed

    monkeypatch.setattr(H, "bisect_gamma", lambda *a, **k: _fake_bisection())
    ran = []
    out = H.synthesise(None, timeout_s=30, while_waiting=lambda: ran.append(1))
    assert ran == [1] and out.gamma == 2.0 and out.K.n == 1
    np.testing.assert_array_equal(out.K.A, [[-1.0]])

    def boom():
        raise ValueError("beside")

    monkeypatch.setattr(H, "bisect_gamma", lambda *a, **k: time.sleep(60))
    with pytest.raises(ValueError, match="beside"):
        H.synthesise(None, timeout_s=30, while_waiting=boom)

    def child_fails(*a, **k):
        raise CheckFailed("no admissible controller")

    monkeypatch.setattr(H, "bisect_gamma", child_fails)
    with pytest.raises(CheckFailed, match="no admissible"):
        H.synthesise(None, timeout_s=30)
    time.sleep(0.1)
    assert not mp.active_children()


@pytest.mark.parametrize("second", ["raises", "runs"])
def test_relaxation_retry_started_ahead_changes_nothing(monkeypatch, second):
    """Retry k + 1 is started (its synthesis in a child) while retry k is screened; when
    retry k passes, k + 1's error is never raised and its running synthesis is stopped."""
    import rotorcli.synth as S

    S_, w, calls, first = _relax_setup(monkeypatch, ZeroDivisionError("not reached"))
    passed = S.Controller("hinf", ["x1"], None, None, "tustin", np.ones(1), np.ones(1), 2,
                          "", "", verified=True)
    prepared, cancelled = [], []

    class Job:
        def wait(self, while_waiting=None):
            return "design"

        def cancel(self):
            cancelled.append(len(prepared))

    def prepare(*a, **k):
        prepared.append(1)
        if len(prepared) == 2 and second == "raises":
            raise ZeroDivisionError("retry 2: a bug, but retry 1 passed first")
        return type("Prep", (), {"scaled": None, "aug": None})()

    monkeypatch.setattr(S, "_prepare_hinf", prepare)
    monkeypatch.setattr(S.H, "start_design", lambda *a, **k: Job())
    monkeypatch.setattr(S, "_post_hinf", lambda *a, **k: (passed, "aug"))
    monkeypatch.setattr(S, "_unstable_at", lambda *a, **k: False)
    monkeypatch.setattr(S, "_verify", lambda *a, **k: type("V", (), {"reasons": []})())
    monkeypatch.setattr(S, "_complete_hinf", lambda c, *a, **k: c)
    out = S.synth_hinf(STUB_MODEL, "", w, np.array([0.0, 100.0]))
    assert out is passed and out.info["weights_relaxed"]["factor"] == S.RELAX_FACTOR
    assert len(prepared) == 2  # retry 1 and retry 2 (started ahead), nothing more
    assert cancelled == ([] if second == "raises" else [2])


# ------------------------------------------------------------------------------------------
# issue 21: the faster synth hinf path gives the same numbers


@pytest.fixture(scope="module")
def design_plant(model):
    """(scaled, unscaled) augmented plant of the thesis weights on the bundled model."""
    from rotorcli.control import hinf as H
    from rotorcli.control.verify import reduced_plant
    from rotorcli.control.weights import load_weights
    from rotorcli.reduce import reduce

    w = load_weights(CONFIGS / "thesis_rig_weights.yaml")
    aug = H.augmented_plant(reduced_plant(reduce(model, "second-order", 1000.0), model, 0.0),
                            w, list(model.axes), list(model.external_axes))
    return H.scale_plant(aug)[0], aug


def test_bisection_by_ab13dd_is_the_swept_one(design_plant, monkeypatch):
    """The bisection decided by ab13dd's norm and confirmed by the swept norm tries the
    same gammas and keeps the same controller as the one that sweeps at every step; when
    ab13dd falls short (made to here: half its value), the confirmation notices it and the
    swept bisection is the result."""
    from rotorcli.control import hinf as H

    scaled, aug = design_plant
    swept = H.bisect_gamma(scaled, swept=True)
    fast = H.bisect_gamma(scaled, swept=False)
    assert str(fast.history) == str(swept.history)  # nan-safe: the same gammas and norms
    assert fast.gamma == swept.gamma and len(swept.history) > 5
    np.testing.assert_array_equal(fast.K.A, swept.K.A)
    ref = H.design_at_backoff(swept, scaled, aug, 0.1)
    des = H.bisect_and_back_off(scaled, aug, backoff=0.1)
    assert (des.gamma_opt, des.gamma, des.backed_off) == (ref.gamma_opt, ref.gamma, True)
    np.testing.assert_array_equal(des.K.C, ref.K.C)
    assert ref.gamma_opt <= swept.gamma_requested * (1 + 1e-3)
    true = H._ab13dd
    monkeypatch.setattr(H, "_ab13dd", lambda sys: 0.5 * true(sys))
    short = H.bisect_and_back_off(scaled, aug, backoff=0.0)
    floor = H.parrott_bound(scaled)  # bisect_and_back_off's floor (tested below)
    unconfirmed = H.bisect_gamma(scaled, swept=False, floor=floor)  # takes ab13dd's word
    swept_short = H.bisect_gamma(scaled, swept=True, floor=floor)  # the sweep sets them now
    assert str(unconfirmed.history) != str(swept_short.history)
    assert unconfirmed.gamma < 0.75 * swept_short.gamma  # ab13dd's halved norm kept
    assert str(short.bisection.history) == str(swept_short.history)
    assert short.gamma_opt == H.hinf_norm(H.lft(aug, H.unscale_controller(swept_short.K)))
    assert short.gamma_opt == pytest.approx(ref.gamma_opt, rel=1e-3)  # the sweep's bound


def test_plant_data_aside_same_entries_and_fallback(model):
    """Entries computed in the aside child are the in-process ones bit for bit; a child
    that fails leaves the entries to be computed here, and no child is left running."""
    import multiprocessing as mp

    from rotorcli.control.pd import PDGains, pd_state_space
    from rotorcli.control.verify import PlantData

    Kc = pd_state_space(PDGains(1e4, 12.0, 1650.0), model.ki)
    from rotorcli.control import hinf as H

    Kd = H.discretise(H.SS(*Kc), 1e-4)
    Kd = (Kd.A, Kd.B, Kd.C, Kd.D)
    ref = PlantData(model)
    want = [ref.digital_poles(sp, 1e-4, Kd) for sp in (0.0, 150.0)]
    data = PlantData(model)
    data.aside([lambda d, sp=sp: d.digital_poles(sp, 1e-4, Kd) for sp in (0.0, 150.0)],
               ("digital",))
    assert data._aside is not None
    got = [data.digital_poles(sp, 1e-4, Kd) for sp in (0.0, 150.0)]
    assert data._aside is None and not mp.active_children()
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)

    def fails(d):
        raise np.linalg.LinAlgError("in the child")

    bad = PlantData(model)
    bad.aside([fails], ("digital",))
    np.testing.assert_array_equal(bad.digital_poles(0.0, 1e-4, Kd), want[0])
    bad.aside([lambda d: time.sleep(30)], ("digital",))
    bad.drop_aside()
    assert bad._aside is None and not mp.active_children()


def test_synchronous_frf_does_not_depend_on_the_chunk(model):
    from rotorcli.control.verify import synchronous_frf, unbalance_pattern

    Fu, _ = unbalance_pattern(model, None)
    sp = np.linspace(1.0, 150.0, 37)
    a, b = (synchronous_frf(model, sp, Fu, chunk=c) for c in (5, 128))
    for x, y in ((a.abs_w, b.abs_w), (a.rel_u, b.rel_u), (a.abs_d, b.abs_d)):
        np.testing.assert_array_equal(x, y)


# ------------------------------------------------------------------------------------------
# issue 21 (session 29): the bisection's floor, the synthesis child's extra work, the split
# unbalance refinement, the warm-started rotor-mode continuation


def test_parrott_bound_analytic():
    """A static plant whose free part is the (1, 1) entry of the closed loop: no controller
    takes ||[[x, b], [c, d]]|| below max(||[c, d]||, ||[b, d]||) (Parrott), and the bound
    is that value; a plant whose every entry the controller reaches has bound 0."""
    from rotorcli.control import hinf as H

    def static(D11, D12, D21):
        nz, nw = D11.shape
        D = np.block([[D11, D12], [D21, np.zeros((D21.shape[0], D12.shape[1]))]])
        P = H.SS(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D)
        return H.Augmented(P, nw, nz, D12.shape[1], D21.shape[0], [], [])

    b, c, d = 3.0, 4.0, 0.5
    aug = static(np.array([[5.0, b], [c, d]]), np.array([[1.0], [0.0]]),
                 np.array([[1.0, 0.0]]))
    want = max(np.hypot(c, d), np.hypot(b, d))
    assert H.parrott_bound(aug) == pytest.approx(want, rel=1e-12)
    full = static(np.array([[5.0]]), np.array([[2.0]]), np.array([[1.0]]))
    assert H.parrott_bound(full) == pytest.approx(0.0, abs=1e-12)
    bad = static(np.array([[np.nan, b], [c, d]]), np.array([[1.0], [0.0]]),
                 np.array([[1.0, 0.0]]))
    assert H._floor(bad) is None and H._floor(aug) == H.parrott_bound(aug)  # no floor


def test_bisection_floor_skips_only_refused_gammas(design_plant):
    """The Parrott floor is below every norm a controller achieved in the plain bisection,
    and the bisection with it tries the same gammas less the ones below it, all of which
    the plain one refused: the same controller, norm and bracket, fewer sb10fd calls."""
    from rotorcli.control import hinf as H

    scaled, _ = design_plant
    accept = 1e-3
    plain = H.bisect_gamma(scaled, swept=False)
    floor = H.parrott_bound(scaled)
    fast = H.bisect_gamma(scaled, swept=False, floor=floor)
    achieved = [n for _, n in plain.history if np.isfinite(n)]
    assert floor <= min(achieved) and floor <= plain.gamma
    cut = floor * (1 - H.FLOOR_SLACK) / (1 + accept)
    assert str(fast.history) == str([h for h in plain.history if h[0] >= cut])
    assert fast.skipped == [g for g, _ in plain.history if g < cut] and fast.skipped
    for g in fast.skipped:  # each one the plain bisection refused
        n = dict(plain.history)[g]
        assert not (np.isfinite(n) and n <= g * (1 + accept))
    assert (fast.gamma, fast.gamma_requested, fast.lower) == (plain.gamma,
                                                             plain.gamma_requested,
                                                             plain.lower)
    np.testing.assert_array_equal(fast.K.A, plain.K.A)
    np.testing.assert_array_equal(fast.K.C, plain.K.C)
    assert fast.floor == floor and np.isnan(plain.floor)


def test_synthesise_design_returns_the_childs_design(monkeypatch):
    """The design comes back from the synthesis child (the child's later work, ``then``,
    is tests/test_synth_child.py's)."""
    from rotorcli.control import hinf as H

    monkeypatch.setattr(H, "bisect_and_back_off", lambda *a, **k: "design")
    assert H.synthesise_design(None, None, 0.1, timeout_s=30) == "design"


def test_unbalance_sweep_refinement_split_is_the_same(model):
    """The open loop's refinement computed ahead (PlantData.warm) and the closed loop's
    computed here give the sweep computed in one piece without cached data, bit for bit."""
    from rotorcli.control import hinf as H
    from rotorcli.control.pd import PDGains, pd_state_space
    from rotorcli.control.verify import (
        PlantData,
        unbalance_pattern,
        unbalance_speeds,
        unbalance_sweep,
    )

    Kd = H.discretise(H.SS(*pd_state_space(PDGains(1e4, 12.0, 1650.0), model.ki)), 1e-4)
    Fu, _ = unbalance_pattern(model, None)
    sp = np.array([0.0, 50.0, 100.0, 150.0])
    us = unbalance_speeds(sp)
    data = PlantData(model)
    data.warm(sp, 1e-4)
    assert sum(k[0] == "sync" for k in data._cache) == 2  # base speeds, open-loop peaks
    got = unbalance_sweep(model, Fu, 1.0, Kd.A, Kd.B, Kd.C, Kd.D, 1e-4, us, data=data)
    want = unbalance_sweep(model, Fu, 1.0, Kd.A, Kd.B, Kd.C, Kd.D, 1e-4, us)
    assert len(got[0]) > len(us)  # refined
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)


def test_nearest_eigenpair_warm_start():
    """From an eigenvector of a nearby matrix the inverse iteration reaches the same
    eigenvalue as from the fixed random start (the nearest one), in fewer solves."""
    import scipy.linalg as sla

    import rotorcli.synth as S

    rng = np.random.default_rng(3)
    n = 40
    T = rng.standard_normal((n, n))
    lam = np.concatenate([-0.01 * np.arange(1, n // 2 + 1) + 1j * np.arange(1, n // 2 + 1),
                          -0.01 * np.arange(1, n // 2 + 1) - 1j * np.arange(1, n // 2 + 1)])
    A = T @ np.diag(lam) @ np.linalg.inv(T)
    sigma = 0.1 + 5.2j
    calls = {"n": 0}
    real = sla.lu_solve

    def counted(*a, **k):
        calls["n"] += 1
        return real(*a, **k)

    sla.lu_solve = counted
    try:
        cold, x = S.nearest_eigenpair(A, sigma)
        n_cold = calls["n"]
        calls["n"] = 0
        warm, _ = S.nearest_eigenpair(A + 1e-6 * rng.standard_normal((n, n)), sigma, x)
        n_warm = calls["n"]
    finally:
        sla.lu_solve = real
    assert cold == pytest.approx(-0.05 + 5.0j, abs=1e-9)
    assert warm == pytest.approx(cold, abs=1e-4)
    assert S.nearest_eigenvalue(A, sigma) == cold
    assert n_warm < n_cold
