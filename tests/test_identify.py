"""`rotor identify` (Section 6.3) and `rotor bias-study` (Table 6.3) on the virtual rig.

Truths here are the thesis rig with different physical parameters (support stiffness,
member damping written into the rig YAML; per-axis bearing constants through
``truth.bearings.constant_scale``) plus sensor noise, and nothing else. The PRBS is 0.02 A
(not the thesis's 0.2 A): the virtual rig's bearings are nonlinear and at 0.2 A the exact
linear model misses the nominal rig's own records by 15-23 % NRMSE; at 0.02 A by 0.2 %.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from rotorcli.cli import app
from rotorcli.config import load_rig, parse_rig
from rotorcli.fe.assembly import assemble
from rotorcli.identify import identify, natural_frequencies
from rotorcli.identify.params import parse_params
from rotorcli.measure import MeasureOptions, measure
from rotorcli.records import write_record
from rotorcli.sim.truth import parse_truth, virtual_rig

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "configs" / "thesis_rig.yaml"
runner = CliRunner()
NOISE = 5e-8  # m RMS, about 1.5 % of the response at 0.02 A

# truth factors of the deviated rig (up to 15 % per axis and end)
DAMPING = {"rotor": 1.15, "shaft_1": 0.87, "shaft_2": 1.10}
CLAMP = {"1": (0.87, 1.13), "2": (1.08, 0.90)}  # lateral (x, y) factor, both clamps of a shaft
BEARING = {"x1": 1.10, "y1": 0.90, "x2": 0.95, "y2": 1.12}  # k0 scale: kn and ki per axis

PARAMS_15 = """
stage_width: 0.2
max_extra_stages: 1
stages:
  - {domain: frequency, kinds: [bearing_kn, bearing_ki, support_lateral]}
  - {domain: time}
  - {domain: time}
parameters:
""" + "".join(f"  - {{name: kn_{a}, kind: bearing_kn, axes: [{a}]}}\n"
              f"  - {{name: ki_{a}, kind: bearing_ki, axes: [{a}]}}\n"
              for a in ("x1", "y1", "x2", "y2")) + """
  - {name: rotor_damping, kind: member_damping, member: rotor}
  - {name: shaft_1_damping, kind: member_damping, member: shaft_1}
  - {name: shaft_2_damping, kind: member_damping, member: shaft_2}
  - {name: clamp_1_x, kind: support_lateral, supports: [clamp_1a, clamp_1b], planes: [x]}
  - {name: clamp_1_y, kind: support_lateral, supports: [clamp_1a, clamp_1b], planes: [y]}
  - {name: clamp_2_x, kind: support_lateral, supports: [clamp_2a, clamp_2b], planes: [x]}
  - {name: clamp_2_y, kind: support_lateral, supports: [clamp_2a, clamp_2b], planes: [y]}
"""
TRUE_15 = {**{f"kn_{a}": f for a, f in BEARING.items()},
           **{f"ki_{a}": f for a, f in BEARING.items()},
           **{f"{m}_damping": f for m, f in DAMPING.items()},
           "clamp_1_x": CLAMP["1"][0], "clamp_1_y": CLAMP["1"][1],
           "clamp_2_x": CLAMP["2"][0], "clamp_2_y": CLAMP["2"][1]}


def truth_text(deviated: bool) -> str:
    d = yaml.safe_load(RIG.read_text())
    truth: dict = {"sensors": {"internal": {"noise": NOISE}, "external": {"noise": NOISE}}}
    if deviated:
        for m in d["members"]:
            m["damping"]["stiffness"] *= DAMPING[m["name"]]
        for s in d["supports"]:
            if s["name"].startswith("clamp_"):
                fx, fy = CLAMP[s["name"][6]]
                k = s.pop("k")
                s["kxx"], s["kyy"] = k * fx, k * fy
        truth["bearings"] = {"constant_scale": BEARING}
    d["truth"] = truth
    return yaml.safe_dump(d, sort_keys=False)


def prbs_record(text: str, path: Path, seed: int = 1, rate: float = 4000.0) -> Path:
    rig = parse_rig(text)
    rec = measure(rig, parse_truth(rig), MeasureOptions(
        test="prbs", seed=seed, duration_s=2.0, sample_rate_hz=rate,
        control_rate_hz=2 * rate, amplitude_a=0.02))
    write_record(path, rec, {})
    return path


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("identify")
    r = runner.invoke(app, ["build", str(RIG), "-o", str(d / "model.h5")])
    assert r.exit_code == 0, r.output
    (d / "p15.yaml").write_text(PARAMS_15)
    prbs_record(truth_text(True), d / "deviated.h5")
    return d


def run(args: list[str]):
    r = runner.invoke(app, args)
    return r, (json.loads(r.stdout.strip().splitlines()[-1]) if r.stdout.strip() else None)


@pytest.mark.slow
def test_identify_15_parameters_from_deviated_rig(work):
    """15 factors, truth up to 15 % off per axis and end, sensor noise: natural frequencies
    in the PRBS band within 1 %, identifiable factors within 5 %, NRMSE down >= 5x."""
    out = work / "identified.h5"
    r, s = run(["identify", str(work / "model.h5"), str(work / "deviated.h5"),
                "--params", str(work / "p15.yaml"), "-o", str(out), "--json"])
    assert r.exit_code == 0, r.output
    assert set(s) >= {"parameters", "fit_before", "fit_after", "natural_frequencies_hz"}
    assert s["fit_before"]["overall"] / s["fit_after"]["overall"] >= 5.0
    for name, p in s["parameters"].items():
        assert {"value", "nominal", "stderr", "at_bound"} <= set(p)
        if p["identifiable"] and p["factor_stderr"] < 0.02:
            assert p["factor"] == pytest.approx(TRUE_15[name], rel=0.05), name
        if p["at_bound"]:  # issue 16: a bound is not an estimate
            assert p["factor_stderr"] is None
    ident_count = sum(p["identifiable"] and p["factor_stderr"] < 0.02
                      for p in s["parameters"].values())
    assert ident_count >= 10
    trig = parse_rig(truth_text(True))
    f_true = natural_frequencies(virtual_rig(trig, parse_truth(trig)).model)
    for member, row in f_true.items():
        for key, f in row.items():
            if f < 450:  # inside the PRBS band
                assert s["natural_frequencies_hz"][member][key] == pytest.approx(f, rel=0.01)
    # the artifacts: a rotor-model with /identification, a reduced sibling, the figure
    with h5py.File(out) as f:
        assert f.attrs["format"] == "rotor-model" and "identification" in f
        assert "matrices/K" in f and "modal/members/rotor" in f
    assert (work / "identified.reduced.h5").exists() and (work / "identified.fit.png").exists()
    r2 = runner.invoke(app, ["reduce", str(out), "-o", str(work / "again.h5")])
    assert r2.exit_code == 0, r2.output


@pytest.mark.slow
def test_nominal_truth_moves_no_parameter_beyond_its_stderr():
    """Truth = nominal: no factor moves by more than its standard error, read statistically.

    A move is bias (deterministic: bearing nonlinearity, the virtual rig's own modal
    truncation at 3 kHz) plus noise. "No factor beyond one standard error" in every single
    record is not a property calibrated standard errors can have (each factor exceeds 1 sigma
    in 32 % of records; all 8 stay inside in 0.68^8 = 5 %). So over 8 noise realisations on
    one noise-free virtual-rig record (nonlinear bearings, 0.02 A PRBS; the rig's sensor
    noise is white Gaussian added per sample, so adding it afterwards is the same): the bias,
    the mean move, is within 1 sigma for every factor; the standard errors are not too small
    (RMS of move / sigma per factor <= 1.58, the chi-square(8) 99 % bound on a unit
    variance); and no fit lands far away (|move| < 4 sigma: no false minimum).

    Measured (12 realisations): mean z -0.79 to +0.18 (rotor damping the largest, from the
    virtual rig's truncation), RMS z 0.47-1.0. Without the small-signal correction the kn
    bias is +1.7 to +1.9 sigma, and before the frequency-stage fixes one realisation in 12
    ended 150 sigma off.
    """
    rig, _ = load_rig(RIG)
    model = assemble(rig)
    params = parse_params("""
stages: [{domain: frequency}, {domain: time}]
max_extra_stages: 0
parameters:
""" + "".join(f"  - {{name: kn_{a}, kind: bearing_kn, axes: [{a}]}}\n"
              for a in ("x1", "y1", "x2", "y2")) + """
  - {name: ki_1, kind: bearing_ki, axes: [x1, y1]}
  - {name: ki_2, kind: bearing_ki, axes: [x2, y2]}
  - {name: rotor_damping, kind: member_damping, member: rotor}
  - {name: shaft_1_damping, kind: member_damping, member: shaft_1}
""")
    d = yaml.safe_load(truth_text(False))
    d["truth"]["sensors"] = {}
    trig = parse_rig(yaml.safe_dump(d, sort_keys=False))
    rec0 = measure(trig, parse_truth(trig), MeasureOptions(
        test="prbs", seed=3, duration_s=2.0, sample_rate_hz=4000.0, control_rate_hz=8000.0,
        amplitude_a=0.02))
    rng = np.random.default_rng(0)
    z = []
    for _ in range(8):
        rec = dataclasses.replace(
            rec0, internal=rec0.internal + NOISE * rng.standard_normal(rec0.internal.shape),
            external=rec0.external + NOISE * rng.standard_normal(rec0.external.shape))
        ident = identify(model, rig, params, [("nominal", rec)])
        z.append((ident.theta - 1.0) / ident.stderr)
    z = np.array(z)
    names = ident.names
    assert np.all(np.abs(z) < 4.0), z.round(2)
    bias = z.mean(axis=0)
    assert np.all(np.abs(bias) <= 1.0), dict(zip(names, bias.round(2), strict=True))
    rms = np.sqrt(np.mean(z**2, axis=0))
    assert np.all(rms <= 1.58), dict(zip(names, rms.round(2), strict=True))


def test_prbs_edges_between_samples_are_simulated_at_their_time():
    """5 kHz record of a 400 Hz PRBS on a 10 kHz control clock: every other edge falls half a
    sample before the recorded step. The nominal model must fit it as well as a 4 kHz one
    (whose edges are on the grid) instead of doubling the NRMSE floor."""
    from rotorcli.identify import fit_table, param_system, prbs_edges, prepare, reduced_system
    from rotorcli.identify.params import load_params

    rig, _ = load_rig(RIG)
    model = assemble(rig)
    params, _ = load_params(ROOT / "configs" / "thesis_rig_params.yaml")
    ps = param_system(model, rig, params)
    theta = np.ones(len(ps.names))
    rs = reduced_system(ps, theta, params.basis_max_hz)
    trig = parse_rig(truth_text(False))
    floor = {}
    for rate, ctrl in ((5000.0, 10000.0), (4000.0, 8000.0)):
        rec = measure(trig, parse_truth(trig), MeasureOptions(
            test="prbs", seed=1, duration_s=1.0, sample_rate_hz=rate, control_rate_hz=ctrl,
            amplitude_a=0.02))
        edge = prbs_edges(rec, rec.current)
        if rate == 4000.0:
            assert edge is None
        else:
            assert edge is not None and set(np.unique(edge)) == {0.5, 1.0}
        floor[rate] = fit_table(rs, theta, prepare([("r", rec)], model))[0]["overall"]
    assert floor[5000.0] == pytest.approx(floor[4000.0], rel=0.1), floor


def test_nrmse_of_dead_and_roundoff_channels():
    """PRBS on the x axes only of the noise-free nominal rig: the y channels are structurally
    zero (exact zeros measured, ~1e-19 m simulated). Divided by their own size their NRMSE was
    ~1e132 (and the fit weighted them 1e15 x); against 1e-3 of the largest channel's RMS it is
    ~1e-10 while the x channels keep their own, unchanged. A dead sensor where the model
    predicts motion still reads as large as it is (>= its error / the largest channel's RMS)."""
    from rotorcli.identify import fit_table, nrmse, param_system, prepare, reduced_system
    from rotorcli.identify.params import load_params

    rig, _ = load_rig(RIG)
    model = assemble(rig)
    params, _ = load_params(ROOT / "configs" / "thesis_rig_params.yaml")
    ps = param_system(model, rig, params)
    theta = np.ones(len(ps.names))
    rs = reduced_system(ps, theta, params.basis_max_hz)
    d = yaml.safe_load(RIG.read_text())
    d["truth"] = {}
    trig = parse_rig(yaml.safe_dump(d, sort_keys=False))
    rec = measure(trig, parse_truth(trig), MeasureOptions(
        test="prbs", seed=1, duration_s=0.5, sample_rate_hz=4000.0, control_rate_hz=8000.0,
        amplitude_a=0.02, axes=["x1", "x2"]))
    data = prepare([("r", rec)], model)
    y = data[0].y
    live = np.std(y, axis=0) > 0
    assert live.tolist() == [True, False] * 4  # the y channels are dead
    assert np.all(data[0].scale >= 1e-3 * np.std(y, axis=0).max())  # bounded fit weights
    tab, sims = fit_table(rs, theta, data)
    e = np.array([tab[k] for k in rs.ps.output_labels])
    assert np.all(e[~live] < 1e-6)
    sim = sims[0]
    own = np.linalg.norm((sim - y) - (sim - y).mean(axis=0), axis=0) / np.linalg.norm(
        y - y.mean(axis=0), axis=0).clip(1e-300)
    assert np.allclose(e[live], own[live], rtol=1e-12) and e[live].max() < 0.01
    # the single-record NRMSE: a round-off channel (1e-12 m) reads round-off, not 100 %
    rng = np.random.default_rng(0)
    y2 = y.copy()
    y2[:, 1] = 1e-12 * rng.standard_normal(len(y))
    n2 = nrmse(sim, y2)
    assert n2[1] < 1e-3 and np.allclose(n2[live], nrmse(sim, y)[live])
    # a disconnected sensor (x1 reads 0) where the model predicts 2.4 um RMS
    y3 = y.copy()
    y3[:, 0] = 0.0
    n3 = nrmse(sim, y3)
    largest = np.linalg.norm(y3 - y3.mean(axis=0), axis=0).max()
    assert np.isfinite(n3[0]) and n3[0] >= np.linalg.norm(sim[:, 0]) / largest > 0.5


def test_unidentifiable_factors_are_found_and_named():
    from rotorcli.identify import unidentifiable

    rng = np.random.default_rng(0)
    J = rng.standard_normal((2000, 4))
    J[:, 1] = 0.5 * J[:, 0] + 1e-3 * rng.standard_normal(2000)  # trades off with column 0
    J[:, 3] *= 1e-3  # hardly seen
    r = 0.01 * rng.standard_normal(2000)
    out = unidentifiable(J, r, ["a", "b", "c", "d"], 0.1, 0.99)
    assert set(out) == {1, 3}
    assert "with a, which is kept" in out[1] and "relative standard error" in out[3]


def _params_file(work: Path, text: str) -> Path:
    p = work / "bad_params.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, message", [
    ("parameters: [{name: a, kind: support_lateral, supports: [nope]}]", "unknown support"),
    ("parameters: [{name: a, kind: bearing_kn, axes: [x1], bounds: [1.1, 2.0]}]",
     "include the nominal"),
    ("parameters: [{name: a, kind: bearing_kn, axes: [z9]}]", "unknown bearing axis"),
    ("parameters: [{name: a, kind: wobble, axes: [x1]}]", "wobble"),
])
def test_bad_params_exit_2(work, text, message):
    r = runner.invoke(app, ["identify", str(work / "model.h5"), str(work / "deviated.h5"),
                            "--params", str(_params_file(work, text)),
                            "-o", str(work / "bad.h5")])
    assert r.exit_code == 2 and message in r.output, r.output
    assert not (work / "bad.h5").exists()


def test_bad_records_exit_2(work, tmp_path):
    rig = parse_rig(truth_text(False))
    rec = measure(rig, parse_truth(rig), MeasureOptions(test="prbs", duration_s=0.2,
                                                        sample_rate_hz=500.0,
                                                        control_rate_hz=1000.0))
    write_record(tmp_path / "slow.h5", rec, {})
    p = _params_file(work, "parameters: [{name: a, kind: bearing_kn, axes: [x1]}]")
    r = runner.invoke(app, ["identify", str(work / "model.h5"), str(tmp_path / "slow.h5"),
                            "--params", str(p), "-o", str(tmp_path / "x.h5")])
    assert r.exit_code == 2 and "Nyquist" in r.output, r.output
    rec.axes = ["y1", "x1", "x2", "y2"]
    write_record(tmp_path / "axes.h5", rec, {})
    r = runner.invoke(app, ["identify", str(work / "model.h5"), str(tmp_path / "axes.h5"),
                            "--params", str(p), "-o", str(tmp_path / "x.h5")])
    assert r.exit_code == 2 and "axes" in r.output, r.output
    assert not (tmp_path / "x.h5").exists()


def test_no_convergence_exits_1_and_writes_only_failed_outputs(work):
    p = _params_file(work, "max_nfev: 1\nstages: [{domain: time}]\nparameters:\n"
                     "  - {name: a, kind: bearing_kn, axes: [x1]}\n"
                     "  - {name: b, kind: member_damping, member: rotor}\n")
    out = work / "nc.h5"
    r = runner.invoke(app, ["identify", str(work / "model.h5"), str(work / "deviated.h5"),
                            "--params", str(p), "-o", str(out)])
    assert r.exit_code == 1 and "did not converge" in r.output, r.output
    assert not out.exists() and not (work / "nc.reduced.h5").exists()
    assert (work / "nc.failed.h5").exists() and (work / "nc.reduced.failed.h5").exists()


def test_bundled_params_parse_against_the_thesis_rig():
    from rotorcli.identify.params import check_against, load_params

    rig, _ = load_rig(RIG)
    p, _ = load_params(ROOT / "configs" / "thesis_rig_params.yaml")
    check_against(p, rig, assemble(rig).axes)
    assert 18 <= len(p.parameters) <= 24


def test_bias_study_table_6_3(work):
    out = work / "bias.h5"
    r, s = run(["bias-study", str(work / "model.h5"), "--currents", "0,3,5",
                "--duration", "1.5", "-o", str(out), "--json"])
    assert r.exit_code == 0, r.output
    rows = s["table"]
    rotor = [row["rotor_hz"]["measured"] for row in rows]
    assert rotor[0] > rotor[1] > rotor[2]
    for row in rows:
        assert row["rotor_hz"]["measured"] == pytest.approx(row["rotor_hz"]["model"], rel=0.02)
        assert row["shaft_hz"]["measured"] == pytest.approx(row["shaft_hz"]["model"], rel=0.03)
    r = runner.invoke(app, ["bias-study", str(work / "model.h5"), "--currents", "a,b",
                            "-o", str(out)])
    assert r.exit_code == 2


@pytest.mark.parametrize("with_actuator", [True, False])
@pytest.mark.slow
def test_identify_with_the_models_actuator(work, with_actuator):
    """A rig with an amplifier lag (2 kHz) and a loop delay (0.25 ms, two control periods):
    a model that carries them (as `rotor diagnose` writes it) identifies the 15 factors
    within 5 % at the noise floor (NRMSE < 1.3 x the deviated rig's ideal-actuator floor,
    0.021); the bare model cannot (measured: 0.060 NRMSE, 17 % off)."""
    rig, _ = load_rig(RIG)
    model = assemble(rig)
    d = yaml.safe_load(truth_text(True))
    d["truth"]["amplifier"] = {"bandwidth_hz": 2000.0, "delay_s": 2.5e-4}
    trig = parse_rig(yaml.safe_dump(d, sort_keys=False))
    rec = measure(trig, parse_truth(trig), MeasureOptions(
        test="prbs", seed=1, duration_s=2.0, sample_rate_hz=4000.0, control_rate_hz=8000.0,
        amplitude_a=0.02))
    if with_actuator:
        model.amplifier_bandwidth_hz, model.loop_delay_s = 2000.0, 2.5e-4
    ident = identify(model, rig, parse_params(PARAMS_15), [("actuator", rec)])
    err = max(abs(t / TRUE_15[n] - 1) for n, t in zip(ident.names, ident.theta, strict=True))
    ok = err <= 0.05 and ident.fit_after["overall"] < 1.3 * 0.021
    assert ok == with_actuator, (err, ident.fit_after["overall"])


def test_delayed_input_moves_every_switch_by_the_delay():
    """u'(t) = u(t - tau) for a held current with sub-sample edges: each switch moves by
    exactly tau (here 1.3 samples), the values between switches are kept."""
    from rotorcli.identify import delayed_input

    h = 1.0 / 1000
    u = np.zeros((12, 1))
    u[3:] = 1.0  # switches in interval 2 at 0.5 h (edge), i.e. at t = 2.5 h
    u[7:] = -1.0  # at the end of interval 6: t = 7 h
    edge = np.ones(11)
    edge[2] = 0.5
    u2, e2 = delayed_input(u, edge, h, 1.3 * h)
    # new switch times 3.8 h (interval 3, fraction 0.8) and 8.3 h (interval 8, 0.3)
    assert e2 is not None
    assert e2[3] == pytest.approx(0.8) and e2[8] == pytest.approx(0.3)
    assert np.all(np.delete(e2, [3, 8]) == 1.0)
    np.testing.assert_array_equal(u2[:, 0], [0, 0, 0, 0, 1, 1, 1, 1, 1, -1, -1, -1])
