"""`rotor metrics` / `rotor diff`: a changed config parameter is caught, an unchanged one not."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from rotorcli.cli import app

runner = CliRunner()

RIG = """
name: tiny
materials: {steel: {E: 2.1e+11, density: 7850}}
members:
  - name: rotor
    rotating: true
    material: steel
    node_prefix: R
    elements: [{length: 0.1, od: 0.05, repeat: 6}]
supports: [{node: R1, k: 1.0e+13}, {node: R7, k: 1.0e+13}]
discs: [{name: d, node: R4, mass: 3.0, diameter: 0.15, thickness: 0.02}]
speed_range: {max: 200}
unbalance: [{node: R4, mass: 0.001, radius: 0.05}]
analysis: {campbell_speeds: 11, response_speeds: 50, sv_points: 20}
"""


def run(tmp: Path, name: str, text: str) -> Path:
    d = tmp / name
    d.mkdir()
    (d / "rig.yaml").write_text(text)
    assert runner.invoke(app, ["build", str(d / "rig.yaml"), "-o", str(d / "model.h5")]
                         ).exit_code == 0
    assert runner.invoke(app, ["metrics", str(d)]).exit_code == 0
    return d


def test_diff_passes_on_identical_run_and_catches_a_changed_parameter(tmp_path: Path):
    golden = run(tmp_path, "golden", RIG)
    same = run(tmp_path, "same", RIG)
    res = runner.invoke(app, ["diff", str(same), str(golden)])
    assert res.exit_code == 0, res.output
    assert "within rtol" in res.output
    changed = run(tmp_path, "changed", RIG.replace("E: 2.1e+11", "E: 2.0e+11"))
    res = runner.invoke(app, ["diff", str(changed), str(golden)])
    assert res.exit_code == 1, res.output
    assert "beyond tolerance" in res.output and "rotor_hz[0]" in res.output
    # the reported change of the first frequency is the physics: f ~ sqrt(E) on rigid supports
    line = next(ln for ln in res.output.splitlines() if ln.startswith("model.rotor_hz[0]"))
    rel = float(line.split()[3])
    assert abs(rel - (1 - (2.0 / 2.1) ** 0.5)) < 5e-4  # printed to 3 digits


def test_diff_refuses_missing_metrics(tmp_path: Path):
    res = runner.invoke(app, ["diff", str(tmp_path), str(tmp_path)])
    assert res.exit_code == 2 and "metrics file does not exist" in res.output
