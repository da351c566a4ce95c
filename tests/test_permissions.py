"""Files the tool writes get the mode a new file gets, 0o666 & ~umask (issue 14, item 5):
0644 under umask 022 and 0640 under 027, not the 0600 of a bare mkstemp temporary file."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest
from test_reduce import toy_text
from typer.testing import CliRunner

from rotorcli.artifacts import atomic_path
from rotorcli.cli import app

runner = CliRunner()


@pytest.fixture
def umask(request):
    old = os.umask(request.param)
    try:
        yield request.param
    finally:
        os.umask(old)


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def _ok(args: list) -> None:
    r = runner.invoke(app, [str(a) for a in args])
    assert r.exit_code == 0, r.output


MODES = [(0o022, 0o644), (0o027, 0o640)]
IDS = ["umask022-0644", "umask027-0640"]


@pytest.mark.parametrize(("umask", "mode"), MODES, indirect=["umask"], ids=IDS)
def test_stage_outputs_follow_the_umask(umask, mode, tmp_path):
    """build (HDF5), reduce (HDF5 + PNGs), figures (PNGs), metrics (JSON), report (HTML)."""
    cfg = tmp_path / "toy.yaml"
    cfg.write_text(toy_text())
    rig = tmp_path / "results" / "toy"
    _ok(["build", cfg, "-o", rig / "model.h5"])
    _ok(["reduce", rig / "model.h5", "-o", rig / "reduced.h5", "--cutoff-hz", "2000"])
    _ok(["figures", rig / "model.h5", "-d", rig])
    _ok(["metrics", rig])
    report = tmp_path / "results" / "report.html"
    _ok(["report", tmp_path / "results", "-o", report])
    written = sorted(rig.iterdir()) + [report]
    assert {p.suffix for p in written} == {".h5", ".png", ".json", ".html"}
    assert {p.name for p in written} >= {"model.h5", "reduced.h5", "reduced.sv.png",
                                          "reduced.step.png", "metrics.json", "report.html"}
    assert {p.name: oct(_mode(p)) for p in written} == {p.name: oct(mode) for p in written}
    assert not [p.name for p in written if p.name.startswith(".")]  # no temporaries left


@pytest.mark.parametrize(("umask", "mode"), MODES, indirect=["umask"], ids=IDS)
def test_atomic_path_mode_and_failure(umask, mode, tmp_path):
    """The mode is set before the rename, also over an existing file of another mode; a
    block that raises leaves the target as it was and no temporary file."""
    target = tmp_path / "a.json"
    target.write_text("good")
    os.chmod(target, 0o600)
    with pytest.raises(ValueError), atomic_path(target) as tmp:
        assert _mode(tmp) == 0o600 and tmp.parent == tmp_path  # mkstemp's, beside the target
        tmp.write_text("half")
        raise ValueError("writer failed")
    assert target.read_text() == "good" and _mode(target) == 0o600
    with atomic_path(target) as tmp:
        tmp.write_text("new")
    assert target.read_text() == "new" and _mode(target) == mode
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]
