"""Issue 17 item 7: the README's quick tour runs as written.

The ``sh`` block after "Quick tour:" is executed line by line in an empty temporary folder
that holds only links to the repository's ``configs/`` and ``.venv/`` (the tour's relative
paths), so a step that needs an artifact no earlier step made, or writes outside
``results/``, fails here. A line ``.venv/bin/rotor ARGS`` runs in this process (the same
arguments, split as the shell splits them, through the `rotor` app: no second interpreter
start per line); any other line runs in bash.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rotorcli.cli import app

ROOT = Path(__file__).resolve().parents[1]


def quick_tour(readme: str) -> list[str]:
    """The command lines of the README's quick-tour block."""
    m = re.search(r"Quick tour:\s*\n\s*```sh\n(.*?)```", readme, flags=re.S)
    assert m, "README.md has no 'Quick tour:' sh block"
    return [ln for ln in m.group(1).splitlines() if ln.strip() and not ln.startswith("#")]


def test_quick_tour_is_found_and_uses_the_venv():
    lines = quick_tour((ROOT / "README.md").read_text())
    assert len(lines) >= 5
    assert all(ln.startswith(".venv/bin/rotor ") for ln in lines), lines


@pytest.mark.slow
def test_quick_tour_runs_in_an_empty_folder(tmp_path, monkeypatch):
    venv = Path(sys.executable).parent.parent  # the venv the tests run in
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    (tmp_path / ".venv").symlink_to(venv)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("ROTOR_PROGRESS", "off")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    before = {p.name for p in tmp_path.iterdir()}
    runner = CliRunner()
    for line in quick_tour((ROOT / "README.md").read_text()):
        words = shlex.split(line)
        if words[0] == ".venv/bin/rotor":
            r = runner.invoke(app, words[1:], catch_exceptions=False)
            assert r.exit_code == 0, f"{line}\n{r.output[-3000:]}"
        else:
            p = subprocess.run(["bash", "-c", line], cwd=tmp_path, env=dict(os.environ),
                               capture_output=True, text=True, timeout=300)
            assert p.returncode == 0, f"{line}\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}"
    # everything the tour wrote is under results/, and the report it ends with exists
    assert {p.name for p in tmp_path.iterdir()} - before == {"results"}
    assert (tmp_path / "results" / "report.html").stat().st_size > 10_000
