"""`rotor export` (issue 18, item 3): the discrete controller as json / mat / C99 / second-order
sections, each read back and run against the state-space response; --order's reduced
controller re-verified on the full model."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from typer.testing import CliRunner

from rotorcli.cli import app
from rotorcli.control import export as X

runner = CliRunner()
AXES = ["x1", "y1", "x2", "y2"]
CC = shutil.which("cc") or shutil.which("gcc")


def _exported(n: int = 12, seed: int = 0, dt: float = 1e-4) -> X.Exported:
    """A coupled stable discrete controller of PD-like scale (A/m) with slow poles (|z| up to
    0.9995, where float round-off accumulates) in a well-conditioned (normal) realisation,
    as synthesis and balancing produce; float accuracy is a property of the realisation,
    which the exporter keeps as verified."""
    from rotorcli.control import hinf as H

    rng = np.random.default_rng(seed)
    Q = np.linalg.qr(rng.standard_normal((n, n)))[0]
    A = Q @ np.diag(-np.concatenate([[5.0, 30.0], rng.uniform(100, 8000, n - 2)])) @ Q.T
    Kc = H.SS(A, 1e3 * rng.standard_normal((n, 4)), 1e2 * rng.standard_normal((4, n)),
              -1e3 * np.eye(4))
    Kd = H.discretise(Kc, dt)
    assert np.abs(np.linalg.eigvals(Kd.A)).max() < 1
    return X.Exported(Kd.A, Kd.B, Kd.C, Kd.D, dt, list(AXES), np.full(4, 6.0), "test",
                      "tustin", {"controller_file": "none"}, {"verified": True})


def _test_input(k: int = 3000, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    y = 1e-5 * rng.standard_normal((k, 4))
    y[: k // 4] += 2e-5  # a step: exercises the slow states
    return y


@pytest.mark.skipif(CC is None, reason="no C compiler (.ci/run installs gcc)")
def test_c_round_trip_double_and_float(tmp_path):
    e = _exported()
    h, c = X.to_c(e, "k18")
    (tmp_path / "k18.h").write_text(h)
    (tmp_path / "k18.c").write_text(c)
    (tmp_path / "main.c").write_text(r"""
#include <stdio.h>
#include "k18.h"
int main(void) {
    k18_state s; k18_state_f sf;
    double y[K18_NY], u[K18_NU]; float yf[K18_NY], uf[K18_NU];
    int i;
    k18_init(&s); k18_init_f(&sf);
    for (;;) {
        for (i = 0; i < K18_NY; ++i) {
            if (scanf("%lf", &y[i]) != 1) return 0;
            yf[i] = (float)y[i];
        }
        k18_step(&s, y, u); k18_step_f(&sf, yf, uf);
        for (i = 0; i < K18_NU; ++i) printf("%.17g %.9g ", u[i], (double)uf[i]);
        printf("\n");
    }
}
""")
    exe = tmp_path / "run"
    r = subprocess.run([CC, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
                        str(tmp_path / "main.c"), str(tmp_path / "k18.c"), "-o", str(exe)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    y = _test_input()
    out = subprocess.run([str(exe)], input="\n".join(" ".join(f"{v:.17g}" for v in row)
                                                      for row in y),
                         capture_output=True, text=True, check=True).stdout
    M = np.array([[float(v) for v in line.split()] for line in out.strip().splitlines()])
    ref = e.simulate(y)
    scale = np.abs(ref).max()
    assert M.shape == (len(y), 8)
    assert np.abs(M[:, 0::2] - ref).max() <= 1e-9 * scale
    assert np.abs(M[:, 1::2] - ref).max() <= 1e-5 * scale
    assert np.abs(M[:, 1::2] - ref).max() > 0  # the float path really is float
    assert "u [A] = +K y" in h and "sample time 0.0001" in h


def test_mat_and_json_round_trip(tmp_path):
    import control

    e = _exported()
    X.write_mat(tmp_path / "k.mat", e)
    m = scipy.io.loadmat(tmp_path / "k.mat")
    for name in "ABCD":
        np.testing.assert_array_equal(m[name], getattr(e, name))
    assert float(m["Ts"].ravel()[0]) == e.dt
    assert [str(x[0]) for x in m["InputName"].ravel()] == ["y_x1", "y_y1", "y_x2", "y_y2"]
    assert [str(x[0]) for x in m["OutputName"].ravel()] == ["u_x1", "u_y1", "u_x2", "u_y2"]
    assert "+K y" in str(m["sign_convention"][0])
    np.testing.assert_array_equal(m["current_limit"].ravel(), e.current_limit)
    K = control.ss(m["A"], m["B"], m["C"], m["D"], float(m["Ts"].ravel()[0]))
    y = _test_input(400)
    _, u = control.forced_response(K, U=y.T)
    np.testing.assert_allclose(u.T, e.simulate(y), rtol=0, atol=1e-12 * np.abs(u).max())
    d = json.loads(X.to_json(e))
    np.testing.assert_array_equal(np.array(d["A"]), e.A)
    assert d["sample_time_s"] == e.dt and d["inputs"][0] == "y_x1" and d["output_units"] == "A"


def test_sos_round_trip_pd_and_refusal():
    """A per-axis PD (diagonal, one state per axis): 4 channels of one section each, poles
    inside the unit circle, the sections' response equal to the state space. A coupled
    24-state controller (24 states in every channel) is refused, not exported inaccurate."""
    from rotorcli.control import hinf as H
    from rotorcli.control.pd import PDGains, pd_state_space

    ki = np.array([9.6, 9.6, 9.0, 9.0])
    Kd = H.discretise(H.SS(*pd_state_space(PDGains(2e4, 15.0, 2000.0), ki)), 1e-4)
    e = X.Exported(Kd.A, Kd.B, Kd.C, Kd.D, 1e-4, list(AXES), np.full(4, 6.0), "pd", "tustin")
    ch = X.to_sos(e)
    assert len(ch) == 4 and all(c.output == c.input and c.order == 1 for c in ch)
    for c in ch:
        assert np.all(np.abs(X.sos_poles(c)) < 1)
    y = _test_input(2000)
    np.testing.assert_allclose(X.sos_simulate(ch, y, 4), e.simulate(y), rtol=0,
                               atol=1e-10 * np.abs(e.simulate(y)).max())
    # the PD's static gain survives: -kp / ki per axis
    for c in ch:
        b, a = c.sos[0, :3], c.sos[0, 3:]
        assert b.sum() / a.sum() == pytest.approx(-2e4 / ki[c.output], rel=1e-9)
    big = _exported(n=24)
    with pytest.raises(Exception, match="states after minimal realisation|reproduce"):
        X.to_sos(X.Exported(big.A, big.B, big.C, big.D, big.dt, list(AXES),
                            big.current_limit, "test", "tustin"))


# ------------------------------------------------------------------------------------------
# CLI on a rig that is not the thesis's


@pytest.fixture(scope="module")
def pd_artifact(tmp_path_factory):
    from test_control_interop import stiff_rig_text

    d = tmp_path_factory.mktemp("export")
    (d / "rig.yaml").write_text(stiff_rig_text())
    assert runner.invoke(app, ["build", str(d / "rig.yaml"), "-o", str(d / "m.h5")]
                         ).exit_code == 0
    r = runner.invoke(app, ["synth", "pd", str(d / "m.h5"), "-o", str(d / "pd.h5"),
                            "--speed-step", "75", "--json"])
    assert r.exit_code == 0, r.output
    return d


def test_cli_export_formats(pd_artifact):
    d = pd_artifact
    for fmt, name in (("json", "pd.json"), ("mat", "pd.mat"), ("sos", "pd.sos.json"),
                      ("c", "pd_ctrl.c")):
        r = runner.invoke(app, ["export", str(d / "pd.h5"), "--format", fmt, "-o",
                                str(d / name), "--json"])
        assert r.exit_code == 0, r.output
    from rotorcli.synth import load_controller

    c = load_controller(d / "pd.h5")
    j = json.loads((d / "pd.json").read_text())
    np.testing.assert_array_equal(np.array(j["D"]), c.Kd.D)
    assert j["provenance"]["model_sha256"] and j["verification"]["verified"] is True
    assert (d / "pd_ctrl.h").is_file() and '#include "pd_ctrl.h"' in (d / "pd_ctrl.c"
                                                                       ).read_text()
    s = json.loads((d / "pd.sos.json").read_text())
    assert len(s["channels"]) == 4 and all(ch["max_pole_modulus"] < 1 for ch in s["channels"])
    r = runner.invoke(app, ["export", str(d / "pd.h5"), "--format", "xml", "-o",
                            str(d / "x")])
    assert r.exit_code == 2 and "--format" in r.output


def test_cli_order_reverified(pd_artifact):
    """--order 2 truncates a 4-axis PD to 2 states: two axes lose their derivative state
    (static gain only). The re-verification on the full model must catch what that does
    (here the sampled loop goes unstable): exit 1, nothing exported, and the margins and |S|
    peaks printed are those of an independent full-model verification of the reduced
    controller. Impossible orders exit 2."""
    from rotorcli.control.verify import verify_controller
    from rotorcli.fe.model_io import read_model_artifact
    from rotorcli.synth import config_unbalance, load_controller

    d = pd_artifact
    out = d / "pd2.json"
    r = runner.invoke(app, ["export", str(d / "pd.h5"), "--format", "json", "-o", str(out),
                            "--order", "2", "--json"])  # the model from the provenance
    c = load_controller(d / "pd.h5")
    Kr, Kd, info = X.reduce_controller(c.Kc, 2, c.Kd.dt)
    assert Kr.n == 2 and info["order_from"] == 4
    m, text, _, _ = read_model_artifact(d / "m.h5")
    import h5py

    with h5py.File(d / "pd.h5") as f:
        speeds = f["verification/speeds_hz"][()]
    v = verify_controller(m, (Kr.A, Kr.B, Kr.C, Kr.D), (Kd.A, Kd.B, Kd.C, Kd.D), Kd.dt,
                          speeds, unbalance=config_unbalance(text))
    assert r.exit_code == (0 if v.verified else 1), r.output
    for j in range(4):
        assert f"|S| peak {float(v.sens_peak[:, j].max()):.3f}" in r.output
        assert f"GM {float(v.gm_db[:, j].min()):.1f} dB" in r.output
    if not v.verified:
        assert "FAILED verification" in r.output and not out.exists()
    else:
        np.testing.assert_allclose(np.array(json.loads(out.read_text())["A"]), Kd.A,
                                   rtol=1e-12, atol=1e-15)
    r = runner.invoke(app, ["export", str(d / "pd.h5"), "--format", "json", "-o", str(out),
                            "--order", "9"])
    assert r.exit_code == 2 and "only 4 states" in r.output


@pytest.mark.slow
def test_cli_order_hinf_reverified(tmp_path):
    """The 48-state H-inf controller of the thesis rig reduced to 12 states by balanced
    truncation: re-verified on the full model (stable at every speed, its zone and margins
    printed), then exported as C and SOS."""
    cfg = Path(__file__).resolve().parents[1] / "configs" / "thesis_rig.yaml"
    m, k = tmp_path / "m.h5", tmp_path / "hinf.h5"
    assert runner.invoke(app, ["build", str(cfg), "-o", str(m)]).exit_code == 0
    w = Path(__file__).resolve().parents[1] / "configs" / "thesis_rig_weights.yaml"
    args = ["--weights", str(w)] if w.is_file() else []
    r = runner.invoke(app, ["synth", "hinf", str(m), "-o", str(k), "--speed-step", "75"]
                      + args)
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["export", str(k), "--format", "sos", "-o", str(tmp_path / "s"),
                            "--order", "12", "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout.strip().splitlines()[-1])
    red = s["reduced"]
    assert red["reduced_from"] > 40 and red["reduced_to"] == 12 and red["reverified"]
    assert red["stable_all_speeds"] and red["iso14839_zone"] in "AB"
    assert set(red["gain_margin_db"]) == set(AXES)
    assert "GM" in r.output and "re-verified" in r.output
