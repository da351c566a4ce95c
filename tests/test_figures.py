"""`rotor figures` on a controller artifact (Figures 7.7, 7.20, 7.27)."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from rotorcli.cli import app

runner = CliRunner()
CFG = Path(__file__).resolve().parents[1] / "configs" / "thesis_rig.yaml"


def test_controller_figures(tmp_path):
    assert runner.invoke(app, ["build", str(CFG), "-o", str(tmp_path / "m.h5")]).exit_code == 0
    assert runner.invoke(app, ["synth", "pd", str(tmp_path / "m.h5"), "-o",
                               str(tmp_path / "pd.h5")]).exit_code == 0
    res = runner.invoke(app, ["figures", str(tmp_path / "pd.h5"), "-d", str(tmp_path)])
    assert res.exit_code == 0, res.output
    for name in ("pd.response.png", "pd.unbalance.png"):
        png = tmp_path / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    bad = tmp_path / "bad.h5"
    bad.write_text("no")
    res = runner.invoke(app, ["figures", str(bad)])
    assert res.exit_code == 2 and "not an HDF5" in res.output
