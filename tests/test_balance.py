"""Influence-coefficient balancing (Section 6.5.2, eq. 6.20-6.28) on a linear virtual rig.

Records are synthesised from the model's own steady unbalance response (eq. 3.20) at the
external sensors, plus a synchronous run-out and sensor noise, so the hidden unbalance is
known exactly and the balancing math is tested on its own.
"""

from __future__ import annotations

import numpy as np
import pytest

from rotorcli.balance import (
    best_trial_angle,
    influence_balance,
    iso_grade,
    runs_from_records,
)
from rotorcli.errors import InputError
from rotorcli.fe.response import unbalance_response
from rotorcli.records import Record

FS = 5000.0
RUNOUT = np.array([8e-6, 8e-6 * -1j, 5e-6 * np.exp(0.6j), -5e-6j * np.exp(0.6j)])


def make_record(model, speed_hz, unbalances, rng, trial=None, noise=0.3e-6, seconds=1.0):
    """A balance record: 1x response of `unbalances` [(node, m e, deg)] + run-out + noise."""
    t = np.arange(int(seconds * FS)) / FS
    Q = unbalance_response(model, np.array([speed_hz]), unbalances)[0]
    R = model.C_external @ Q + RUNOUT
    th = 2 * np.pi * speed_hz * t
    x = np.real(R[None, :] * np.exp(1j * th)[:, None]) + noise * rng.standard_normal((len(t), 4))
    tr = trial or {"trial_mass_kg": 0.0, "trial_radius_m": 0.0, "trial_angle_deg": 0.0,
                   "trial_plane": ""}
    return Record("balance", FS, 3.0, list(model.external_axes), t, np.zeros((len(t), 4)),
                  np.zeros((len(t), 4)), x, np.full(len(t), speed_hz), trial=tr,
                  path=f"<{tr['trial_plane'] or 'asis'}-{tr['trial_angle_deg']}>")


def trial(mass, radius, angle, plane):
    return {"trial_mass_kg": mass, "trial_radius_m": radius, "trial_angle_deg": angle,
            "trial_plane": plane}


def response_1x(model, speed, unbalances):
    if not unbalances:
        return np.zeros(4)
    return model.C_external @ unbalance_response(model, np.array([speed]), unbalances)[0]


def test_single_plane_recovers_hidden_unbalance_and_cuts_1x_by_80_percent(thesis_rig):
    _, model = thesis_rig
    rng = np.random.default_rng(1)
    hidden = [("R5", 3e-3 * 0.04, 70.0)]  # 3 g at 40 mm, 70 deg
    recs = [make_record(model, 39.0, hidden, rng),
            make_record(model, 39.0, hidden + [("R5", 5e-3 * 0.04, 0.0)], rng,
                        trial(5e-3, 0.04, 0.0, "R5")),
            make_record(model, 2.0, hidden, rng)]  # slow roll: run-out dominates
    runs = runs_from_records(recs[:2])
    slow = runs_from_records(recs[2:])[0]
    res = influence_balance(runs, slow_roll=slow)
    assert res.planes == ["R5"]
    assert res.correction_mass_kg[0] == pytest.approx(3e-3, rel=0.10)
    angle_err = (res.correction_angle_deg[0] - 250.0 + 180) % 360 - 180
    assert abs(angle_err) < 10.0
    # apply the correction in the truth: the 1x response at the external sensors falls >= 80%
    corr = [("R5", res.correction_mass_kg[0] * res.correction_radius_m[0],
             res.correction_angle_deg[0])]
    before = np.linalg.norm(response_1x(model, 39.0, hidden))
    after = np.linalg.norm(response_1x(model, 39.0, hidden + corr))
    assert after < 0.2 * before
    assert res.predicted_reduction > 0.8


def test_two_plane_with_three_runs(thesis_rig):
    _, model = thesis_rig
    rng = np.random.default_rng(2)
    hidden = [("R5", 4e-3 * 0.04, 30.0), ("R9", 2e-3 * 0.04, 200.0)]
    recs = [make_record(model, 39.0, hidden, rng),
            make_record(model, 39.0, hidden + [("R5", 5e-3 * 0.04, 90.0)], rng,
                        trial(5e-3, 0.04, 90.0, "R5")),
            make_record(model, 39.0, hidden + [("R9", 5e-3 * 0.04, 0.0)], rng,
                        trial(5e-3, 0.04, 0.0, "R9"))]
    slow = runs_from_records([make_record(model, 2.0, hidden, rng)])[0]
    res = influence_balance(runs_from_records(recs), slow_roll=slow)
    assert res.planes == ["R5", "R9"]
    np.testing.assert_allclose(res.correction_mass_kg, [4e-3, 2e-3], rtol=0.10)
    for got, want in zip(res.correction_angle_deg, [210.0, 20.0], strict=True):
        assert abs((got - want + 180) % 360 - 180) < 10.0
    corr = [(p, m * r, a) for p, m, r, a in zip(res.planes, res.correction_mass_kg,
                                                 res.correction_radius_m,
                                                 res.correction_angle_deg, strict=True)]
    before = np.linalg.norm(response_1x(model, 39.0, hidden))
    after = np.linalg.norm(response_1x(model, 39.0, hidden + corr))
    assert after < 0.2 * before


def test_without_slow_roll_runout_biases_the_answer(thesis_rig):
    """Run-out dominates small orbits (Figure 6.14): ignoring it moves the estimate."""
    _, model = thesis_rig
    rng = np.random.default_rng(3)
    hidden = [("R5", 1e-3 * 0.04, 70.0)]
    recs = [make_record(model, 39.0, hidden, rng, noise=0.0),
            make_record(model, 39.0, hidden + [("R5", 5e-3 * 0.04, 0.0)], rng,
                        trial(5e-3, 0.04, 0.0, "R5"), noise=0.0)]
    slow = runs_from_records([make_record(model, 2.0, hidden, rng, noise=0.0)])[0]
    with_sr = influence_balance(runs_from_records(recs), slow_roll=slow)
    without = influence_balance(runs_from_records(recs))
    assert with_sr.correction_mass_kg[0] == pytest.approx(1e-3, rel=0.05)
    assert abs(without.correction_mass_kg[0] - 1e-3) > 0.2e-3


def test_experimental_best_angle_figure_6_14(thesis_rig):
    """5 g at several angles at 39 Hz: the best angle is the one opposite the unbalance."""
    _, model = thesis_rig
    rng = np.random.default_rng(4)
    hidden = [("R5", 5e-3 * 0.04, 60.0)]
    recs = [make_record(model, 39.0, hidden + [("R5", 5e-3 * 0.04, a)], rng,
                        trial(5e-3, 0.04, a, "R5")) for a in range(0, 360, 60)]
    best, table = best_trial_angle(runs_from_records(recs))
    assert best == 240.0
    assert len(table) == 6


def test_iso_21940_grade():
    # 1 kg rotor, 100 Hz max: e = U/M; G = e * 2 pi n * 1000 mm/s
    value, grade = iso_grade(1e-6, 1.0, 100.0)  # 1 g mm on 1 kg = 1 um
    assert value == pytest.approx(2 * np.pi * 100 * 1e-3)
    assert grade == "G 1"


def test_bad_balance_inputs(thesis_rig):
    _, model = thesis_rig
    rng = np.random.default_rng(5)
    asis = make_record(model, 39.0, [], rng)
    with pytest.raises(InputError, match="no run with a trial mass"):
        influence_balance(runs_from_records([asis]))
    other = make_record(model, 45.0, [("R5", 2e-4, 0.0)], rng, trial(5e-3, 0.04, 0.0, "R5"))
    with pytest.raises(InputError, match="must share one speed"):
        influence_balance(runs_from_records([asis, other]))
    nospeed = make_record(model, 39.0, [], rng)
    nospeed.speed = None
    with pytest.raises(InputError, match="/speed is missing"):
        runs_from_records([nospeed])


def test_cli_balance_end_to_end(thesis_rig, tmp_path):
    """`rotor balance` on written records: JSON keys, the correction, exit 2 on bad input."""
    import json

    from typer.testing import CliRunner

    from rotorcli.artifacts import provenance
    from rotorcli.cli import app
    from rotorcli.records import write_record

    rig, model = thesis_rig
    rng = np.random.default_rng(6)
    hidden = [("R5", 3e-3 * 0.04, 120.0)]
    specs = [("asis", 39.0, hidden, None), ("slow", 2.0, hidden, None),
             ("t1", 39.0, hidden + [("R5", 5e-3 * 0.04, 0.0)], trial(5e-3, 0.04, 0.0, "R5"))]
    paths = []
    for name, sp, ub, tr in specs:
        p = tmp_path / f"{name}.h5"
        write_record(p, make_record(model, sp, ub, rng, tr), provenance())
        paths.append(str(p))
    mpath = tmp_path / "model.h5"
    runner = CliRunner()
    from pathlib import Path

    cfg = Path(__file__).resolve().parents[1] / "configs" / "thesis_rig.yaml"
    assert runner.invoke(app, ["build", str(cfg), "-o", str(mpath)]).exit_code == 0
    out = tmp_path / "balance.h5"
    res = runner.invoke(app, ["balance", *paths, "--model", str(mpath), "-o", str(out),
                              "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout.strip().splitlines()[-1])
    assert data["planes"][0]["plane"] == "R5"
    assert data["planes"][0]["correction_mass_kg"] == pytest.approx(3e-3, rel=0.1)
    assert abs((data["planes"][0]["correction_angle_deg"] - 300 + 180) % 360 - 180) < 10
    assert data["predicted_residual_reduction"] > 0.8
    assert data["iso_grade"]["as_is"].startswith("G ")
    assert out.exists()
    # no trial run: exit 2, nothing written
    bad = tmp_path / "bad.h5"
    res = runner.invoke(app, ["balance", paths[0], "-o", str(bad)])
    assert res.exit_code == 2 and "no run with a trial mass" in res.output
    assert not bad.exists()


# --- acceptance on the nonlinear virtual rig (issue 7) -----------------------------------

def _truth_yaml(unbalance: list[tuple[str, float, float]]) -> str:
    """The thesis rig with run-out, sensor noise and a hidden unbalance, nothing else."""
    from pathlib import Path

    rig = (Path(__file__).resolve().parents[1] / "configs" / "thesis_rig.yaml").read_text()
    ub = "\n".join(f"    - {{node: {n}, mass: {m}, radius: 0.04, phase: {p}}}"
                   for n, m, p in unbalance)
    return rig + f"""
truth:
  sensors:
    internal: {{noise: 0.3e-6}}
    external: {{noise: 0.3e-6}}
  runout:
    - {{end: 1, amplitude: 1.2e-5, phase: 35}}
    - {{end: 2, amplitude: 0.8e-5, phase: -60}}
  unbalance:
{ub}
"""


def _measure(runner, app, truth, out, speed, mass=0.0, angle=0.0, plane="R5", seed=1):
    args = ["measure", str(truth), "--test", "balance", "--speed", str(speed), "--seed",
            str(seed), "--duration", "2", "-o", str(out)]
    if mass:
        args += ["--trial-mass", str(mass), "--trial-radius", "0.04", "--trial-angle",
                 str(angle), "--trial-plane", plane]
    res = runner.invoke(app, args + ["--json"])
    assert res.exit_code == 0, res.output
    import json

    assert json.loads(res.stdout.strip().splitlines()[-1])["touchdown"] is False
    return out


def _1x_without_runout(paths):
    from rotorcli.records import read_record

    runs = runs_from_records([read_record(p) for p in paths])
    slow = runs[-1].phasors
    return [np.linalg.norm(r.phasors - slow) for r in runs[:-1]]


@pytest.mark.parametrize("case", ["single", "two-plane"])
def test_virtual_rig_balance_acceptance(tmp_path, case):
    """Issue 7: balance records at 39 Hz from the nonlinear virtual rig (run-out present):
    the correction, applied in the truth, cuts the run-out-compensated 1x response at the
    external sensors by >= 80%; mass within 10%, angle within 10 degrees of the truth."""
    import json

    from typer.testing import CliRunner

    from rotorcli.cli import app

    runner = CliRunner()
    hidden = ([("R5", 0.003, 70.0)] if case == "single"
              else [("R5", 0.003, 70.0), ("R9", 0.002, 300.0)])
    truth = tmp_path / "truth.yaml"
    truth.write_text(_truth_yaml(hidden))
    runs = [_measure(runner, app, truth, tmp_path / "asis.h5", 39.0),
            _measure(runner, app, truth, tmp_path / "t5.h5", 39.0, 0.002, 0.0, "R5", 2)]
    if case == "two-plane":
        runs.append(_measure(runner, app, truth, tmp_path / "t9.h5", 39.0, 0.002, 90.0, "R9", 3))
    slow = _measure(runner, app, truth, tmp_path / "slow.h5", 3.0, seed=4)
    res = runner.invoke(app, ["balance", *map(str, runs), str(slow), "-o",
                              str(tmp_path / "b.h5"), "--json"])
    assert res.exit_code == 0, res.output
    planes = json.loads(res.stdout.strip().splitlines()[-1])["planes"]
    assert [p["plane"] for p in planes] == [n for n, _, _ in hidden]
    for p, (_, m, ang) in zip(planes, hidden, strict=True):
        assert p["correction_mass_kg"] == pytest.approx(m, rel=0.10)
        assert abs((p["correction_angle_deg"] - (ang + 180) + 180) % 360 - 180) < 10
    corrected = tmp_path / "corrected.yaml"
    corrected.write_text(_truth_yaml(hidden + [(p["plane"], p["correction_mass_kg"],
                                                p["correction_angle_deg"]) for p in planes]))
    after = _measure(runner, app, corrected, tmp_path / "after.h5", 39.0)
    slow2 = _measure(runner, app, corrected, tmp_path / "slow2.h5", 3.0, seed=4)
    before_1x = _1x_without_runout([runs[0], slow])[0]
    after_1x = _1x_without_runout([after, slow2])[0]
    assert after_1x < 0.2 * before_1x, (after_1x, before_1x)
