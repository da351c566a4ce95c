"""`rotor robust` / `rotor sweep` (rotorcli/robust/): the sampled plants against independent
constructions (eq. 5.12, a re-assembled rig, the virtual rig of the worst-sample truth), the
draws against the covariance they come from, resume, seeds across worker counts, and the
commands on a small rig that is not the thesis's (one bearing, a rotor pinned at one end
and a cantilevered shaft; PD control), on a Dask LocalCluster.

The end-to-end runs use a coarse verification (2 speeds, 120 frequency points, 20
unbalance speeds) to stay within a few seconds."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from rotorcli.cli import app

runner = CliRunner()

TINY = """
name: tiny_robust
materials: {steel: {E: 2.1e+11, density: 7850}}
members:
  - name: rotor
    rotating: true
    material: steel
    node_prefix: R
    damping: {stiffness: 2.0e-5, mass: 0}
    elements: [{length: 0.1, od: 0.05, id: 0.03, repeat: 4}]
  - name: shaft
    material: steel
    node_prefix: S
    damping: {stiffness: 2.0e-5, mass: 0}
    elements: [{length: 0.08, od: 0.03, repeat: 3}]
discs:
  - {name: d1, node: R3, mass: 2.0, diameter: 0.1, thickness: 0.02}
supports:
  - {name: brg_a, node: R1, k: 5.0e+7}
  - {name: clamp, node: S1, k: 5.0e+7, kr: 1.0e+5}
magnetic_bearings:
  - {name: mb, rotor_node: R5, shaft_node: S4, axes: [x1, y1], turns: 100,
     pole_area: 1.0e-4, gap: 0.7 mm, bias_current: 2, current_limit: 6, clearance: 0.4 mm}
sensors:
  internal: [{name: s1, rotor_node: R5, shaft_node: S4, axes: [x1, y1]}]
  external: [{name: e1, rotor_node: R5, axes: [x1, y1]}]
speed_range: {min: 0, max: 60}
unbalance: [{node: R3, mass: 0.001, radius: 0.02}]
analysis: {campbell_speeds: 5, response_speeds: 20, sv_points: 20}
"""

SPREAD = """
parameters:
  - {name: clamp_x, kind: support_lateral, supports: [clamp], planes: [x], sd: 0.15}
  - {name: clamp_rot, kind: support_rotational, supports: [clamp], min: 0.5, max: 1.5}
  - {name: kn_x1, kind: bearing_kn, axes: [x1], sd: 0.1}
  - {name: ki_x1, kind: bearing_ki, axes: [x1], sd: 0.05}
bias_current: {min: 1.0, max: 4.0}
"""

COARSE = ["--speeds", "0:60", "--speed-step", "60", "--freq-points", "120",
          "--unbalance-points", "20"]


@pytest.fixture(scope="module")
def rig_files(tmp_path_factory) -> dict[str, Path]:
    """The small rig's YAML, model and a verified PD controller (kp beats kn 3x)."""
    from rotorcli.artifacts import provenance
    from rotorcli.build import build_model, write_model
    from rotorcli.config import parse_rig
    from rotorcli.control.pd import PDGains
    from rotorcli.synth import synth_pd, verification_speeds, write_controller

    d = tmp_path_factory.mktemp("robust")
    cfg = d / "tiny.yaml"
    cfg.write_text(TINY)
    rig = parse_rig(TINY)
    res = build_model(rig, TINY)
    write_model(res, str(d / "model.h5"), provenance(TINY))
    ctrl = synth_pd(res.model, TINY, PDGains(5e4, 150.0, 3000.0, 0.0),
                    verification_speeds(0, 60, 30), 5000.0, model_path=d / "model.h5")
    assert ctrl.verified, ctrl.reasons
    write_controller(d / "pd.h5", ctrl, provenance(TINY, [d / "model.h5"]))
    (d / "spread.yaml").write_text(SPREAD)
    return {"dir": d, "config": cfg, "model": d / "model.h5", "ctrl": d / "pd.h5",
            "spread": d / "spread.yaml"}


@pytest.fixture(scope="module")
def job(rig_files):
    from rotorcli.robust import read_inputs, robust_job

    inp = read_inputs(rig_files["model"], rig_files["ctrl"])
    return robust_job(inp, 6, 11, rig_files["spread"], speeds="0:60", speed_step=60.0,
                      points=(120, 20))


@pytest.fixture(scope="module")
def reference(job, tmp_path_factory):
    """The job's results computed in this process, no Dask."""
    from rotorcli.robust import execute

    rows, _ = execute(job, tmp_path_factory.mktemp("ref") / "ref.h5", workers=0)
    return rows


def _metrics(rows):
    return np.array([[r["metrics"][k] for k in sorted(r["metrics"]) if k != "seconds"]
                     for r in rows])


def test_bias_follows_eq_5_12(job):
    """kn = k0 ib^2 / g0^3 and ki = k0 ib / g0^2 (eq. 5.12) at the sample's bias, from the
    model's bearing constant and gap (not from its nominal kn/ki)."""
    from rotorcli.robust import Sample, sample_model

    m0 = job.problem.model
    c = tuple(job.problem.center)
    for ib in (0.7, 2.0, 3.9):
        m = sample_model(job.problem, Sample(0, c, ib))
        k0, g0 = m0.bearing_constant, m0.gap
        np.testing.assert_allclose(m.kn, k0 * ib**2 / g0**3, rtol=1e-9)
        np.testing.assert_allclose(m.ki, k0 * ib / g0**2, rtol=1e-9)
    # at the center and the nominal bias the sample is the model itself
    m = sample_model(job.problem, Sample(0, c, None))
    assert np.array_equal(m.K, m0.K) and np.array_equal(m.kn, m0.kn)


def test_factors_match_a_reassembled_rig_and_the_worst_truth(job, rig_files):
    """A sample's stiffness equals the rig re-assembled with the scaled support, and its
    truth YAML, run through the virtual rig's own parser/assembly (what `rotor measure`
    does), gives the same structure and, on a bearing whose kn and ki factors agree, the
    same kn and ki at the sample's bias."""
    from rotorcli.config import parse_rig
    from rotorcli.fe.assembly import assemble
    from rotorcli.robust import Sample, sample_model, sample_truth
    from rotorcli.sim.truth import parse_truth, virtual_rig

    names = job.spread.names
    f = {"clamp_x": 1.3, "clamp_rot": 0.6, "kn_x1": 1.2, "ki_x1": 1.2}
    th = tuple(f[n] for n in names)
    s = Sample(0, th, 3.0)
    m = sample_model(job.problem, s)
    rig = parse_rig(TINY)
    sup = [sp.model_copy(update={"k": None, "kxx": 5e7 * 1.3, "kyy": 5e7, "kr": None,
                                 "krx": 1e5 * 0.6, "kry": 1e5 * 0.6}) if sp.name == "clamp" else sp
           for sp in rig.supports]
    ref = assemble(rig.model_copy(update={"supports": sup}))
    np.testing.assert_allclose(m.K, ref.K, rtol=1e-12, atol=1e-6)
    text = sample_truth(TINY, job.spread.entries, np.array(th), 3.0, job.problem.model)
    trig = parse_rig(text)
    vr = virtual_rig(trig, parse_truth(trig))
    np.testing.assert_allclose(vr.K, m.K + m.K_active, rtol=1e-12, atol=1e-6)
    ib = trig.magnetic_bearings[0].bias_current
    kn_true = vr.bearings.bearing_constant * ib**2 / vr.model.gap**3
    ki_true = vr.bearings.bearing_constant * ib / vr.model.gap**2
    np.testing.assert_allclose(kn_true, m.kn, rtol=1e-9)
    np.testing.assert_allclose(ki_true, m.ki, rtol=1e-9)


def test_draws_follow_the_identified_covariance():
    """Draws of an identification's spread: mean and covariance of 4000 samples within
    sampling error of the factors and diag(se) R diag(se); sample i is the same whatever
    N or the order it is drawn in."""
    from rotorcli.robust.spread import draw, identification_spread

    R = np.array([[1.0, 0.8, 0.0], [0.8, 1.0, -0.5], [0.0, -0.5, 1.0]])
    ident = {"names": ["a", "b", "c"], "entries": [{"name": n} for n in "abc"],
             "factor": [1.1, 0.9, 1.3], "factor_stderr": [0.05, 0.02, 0.1], "correlation": R}
    sp = identification_spread(ident)
    X = np.array([draw(sp, 5, i)[0] for i in range(4000)])
    se = np.array([0.05, 0.02, 0.1])
    np.testing.assert_allclose(X.mean(0), [1.1, 0.9, 1.3], atol=4 * se.max() / np.sqrt(4000))
    C = np.cov(X.T)
    np.testing.assert_allclose(np.sqrt(np.diag(C)), se, rtol=0.05)
    np.testing.assert_allclose(np.corrcoef(X.T), R, atol=0.05)
    assert np.array_equal(draw(sp, 5, 17)[0], X[17])
    assert not np.array_equal(draw(sp, 6, 17)[0], X[17])


def test_center_sample_reproduces_the_controllers_own_verification(rig_files):
    """The sample at the model's own factors and bias is the verification `rotor synth`
    stored (same speeds and points): max |S| and the unbalance peak to round-off."""
    from rotorcli.robust import Sample, evaluate, read_inputs, robust_job

    inp = read_inputs(rig_files["model"], rig_files["ctrl"])
    jb = robust_job(inp, 1, 0, rig_files["spread"], speeds="0:60", speed_step=30.0)
    r = evaluate(jb.problem, Sample(0, tuple(jb.problem.center), None))["metrics"]
    with h5py.File(rig_files["ctrl"]) as f:
        peak = float(f["verification/sensitivity_peak"][:].max())
        unb = float(f["verification/unbalance/closed"][:].max())
    assert r["stable"] == 1.0
    assert r["sensitivity_peak"] == pytest.approx(peak, rel=1e-9)
    assert r["unbalance_peak_m"] == pytest.approx(unb, rel=1e-9)


def test_resume_after_interruption_equals_a_clean_run(job, reference, tmp_path):
    """Interrupted after 3 of 6 samples, the work file holds 3; --resume computes only the
    other 3 and the result equals an uninterrupted run's."""
    from rotorcli.robust import execute, work_path

    out = tmp_path / "r.h5"

    def stop_at_3(stage, done, total):
        if done >= 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        execute(job, out, workers=0, progress=stop_at_3)
    with h5py.File(work_path(out)) as f:
        assert f["index"].shape == (3,)
    rows, info = execute(job, out, workers=0, resume=True)
    assert (info["resumed"], info["computed"]) == (3, 3)
    assert [r["index"] for r in rows] == list(range(6))
    np.testing.assert_array_equal(_metrics(rows), _metrics(reference))


@pytest.mark.slow
def test_robust_cli_on_local_cluster_seeded_across_worker_counts(rig_files, tmp_path,
                                                                 reference):
    """`rotor robust` on a 2-worker LocalCluster: every sample, zone shares summing to 1,
    figures and a worst-sample truth that `rotor measure` runs; the same seed on 2 workers
    and in one process (--workers 0) gives the same numbers."""
    from rotorcli.robust import load_robust

    out = tmp_path / "robust.h5"
    r = runner.invoke(app, ["robust", str(rig_files["model"]), str(rig_files["ctrl"]), "-n",
                            "6", "--seed", "11", "--spread", str(rig_files["spread"]),
                            "--workers", "2", *COARSE, "-o", str(out), "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["n_samples"] == 6 and s["run"]["workers"] == 2
    assert sum(z["probability"] for z in s["zones"].values()) == pytest.approx(1.0)
    for suffix in ("histograms.png", "zones.png", "worst_sensitivity.png", "worst.yaml"):
        assert (tmp_path / f"robust.{suffix}").stat().st_size > 0
    art = load_robust(out)
    got = np.array([[art["metrics"][k][i] for k in sorted(art["metrics"]) if k != "seconds"]
                    for i in range(6)])
    np.testing.assert_array_equal(got, _metrics(reference))
    m = runner.invoke(app, ["measure", str(tmp_path / "robust.worst.yaml"), "--test",
                            "impulse", "--duration", "0.05", "--control-rate", "5000",
                            "--controller", str(rig_files["ctrl"]), "-o",
                            str(tmp_path / "imp.h5")])
    assert m.exit_code == 0, m.output


def test_sweep_grid_over_bias(rig_files, tmp_path):
    """`rotor sweep` on a bias grid (in process): one sample per grid point in order, and
    the bearing's negative stiffness growing as ib^2 costs gain margin monotonically."""
    from rotorcli.robust import load_robust

    out = tmp_path / "sweep.h5"
    r = runner.invoke(app, ["sweep", str(rig_files["model"]), str(rig_files["ctrl"]),
                            "--vary", "bias_current=1:5:4", "--workers", "0", *COARSE,
                            "-o", str(out), "--json"])
    assert r.exit_code == 0, r.output
    art = load_robust(out)
    np.testing.assert_allclose(art["bias_current"], np.linspace(1, 5, 4))
    gm = art["metrics"]["gain_margin_db"]
    assert np.all(np.diff(gm) < 0), gm


@pytest.mark.parametrize("args, pattern", [
    (["--spread", "BADSPREAD"],
     r"bad\.yaml.*parameters\[0\].*no distribution.*sd .*or min and max"),
    (["--bias", "3:1"], r"--bias.*max 1 is below min 3"),
    (["--bias", "1:9"], r"--bias.*above the current limit 6 A"),
    (["-n", "0"], r"-n.*allowed 1"),
])
def test_bad_input_exit_2(rig_files, tmp_path, args, pattern):
    import re

    bad = tmp_path / "bad.yaml"
    bad.write_text("parameters:\n  - {name: c, kind: support_lateral, supports: [clamp]}\n")
    args = [str(bad) if a == "BADSPREAD" else a for a in args]
    base = ["robust", str(rig_files["model"]), str(rig_files["ctrl"]), "-o",
            str(tmp_path / "o.h5"), "--bias", "1:2"]
    r = runner.invoke(app, base + args)
    assert r.exit_code == 2, r.output
    assert re.search(pattern, r.output), r.output
    assert "Traceback" not in r.output and not (tmp_path / "o.h5").exists()


def test_identification_covariance_is_the_default_spread(rig_files, tmp_path):
    """A model carrying /identification (as `rotor identify` writes it): the run's spread is
    centred on the identified factors with cov = diag(se) R diag(se), the model is taken to
    sit at those factors (a draw moves K by (draw - factor) x the nominal clamp stiffness),
    and the worst-sample truth carries the total factor relative to the config."""
    import shutil

    from rotorcli.artifacts import write_array, write_text
    from rotorcli.config import parse_rig
    from rotorcli.robust import Sample, read_inputs, robust_job, sample_model, sample_truth

    m = tmp_path / "identified.h5"
    shutil.copy(rig_files["model"], m)
    R = np.array([[1.0, 0.5], [0.5, 1.0]])
    with h5py.File(m, "a") as f:
        g = f.create_group("identification")
        write_array(g, "names", np.array(["clamp_x", "kn_x1"], dtype=object), "1")
        write_array(g, "factor", np.array([1.2, 0.9]), "1")
        write_array(g, "factor_stderr", np.array([0.05, 0.03]), "1")
        write_array(g, "correlation", R, "1")
        write_text(g, "params_yaml", "parameters:\n"
                   "  - {name: clamp_x, kind: support_lateral, supports: [clamp], planes: [x]}\n"
                   "  - {name: kn_x1, kind: bearing_kn, axes: [x1]}\n")
    inp = read_inputs(m, rig_files["ctrl"])
    jb = robust_job(inp, 3, 2, speeds="0:60", speed_step=60.0, points=(120, 20))
    se = np.array([0.05, 0.03])
    np.testing.assert_array_equal(jb.spread.center, [1.2, 0.9])
    np.testing.assert_allclose(jb.spread.cov, se[:, None] * R * se[None, :])
    s = Sample(0, (1.5, 0.9), None)
    K = sample_model(jb.problem, s).K
    i = inp.model.dof("S1", "x")
    dK = K - inp.model.K
    assert dK[i, i] == pytest.approx(0.3 * 5e7, rel=1e-12)
    assert np.count_nonzero(dK) == 1
    text = sample_truth(inp.config_text, jb.spread.entries, np.array(s.factor), None,
                        inp.model)
    clamp = next(sp for sp in parse_rig(text).supports if sp.name == "clamp")
    assert clamp.lateral()[0][0][0] == pytest.approx(1.5 * 5e7, rel=1e-12)


@pytest.mark.slow
def test_rundown_subset_agrees_with_the_linear_unbalance_peak(rig_files, tmp_path):
    """`--rundowns 1`: the nonlinear run-down (bearing law eq. 5.9, touchdown) of a sample
    whose orbit stays ~1e-5 m in a 0.7 mm gap does not touch down and peaks within 20 % of
    the linear closed-loop unbalance peak the verification predicts for the same plant
    (at or below it: the 30 Hz/s spin-up sweeps through the 22 Hz closed-loop mode faster
    than the steady state builds up)."""
    out = tmp_path / "rd.h5"
    r = runner.invoke(app, ["robust", str(rig_files["model"]), str(rig_files["ctrl"]), "-n",
                            "1", "--bias", "1:4", "--rundowns", "1", "--rundown-profile",
                            "ramp:30", "--workers", "0", *COARSE, "-o", str(out), "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["rundowns"]["n"] == 1 and s["rundowns"]["touchdowns"] == 0
    with h5py.File(out) as f:
        nonlinear = float(f["rundowns/max_rotor_amplitude_before_contact_m"][0])
        linear = float(f["results/unbalance_peak_m"][0])
        assert f["rundowns/max_speed_reached_hz"][0] == pytest.approx(60.0)
    assert 0.8 * linear < nonlinear < 1.02 * linear


def test_sweep_random_design_in_its_box_and_seeded(rig_files):
    """`--random N`: N points uniform in the --vary box (factor x the model's value, bias
    in A), the same for the same seed, other points for another seed."""
    from rotorcli.robust import read_inputs, sweep_job

    inp = read_inputs(rig_files["model"], rig_files["ctrl"])
    vary = ["bias_current=1:3", "clamp_x=0.5:2"]
    jobs = [sweep_job(inp, vary, rig_files["spread"], random=50, seed=s, speeds="0:60",
                      speed_step=60.0) for s in (4, 4, 5)]
    k = jobs[0].spread.names.index("clamp_x")
    b = np.array([s.bias_current for s in jobs[0].samples])
    c = np.array([s.factor[k] for s in jobs[0].samples])
    assert b.min() >= 1 and b.max() <= 3 and c.min() >= 0.5 and c.max() <= 2
    assert b.std() > 0.4 and c.std() > 0.3  # spread over the box, not a point
    others = [i for i in range(len(jobs[0].spread.names)) if i != k]
    assert all(s.factor[i] == 1.0 for s in jobs[0].samples for i in others)
    assert jobs[0].samples == jobs[1].samples and jobs[0].samples != jobs[2].samples


@pytest.mark.slow
def test_sweep_over_an_hinf_weight_resynthesises(tmp_path):
    """`--vary weight.actuator=1:4:2` on an H-inf controller (the small rig with a
    rotational stiffness at R1, so that the structure without bearings is supported): at
    factor 1 the re-synthesis is the stored controller (gamma and max |S| to round-off);
    a 4x heavier actuator penalty gives a gentler controller: more gain margin, lower |S|."""
    from rotorcli.artifacts import provenance
    from rotorcli.build import build_model, write_model
    from rotorcli.config import parse_rig
    from rotorcli.control.weights import load_weights
    from rotorcli.robust import load_robust
    from rotorcli.synth import synth_hinf, write_controller

    text = TINY.replace("{name: brg_a, node: R1, k: 5.0e+7}",
                        "{name: brg_a, node: R1, k: 5.0e+7, kr: 2.0e+4}")
    res = build_model(parse_rig(text), text)
    mp, cp = tmp_path / "model.h5", tmp_path / "hinf.h5"
    write_model(res, str(mp), provenance(text))
    ctrl = synth_hinf(res.model, text, load_weights(None), np.array([0.0, 60.0]),
                      sample_rate_hz=5000.0, model_path=mp)
    assert ctrl.verified, ctrl.reasons
    write_controller(cp, ctrl, provenance(text, [mp]))
    out = tmp_path / "w.h5"
    r = runner.invoke(app, ["sweep", str(mp), str(cp), "--vary", "weight.actuator=1:4:2",
                            "--workers", "0", *COARSE, "-o", str(out)])
    assert r.exit_code == 0, r.output
    m = load_robust(out)["metrics"]
    assert m["gamma"][0] == pytest.approx(ctrl.gamma, rel=1e-9)
    # 120 against synth's 700 frequency points; both grids hold the loop's mode frequencies
    assert m["sensitivity_peak"][0] == pytest.approx(
        float(ctrl.verification.sens_peak.max()), rel=1e-3)
    assert m["gain_margin_db"][1] > m["gain_margin_db"][0]
    assert m["sensitivity_peak"][1] < m["sensitivity_peak"][0]
