"""`rotor inspect` on every artifact kind the pipeline writes (issue 10)."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from rotorcli.cli import app

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory, thesis_model_h5, thesis_pd_h5):
    """One artifact of each kind: the model and the PD are conftest's session `rotor build`
    and `rotor synth pd` of the thesis rig."""
    d = tmp_path_factory.mktemp("arts")
    model = thesis_model_h5[0]
    truth = ROOT / "configs" / "thesis_rig_truth.yaml"
    steps = {
        "rotor-reduced": ["reduce", str(model), "-o", str(d / "reduced.h5")],
        "rotor-record": ["measure", str(truth), "--test", "impulse", "--duration", "0.3",
                         "-o", str(d / "rec.h5")],
    }
    out = {"rotor-model": model, "rotor-controller": thesis_pd_h5[0]}
    for fmt, args in steps.items():
        res = runner.invoke(app, args)
        assert res.exit_code == 0, (fmt, res.output)
        out[fmt] = Path(args[args.index("-o") + 1])
    return out


@pytest.mark.parametrize("fmt", ["rotor-model", "rotor-reduced", "rotor-record",
                                 "rotor-controller"])
def test_inspect_every_kind(artifacts, fmt):
    res = runner.invoke(app, ["inspect", str(artifacts[fmt])])
    assert res.exit_code == 0, res.output
    first = res.stdout.splitlines()[0]
    assert f"{fmt} v1" in first
    for key in ("tool_version", "git_commit", "command", "created_utc", "config_sha256"):
        assert f"  {key}: " in res.stdout, key
    if fmt != "rotor-model" and fmt != "rotor-record":
        assert "input: " in res.stdout and "sha256" in res.stdout  # its input's hash


def test_inspect_refuses_non_hdf5(tmp_path):
    bad = tmp_path / "x.h5"
    bad.write_text("hello")
    res = runner.invoke(app, ["inspect", str(bad)])
    assert res.exit_code == 2 and "not an HDF5 file" in res.output
