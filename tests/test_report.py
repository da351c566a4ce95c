"""`rotor report`: a self-contained HTML with the thesis tables, figures and provenance."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rotorcli.cli import app

runner = CliRunner()
CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.fixture(scope="module")
def case_study_report(tmp_path_factory) -> tuple[Path, Path]:
    """configs/case_study.yaml built, its figures drawn and reported through the CLI, once
    for the tests that read the page: (rig folder, report.html). Neither test writes into
    the folder."""
    tmp = tmp_path_factory.mktemp("report")
    rig = tmp / "results" / "case_study"
    assert runner.invoke(app, ["build", str(CONFIGS / "case_study.yaml"), "-o",
                               str(rig / "model.h5")]).exit_code == 0
    assert runner.invoke(app, ["figures", str(rig / "model.h5"), "-d", str(rig)]).exit_code == 0
    out = tmp / "report.html"
    res = runner.invoke(app, ["report", str(tmp / "results"), "-o", str(out)])
    assert res.exit_code == 0, res.output
    return rig, out


@pytest.mark.slow
def test_report_embeds_figures_tables_and_provenance(case_study_report):
    rig, out = case_study_report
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


def test_report_renders_in_headless_chromium(case_study_report, tmp_path: Path):
    """Issue 10: the report shows its figures in a browser. Skipped where no Chromium is
    installed (Debian's `chromium` package)."""
    import shutil
    import subprocess

    import pytest

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("no chromium on this machine")
    _, page = case_study_report
    shot = tmp_path / "shot.png"
    subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                    "--no-first-run", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync",
                    f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1200,3000",
                    f"--screenshot={shot}", page.as_uri()], check=True, timeout=120,
                   capture_output=True)
    import matplotlib.image as mpimg
    import numpy as np

    img = mpimg.imread(shot)
    assert img.shape[0] == 3000 and img.shape[1] == 1200
    # figures drawn: many non-white pixels with colour (plot lines), not a blank page
    rgb = img[..., :3]
    coloured = np.abs(rgb[..., 0] - rgb[..., 2]) > 0.2
    assert coloured.mean() > 0.002


@pytest.mark.slow
def test_report_contents_sections_captions_and_names(tmp_path: Path):
    """Issue 19/17: a contents list, sections in pipeline order (model before records),
    captions that say what a figure shows and which thesis figure it reproduces, the API
    684 table, record figures under their file names, inputs with a format (not None),
    and one copy of a figure written twice under two names; on a rig that is not the
    thesis's (a damped beam) with a run-down record imported from a logger's CSV."""
    import shutil

    import yaml

    from tests.test_api684 import DAMPED
    from tests.test_import import mapping, raw_channels, truth, write_csv

    rig = tmp_path / "results" / "beam"
    (rig / "records").mkdir(parents=True)
    cfg = tmp_path / "beam.yaml"
    cfg.write_text(DAMPED)
    assert runner.invoke(app, ["build", str(cfg), "-o", str(rig / "model.h5")]).exit_code == 0
    assert runner.invoke(app, ["figures", str(rig / "model.h5"), "-d", str(rig)]).exit_code == 0
    shutil.copy(rig / "campbell.png", rig / "model.campbell.png")  # issue 17: shown once
    rec = rig / "records" / "coast_down_3A.h5"
    log = tmp_path / "logger.csv"
    write_csv(log, raw_channels(truth()))
    (tmp_path / "map.yaml").write_text(yaml.safe_dump(mapping()))
    res = runner.invoke(app, ["import", str(log), "--map", str(tmp_path / "map.yaml"), "-o",
                              str(rec)])
    assert res.exit_code == 0, res.output
    assert runner.invoke(app, ["figures", str(rec), "-d", str(rig)]).exit_code == 0
    out = tmp_path / "report.html"
    res = runner.invoke(app, ["report", str(tmp_path / "results"), "-o", str(out)])
    assert res.exit_code == 0, res.output
    page = out.read_text()
    nav = page[page.index("<nav>"):page.index("</nav>")]
    for anchor in ("#beam-api684", "#beam-model", "#beam-records", "#beam-provenance"):
        assert anchor in nav and f'id="{anchor[1:]}"' in page, anchor
    assert page.index('id="beam-model"') < page.index('id="beam-records"')
    assert "thesis Figure 3.8" in page and "Campbell diagram: damped natural" in page
    assert "Run-down cascade (waterfall)" in page and "records/coast_down_3A.h5" in page
    assert "(None)" not in page and "(CSV)" in page and "(YAML)" in page  # import's inputs
    assert "AF half-power" in page
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    assert len(images) == len(list(rig.glob("*.png"))) - 1  # the duplicate left out
