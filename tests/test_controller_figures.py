"""Loop figures of a controller artifact (issue 18, item 1): `rotor figures ctrl.h5` writes
|S| with the ISO 14839-3 limits, |T| and |KS|, Bode with margins, Nyquist; the stored loop
curves they plot are consistent with each other and with the verification."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from rotorcli.cli import app

runner = CliRunner()


@pytest.fixture(scope="module")
def pd_ctrl(tmp_path_factory):
    from test_control_interop import stiff_rig_text

    d = tmp_path_factory.mktemp("figs")
    (d / "rig.yaml").write_text(stiff_rig_text())
    assert runner.invoke(app, ["build", str(d / "rig.yaml"), "-o", str(d / "m.h5")]
                         ).exit_code == 0
    r = runner.invoke(app, ["synth", "pd", str(d / "m.h5"), "-o", str(d / "pd.h5"),
                            "--speed-step", "150"])
    assert r.exit_code == 0, r.output
    return d / "pd.h5"


def test_loop_curves_consistent(pd_ctrl):
    with h5py.File(pd_ctrl) as f:
        g = f["verification/loops"]
        sp, fr = g["speeds_hz"][()], g["frequency_hz"][()]
        S, KS, L = g["S"][()], g["KS"][()], g["L"][()]
        v = f["verification"]
        peak = v["sensitivity_peak"][()]
        vs = v["speeds_hz"][()]
        design = float(f.attrs["design_speed_hz"])
    # the design speed and both ends of the speed range
    assert design in sp and vs.min() in sp and vs.max() in sp
    assert S.shape == KS.shape == L.shape == (len(sp), len(fr), 4)
    np.testing.assert_allclose(S, 1 / (1 + L), rtol=1e-12)  # S_ii = 1 / (1 + L_i)
    # the plotted |S| peak is the verification's at the same speeds (same loop, own grid:
    # the figure's grid is at least as fine near the modes, so never lower by > 1 %)
    for i, s in enumerate(sp):
        k = int(np.argmin(np.abs(vs - s)))
        assert np.abs(S[i]).max(axis=0) == pytest.approx(peak[k], rel=1e-2)
    # a PD is diagonal, so (K S)_ii = K_ii S_ii with K the implemented controller's response
    # (tustin, zero-order hold, one sample delay); at low frequency K_ii -> -kp / Ki
    from rotorcli.control.verify import digital_frf

    with h5py.File(pd_ctrl) as f:
        Kd = {m: f[f"controller/discrete/{m}"][()] for m in "ABCD"}
        dt = float(f.attrs["dt"])
        kp = float(f["gains"].attrs["kp_n_per_m"])
        ki = f["controller/ki"][()]
    K = np.einsum("fii->fi", digital_frf(Kd["A"], Kd["B"], Kd["C"], Kd["D"], dt, fr))
    np.testing.assert_allclose(KS, K[None] * S, rtol=1e-10)
    k0 = np.diag(Kd["C"] @ np.linalg.solve(np.eye(4) - Kd["A"], Kd["B"]) + Kd["D"])
    np.testing.assert_allclose(k0, -kp / ki, rtol=1e-9)


def test_figures_cli_writes_loop_figures(pd_ctrl, tmp_path):
    r = runner.invoke(app, ["figures", str(pd_ctrl), "-d", str(tmp_path), "--json"])
    assert r.exit_code == 0, r.output
    written = json.loads(r.stdout.strip().splitlines()[-1])["figures"]
    names = {p.rsplit("/", 1)[-1] for p in written}
    for suffix in ("response", "unbalance", "sensitivity", "t_ks", "bode", "nyquist"):
        assert f"pd.{suffix}.png" in names
        assert (tmp_path / f"pd.{suffix}.png").stat().st_size > 10_000
    assert "pd.sigma.png" not in names  # singular values of weighted channels: H-inf only


def test_compare_controllers(pd_ctrl, tmp_path):
    """`rotor compare` on controllers overlays them; records and controllers mixed: exit 2."""
    out = tmp_path / "cmp.png"
    r = runner.invoke(app, ["compare", str(pd_ctrl), str(pd_ctrl), "--labels", "a,b", "-o",
                            str(out)])
    assert r.exit_code == 0, r.output
    assert out.stat().st_size > 10_000
    bad = tmp_path / "m.txt"
    bad.write_text("x")
    r = runner.invoke(app, ["compare", str(pd_ctrl), str(bad), "-o", str(tmp_path / "c.png")])
    assert r.exit_code == 2
