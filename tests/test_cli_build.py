"""`rotor build` from the command line: bad configs exit 2 with a clear message and write
nothing; good ones write a model artifact with provenance and the documented JSON keys."""

from __future__ import annotations

import json
import re
from pathlib import Path

import h5py
import pytest
from typer.testing import CliRunner

from rotorcli.cli import app

CONFIGS = Path(__file__).resolve().parents[1] / "configs"

runner = CliRunner()

GOOD = """
name: tiny
materials: {steel: {E: 2.1e+11, density: 7850}}
members:
  - name: rotor
    rotating: true
    material: steel
    node_prefix: R
    elements: [{length: 0.1, od: 0.05, id: 0.03, repeat: 4}]
  - name: shaft
    material: steel
    node_prefix: S
    elements: [{length: 0.1, od: 0.02, repeat: 4}]
discs:
  - {name: d1, node: R3, mass: 2.0, diameter: 0.1, thickness: 0.02}
supports:
  - {node: R1, k: 1.0e+8}
  - {node: R5, k: "1e5 N/mm"}
  - {node: S1, k: 1.0e+9, kr: 1.0e+5}
magnetic_bearings:
  - {name: mb, rotor_node: R4, shaft_node: S4, axes: [x1, y1], turns: 100,
     pole_area: 1.0e-4, gap: 0.7 mm, bias_current: 3, current_limit: 6, clearance: 0.4 mm}
sensors:
  internal: [{name: s1, rotor_node: R4, shaft_node: S4, axes: [x1, y1]}]
  external: [{name: e1, rotor_node: R4, axes: [x1, y1]}]
speed_range: {min: 0, max: 100}
unbalance: [{node: R3, mass: 0.001, radius: 0.02}]
analysis: {campbell_speeds: 5, response_speeds: 20, sv_points: 20}
"""

BAD = [
    ("missing key", ("speed_range: {min: 0, max: 100}\n", ""), r"speed_range: required"),
    ("unknown key", ("name: tiny\n", "name: tiny\ncolour: red\n"), r"colour.*unknown key"),
    ("zero length", ("length: 0.1, od: 0.05", "length: 0, od: 0.05"),
     r"members\[0\]\.elements\[0\]\.length: value 0.*> 0"),
    ("negative mass", ("mass: 2.0", "mass: -2.0"), r"discs\[0\]\.mass: value -2\.0"),
    ("zero modulus", ("E: 2.1e+11", "E: 0"), r"materials\.steel\.E: value 0"),
    ("inner >= outer", ("od: 0.05, id: 0.03", "od: 0.05, id: 0.06"),
     r"members\[0\]\.elements\[0\].*inner diameter.*less than outer"),
    ("unknown node", ("node: R3, mass: 2.0", "node: R33, mass: 2.0"),
     r"discs\[0\]\.node: unknown node 'R33'"),
    ("bearing on one member", ("shaft_node: S4, axes: [x1, y1], turns",
                               "shaft_node: R2, axes: [x1, y1], turns"),
     r"magnetic_bearings\[0\].*both on member 'rotor'"),
    ("duplicate names", ("  - name: shaft\n", "  - name: rotor\n"),
     r"members\[1\]\.name: duplicate name 'rotor'"),
    ("speed range", ("{min: 0, max: 100}", "{min: 200, max: 100}"),
     r"speed_range.*min = 200 Hz is above max = 100 Hz"),
    ("bad unit", ('"1e5 N/mm"', '"1e5 N/furlong"'), r"supports\[1\]\.k.*not a stiffness unit"),
    ("positive ky", ("turns: 100,\n     pole_area: 1.0e-4,", "ky: 1.0e+4, ki: 5,"),
     r"magnetic_bearings\[0\].*ky = 10000 N/m.*negative"),
]


@pytest.mark.parametrize("name,edit,pattern", BAD, ids=[b[0] for b in BAD])
def test_bad_config_exits_2_names_field_writes_nothing(tmp_path: Path, name, edit, pattern):
    old, new = edit
    assert old in GOOD, name
    cfg = tmp_path / "rig.yaml"
    cfg.write_text(GOOD.replace(old, new, 1))
    out = tmp_path / "model.h5"
    res = runner.invoke(app, ["build", str(cfg), "-o", str(out)])
    assert res.exit_code == 2, res.output
    msg = res.stderr if hasattr(res, "stderr") else res.output
    assert str(cfg) in msg
    assert re.search(pattern, msg), msg
    assert "Traceback" not in msg
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [cfg]  # no temporary file left either


def test_good_config_writes_artifact_with_provenance_and_json(tmp_path: Path):
    cfg = tmp_path / "rig.yaml"
    cfg.write_text(GOOD)
    out = tmp_path / "model.h5"
    res = runner.invoke(app, ["build", str(cfg), "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout.strip().splitlines()[-1])
    assert data["states"] == 2 * 4 * 10
    assert set(data["members"]) == {"rotor", "shaft"}
    assert data["members"]["rotor"]["natural_frequencies_hz"][0] > 0
    assert data["coupled_natural_frequencies_hz"]
    with h5py.File(out) as f:
        assert f.attrs["format"] == "rotor-model" and f.attrs["format_version"] == 1
        for key in ("tool_version", "git_commit", "command", "created_utc", "config_sha256",
                    "inputs"):
            assert key in f.attrs, key
        import hashlib

        assert f.attrs["config_sha256"] == hashlib.sha256(GOOD.encode()).hexdigest()
        assert f["matrices/M"].attrs["units"] == "kg"
        assert f["config"][()].decode() == GOOD
        # the unit string "1e5 N/mm" became 1e8 N/m in K at R5.x
        assert f["bearings/ki"][0] > 0 and f["bearings/kn"][0] > 0


def test_failed_build_keeps_the_good_artifact(tmp_path: Path):
    cfg = tmp_path / "rig.yaml"
    cfg.write_text(GOOD)
    out = tmp_path / "model.h5"
    assert runner.invoke(app, ["build", str(cfg), "-o", str(out)]).exit_code == 0
    before = out.read_bytes()
    cfg.write_text(GOOD.replace("mass: 2.0", "mass: -1"))
    assert runner.invoke(app, ["build", str(cfg), "-o", str(out)]).exit_code == 2
    assert out.read_bytes() == before


def test_modes_campbell_inspect_on_built_model(tmp_path: Path):
    out = tmp_path / "model.h5"
    assert runner.invoke(app, ["build", str(CONFIGS / "case_study.yaml"), "-o", str(out)]
                         ).exit_code == 0
    res = runner.invoke(app, ["modes", str(out), "--speed", "75", "--json"])
    assert res.exit_code == 0, res.output
    modes = json.loads(res.stdout.strip().splitlines()[-1])
    assert "forward" in modes["whirl"] and "backward" in modes["whirl"]
    res = runner.invoke(app, ["campbell", str(out), "-o", str(tmp_path / "c.png"), "--json"])
    assert res.exit_code == 0, res.output
    crit = json.loads(res.stdout.strip().splitlines()[-1])["critical_speeds_hz"]
    forward = [c["speed_hz"] for c in crit if c["whirl"] == "forward"]
    assert forward and 62.0 < forward[0] < 64.0  # Figure 3.8's forward critical near 63 Hz
    assert (tmp_path / "c.png").stat().st_size > 10_000
    res = runner.invoke(app, ["inspect", str(out)])
    assert res.exit_code == 0 and "rotor-model" in res.stdout and "config_sha256" in res.stdout


def test_model_commands_refuse_wrong_or_corrupt_files(tmp_path: Path):
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5 at all")
    res = runner.invoke(app, ["modes", str(junk)])
    assert res.exit_code == 2 and "not an HDF5 file" in res.output
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["format"] = "rotor-record"
        f.attrs["format_version"] = 1
    res = runner.invoke(app, ["campbell", str(other)])
    assert res.exit_code == 2 and "'rotor-record'" in res.output and "rotor-model" in res.output
    out = tmp_path / "model.h5"
    cfg = tmp_path / "rig.yaml"
    cfg.write_text(GOOD)
    runner.invoke(app, ["build", str(cfg), "-o", str(out)])
    with h5py.File(out, "a") as f:
        del f["matrices/K"]
    res = runner.invoke(app, ["modes", str(out)])
    assert res.exit_code == 2 and "/matrices/K is missing" in res.output
