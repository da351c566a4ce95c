"""H-infinity weights derived from the plant (rotorcli.control.weights.plant_weights) on rigs
that are not the thesis's: a clear exit-2 message where the plant gives nothing to derive
them from (no traceback), a verification failure stated once with the speeds where it holds,
and a design unbalance force held within the bearing's force capacity."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import rigs
import yaml
from typer.testing import CliRunner

from rotorcli.cli import app

runner = CliRunner()

#: the one-bearing rig of tests/rigs.py, under its own name
TINY = {**rigs.TINY, "name": "tiny_hinf"}


def _build(tmp: Path, name: str, end_k: float | None = None) -> Path:
    d = yaml.safe_load(yaml.safe_dump(TINY))
    if end_k is not None:
        for s in d["supports"]:
            if s["name"].startswith("end"):
                s["k"] = end_k
    (tmp / f"{name}.yaml").write_text(yaml.safe_dump(d, sort_keys=False))
    out = tmp / f"{name}.h5"
    r = runner.invoke(app, ["build", str(tmp / f"{name}.yaml"), "-o", str(out)])
    assert r.exit_code == 0, r.output
    return out


def test_no_rotor_mode_is_a_clear_input_error(tmp_path):
    """End mounts softer than the bias's negative stiffness: no open-loop rotor mode (0 Hz)
    to place the corners at. Was a ZeroDivisionError traceback; now exit 2 saying why,
    nothing written."""
    model = _build(tmp_path, "soft", end_k=1e3)
    out = tmp_path / "hinf.h5"
    r = runner.invoke(app, ["synth", "hinf", str(model), "-o", str(out)])
    assert r.exit_code == 2, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert "Traceback" not in r.output and "ZeroDivision" not in r.output
    assert "rotor mode" in r.output and "--weights" in r.output
    assert not out.exists()


def test_failure_stated_once_with_its_speeds(tmp_path):
    """A destabilising controller (kd < 0) fails at every speed: one sentence per failure
    kind naming the speeds, not the same sentence repeated per speed."""
    model = _build(tmp_path, "tiny")
    out = tmp_path / "pd.h5"
    r = runner.invoke(app, ["synth", "pd", str(model), "-o", str(out), "--kd", "-20",
                            "--speed-step", "25", "--json"])
    assert r.exit_code == 1, r.output
    reasons = json.loads(r.stdout.strip().splitlines()[-1])["reasons"]
    cont = [x for x in reasons if x.startswith("continuous closed loop unstable")]
    assert len(cont) == 1, reasons
    assert "every verification speed (0-100 Hz, 5 speeds)" in cont[0]
    assert sum(x.startswith("sampled loop") for x in reasons) <= 1


def test_design_unbalance_within_bearing_capacity(tmp_path):
    """The design unbalance force m e w_u^2 (W_UNBAL saturated) is at most the rule's
    fraction of ki i_max, on a rig whose stiff end mounts would otherwise ask for more
    force than the bearing has; and derived weights on the small rig verify."""
    from rotorcli.control.weights import PLANT_RULES, plant_weights
    from rotorcli.fe.model_io import read_model_artifact

    model = _build(tmp_path, "stiff", end_k=1.5e8)
    m = read_model_artifact(model)[0]
    w = plant_weights(m)
    d = yaml.safe_load(w.text)["derived_from_plant"]
    wu = PLANT_RULES["unbalance_corner_per_rotor_mode"] * 2 * np.pi * d["rotor_mode_hz"]
    cap = PLANT_RULES["unbalance_force_per_bearing_capacity"] * float(
        np.min(m.ki) * np.min(m.current_limit))
    force = d["design_unbalance_kg_m"] * wu**2
    assert force == pytest.approx(min(cap, force), rel=1e-9)
    assert force <= cap * (1 + 1e-9)
    out = tmp_path / "hinf.h5"
    r = runner.invoke(app, ["synth", "hinf", str(model), "-o", str(out), "--speed-step",
                            "50", "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["verified"] and s["stable_all_speeds"] and s["iso14839_zone"] in "AB"
