"""A run whose check fails (exit 1) never replaces a good artifact (issue 14, item 6).

Every stage that can exit 1 is run over a good artifact of its own, with inputs that fail
its check. When the computation produced a result (a controller that fails verification, an
identification that did not converge), the result goes to ``<stem>.failed.h5`` (the stage's
other outputs to their own .failed names), a valid artifact of the same format. When the
computation stopped without a result (H-inf past its timeout, balanced truncation of a
structure with too many unstable states, a re-identification that did not converge, a
diverged simulation), nothing is written. Either way the good files are byte-identical
(sha256 before and after) and the message says where the result went.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import h5py
import pytest
from conftest import thesis_model_copy
from test_reduce import toy_text
from typer.testing import CliRunner

from rotorcli.artifacts import Artifact, atomic_paths, failed_path
from rotorcli.cli import app

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
TRUTH = CONFIGS / "thesis_rig_truth.yaml"
STEP = ["--speed-step", "75"]  # verification at 0, 75, 150 Hz
runner = CliRunner()

PARAMS = """basis_max_hz: 2500
frequency: {{f_min_hz: 5, f_max_hz: 450, segment_s: 0.5}}
{extra}stages:
  - {{domain: time}}
parameters:
  - {{name: kn_x1, kind: bearing_kn, axes: [x1]}}
  - {{name: ki_x1, kind: bearing_ki, axes: [x1]}}
"""
# at most one residual evaluation: least_squares stops with status 0 (not converged)
NOT_CONVERGING = PARAMS.format(extra="max_nfev: 1\n")


def _run(args: list) -> object:
    return runner.invoke(app, [str(a) for a in args])


def _sha(paths: list[Path]) -> dict[Path, str]:
    return {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in paths}


def _last_json(result) -> dict:
    return json.loads(result.stdout.strip().splitlines()[-1])


def _good(args: list, outputs: list[Path]) -> dict[Path, str]:
    """Run a stage that must pass; the sha256 of its outputs."""
    r = _run(args)
    assert r.exit_code == 0, r.output
    return _sha(outputs)


def _assert_failed_kept(result, good: dict[Path, str]) -> None:
    """Exit 1, every good file byte-identical, the message naming the first one kept."""
    assert result.exit_code == 1, result.output
    assert _sha(list(good)) == good
    assert f"{next(iter(good))} left unchanged" in result.output


def _assert_no_result(result, good: dict[Path, str]) -> None:
    _assert_failed_kept(result, good)
    assert "no result to write" in result.output
    for p in good:
        assert not failed_path(p).exists()
    _assert_no_temporaries(next(iter(good)).parent)


def _assert_no_temporaries(folder: Path) -> None:
    assert not [p.name for p in folder.iterdir() if p.name.startswith(".")]


@pytest.fixture(scope="module")
def work(tmp_path_factory, thesis_model_h5) -> Path:
    """A folder with the thesis rig's model.h5 (conftest's session build, copied)."""
    d = tmp_path_factory.mktemp("failed_runs")
    thesis_model_copy(thesis_model_h5, d)
    return d


def _controller(path: Path):
    from rotorcli.synth import load_controller

    return load_controller(path, force=True)


def _assert_refused_unforced(path: Path) -> None:
    from rotorcli.errors import InputError
    from rotorcli.synth import load_controller

    with pytest.raises(InputError, match="failed verification"):
        load_controller(path)


# ------------------------------------------------------------------------------------------
# synth: the controller is the result; verification is the check


def test_synth_pd_destabilising_gains(work, tmp_path):
    """kd < 0: negative damping, the closed loop is unstable at every speed."""
    out = tmp_path / "pd.h5"
    good = _good(["synth", "pd", work / "model.h5", "-o", out, *STEP], [out])
    r = _run(["synth", "pd", work / "model.h5", "-o", out, "--kd", "-20", *STEP, "--json"])
    _assert_failed_kept(r, good)
    bad = failed_path(out)
    assert bad.name == "pd.failed.h5" and str(bad) in r.output
    js = _last_json(r)
    assert js["exit_code"] == 1 and js["output"] == str(bad) and js["verified"] is False
    c = _controller(bad)
    assert c.kind == "pd" and not c.verified
    with h5py.File(bad, "r") as f:
        assert not f["verification/stable_continuous"][()].any()
        assert "continuous closed loop unstable" in str(f.attrs["reasons"])
        assert "continuous closed loop unstable" in str(f.attrs["check_failed"])
    with h5py.File(out, "r") as f:
        assert f["verification/stable_continuous"][()].all()
        assert "check_failed" not in f.attrs
    _assert_refused_unforced(bad)
    assert _controller(out).verified


@pytest.mark.slow
def test_synth_hinf_too_slow_a_sample_rate_and_a_timeout(work, tmp_path):
    """At 1 kHz the thesis design's one-sample delay destabilises the sampled loop (the
    continuous design is fine): a result that fails verification (the thesis's weights:
    the default ones, derived from the plant, move freqsep with the sample rate and pass).
    A 0.05 s timeout stops the gamma search before any controller exists: no result."""
    out = tmp_path / "hinf.h5"
    good = _good(["synth", "hinf", work / "model.h5", "-o", out, *STEP], [out])
    r = _run(["synth", "hinf", work / "model.h5", "-o", out, "--timeout", "0.05", *STEP])
    _assert_no_result(r, good)
    assert "did not finish within 0.05 s" in r.output

    r = _run(["synth", "hinf", work / "model.h5", "-o", out, "--sample-rate", "1000", *STEP,
              "--weights", CONFIGS / "thesis_rig_weights.yaml"])
    _assert_failed_kept(r, good)
    bad = failed_path(out)
    c = _controller(bad)
    assert c.kind == "hinf" and not c.verified
    assert c.Kd.dt == pytest.approx(1e-3) and _controller(out).Kd.dt == pytest.approx(1e-4)
    with h5py.File(bad, "r") as f:
        assert "sampled loop" in str(f.attrs["reasons"])
    _assert_refused_unforced(bad)


@pytest.mark.slow
def test_synth_mixsyn_sensitivity_beyond_the_accepted_zone(work, tmp_path):
    """Controller 1's sensitivity peak is in ISO 14839-3 zone D: accepted with --max-zone D,
    a failed verification at the default zone B."""
    out = tmp_path / "mixsyn.h5"
    good = _good(["synth", "mixsyn", work / "model.h5", "-o", out, "--max-zone", "D", *STEP],
                 [out])
    r = _run(["synth", "mixsyn", work / "model.h5", "-o", out, *STEP])
    _assert_failed_kept(r, good)
    bad = failed_path(out)
    c = _controller(bad)
    assert c.kind == "mixsyn" and not c.verified and _controller(out).verified
    with h5py.File(bad, "r") as f:
        assert "zone D, worse than the accepted zone B" in str(f.attrs["reasons"])


# ------------------------------------------------------------------------------------------
# identify: three outputs, all to the .failed names or none


@pytest.fixture(scope="module")
def prbs(work) -> Path:
    rec = work / "prbs.h5"
    r = _run(["measure", TRUTH, "--test", "prbs", "--seed", "21", "--duration", "0.5",
              "--amplitude", "0.02", "--sample-rate", "4000", "--control-rate", "8000",
              "-o", rec])
    assert r.exit_code == 0, r.output
    return rec


def _identify(work, prbs, params: str, out: Path):
    p = out.with_suffix(".yaml")
    p.write_text(params)
    return _run(["identify", work / "model.h5", prbs, "--params", p, "-o", out, "--json"])


def test_identify_not_converged(work, prbs, tmp_path):
    out = tmp_path / "identified.h5"
    outputs = [out, tmp_path / "identified.reduced.h5", tmp_path / "identified.fit.png"]
    r = _identify(work, prbs, PARAMS.format(extra=""), out)
    assert r.exit_code == 0, r.output
    good = _sha(outputs)
    r = _identify(work, prbs, NOT_CONVERGING, out)
    _assert_failed_kept(r, good)
    assert "did not converge" in r.output
    bad = [failed_path(p) for p in outputs]
    assert [p.name for p in bad] == ["identified.failed.h5", "identified.reduced.failed.h5",
                                     "identified.fit.failed.png"]
    js = _last_json(r)
    assert js["exit_code"] == 1 and js["output"] == str(bad[0])
    assert js["reduced"] == str(bad[1]) and js["figures"] == [str(bad[2])]
    with Artifact(bad[0], "rotor-model") as art:
        assert "did not converge" in art.attrs()["check_failed"]
        assert int(art.f["identification/stages/1"].attrs["nfev"]) == 1  # the unconverged fit
        assert art.array("identification/factor").shape == (2,)
    with Artifact(out, "rotor-model") as art:
        assert "check_failed" not in art.attrs()
        assert int(art.f["identification/stages/1"].attrs["nfev"]) > 1
    from rotorcli.reduce import load_reduced

    with Artifact(bad[1], "rotor-reduced") as art:
        assert load_reduced(art).states > 0 and "check_failed" in art.attrs()
    assert bad[2].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    _assert_no_temporaries(tmp_path)


def test_identify_writes_all_outputs_or_none(work, prbs, tmp_path, monkeypatch):
    """A write that breaks after the first output was written leaves neither in place."""
    import rotorcli.reduce

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(rotorcli.reduce, "write_reduced", broken)
    out = tmp_path / "identified.h5"
    r = _identify(work, prbs, NOT_CONVERGING, out)
    assert isinstance(r.exception, OSError)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["identified.yaml"]


def test_atomic_paths_all_or_none(tmp_path):
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    a.write_bytes(b"good a")
    with pytest.raises(RuntimeError), atomic_paths([a, b]) as (ta, tb):
        ta.write_bytes(b"new a")
        tb.write_bytes(b"half of b")
        raise RuntimeError("second writer failed")
    assert a.read_bytes() == b"good a" and not b.exists()
    _assert_no_temporaries(tmp_path)
    with atomic_paths([a, b]) as (ta, tb):
        ta.write_bytes(b"new a")
        tb.write_bytes(b"new b")
    assert (a.read_bytes(), b.read_bytes()) == (b"new a", b"new b")
    _assert_no_temporaries(tmp_path)


# ------------------------------------------------------------------------------------------
# reduce: balanced truncation cannot keep fewer states than the unstable part

CIRCULATORY = "".join(f"  - {{node: {n}, kxy: 1.0e+7, kyx: -1.0e+7}}\n"
                      for n in ("R2", "R3", "R4", "S2", "T2"))


def test_reduce_balanced_below_the_unstable_part(tmp_path):
    """Circulatory cross-coupled supports (kxy = -kyx = 1e7 N/m) destabilise 8 states of the
    structure; a cut-off of 400 Hz keeps 4: balanced truncation cannot reduce it (exit 1)
    and there is no reduced model to keep. At 2000 Hz it can."""
    cfg = tmp_path / "circulatory.yaml"
    cfg.write_text(toy_text().replace("supports:\n", "supports:\n" + CIRCULATORY))
    model, out = tmp_path / "model.h5", tmp_path / "reduced.h5"
    assert _run(["build", cfg, "-o", model]).exit_code == 0
    outputs = [out, tmp_path / "reduced.sv.png", tmp_path / "reduced.step.png"]
    good = _good(["reduce", model, "-o", out, "--method", "balanced", "--cutoff-hz", "2000"],
                 outputs)
    with Artifact(out, "rotor-reduced") as art:
        assert int(art.attrs()["n_unstable"]) == 8
    r = _run(["reduce", model, "-o", out, "--method", "balanced", "--cutoff-hz", "400"])
    _assert_no_result(r, good)
    assert "8 unstable or marginal states, not fewer than the order 4" in r.output


# ------------------------------------------------------------------------------------------
# diagnose: the re-identification with the found effect does not converge

ECCENTRIC = """
truth:
  sensors: {internal: {noise: 1.0e-7}, external: {noise: 1.0e-7}}
  bearings: {eccentricity: {x1: 1.0e-5, y1: -6.0e-6, x2: -5.0e-6, y2: 8.0e-6}}
"""


@pytest.mark.slow
def test_diagnose_reidentification_not_converged(work, tmp_path):
    truth = tmp_path / "eccentric.yaml"
    truth.write_text((CONFIGS / "thesis_rig.yaml").read_text() + ECCENTRIC)
    rec = tmp_path / "prbs.h5"
    r = _run(["measure", truth, "--test", "prbs", "--seed", "1", "--duration", "1.0",
              "--amplitude", "0.05", "--sample-rate", "2000", "-o", rec])
    assert r.exit_code == 0, r.output
    out = tmp_path / "diagnosed.h5"
    good = _good(["diagnose", work / "model.h5", rec, "-o", out, "--no-figures",
                  "--no-reidentify"], [out])
    with Artifact(out, "rotor-diagnosis") as art:
        assert json.loads(art.f["augmentation"].attrs["effects"]) == ["bearing_eccentricity"]
    params = tmp_path / "params.yaml"
    params.write_text(NOT_CONVERGING)
    r = _run(["diagnose", work / "model.h5", rec, "-o", out, "--no-figures",
              "--params", params, "--json"])
    _assert_no_result(r, good)
    assert "did not converge" in r.output and _last_json(r)["exit_code"] == 1


# ------------------------------------------------------------------------------------------
# measure, rundown, bias-study: the simulation diverges (the engine's step choice keeps every
# real input stable, so the kernel is made to report a non-finite state at step 10)


def _diverge(monkeypatch) -> None:
    from rotorcli.sim import kernel

    monkeypatch.setattr(kernel, "run", lambda *args, **kwargs: 10)


SIM_STAGES = {
    "measure": ["measure", TRUTH, "--test", "impulse", "--duration", "0.2"],
    "rundown": ["rundown", "{model}", "--top-speed", "20", "--end-speed",
                "10", "--profile", "ramp:20", "--sample-rate", "1000", "--no-figures",
                "--unbalance", "R5:0.001:0.04:0"],
    "bias-study": ["bias-study", TRUTH, "--currents", "3", "--duration", "0.5"],
}


@pytest.mark.parametrize("stage", sorted(SIM_STAGES))
def test_simulation_diverged(stage, work, tmp_path, monkeypatch):
    args = [a.format(model=work / "model.h5") for a in map(str, SIM_STAGES[stage])]
    out = tmp_path / f"{stage}.h5"
    good = _good([*args, "-o", out], [out])
    _diverge(monkeypatch)
    r = _run([*args, "-o", out])
    _assert_no_result(r, good)
    assert "the simulation diverged at t = " in r.output
