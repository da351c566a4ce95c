"""`rotor report`: a self-contained HTML with the thesis tables, figures and provenance."""

from __future__ import annotations

import base64
import re
from pathlib import Path

from typer.testing import CliRunner

from rotorcli.cli import app

runner = CliRunner()
CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def test_report_embeds_figures_tables_and_provenance(tmp_path: Path):
    rig = tmp_path / "results" / "case_study"
    assert runner.invoke(app, ["build", str(CONFIGS / "case_study.yaml"), "-o",
                               str(rig / "model.h5")]).exit_code == 0
    assert runner.invoke(app, ["figures", str(rig / "model.h5"), "-d", str(rig)]).exit_code == 0
    out = tmp_path / "report.html"
    res = runner.invoke(app, ["report", str(tmp_path / "results"), "-o", str(out)])
    assert res.exit_code == 0, res.output
    page = out.read_text()
    for needle in ("Table 3.2 rotor", "Table 3.3 shaft", "Figure 3.8", "Figure 3.7",
                   "Provenance", "config sha256"):
        assert needle in page, needle
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    assert len(images) == len(list(rig.glob("*.png"))) >= 4
    for img in images:
        assert base64.b64decode(img)[:8] == b"\x89PNG\r\n\x1a\n"
    assert "http://" not in page and "https://" not in page  # self-contained


def test_report_refuses_an_empty_folder(tmp_path: Path):
    res = runner.invoke(app, ["report", str(tmp_path), "-o", str(tmp_path / "r.html")])
    assert res.exit_code == 2 and "no rig folders" in res.output
    assert not (tmp_path / "r.html").exists()
