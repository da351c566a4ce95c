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
    assert "within their tolerance" in res.output
    changed = run(tmp_path, "changed", RIG.replace("E: 2.1e+11", "E: 2.0e+11"))
    res = runner.invoke(app, ["diff", str(changed), str(golden)])
    assert res.exit_code == 1, res.output
    assert "beyond tolerance" in res.output and "rotor_hz[0]" in res.output
    # the reported change of the first frequency is the physics: f ~ sqrt(E) on rigid supports
    line = next(ln for ln in res.output.splitlines() if ln.startswith("model.rotor_hz[0]"))
    rel = float(line.split()[4])
    assert abs(rel - (1 - (2.0 / 2.1) ** 0.5)) < 5e-4  # printed to 3 digits


def test_diff_refuses_missing_metrics(tmp_path: Path):
    res = runner.invoke(app, ["diff", str(tmp_path), str(tmp_path)])
    assert res.exit_code == 2 and "metrics file does not exist" in res.output


def _doc(**metrics):
    from rotorcli.metrics import to_json

    return to_json({"a": metrics})


def test_each_golden_metric_is_checked_with_its_own_kind():
    from rotorcli.metrics import Metric, diff

    golden = _doc(f=Metric(100.0, "linear"), g=Metric(100.0, "fit"), n=Metric(7, "exact"),
                  s=Metric("True", "exact"), dc=Metric(1e-11, "bound", max=1e-6))
    # 0.5 %: beyond round-off for a linear quantity, within a fit's 1 %
    cur = _doc(f=Metric(100.5, "linear"), g=Metric(100.5, "fit"), n=Metric(7, "exact"),
               s=Metric("True", "exact"), dc=Metric(3e-9, "bound", max=1e-6))
    ok = {c.key: c.ok for c in diff(cur, golden)}
    assert ok == {"a.f": False, "a.g": True, "a.n": True, "a.s": True, "a.dc": True}
    cur = _doc(f=Metric(100.0 + 5e-3, "linear"), g=Metric(102.0, "fit"), n=Metric(8, "exact"),
               s=Metric("False", "exact"), dc=Metric(1e-5, "bound", max=1e-6))
    ok = {c.key: c.ok for c in diff(cur, golden)}
    assert ok == {"a.f": True, "a.g": False, "a.n": False, "a.s": False, "a.dc": False}
    # the tolerance is the golden's: a current file claiming a looser kind changes nothing
    cur = _doc(f=Metric(100.5, "simulation"), g=Metric(100.5, "fit"), n=Metric(7, "exact"),
               s=Metric("True", "exact"), dc=Metric(1e-11, "bound", max=1e-6))
    assert not {c.key: c.ok for c in diff(cur, golden)}["a.f"]
    # a metric on one side only fails
    assert [c.key for c in diff(_doc(f=Metric(100.0)), golden) if not c.ok] == [
        "a.dc", "a.g", "a.n", "a.s"]


def test_diff_refuses_an_old_or_malformed_metrics_file(tmp_path: Path):
    import json

    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "metrics.json").write_text(json.dumps({"model": {"states": 4}}))
    res = runner.invoke(app, ["diff", str(tmp_path / "old"), str(tmp_path / "old")])
    assert res.exit_code == 2 and "'format'" in res.output and "rotor-metrics" in res.output
    doc = _doc()
    doc["artifacts"] = {"model": {"states": {"value": 4, "kind": "roughly"}}}
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    res = runner.invoke(app, ["diff", str(tmp_path / "bad.json"), str(tmp_path / "bad.json")])
    assert res.exit_code == 2 and "model.states" in res.output and "kind" in res.output
