"""The augmented model of `rotor diagnose`, used by `rotor synth` and `rotor rundown` (issue 6,
step 3): a rig with an undeclared loop delay and external sensor scale error is diagnosed,
and the controllers designed on the diagnosis artifact see the delay that the bare model
lacks.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from test_diagnose import CONFIGS, EXT, records
from typer.testing import CliRunner

from rotorcli.cli import app
from rotorcli.control.verify import actuator_frf, actuator_ss, ss_frf
from rotorcli.fe.assembly import assemble

DELAY = 3.0e-4  # s
runner = CliRunner()


def run(args: list[str]):
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    return json.loads(r.output.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def diagnosed(tmp_path_factory):
    from rotorcli.build import build_model, write_model
    from rotorcli.config import load_rig
    from rotorcli.records import write_record

    d = tmp_path_factory.mktemp("augment")
    rig, text = load_rig(CONFIGS / "thesis_rig.yaml")
    write_model(build_model(rig, text), str(d / "model.h5"), {})
    paths = []
    truth = {"amplifier": {"delay_s": DELAY}, "sensors": {"external": {"scale": EXT}}}
    for i, rec in enumerate(records(rig, truth)):
        write_record(d / f"rec{i}.h5", rec, {})
        paths.append(str(d / f"rec{i}.h5"))
    js = run(["diagnose", str(d / "model.h5"), *paths, "-o", str(d / "diag.h5"), "--json",
              "--no-figures"])
    return d, js


def test_augmented_model_carries_the_effects(diagnosed):
    """The diagnosis artifact is a model: the delay as its actuator, the external scale in its
    external sensor rows, the whole augmentation as a truth section the virtual rig parses."""
    from rotorcli.config import load_rig
    from rotorcli.fe.model_io import read_model_artifact
    from rotorcli.sim.truth import parse_truth

    d, js = diagnosed
    assert set(js["chosen"]) == {"loop_delay", "external_sensor_scale"}
    m, text, _, _ = read_model_artifact(d / "diag.h5")
    bare, _, _, _ = read_model_artifact(d / "model.h5")
    assert m.loop_delay_s == pytest.approx(DELAY, rel=0.1)
    assert bare.loop_delay_s == 0.0 and bare.amplifier_bandwidth_hz is None
    for r, ax in enumerate(m.external_axes):  # scaled rows, same shape otherwise
        ratio = m.C_external[r].sum() / bare.C_external[r].sum()
        assert ratio == pytest.approx(EXT[ax], rel=0.05), ax
    np.testing.assert_allclose(m.C_internal, bare.C_internal, atol=1e-12)
    import h5py

    with h5py.File(d / "diag.h5") as f:
        tr = yaml.safe_load(f["augmentation/truth_yaml"][()].decode())
    rig, _ = load_rig(CONFIGS / "thesis_rig.yaml")
    t = parse_truth(rig.model_copy(update={"truth": tr["truth"]}))
    assert t.amplifier.delay_s == pytest.approx(DELAY, rel=0.1)
    assert t.sensors.external.scale["x1"] == pytest.approx(EXT["x1"], rel=0.05)


def test_synth_on_the_diagnosis_sees_the_delay(diagnosed):
    """PD designed on the diagnosis: its verification includes the diagnosed delay, so the
    phase margin is lower than on the bare model (0.3 ms is 11 deg at 100 Hz)."""
    d, _ = diagnosed
    bare = run(["synth", "pd", str(d / "model.h5"), "-o", str(d / "pd_bare.h5"), "--json"])
    aug = run(["synth", "pd", str(d / "diag.h5"), "-o", str(d / "pd_aug.h5"), "--json"])
    import h5py

    with h5py.File(d / "pd_bare.h5") as f:
        pm_b = np.abs(f["verification/phase_margin_deg"][()]).min()
    with h5py.File(d / "pd_aug.h5") as f:
        pm_a = np.abs(f["verification/phase_margin_deg"][()]).min()
    assert bare["verified"] in (True, False) and aug["verified"] in (True, False)
    assert pm_a < pm_b - 1.0, (pm_a, pm_b)


def test_rundown_plan_of_the_diagnosis_runs_the_actuator(diagnosed):
    """Without --truth, a run-down of the diagnosis simulates the augmented model: the
    engine's amplifier gets the diagnosed delay, the bearings the diagnosed eccentricity."""
    from rotorcli.fe.model_io import read_model_artifact
    from rotorcli.rundown import plan_model

    d, _ = diagnosed
    m, text, _, _ = read_model_artifact(d / "diag.h5")
    plan = plan_model(m, text, 3000.0, {"bearings": {"eccentricity": {"x1": 1e-5}}})
    assert plan.amplifier.delay_s == pytest.approx(m.loop_delay_s)
    assert plan.bearings.offset_m[m.axes.index("x1")] == 1e-5
    from rotorcli.config import load_rig

    bare = plan_model(assemble(load_rig(CONFIGS / "thesis_rig.yaml")[0]), text, 3000.0)
    assert bare.amplifier.delay_s == 0.0


def test_actuator_state_space_matches_its_frequency_response():
    """Lag x first-order Pade delay: unit-gain delay part, phase within 1 % of e^{-j w tau}
    for w tau < 0.3 (Pade error (w tau)^3 / 12), lag exact."""
    from rotorcli.config import load_rig

    m = assemble(load_rig(CONFIGS / "thesis_rig.yaml")[0])
    m.amplifier_bandwidth_hz, m.loop_delay_s = 1500.0, 2e-4
    A, B, C, D = actuator_ss(m)
    a = len(m.axes)
    assert A.shape[0] == 2 * a
    f = np.linspace(10.0, 0.3 / (2 * np.pi * m.loop_delay_s), 40)
    H = ss_frf(A, B, C, D, 1j * 2 * np.pi * f)
    g = actuator_frf(m, f)
    np.testing.assert_allclose(np.abs(H[:, 0, 0]), np.abs(g), rtol=1e-9)
    np.testing.assert_allclose(np.angle(H[:, 0, 0]), np.angle(g), rtol=0.01)
    assert np.allclose(H[:, 0, 1], 0.0)  # per axis


def test_transplant_keeps_the_identified_changes():
    """A structural effect re-assembles the rig: the identified model's own changes (here a
    stiffer clamp) must survive it; a nominal model passes through unchanged."""
    from rotorcli.config import load_rig
    from rotorcli.diagnose.effects import _anisotropy_builder
    from rotorcli.diagnose.residual import Context

    rig, text = load_rig(CONFIGS / "thesis_rig.yaml")
    nom = assemble(rig)
    ident = assemble(rig)
    j = nom.node_index["S1"]
    ident.K[j, j] += 3.0e7
    ctx = Context(model=ident, records=[], rig_text=text)
    same = _anisotropy_builder(ctx, ident, (1.0, 1.0, 1.0, 1.0))
    np.testing.assert_allclose(same.K, ident.K, rtol=0, atol=1e-6)
    ctx2 = Context(model=nom, records=[], rig_text=text)
    scaled = _anisotropy_builder(ctx2, nom, (2.0, 1.0, 1.0, 1.0))
    scaled_id = _anisotropy_builder(ctx, ident, (2.0, 1.0, 1.0, 1.0))
    np.testing.assert_allclose(scaled_id.K - scaled.K, ident.K - nom.K, atol=1e-6)
