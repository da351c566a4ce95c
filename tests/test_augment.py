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
from conftest import thesis_model_copy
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
def diagnosed(tmp_path_factory, thesis_model_h5):
    from rotorcli.config import load_rig
    from rotorcli.records import write_record

    d = tmp_path_factory.mktemp("augment")
    rig, _ = load_rig(CONFIGS / "thesis_rig.yaml")
    thesis_model_copy(thesis_model_h5, d)  # conftest's session build of the same file
    paths = []
    truth = {"amplifier": {"delay_s": DELAY}, "sensors": {"external": {"scale": EXT}}}
    for i, rec in enumerate(records(rig, truth)):
        write_record(d / f"rec{i}.h5", rec, {})
        paths.append(str(d / f"rec{i}.h5"))
    js = run(["diagnose", str(d / "model.h5"), *paths, "-o", str(d / "diag.h5"), "--json",
              "--no-figures"])
    return d, js


@pytest.mark.slow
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


@pytest.mark.slow
def test_synth_on_the_diagnosis_sees_the_delay(diagnosed, thesis_pd_h5):
    """PD designed on the diagnosis: its verification includes the diagnosed delay, so the
    phase margin is lower than on the bare model (0.3 ms is 11 deg at 100 Hz). The bare
    model's PD is conftest's session `synth pd --json` of the same build (d / model.h5 is
    a copy of it)."""
    d, _ = diagnosed
    pd_bare, bare = thesis_pd_h5
    aug = run(["synth", "pd", str(d / "diag.h5"), "-o", str(d / "pd_aug.h5"), "--json"])
    import h5py

    with h5py.File(pd_bare) as f:
        pm_b = np.abs(f["verification/phase_margin_deg"][()]).min()
    with h5py.File(d / "pd_aug.h5") as f:
        pm_a = np.abs(f["verification/phase_margin_deg"][()]).min()
    assert bare["verified"] in (True, False) and aug["verified"] in (True, False)
    assert pm_a < pm_b - 1.0, (pm_a, pm_b)


@pytest.mark.slow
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


@pytest.mark.slow
def test_reidentification_with_the_effects_in_place(tmp_path, thesis_model_h5):
    """Identify (15 factors, truth up to 15 % off) on a rig that also has an undeclared
    loop delay (0.25 ms) and external sensor scale errors: the factors compensate (up to
    29 % off). Diagnose names the sensor/actuator effects and re-identifies the structure
    with them in place: the error falls at least 2x below the effects-only fit, the
    structural factors come back (mean error at least 2x smaller), and what the records can
    determine, ki x sensor gain per channel, is within 3 % of the truth.

    Measured: NRMSE 0.126 (identified) -> 0.057 (effects) -> 0.020 (re-identified); mean
    structural factor error 12 % -> 3.8 %; the delay is read as an amplifier lag (680 Hz: the same
    phase below 400 Hz), and internal scale with ki held (the ki / sensor-scale
    degeneracy)."""
    from test_identify import PARAMS_15, RIG, TRUE_15, truth_text

    from rotorcli.config import parse_rig
    from rotorcli.measure import MeasureOptions, measure
    from rotorcli.records import write_record
    from rotorcli.sim.truth import parse_truth

    ext = {"x1": 1.3, "y1": 1.2, "x2": 0.8, "y2": 1.1}
    assert RIG == CONFIGS / "thesis_rig.yaml"
    thesis_model_copy(thesis_model_h5, tmp_path)  # conftest's `build RIG --json`
    (tmp_path / "p15.yaml").write_text(PARAMS_15)
    y = yaml.safe_load(truth_text(True))
    y["truth"]["amplifier"] = {"delay_s": 2.5e-4}
    y["truth"]["sensors"]["external"]["scale"] = ext
    trig = parse_rig(yaml.safe_dump(y, sort_keys=False))
    rec = measure(trig, parse_truth(trig), MeasureOptions(
        test="prbs", seed=1, duration_s=2.0, sample_rate_hz=4000.0, control_rate_hz=8000.0,
        amplitude_a=0.02))
    write_record(tmp_path / "rec.h5", rec, {})
    s = run(["identify", str(tmp_path / "model.h5"), str(tmp_path / "rec.h5"), "--params",
             str(tmp_path / "p15.yaml"), "-o", str(tmp_path / "ident.h5"), "--json"])
    d = run(["diagnose", str(tmp_path / "ident.h5"), str(tmp_path / "rec.h5"), "-o",
             str(tmp_path / "diag.h5"), "--json", "--no-figures"])
    assert "external_sensor_scale" in d["chosen"]
    ri = d["reidentification"]
    assert ri["accepted"], ri
    assert d["error_after"] <= 0.5 * d["error_after_effects"] < d["error_before"]
    ident = {n: p["factor"] for n, p in s["parameters"].items()}
    final = {n: ident[n] * p["factor"] if n.startswith(("kn_", "ki_"))
             else ident[n] + p["factor"] - 1.0 for n, p in ri["parameters"].items()}
    structural = [n for n in TRUE_15 if not n.startswith("ki_")]
    err_id = np.mean([abs(ident[n] / TRUE_15[n] - 1) for n in structural])
    err_re = np.mean([abs(final[n] / TRUE_15[n] - 1) for n in structural])
    assert err_re <= 0.5 * err_id, (err_id, err_re)
    eff = {e["name"]: e["params"] for e in d["effects"]}
    for ax in ("x1", "y1", "x2", "y2"):  # ki x gain: what the records determine
        g_int = eff.get("internal_sensor_scale", {}).get(f"scale_{ax}", {"value": 1.0})
        g_ext = eff["external_sensor_scale"][f"scale_{ax}"]["value"]
        ki = final[f"ki_{ax}"] / TRUE_15[f"ki_{ax}"]
        assert ki * g_int["value"] == pytest.approx(1.0, abs=0.03), ax
        assert ki * g_ext == pytest.approx(ext[ax], rel=0.03), ax
