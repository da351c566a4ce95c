"""The rig's declared unbalance set travels with the model (issue 21).

`rotor build` stores the config's unbalance set in the model artifact (``/rig_unbalance``),
as it stores the bearings' constants, and every model read back carries it
(``Model.unbalance``): the stages after the build (synth, rundown, export, robust) take it
from there instead of importing and validating the whole rig schema again (about 0.1 s of
pydantic in the parent of `synth hinf`, while its synthesis child works). An artifact
written before the set was stored still works: the set is then read from its config text.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from conftest import python_stdout, write_model_artifact

from rotorcli.config import parse_rig
from rotorcli.errors import InputError
from rotorcli.fe.assembly import assemble
from rotorcli.fe.model_io import read_model_artifact
from rotorcli.synth import config_unbalance, model_unbalance

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
RIGS = ("thesis_rig", "overhung_rig", "case_study")


def _write(path: Path, text: str) -> Path:
    """A model artifact of the rig ``text`` as `rotor build` writes its model part."""
    return write_model_artifact(path, text, assemble(parse_rig(text)))


@pytest.fixture(scope="module")
def overhung_h5(tmp_path_factory) -> Path:
    """The overhung rig's model artifact, written once (each test edits a copy)."""
    return _write(tmp_path_factory.mktemp("unbalance") / "overhung.h5",
                  (CONFIGS / "overhung_rig.yaml").read_text())


def _copy(src: Path, folder: Path) -> Path:
    dst = folder / src.name
    shutil.copyfile(src, dst)
    return dst


def _without_unbalance(text: str) -> str:
    doc = yaml.safe_load(text)
    doc.pop("unbalance", None)
    return yaml.safe_dump(doc, sort_keys=False)


@pytest.mark.parametrize("rig", RIGS)
def test_the_model_carries_the_configs_set_through_its_artifact(rig, tmp_path):
    text = (CONFIGS / f"{rig}.yaml").read_text()
    r = parse_rig(text)
    model = assemble(r)
    assert model.unbalance  # every bundled rig declares one
    assert model.unbalance == r.unbalance_set() == tuple(config_unbalance(text))
    assert [u[0] for u in model.unbalance] == [u.node for u in r.unbalance]
    assert [u[1] for u in model.unbalance] == [u.mass * u.radius for u in r.unbalance]
    back, _, _, _ = read_model_artifact(_write(tmp_path / "m.h5", text))
    assert back.unbalance == model.unbalance  # the same floats
    # no config text needed, and the same set as the config's
    assert model_unbalance(back, "") == config_unbalance(text)


def test_none_declared_is_stored_as_none_declared(tmp_path):
    text = _without_unbalance((CONFIGS / "overhung_rig.yaml").read_text())
    back, _, _, _ = read_model_artifact(_write(tmp_path / "m.h5", text))
    assert back.unbalance == ()
    assert model_unbalance(back, text) == [] == config_unbalance(text)


def test_an_artifact_from_before_reads_the_config_text(tmp_path, overhung_h5):
    text = (CONFIGS / "overhung_rig.yaml").read_text()
    path = _copy(overhung_h5, tmp_path)
    with h5py.File(path, "a") as f:
        del f["rig_unbalance"]
    back, btext, _, _ = read_model_artifact(path)
    assert back.unbalance is None
    assert model_unbalance(back, btext) == config_unbalance(text)
    assert model_unbalance(back, btext)


@pytest.mark.parametrize(("dataset", "value", "needle"), [
    ("node", np.array(["S1"], dtype=object), "not a rotor node"),
    ("me", np.array([-1e-4]), "allowed: > 0"),
    ("me", np.array([5.0]), "up to 1 kg m"),
    ("me", np.array([np.nan]), "/rig_unbalance/me"),
    ("me", np.array([1e-4, 2e-4]), "/rig_unbalance/me"),
    ("phase_deg", np.array([1e6]), "-3600 .. 3600 deg"),
    ("phase_deg", np.array(["0"], dtype=object), "/rig_unbalance/phase_deg"),
])
def test_a_corrupted_set_is_refused_naming_the_dataset(tmp_path, overhung_h5, dataset, value,
                                                       needle):
    path = _copy(overhung_h5, tmp_path)
    assert len(read_model_artifact(path)[0].unbalance) == 1  # the rows below replace it
    with h5py.File(path, "a") as f:
        del f[f"rig_unbalance/{dataset}"]
        dt = h5py.string_dtype() if value.dtype == object else value.dtype
        f["rig_unbalance"].create_dataset(dataset, data=value, dtype=dt)
    with pytest.raises(InputError) as e:
        read_model_artifact(path)
    assert needle in str(e.value), str(e.value)
    assert str(path) in str(e.value)


def test_a_corrupted_set_exits_2_and_writes_nothing(tmp_path, overhung_h5):
    from typer.testing import CliRunner

    from rotorcli.cli import app

    path = _copy(overhung_h5, tmp_path)
    with h5py.File(path, "a") as f:
        f["rig_unbalance/me"][0] = -1.0
    out = tmp_path / "c.h5"
    r = CliRunner().invoke(app, ["synth", "pd", str(path), "-o", str(out)])
    assert r.exit_code == 2, r.output
    assert "/rig_unbalance/me" in r.output
    assert not out.exists()


def test_reading_the_set_leaves_the_rig_schema_unloaded(tmp_path):
    """The point of storing it: no pydantic (the schema's) import to get it."""
    path = _write(tmp_path / "m.h5", (CONFIGS / "thesis_rig.yaml").read_text())
    out = python_stdout(
        "import sys; from rotorcli.fe.model_io import read_model_artifact; "
        "from rotorcli.synth import model_unbalance; "
        f"m, t, _, _ = read_model_artifact({str(path)!r}); u = model_unbalance(m, t); "
        "print(len(u), sorted(k for k in ('pydantic', 'rotorcli.config') if k in sys.modules))")
    assert out == "1 []", out
