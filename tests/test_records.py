"""The test-record contract: writing, validated reading, CSV import, and the CLI's exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from rotorcli.cli import app
from rotorcli.errors import InputError
from rotorcli.records import Record, check_axes, read_csv, read_record, write_record

ROOT = Path(__file__).resolve().parents[1]
TRUTH = ROOT / "configs" / "thesis_rig_truth.yaml"
AXES = ["x1", "y1", "x2", "y2"]
runner = CliRunner()


def _record(kind: str = "impulse", n: int = 200, fs: float = 1000.0) -> Record:
    rng = np.random.default_rng(0)
    t = np.arange(n) / fs
    return Record(kind=kind, sample_rate_hz=fs, bias_current_a=3.0, axes=list(AXES), time=t,
                  current=rng.normal(size=(n, 4)) * 0.1, internal=rng.normal(size=(n, 4)) * 1e-5,
                  external=rng.normal(size=(n, 4)) * 1e-5, speed=np.full(n, 20.0),
                  rig="thesis_rig", description="test")


def _write(tmp_path: Path, rec: Record, name: str = "r.h5") -> Path:
    p = tmp_path / name
    write_record(p, rec, {"tool_version": "test"})
    return p


def test_roundtrip(tmp_path):
    rec = _record("balance")
    rec.trial = {"trial_mass_kg": 0.005, "trial_radius_m": 0.04, "trial_angle_deg": 30.0,
                 "trial_plane": "R5"}
    p = _write(tmp_path, rec)
    back = read_record(p)
    assert back.kind == "balance" and back.axes == AXES and back.sample_rate_hz == 1000.0
    np.testing.assert_array_equal(back.internal, rec.internal)
    assert back.trial == rec.trial
    check_axes(back, AXES)
    with h5py.File(p) as f:
        assert f.attrs["format"] == "rotor-record" and f.attrs["format_version"] == 1
        for name, units in (("time", "s"), ("current", "A"), ("internal", "m"), ("speed", "Hz")):
            assert f[name].attrs["units"] == units


def _corrupt(path: Path, how: str) -> None:
    with h5py.File(path, "r+") as f:
        if how == "nonuniform":
            t = f["time"][()]
            t[57] += 0.3e-3
            f["time"][...] = t
        elif how == "decreasing":
            t = f["time"][()]
            t[40] = t[38]
            f["time"][...] = t
        elif how == "nan":
            x = f["internal"][()]
            x[123, 2] = np.nan
            f["internal"][...] = x
        elif how == "shape":
            del f["current"]
            f.create_dataset("current", data=np.zeros((200, 3)))
            f["current"].attrs["units"] = "A"
        elif how == "no_units":
            del f["internal"].attrs["units"]
        elif how == "bad_units":
            f["internal"].attrs["units"] = "inch"
        elif how == "missing":
            del f["current"]
        elif how == "kind":
            f.attrs["kind"] = "tapping"
        elif how == "format":
            f.attrs["format"] = "rotor-model"


@pytest.mark.parametrize("how,needle", [
    ("nonuniform", "/time: not uniform at sample 57"),
    ("decreasing", "/time: not increasing at sample 40: t[40] = 0.038 s"),
    ("nan", "/internal: non-finite value nan at sample 123, axis x2"),
    ("shape", "/current: has shape (200, 3)"),
    ("no_units", "/internal: has no 'units'"),
    ("bad_units", "/internal: units 'inch' are not known"),
    ("missing", "/current: dataset is missing"),
    ("kind", "attribute 'kind' is 'tapping'"),
    ("format", "attribute 'format' is 'rotor-model'"),
])
def test_malformed_records_are_refused(tmp_path, how, needle):
    p = _write(tmp_path, _record())
    _corrupt(p, how)
    with pytest.raises(InputError) as exc:
        read_record(p)
    assert needle in str(exc.value)
    assert str(p) in str(exc.value)
    r = runner.invoke(app, ["check-record", str(p)])
    assert r.exit_code == 2
    assert needle in r.output


def test_wrong_axes_and_missing_kind_data(tmp_path):
    rec = _record()
    rec.axes = ["x1", "y1", "x3", "y3"]
    back = read_record(_write(tmp_path, rec))
    with pytest.raises(InputError, match=r"axes.*model's axes are \['x1', 'y1', 'x2', 'y2'\]"):
        check_axes(back, AXES)
    rund = _record("rundown")
    rund.speed = None
    with pytest.raises(InputError, match="/speed: dataset is missing; a rundown record"):
        write_record(tmp_path / "x.h5", rund, {})
    assert not (tmp_path / "x.h5").exists()
    bal = _record("balance")
    with pytest.raises(InputError, match="trial_mass_kg"):
        write_record(tmp_path / "b.h5", bal, {})


def test_units_are_converted(tmp_path):
    p = _write(tmp_path, _record())
    with h5py.File(p, "r+") as f:
        x = f["internal"][()]
        f["internal"][...] = x * 1e6
        f["internal"].attrs["units"] = "um"
    np.testing.assert_allclose(read_record(p).internal, _record().internal, rtol=1e-12)


def _csv(path: Path, n: int = 100, fs: float = 2000.0, external: bool = True,
         speed: bool = False) -> Path:
    t = np.arange(n) / fs
    cols = {"time": t}
    for g in ("current", "internal") + (("external",) if external else ()):
        for j, ax in enumerate(AXES):
            cols[f"{g}_{ax}"] = np.sin(2 * np.pi * 50 * t + j) * (0.1 if g == "current" else 1e-5)
    if speed:
        cols["speed"] = np.full(n, 39.0)
    with open(path, "w") as fh:
        fh.write(",".join(cols) + "\n")
        for i in range(n):
            fh.write(",".join(f"{cols[c][i]:.9g}" for c in cols) + "\n")
    return path


def test_import_csv(tmp_path):
    src = _csv(tmp_path / "log.csv", speed=True)
    out = tmp_path / "rec.h5"
    r = runner.invoke(app, ["import-csv", str(src), "--test", "balance", "--rig", "thesis_rig",
                            "--bias-current", "3", "-o", str(out), "--json"])
    assert r.exit_code == 0, r.output
    js = json.loads(r.output.strip().splitlines()[-1])
    assert js["samples"] == 100 and js["sample_rate_hz"] == pytest.approx(2000.0)
    rec = read_record(out)
    assert rec.kind == "balance" and rec.trial["trial_mass_kg"] == 0.0
    assert rec.external is not None and rec.speed is not None
    r = runner.invoke(app, ["check-record", str(out), "--json"])
    assert r.exit_code == 0 and json.loads(r.output.strip().splitlines()[-1])["valid"]


@pytest.mark.parametrize("edit,needle", [
    (lambda lines: lines.__setitem__(30, lines[30].replace(lines[30].split(",")[0], "0.0149", 1)),
     "not uniform at sample 29"),
    (lambda lines: lines.__setitem__(12, lines[12].rsplit(",", 1)[0] + ",nan"),
     "non-finite value nan at sample 11, axis y2"),
    (lambda lines: lines.__setitem__(5, lines[5].rsplit(",", 1)[0] + ",abc"),
     "line 6, column 'external_y2': 'abc' is not a number"),
    (lambda lines: lines.__setitem__(0, lines[0].replace("internal_x2", "internal_z2")),
     "unknown column(s) ['internal_z2']"),
    (lambda lines: lines.__setitem__(7, lines[7].rsplit(",", 1)[0]),
     "line 8 has 12 values, the header has 13"),
])
def test_import_csv_refuses_bad_files(tmp_path, edit, needle):
    src = _csv(tmp_path / "log.csv")
    lines = src.read_text().splitlines()
    edit(lines)
    src.write_text("\n".join(lines) + "\n")
    out = tmp_path / "rec.h5"
    r = runner.invoke(app, ["import-csv", str(src), "--test", "impulse", "-o", str(out)])
    assert r.exit_code == 2, r.output
    assert needle in r.output
    assert not out.exists()
    with pytest.raises(InputError):
        read_csv(src, "impulse")


def test_measure_cli_writes_valid_record(tmp_path):
    out = tmp_path / "imp.h5"
    r = runner.invoke(app, ["measure", str(TRUTH), "--test", "impulse", "--duration", "0.3",
                            "--seed", "2", "-o", str(out), "--json"])
    assert r.exit_code == 0, r.output
    js = json.loads(r.output.strip().splitlines()[-1])
    assert set(js) == {"kind", "samples", "duration_s", "touchdown", "touchdown_time_s",
                       "touchdown_speed_hz"}
    assert js["kind"] == "impulse" and js["samples"] == 1500 and js["touchdown"] is False
    rec = read_record(out)
    check_axes(rec, AXES)
    assert rec.attrs["seed"] == 2 and rec.rig == "thesis_rig"
    assert runner.invoke(app, ["check-record", str(out)]).exit_code == 0


def test_measure_balance_cli_records_trial(tmp_path):
    out = tmp_path / "bal.h5"
    r = runner.invoke(app, ["measure", str(TRUTH), "--test", "balance", "--duration", "0.5",
                            "--settle", "0.5", "--trial-mass", "5 g", "--trial-radius",
                            "40 mm", "--trial-angle", "90", "--trial-plane", "R5",
                            "--speed", "2340 rpm", "-o", str(out)])
    assert r.exit_code == 0, r.output
    rec = read_record(out)
    assert rec.trial == {"trial_mass_kg": 0.005, "trial_radius_m": 0.04,
                         "trial_angle_deg": 90.0, "trial_plane": "R5"}
    np.testing.assert_allclose(rec.speed, 39.0)


@pytest.mark.parametrize("edit,needle", [
    ("    - {support: clamp_1a, x: 0.6, y: 1.6}",
     "truth.supports[0].support: unknown support 'clamp_9'"),
    ("    - {support: clamp_1a, x: 0.6, y: 1.6}", "truth.supports[0].x"),
    ("  amplifier: {bandwidth_hz: 2000, delay_s: 1.0e-4}", "truth.amplifier.bandwith_hz"),
    ("    - {end: 1, amplitude: 1.2e-5, phase: 35}", "truth.runout[0].end: unknown end 3"),
])
def test_measure_bad_truth_exits_2(tmp_path, edit, needle):
    text = TRUTH.read_text()
    assert edit in text
    repl = {
        "truth.supports[0].support: unknown support 'clamp_9'":
            "    - {support: clamp_9, x: 0.6, y: 1.6}",
        "truth.supports[0].x": "    - {support: clamp_1a, x: -1, y: 1.6}",
        "truth.amplifier.bandwith_hz": "  amplifier: {bandwith_hz: 2000, delay_s: 1.0e-4}",
        "truth.runout[0].end: unknown end 3": "    - {end: 3, amplitude: 1.2e-5, phase: 35}",
    }[needle]
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace(edit, repl))
    out = tmp_path / "x.h5"
    r = runner.invoke(app, ["measure", str(bad), "--test", "impulse", "--duration", "0.1",
                            "-o", str(out), "--json"])
    assert r.exit_code == 2, r.output
    assert needle in r.output and str(bad) in r.output
    assert not out.exists()


@pytest.mark.parametrize("args,needle", [
    (["--test", "tap"], "--test: unknown test 'tap'"),
    (["--test", "impulse", "--bias-current", "7"], "--bias-current: 7.0 A is above"),
    (["--test", "impulse", "--sample-rate", "3000"], "--sample-rate: 3000 Hz must divide"),
    (["--test", "balance", "--trial-mass", "0.01"], "--trial-plane"),
])
def test_measure_bad_options_exit_2(tmp_path, args, needle):
    r = runner.invoke(app, ["measure", str(TRUTH), *args, "-o", str(tmp_path / "x.h5")])
    assert r.exit_code == 2, r.output
    assert needle in r.output


def test_record_figures_for_each_kind(tmp_path):
    """`rotor figures RECORD.h5` draws the figure of its kind (Figures 6.6, 7.9/7.10,
    7.12/7.13, 6.14) from records the virtual rig wrote."""
    from pathlib import Path

    from typer.testing import CliRunner

    from rotorcli.cli import app

    truth = Path(__file__).resolve().parents[1] / "configs" / "thesis_rig_truth.yaml"
    runner = CliRunner()
    tests = {"prbs": ["--duration", "0.5"], "impulse": ["--duration", "0.5"],
             "sweep": ["--dwell", "0.1", "--sweep-max", "30", "--ends", "1"],
             "balance": ["--duration", "0.5", "--settle", "0.5"]}
    for kind, extra in tests.items():
        rec = tmp_path / f"{kind}.h5"
        res = runner.invoke(app, ["measure", str(truth), "--test", kind, "--seed", "1",
                                  *extra, "-o", str(rec)])
        assert res.exit_code == 0, (kind, res.output)
        res = runner.invoke(app, ["figures", str(rec), "-d", str(tmp_path)])
        assert res.exit_code == 0, (kind, res.output)
        png = tmp_path / f"{kind}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
