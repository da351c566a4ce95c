"""`rotor figures` on a controller artifact (Figures 7.7, 7.20, 7.27)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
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


def test_compare_open_and_closed_loop_impulse(tmp_path):
    """`rotor compare` (Figures 7.18 / 7.25): with the PD in the loop the closed-loop impulse
    record is analysed from the end of the burst (not from the controller's own current)."""
    from rotorcli.records import read_record
    from rotorcli.sim.analysis import impulse_spectrum

    truth = CFG.parent / "thesis_rig_truth.yaml"
    assert runner.invoke(app, ["build", str(CFG), "-o", str(tmp_path / "m.h5")]).exit_code == 0
    assert runner.invoke(app, ["synth", "pd", str(tmp_path / "m.h5"), "-o",
                               str(tmp_path / "pd.h5")]).exit_code == 0
    for name, extra in (("open", []), ("pd", ["--controller", str(tmp_path / "pd.h5")])):
        res = runner.invoke(app, ["measure", str(truth), "--test", "impulse", "--duration", "1",
                                  "--seed", "2", *extra, "-o",
                                  str(tmp_path / f"impulse_{name}.h5")])
        assert res.exit_code == 0, res.output
    out = tmp_path / "cmp.png"
    res = runner.invoke(app, ["compare", str(tmp_path / "impulse_open.h5"),
                              str(tmp_path / "impulse_pd.h5"),
                              "--labels", "none,pd", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert out.stat().st_size > 20_000
    # both spectra show the rotor mode (~43-45 Hz) clearly above the noise floor
    for name in ("open", "pd"):
        sp = impulse_spectrum(read_record(tmp_path / f"impulse_{name}.h5"), "external")
        f, a = sp.peak(35, 55)
        floor = float(np.median(sp.magnitude[(sp.freq_hz > 150) & (sp.freq_hz < 200), 0]))
        assert 40 < f < 50 and a > 20 * floor, (name, f, a, floor)
    res = runner.invoke(app, ["compare", str(tmp_path / "impulse_open.h5"), "-o", str(out),
                              "--labels", "a,b"])
    assert res.exit_code == 2 and "labels" in res.output
