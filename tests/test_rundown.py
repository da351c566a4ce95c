"""`rotor rundown` (issue 9) and `rotor measure --controller`: spin-up / touchdown / coast-down.

Coarse, short runs: spin-up at 5 Hz/s, records at 1 kHz, coast-down stopped early.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from rotorcli.cli import app

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
FAST = ["--profile", "ramp:5", "--sample-rate", "1000"]
runner = CliRunner()


def _run(args: list[str]):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def _json(result) -> dict:
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    d = tmp_path_factory.mktemp("rundown")
    model, pd, hinf = d / "model.h5", d / "pd.h5", d / "hinf.h5"
    for args in (["build", CONFIGS / "thesis_rig.yaml", "-o", model],
                 ["synth", "pd", model, "-o", pd], ["synth", "hinf", model, "-o", hinf]):
        r = _run(args)
        assert r.exit_code == 0, r.output
    return d, model, pd, hinf


@pytest.fixture(scope="module")
def uncontrolled(built):
    d, model, _, _ = built
    out = d / "none.h5"
    r = _run(["rundown", model, "--top-speed", 100, "--end-speed", 30, *FAST,
              "-o", out, "--json"])
    assert r.exit_code == 0, r.output
    return out, _json(r)


def test_profiles():
    from rotorcli.errors import InputError
    from rotorcli.sim import profile as P

    drag = P.parse_drag(P.DEFAULT_DRAG)
    assert P.coast_time(drag, 150.0, 0.0) == pytest.approx(60.0, rel=0.01)
    up = P.parse_spinup("ramp:5")
    assert P.spinup_time(up, drag, 150.0) == pytest.approx(30.0)
    t = np.linspace(0, 40, 401)
    w = P.run_profile(t, up, drag, 10.0)
    assert w[100] == pytest.approx(50.0) and np.all(np.diff(w[101:]) < 0)
    tu = P.parse_spinup("turbine:20:300")
    t150 = P.spinup_time(tu, drag, 150.0)
    assert P.spinup_speed(np.array([t150]), tu, drag)[0] == pytest.approx(150.0)
    for bad in ("ramp", "ramp:-1", "jet:3", "turbine:1:300"):
        with pytest.raises(InputError):
            P.spinup_time(P.parse_spinup(bad), drag, 150.0)


@pytest.mark.slow
def test_uncontrolled_touches_down_near_critical_and_stops_spinup(built, uncontrolled):
    out, s = uncontrolled
    for k in ("controller", "touchdown_speed_hz", "max_speed_reached_hz", "max_current_a",
              "max_rotor_amplitude_m"):
        assert k in s
    assert s["controller"] == "none" and s["max_current_a"] == 0.0
    # coupled rotor mode 43.4 Hz at 3 A; the unbalance is set to reach the clearance on the
    # rising flank; the 5 Hz/s sweep delays the linear peak to ~45 Hz: 35-55 Hz
    assert 35.0 <= s["touchdown_speed_hz"] <= 55.0
    # the touchdown ended the spin-up: nothing faster than the touchdown speed
    assert s["max_speed_reached_hz"] == pytest.approx(s["touchdown_speed_hz"], abs=0.01)
    with h5py.File(out) as f:
        assert f.attrs["format"] == "rotor-rundown" and f.attrs["format_version"] == 1
        assert json.loads(f.attrs["inputs"])[0]["sha256"]
        t = f["series/time"][:]
        sp = f["series/speed_hz"][:]
        cut = f.attrs["cut_time_s"]
        assert cut == pytest.approx(f.attrs["touchdown_time_s"])
        assert np.all(np.diff(sp[t > cut]) <= 0) and sp[-1] == pytest.approx(30.0, abs=0.1)
        ph = f["contacts/phase"][:].astype(str)
        assert ph[0] == "spinup"
        assert f["contacts/time_s"][0] == pytest.approx(cut, abs=1e-3)
        assert f["bands/coastdown/speed_hz"].shape[0] > 5
        assert f["bands/spinup/orbit_external_m"].shape[1:] == (2, 2, 32)
        assert f["unbalance/node"][0].decode() == "R5"
        assert f["calibration"].attrs["scale"] > 0
    for name in ("waterfall", "phase", "axis_x2", "axis_y2"):
        assert (out.parent / f"none_{name}.png").stat().st_size > 1000


@pytest.mark.slow
def test_hinf_same_unbalance_passes_without_touchdown(built, uncontrolled):
    d, model, _, hinf = built
    _, s0 = uncontrolled
    unb = [f"{u['node']}:{u['me_kg_m']}:1:{u['phase_deg']}" for u in s0["unbalance"]]
    r = _run(["rundown", model, "--controller", hinf, "--top-speed", 150, "--end-speed", 140,
              *FAST,
              "--no-figures", *sum((["--unbalance", u] for u in unb), []), "-o", d / "h.h5",
              "--json"])
    assert r.exit_code == 0, r.output
    s = _json(r)
    assert s["controller"] == "hinf" and s["unbalance_source"] == "given"
    assert s["touchdown_speed_hz"] is None and s["contacts"] == 0
    assert s["max_speed_reached_hz"] == pytest.approx(150.0)
    assert 0.0 < s["max_current_a"] <= 0.5  # Section 7.3.4: <= 0.5 A
    assert s["max_rotor_amplitude_m"] < 0.2 * s0["max_rotor_amplitude_m"]
    # issue 17: the summary states this run's numbers, no thesis text
    assert "no touchdown on spin-up" in s["summary"] and "thesis" not in s["summary"]
    assert f"{s['max_current_a']:.3g} A" in s["summary"]


def test_unbalance_declared_used_and_why(uncontrolled):
    """Issue 17 item 3: the calibrated unbalance is the declared one times a stated factor,
    and the summary (printed and stored) says so, with the factor and why."""
    out, s = uncontrolled
    assert s["unbalance_source"] == "calibrated"
    declared = {u["node"]: u["me_kg_m"] for u in s["unbalance_declared"]}
    for u in s["unbalance"]:
        assert u["me_kg_m"] == pytest.approx(declared[u["node"]] * s["unbalance_scale"],
                                             rel=1e-12)
    note = s["unbalance_note"]
    assert f"x {s['unbalance_scale']:.3g}" in note and "declared" in note
    assert "clearance" in note and "--unbalance" in note
    assert note in s["summary"].splitlines()
    with h5py.File(out) as f:
        assert f.attrs["unbalance_note"] == note
        assert f["calibration"].attrs["scale"] == pytest.approx(s["unbalance_scale"])


def test_static_stiffness_of_the_pd_is_its_kp(built):
    """-Ki K(DC) of the synthesised PD on its own model is its proportional gain kp (the PD
    is u = -(kp/ki) y at DC); the net against the bearing's negative stiffness is kp - kn."""
    from rotorcli.artifacts import Artifact
    from rotorcli.fe.model_io import load_model
    from rotorcli.rundown import static_stiffness
    from rotorcli.synth import load_controller

    _, model, pd, _ = built
    with Artifact(model, "rotor-model") as art:
        m = load_model(art)
    with h5py.File(pd) as f:
        kp = float(f["gains"].attrs["kp_n_per_m"])
    st = static_stiffness(m, load_controller(pd))
    assert st["controller_n_per_m"] == pytest.approx([kp] * len(m.axes), rel=1e-6)
    assert st["net_n_per_m"] == pytest.approx(list(kp - m.kn), rel=1e-6)
    assert static_stiffness(m)["net_n_per_m"] == []


def _copy_with(src: Path, dst: Path, attrs: dict | None = None, axes=None) -> Path:
    shutil.copy(src, dst)
    with h5py.File(dst, "a") as f:
        for k, v in (attrs or {}).items():
            f.attrs[k] = v
        if axes is not None:
            del f["controller/axes"]
            f["controller"].create_dataset("axes", data=np.array(axes, dtype=object),
                                           dtype=h5py.string_dtype())
    return dst


def test_bad_inputs_exit_2_and_write_nothing(built):
    d, model, pd, _ = built
    other = _copy_with(pd, d / "other.h5", {"model_states": 12})
    failed = _copy_with(pd, d / "failed.h5", {"verified": False, "reasons": "made up"})
    axes = _copy_with(pd, d / "axes.h5", axes=["x1", "y1", "x3", "y3"])
    out = d / "bad.h5"
    for extra, msg in (([ "--controller", other], "12-state"),
                       (["--controller", failed], "failed verification"),
                       (["--controller", axes], "axes"),
                       (["--top-speed", 200], "speed range"),
                       (["--profile", "ramp:x"], "--profile"),
                       (["--unbalance", "S3:0.001:0.04:0"], "rotor node")):
        r = runner.invoke(app, [str(a) for a in ["rundown", model, *extra, "-o", out]])
        assert r.exit_code == 2, (extra, r.output)
        assert msg in r.output, (msg, r.output)
        assert not out.exists()
    # --force accepts the failed controller (short run)
    r = _run(["rundown", model, "--controller", failed, "--force", "--top-speed", 10,
              "--end-speed", 8, "--unbalance", "R5:0.001:0.04:0", *FAST, "--no-figures",
              "-o", out, "--json"])
    assert r.exit_code == 0, r.output
    assert _json(r)["controller"] == "pd" and out.exists()
    # a given unbalance: one engine run, the spin-up and coast-down, each second once
    s = _json(r)
    assert s["engine_calls"] == 1
    assert s["simulated_s"] == pytest.approx(_recorded_s(out), abs=1e-9)


def _recorded_s(path: Path) -> float:
    """Length s of a run-down's spin-up + coast-down from its attributes (whole control
    periods after the cut)."""
    import math

    from rotorcli.sim import profile as P

    with h5py.File(path) as f:
        at = dict(f.attrs)
    drag = P.parse_drag(str(at["drag"]))
    cut, cut_hz, end, rate = (float(at[k]) for k in ("cut_time_s", "cut_speed_hz", "end_hz",
                                                     "control_rate_hz"))
    coast = P.coast_time(drag, cut_hz, end) if cut_hz > end else 0.0
    return math.ceil((cut + coast) * rate) / rate


def test_engine_work_is_counted_and_nothing_is_simulated_twice(uncontrolled):
    """Issue 21: `--json` and the artifact give the engine's runs and simulated seconds. The
    calibrated uncontrolled run-down is the linear calibration spin-up plus one run (the
    spin-up to the touchdown and the coast-down, which is also the nonlinear check run) when
    the first scale touched down: no detection pass, no separate check run."""
    from rotorcli.sim import profile as P

    out, s = uncontrolled
    with h5py.File(out) as f:
        at = dict(f.attrs)
        steps = int(f["calibration"].attrs["nonlinear_steps"])
        t_end = float(f["series/time"][-1])
    assert s["engine_calls"] == at["engine_calls"] == 2 + steps
    assert at["simulated_s"] == pytest.approx(s["simulated_s"])
    rec = _recorded_s(out)
    assert rec - 1.0 / at["sample_rate_hz"] - 1e-9 <= t_end < rec  # the records end with it
    t_lin = P.spinup_time(P.parse_spinup("ramp:5"), P.parse_drag(P.DEFAULT_DRAG), 100.0)
    if steps == 0:
        assert s["simulated_s"] == pytest.approx(t_lin + rec, abs=1e-9)
    else:
        assert s["simulated_s"] > t_lin + rec


def test_measure_impulse_closed_loop_lowers_rotor_peak(built):
    from rotorcli.records import read_record
    from rotorcli.sim.analysis import impulse_spectrum

    d, _, _, hinf = built
    peaks = {}
    for name, extra in (("open", []), ("hinf", ["--controller", hinf])):
        out = d / f"imp_{name}.h5"
        r = _run(["measure", CONFIGS / "thesis_rig_truth.yaml", "--test", "impulse",
                  "--duration", 1.5, *extra, "-o", out])
        assert r.exit_code == 0, r.output
        rec = read_record(out)
        assert rec.attrs["controller"] == ("none" if name == "open" else "hinf")
        spec = impulse_spectrum(rec, "external", start_s=0.2)
        peaks[name] = max(spec.peak(35.0, 55.0, j)[1] for j in range(4))
    assert peaks["hinf"] < 0.5 * peaks["open"], peaks


def test_measure_sweep_closed_loop_runs(built):
    from rotorcli.records import read_record

    d, _, _, hinf = built
    out = d / "sweep_hinf.h5"
    r = _run(["measure", CONFIGS / "thesis_rig_truth.yaml", "--test", "sweep", "--dwell", 0.2,
              "--sweep-max", 10, "--controller", hinf, "-o", out])
    assert r.exit_code == 0, r.output
    rec = read_record(out)
    assert rec.attrs["controller"] == "hinf" and rec.kind == "sweep"
    # closed loop both bearings stay biased and controlled: bounded, small internal motion
    assert np.all(np.isfinite(rec.internal)) and np.max(np.abs(rec.internal)) < 4e-4


def test_linear_calibration_on_fewer_modes_matches_the_full_basis():
    """Issue 21: the linear calibration spin-up runs on the modes up to 8 x the top speed at
    its record rate (:func:`rotorcli.rundown.calibration_plant`); its peak radial bearing
    displacement and that peak's speed must be those of the full basis at the control rate
    (the previous scheme) within 1e-3 relative and 0.1 Hz."""
    from rotorcli.config import load_rig
    from rotorcli.rundown import (
        RundownOptions,
        calibration_plant,
        contact_pairs,
        linear_calibration,
        plan_truth,
    )
    from rotorcli.sim import profile as P
    from rotorcli.sim.engine import Amplifier, Bearings, Sensors, Touchdown, simulate
    from rotorcli.sim.truth import parse_truth, virtual_rig

    truth = CONFIGS / "thesis_rig_truth.yaml"
    rig, _ = load_rig(truth)
    plan = plan_truth(virtual_rig(rig, parse_truth(rig, str(truth))), 3000.0)
    o = RundownOptions(profile="ramp:5")
    up, drag, top = P.parse_spinup(o.profile), P.parse_drag(o.drag), 100.0
    assert calibration_plant(plan, top, o.f_max_hz).r < plan.plant.r  # fewer modes
    got = linear_calibration(plan, o, up, drag, top)

    lin = Bearings(law="linear", bearing_constant=plan.bearings.bearing_constant,
                   loss_damping=plan.bearings.loss_damping)
    res = simulate(plan.plant, P.spinup_time(up, drag, top), control_rate_hz=1e4,
                   record_rate_hz=1000.0,
                   speed_hz=lambda t: np.minimum(P.spinup_speed(t, up, drag), top),
                   unbalance=plan.pattern, bearings=lin, amplifier=Amplifier(),
                   touchdown=Touchdown(enabled=False), sensors=Sensors(), record_state=True)
    gap = res.eta @ plan.plant.Pb.T
    radial = np.max([np.hypot(gap[:, x], gap[:, y])
                     for x, y, _ in contact_pairs(list(plan.plant.model.axes))], axis=0)
    k = int(np.argmax(radial))
    assert got["pattern_peak_m"] == pytest.approx(radial[k], rel=1e-3)
    assert abs(got["peak_speed_hz"] - res.speed_hz[k]) < 0.1


def test_calibration_reused_from_an_earlier_run_down(built, uncontrolled):
    """Issue 21: `--calibration` takes the calibrated unbalance of an earlier run-down of the
    same rig, model and calibration settings (the uncontrolled one): no calibration runs,
    one engine call; another margin (a calibration setting) is refused, another end speed is
    not one."""
    d, model, pd, _ = built
    out0, s0 = uncontrolled
    out = d / "pd_reused.h5"
    r = _run(["rundown", model, "--controller", pd, "--top-speed", 100, "--end-speed", 90,
              *FAST, "--no-figures", "--calibration", out0, "-o", out, "--json"])
    assert r.exit_code == 0, r.output
    s = _json(r)
    assert s["engine_calls"] == 1 and s["unbalance_source"] == "calibrated"
    assert s["unbalance"] == s0["unbalance"] and s["unbalance_scale"] == s0["unbalance_scale"]
    assert "reused from" in s["unbalance_note"]
    with h5py.File(out) as f:
        assert f["calibration"].attrs["reused_from"] == str(out0)
        assert f.attrs["simulated_s"] == pytest.approx(_recorded_s(out))  # the run-down only
    bad = d / "pd_margin.h5"
    r = _run(["rundown", model, "--controller", pd, "--top-speed", 100, "--end-speed", 90,
              *FAST, "--no-figures", "--margin", 1.5, "--calibration", out0, "-o", bad])
    assert r.exit_code == 2 and "margin" in r.output and not bad.exists(), r.output
