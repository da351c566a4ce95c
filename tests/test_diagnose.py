"""`rotor diagnose`: one (or two) undeclared effects in the virtual rig found, named, fitted.

Records: two open-loop PRBS tests (0.05 A, 1.5 s at 2 kHz) at bias 3 A and 2 A on the nominal
thesis rig plus a truth section with sensor noise and the effect(s) under test; for the
speed-dependent effects (run-out, aerodynamic load) three open-loop balance-kind runs at 10, 20
and 30 Hz (1 s after 1 s of settling) with the truth's unbalance removed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import thesis_model_copy

from rotorcli.config import load_rig
from rotorcli.diagnose.stage import run, summary
from rotorcli.fe.assembly import assemble
from rotorcli.measure import MeasureOptions, measure
from rotorcli.sim.truth import parse_truth

CONFIGS = Path(__file__).resolve().parents[1] / "configs"

NOISE = {"internal": {"noise": 0.1e-6}, "external": {"noise": 0.1e-6}}
ECC = {"x1": 1.0e-5, "y1": -6.0e-6, "x2": -5.0e-6, "y2": 8.0e-6}
EXT = {"x1": 1.6, "y1": 1.7, "x2": 1.4, "y2": 1.4}


@pytest.fixture(scope="module")
def nominal():
    rig, text = load_rig(CONFIGS / "thesis_rig.yaml")
    return rig, text, assemble(rig)


def records(rig, truth: dict, seeds=(1, 2)):
    t = {"sensors": dict(NOISE)}
    for k, v in truth.items():
        t[k] = {**t.get(k, {}), **v} if isinstance(v, dict) else v
    r = rig.model_copy(update={"truth": t})
    tr = parse_truth(r)
    return [measure(r, tr, MeasureOptions(test="prbs", duration_s=1.5, sample_rate_hz=2000.0,
                                          seed=s, bias_current_a=b, amplitude_a=0.05))
            for s, b in zip(seeds, (3.0, 2.0), strict=True)]


SPEEDS = (10.0, 20.0, 30.0)


def rotating_records(rig, truth: dict):
    t = {"sensors": dict(NOISE), "unbalance": [], **truth}
    r = rig.model_copy(update={"truth": t})
    tr = parse_truth(r)
    return [measure(r, tr, MeasureOptions(test="balance", speed_hz=sp, duration_s=1.0,
                                          settle_s=1.0, sample_rate_hz=2000.0, seed=k + 1,
                                          bias_current_a=3.0))
            for k, sp in enumerate(SPEEDS)]


# effects that show in the static offsets, which the error (identify's definition, offset-free)
# leaves out: their error reduction is in offset_error_*
STATIC = {"bearing_eccentricity", "sensor_offset", "aero_load"}


def halved(s, names) -> bool:
    """The error of each kind the effects act on (dynamic and/or static) at least halved."""
    ok = True
    if set(names) & STATIC:
        ok &= s["offset_error_after"] <= 0.5 * s["offset_error_before"]
    if set(names) - STATIC:
        ok &= s["error_after"] <= 0.5 * s["error_before"]
    return ok


def params(d, name):
    c = next(c for c in d.chosen if c["name"] == name)
    return {k: v["value"] for k, v in c["params"].items()}


CLAMPS = [{"support": "clamp_1a", "x": 0.6, "y": 1.0}, {"support": "clamp_1b", "x": 0.6, "y": 1.0},
          {"support": "clamp_2a", "x": 1.0, "y": 1.5}, {"support": "clamp_2b", "x": 1.0, "y": 1.5}]
RUNOUT = [{"end": 1, "amplitude": 1.5e-5, "phase": 40}, {"end": 2, "amplitude": 1.0e-5,
                                                         "phase": -110}]

CASES = {
    "external_sensor_scale": ({"sensors": {"external": {"noise": 0.1e-6, "scale": EXT}}},
                              {f"scale_{a}": v for a, v in EXT.items()}),
    "loop_delay": ({"amplifier": {"delay_s": 3.0e-4}}, {"delay_s": 3.0e-4}),
    "amplifier_lag": ({"amplifier": {"bandwidth_hz": 300.0}}, {"bandwidth_hz": 300.0}),
    "bearing_eccentricity": ({"bearings": {"eccentricity": ECC}},
                             {f"eccentricity_{a}": v for a, v in ECC.items()}),
    "base_plate": ({"base_plate": {"frequency_hz": 60.0, "damping_ratio": 0.02}},
                   {"frequency_hz": 60.0, "damping_ratio": 0.02, "mass_kg": 60.75}),
    # a stable (not circulatory) cross-coupling at the turbine, R7: the effect's fixed node
    "cross_coupling": ({"cross_coupling": [{"node": "R7", "kxy": 3.0e4, "kyx": 1.5e4}]},
                       {"kxy": 3.0e4, "kyx": 1.5e4}),
    "support_anisotropy": ({"supports": CLAMPS},
                           {"scale_shaft_1_x": 0.6, "scale_shaft_1_y": 1.0,
                            "scale_shaft_2_x": 1.0, "scale_shaft_2_y": 1.5}),
    # the run-out of a rotor stopped at angle 0: r cos(p) on x, r cos(p - 90 deg) on y, the
    # same on both sensor sets and at both bias currents
    "sensor_offset": ({"runout": RUNOUT}, {
        f"offset_{s}_{pl}{r['end']}": r["amplitude"] * np.cos(np.radians(
            r["phase"] - (0.0 if pl == "x" else 90.0)))
        for r in RUNOUT for pl in ("x", "y") for s in ("int", "ext")}),
}
ROTATING = {
    "rotor_runout": ({"runout": RUNOUT},
                     {"amplitude_1": 1.5e-5, "phase_1": 40.0, "amplitude_2": 1.0e-5,
                      "phase_2": -110.0}),
    "aero_load": ({"aero": [{"node": "R7", "coefficient": 1.0e-3, "angle": 90}]},
                  {"coefficient": 1.0e-3, "angle": 90.0}),
}


@pytest.fixture(scope="module")
def eccentric_cli(nominal, tmp_path_factory, thesis_model_h5):
    """CASES["bearing_eccentricity"] diagnosed once through `rotor diagnose --json`: the
    build's model artifact (conftest's session `rotor build` of thesis_rig.yaml) and the two
    records written to HDF5 and read back by the CLI.
    Returns (folder, model path, record paths, CLI result, the Diagnosis that the CLI's call
    of :func:`rotorcli.diagnose.stage.run` returned). The same inputs as the in-process
    ``run(model, records(rig, truth))`` (the artifact holds the assembled matrices, the
    records round-trip exactly), so test_one_undeclared_effect_found checks that Diagnosis
    and test_cli_writes_artifact_and_json the artifact and JSON of the same run."""
    from typer.testing import CliRunner

    from rotorcli.cli import app
    from rotorcli.diagnose import stage
    from rotorcli.records import write_record

    rig, _, _ = nominal
    tmp = tmp_path_factory.mktemp("diagnose_cli")
    mpath = thesis_model_copy(thesis_model_h5, tmp)
    paths = []
    for i, rec in enumerate(records(rig, CASES["bearing_eccentricity"][0])):
        p = tmp / f"rec{i}.h5"
        write_record(p, rec, {})
        paths.append(str(p))
    out = tmp / "diag.h5"
    seen = []

    def spy(*args, **kwargs):
        d = run(*args, **kwargs)
        seen.append(d)
        return d

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(stage, "run", spy)
        res = CliRunner().invoke(app, ["diagnose", str(mpath), *paths, "-o", str(out),
                                       "--json"])
    assert res.exit_code == 0, res.output
    assert len(seen) == 1
    return tmp, mpath, paths, res, seen[0]


@pytest.mark.parametrize("name", list(CASES) + list(ROTATING))
@pytest.mark.slow
def test_one_undeclared_effect_found(nominal, name, request):
    rig, text, model = nominal
    if name in ROTATING:
        truth, expect = ROTATING[name]
        d = run(model, rotating_records(rig, truth), rig_text=text)
    elif name == "bearing_eccentricity":  # the same run as the CLI test's: computed once
        expect = CASES[name][1]
        d = request.getfixturevalue("eccentric_cli")[-1]
    else:
        truth, expect = CASES[name]
        d = run(model, records(rig, truth), rig_text=text)
    s = summary(d)
    assert s["candidates"][0]["name"] == name
    assert s["chosen"][0] == name
    got = params(d, name)
    for k, v in expect.items():
        assert got[k] == pytest.approx(v, rel=0.10), (k, got[k], v)
    assert halved(s, [name])
    assert d.reasons[name]


PAIRS = {
    "scale+eccentricity": ({"sensors": {"external": {"noise": 0.1e-6, "scale": EXT}},
                            "bearings": {"eccentricity": ECC}},
                           ("external_sensor_scale", "bearing_eccentricity")),
    "delay+eccentricity": ({"amplifier": {"delay_s": 3.0e-4}, "bearings": {"eccentricity": ECC}},
                           ("loop_delay", "bearing_eccentricity")),
}


@pytest.mark.parametrize("pair", list(PAIRS))
@pytest.mark.slow
def test_two_undeclared_effects_found(nominal, pair):
    """Two undeclared effects at once: both chosen, each one's parameters within 10%."""
    rig, text, model = nominal
    truth, names = PAIRS[pair]
    d = run(model, records(rig, truth), rig_text=text)
    s = summary(d)
    assert set(s["chosen"][:2]) == set(names)
    single = {**CASES}
    for name in names:
        got = params(d, name)
        for k, v in single[name][1].items():
            assert got[k] == pytest.approx(v, rel=0.10), (name, k, got[k], v)
    assert halved(s, names)


@pytest.mark.parametrize("kind", ["prbs", "rotating"])
def test_noise_only_adds_nothing(nominal, kind):
    rig, text, model = nominal
    recs = records(rig, {}) if kind == "prbs" else rotating_records(rig, {})
    d = run(model, recs, rig_text=text)
    s = summary(d)
    assert s["chosen"] == []
    assert s["consistent_with_noise"]
    assert "consistent with noise" in s["verdict"]
    assert not any(c["significant"] for c in s["candidates"])


def test_dead_and_roundoff_channels_in_a_record(nominal):
    """PRBS on the x axes only of the noise-free rig: the y channels are structurally zero
    (exact zeros measured, ~1e-18 m predicted); one is then given round-off (1e-12 m plus a
    1e-12 m constant). Their NRMSE, fit weight, scale evidence and DC offset must not come
    from dividing round-off by round-off: NRMSE <= 2e-4 (was ~1e282 / ~1), weights at most 1e3
    x the live channels' (was 1e7 x), gain 1 (was 0), no DC offset reported (was one)."""
    from rotorcli.diagnose import rank, stage
    from rotorcli.diagnose.residual import Context, signatures

    rig, text, model = nominal
    r = rig.model_copy(update={"truth": {}})
    rec = measure(r, parse_truth(r), MeasureOptions(
        test="prbs", duration_s=1.0, sample_rate_hz=2000.0, seed=1, bias_current_a=3.0,
        amplitude_a=0.05, axes=["x1", "x2"]))
    rng = np.random.default_rng(0)
    rec.internal[:, 1] = 1e-12 * (1.0 + rng.standard_normal(rec.n))  # round-off, with a mean
    ctx = Context(model=model, records=[rec], rig_text=text)
    y = ctx.measured(0)
    rms = np.sqrt(np.mean(y**2, 0))
    dead = rms < 1e-9
    assert dead.tolist() == [False, True] * 4 and rms[1] > 0
    base = rank.baseline(ctx)
    err = np.array(stage.errors(ctx, base)[0]["nrmse"])
    assert err[~dead].max() < 0.01 and err[dead].max() < 1e-3
    # the live channels' NRMSE is their own, unchanged
    own = np.sqrt(np.mean(base.residuals[0] ** 2, 0)) / np.where(dead, 1.0, rms)
    assert np.allclose(err[~dead], own[~dead], rtol=1e-12)
    w = rank.weights(ctx)[0]
    assert np.all(np.isfinite(w)) and w.max() <= 1e3 / rms.max() * (1 + 1e-12)
    sig = signatures(ctx, base.residuals, base.preds)
    rs = sig["records"][0]
    assert np.allclose(rs["nrmse"], err)
    gain = np.array(rs["gain_measured_over_model"])
    assert np.all(gain[dead] == 1.0) and np.allclose(gain[~dead], 1.0, atol=0.01)
    assert not [u for u in stage._unexplained(ctx, sig) if u["kind"] == "DC offset"]


def test_effect_outside_library_is_unexplained(nominal):
    """A narrowband disturbance at 233 Hz (no model mode, not coherent with the input) on
    one external sensor, e.g. a loose sensor mount ringing: reported, not misattributed."""
    rig, text, model = nominal
    recs = records(rig, {})
    for rec in recs:
        rec.external[:, 0] += 2.0e-6 * np.sin(2 * np.pi * 233.0 * rec.time + 0.3)
    d = run(model, recs, rig_text=text)
    s = summary(d)
    assert s["chosen"] == []
    assert not s["consistent_with_noise"]
    hits = [u for u in s["unexplained"] if u["kind"] == "narrowband residual"]
    assert hits
    assert {u["channel"] for u in hits} == {"external_x1"}
    assert hits[0]["frequency_hz"] == pytest.approx(233.0, abs=4.0)
    assert "not speed-locked" in hits[0]["signature"]


@pytest.mark.slow
def test_cli_writes_artifact_and_json(eccentric_cli):
    from typer.testing import CliRunner

    from rotorcli.artifacts import Artifact
    from rotorcli.cli import app

    tmp_path, mpath, paths, res, _ = eccentric_cli
    out = tmp_path / "diag.h5"
    js = json.loads(res.output.strip().splitlines()[-1])
    for k in ("candidates", "chosen", "error_before", "error_after", "unexplained"):
        assert k in js
    assert js["chosen"] == ["bearing_eccentricity"]
    assert {"name", "score", "error_after", "added_params"} <= set(js["candidates"][0])
    assert (tmp_path / "diag_residual_spectra.png").stat().st_size > 1000
    with Artifact(out, "rotor-diagnosis") as art:
        assert "matrices" in art.f and "augmentation" in art.f
        assert json.loads(art.f["augmentation"].attrs["effects"]) == ["bearing_eccentricity"]
        v = art.array("augmentation/bearing_eccentricity/eccentricity_x1")
        assert float(v) == pytest.approx(ECC["x1"], rel=0.1)
        assert art.f["augmentation/bearing_eccentricity/eccentricity_x1"].attrs["sd"] > 0
        assert art.array("diagnosis/spectra/record_0/before").shape[1] == 8

    # bad input: a missing record, a model passed as a record, a record passed as the model
    r = CliRunner().invoke(app, ["diagnose", str(mpath), str(tmp_path / "nope.h5"),
                                 "-o", str(tmp_path / "x.h5")])
    assert r.exit_code == 2
    r = CliRunner().invoke(app, ["diagnose", str(mpath), str(mpath), "-o",
                                 str(tmp_path / "x.h5")])
    assert r.exit_code == 2
    r = CliRunner().invoke(app, ["diagnose", paths[0], paths[0], "-o", str(tmp_path / "x.h5"),
                                 "--json"])
    assert r.exit_code == 2
    assert json.loads(r.output.strip().splitlines()[-1])["exit_code"] == 2


@pytest.mark.parametrize("delay", [0.0, 3.0e-4])
@pytest.mark.slow
def test_bearing_nonlinearity_at_the_thesis_amplitude(nominal, delay):
    """At the thesis's 0.2 A PRBS the linearised model (eq. 5.12) misses the bearings' own
    nonlinearity by 23 % NRMSE, which used to be read as a loop delay. The prediction now
    carries eq. 5.9's cubic part (residual.nonlinear_response): on the nominal rig nothing is
    added (what is left, 1.6 %, is below the 1 % floor an effect must clear), and a real
    0.3 ms delay is still found, within 10 %, with the error down by half."""
    from rotorcli.diagnose.residual import Context, nonlinear_response

    rig, text, model = nominal
    t = {"sensors": dict(NOISE)}
    if delay:
        t["amplifier"] = {"delay_s": delay}
    r = rig.model_copy(update={"truth": t})
    tr = parse_truth(r)
    recs = [measure(r, tr, MeasureOptions(test="prbs", duration_s=1.5, sample_rate_hz=2000.0,
                                          seed=s, bias_current_a=b, amplitude_a=0.2))
            for s, b in ((1, 3.0), (2, 2.0))]
    d = run(model, recs, rig_text=text)
    s = summary(d)
    if not delay:
        assert s["chosen"] == [] and s["error_before"] < 0.03
        # the cubic term is what took the error from ~0.23 down: without it, far larger
        ctx = Context(model=model, records=recs, rig_text=text)
        y3 = nonlinear_response(ctx, 0)
        assert np.sqrt(np.mean(y3**2)) > 5 * s["error_before"] * np.sqrt(
            np.mean(ctx.measured(0) ** 2))
    else:
        assert s["chosen"][0] == "loop_delay"
        assert params(d, "loop_delay")["delay_s"] == pytest.approx(delay, rel=0.10)
        assert s["error_after"] <= 0.5 * s["error_before"]


def test_record_too_short_for_the_frf_ratio_is_refused(nominal):
    """(issue 23) A PRBS record with fewer Welch segments than current axes made S_uu singular
    (a LinAlgError traceback): refused as bad input, with the length it needs; one just long
    enough passes."""
    from rotorcli.diagnose.residual import NPERSEG, check_records, min_samples
    from rotorcli.errors import InputError

    rig, _, model = nominal
    tr = parse_truth(rig)
    need = min_samples(len(model.axes))
    assert need == NPERSEG + 4 * NPERSEG // 2  # 4 current axes: 5 half-overlapping segments

    def rec(n):
        return measure(rig, tr, MeasureOptions(test="prbs", duration_s=n / 2000.0,
                                               sample_rate_hz=2000.0, seed=1,
                                               amplitude_a=0.05))

    with pytest.raises(InputError) as exc:
        check_records(model, [rec(1200)])
    assert "/time" in str(exc.value) and str(need) in str(exc.value)
    check_records(model, [rec(need)])
