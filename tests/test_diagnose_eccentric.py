"""Issue 15 (7): a sensor offset is not read as a bearing eccentricity.

On the nominal thesis rig with two open-loop PRBS records at 3 A and 2 A, a constant
reading per channel (the stopped rotor's run-out: the same at both biases, present from the
first sample) is chosen as a sensor offset and nothing else. The converse (an eccentricity
is not read as sensor offset + lag) is in tests/test_diagnose_heldout.py and
tests/test_diagnose.py.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from rotorcli.config import load_rig
from rotorcli.diagnose.stage import run, summary
from rotorcli.fe.assembly import assemble
from rotorcli.measure import MeasureOptions, measure
from rotorcli.sim.truth import parse_truth

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
NOISE = {"internal": {"noise": 0.1e-6}, "external": {"noise": 0.1e-6}}
RUNOUT = [{"end": 1, "amplitude": 1.5e-5, "phase": 40}, {"end": 2, "amplitude": 1.0e-5,
                                                         "phase": -110}]


@pytest.fixture(scope="module")
def nominal():
    rig, text = load_rig(CONFIGS / "thesis_rig.yaml")
    return rig, text, assemble(rig)


def _records(rig, truth: dict):
    r = rig.model_copy(update={"truth": {"sensors": dict(NOISE), **truth}})
    tr = parse_truth(r)
    return [measure(r, tr, MeasureOptions(test="prbs", duration_s=1.5, sample_rate_hz=2000.0,
                                          seed=s, bias_current_a=b, amplitude_a=0.05))
            for s, b in zip((1, 2), (3.0, 2.0), strict=True)]


@pytest.mark.slow
def test_sensor_offset_is_not_eccentricity(nominal):
    rig, text, model = nominal
    d = run(model, _records(rig, {"runout": RUNOUT}), rig_text=text)
    s = summary(d)
    assert s["chosen"] == ["sensor_offset"], s["chosen"]
