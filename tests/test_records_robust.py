"""Issue 23, records and artifacts: one test per finding of the fuzzing of the landed CLI.

Each input that used to give a traceback, a wrong exit code or a non-finite number in an
artifact is now refused with exit 2 and one message naming the file and the field (dataset,
attribute or option), the value and what is allowed.
"""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from rotorcli.balance import runs_from_records
from rotorcli.cli import app
from rotorcli.errors import InputError
from rotorcli.records import Record, read_record, write_record

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
AXES = ["x1", "y1", "x2", "y2"]
runner = CliRunner()


def _cli(*args) -> object:
    return runner.invoke(app, [str(a) for a in args])


def _error_line(r) -> str:
    """The one `error:` line of a refused run (exit 2), checked to be the only one."""
    assert r.exit_code == 2, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    lines = [ln for ln in r.output.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in r.output, r.output
    return lines[0]


def _record(kind: str = "impulse", n: int = 200, fs: float = 1000.0, speed: float = 20.0,
            trial: dict | None = None) -> Record:
    rng = np.random.default_rng(0)
    t = np.arange(n) / fs
    th = 2 * np.pi * speed * t
    ext = 1e-5 * np.column_stack([np.cos(th), np.sin(th), np.cos(th + 1), np.sin(th + 1)])
    return Record(kind=kind, sample_rate_hz=fs, bias_current_a=3.0, axes=list(AXES), time=t,
                  current=rng.normal(size=(n, 4)) * 0.1, internal=rng.normal(size=(n, 4)) * 1e-5,
                  external=ext + 1e-7 * rng.normal(size=(n, 4)), speed=np.full(n, speed),
                  rig="thesis_rig", description="test", trial=trial)


def _write(path: Path, rec: Record) -> Path:
    write_record(path, rec, {"tool_version": "test"})
    return path


def _trial(mass: float, radius: float = 0.04, angle: float = 0.0, plane: str = "R5") -> dict:
    return {"trial_mass_kg": mass, "trial_radius_m": radius, "trial_angle_deg": angle,
            "trial_plane": plane}


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("robust") / "model.h5"
    r = _cli("build", CONFIGS / "thesis_rig.yaml", "-o", out)
    assert r.exit_code == 0, r.output
    return out


# -- records --------------------------------------------------------------------------------
def test_corrupted_chunk_is_exit_2_not_oserror(tmp_path):
    """`OSError: Can't synchronously read data` (a byte-flipped gzip chunk, x12)."""
    p = _write(tmp_path / "r.h5", _record(n=2000))  # 2000 x 4 samples: gzip-compressed
    with h5py.File(p, "r") as f:
        assert f["current"].compression == "gzip"
        info = f["current"].id.get_chunk_info(0)
    raw = bytearray(p.read_bytes())
    for i in range(info.byte_offset + 10, info.byte_offset + 60):
        raw[i] ^= 0xFF
    p.write_bytes(bytes(raw))
    with pytest.raises(InputError) as exc:
        read_record(p)
    assert str(p) in str(exc.value) and "/current" in str(exc.value)
    assert "corrupted" in str(exc.value)
    line = _error_line(_cli("check-record", p))
    assert str(p) in line and "/current" in line


@pytest.mark.parametrize("name,value", [
    ("sample_rate_hz", np.array([1000.0, 1000.0])),
    ("bias_current_a", np.array([3.0, 3.0])),
    ("kind", np.array(["impulse", "prbs"], dtype=h5py.string_dtype())),
])
def test_array_attribute_is_refused(tmp_path, name, value):
    """`ValueError: The truth value of an array ... is ambiguous` when an attribute is an
    array where one value is expected."""
    p = _write(tmp_path / "r.h5", _record())
    with h5py.File(p, "r+") as f:
        f.attrs[name] = value
    line = _error_line(_cli("check-record", p))
    assert str(p) in line and f"attribute {name!r} is an array" in line and "expected" in line


@pytest.mark.parametrize("value,shown", [
    ("one", "'one'"), (math.nan, "nan"), (1.5, "1.5"), (np.array([1, 1]), "array"),
    (0, "0"), (99, "99"), (True, "True"),
])
def test_format_version_must_be_an_integer_in_range(tmp_path, value, shown):
    """`invalid literal for int() ... 'one'`, `cannot convert float NaN to integer`, and
    1.5 read as version 1."""
    p = _write(tmp_path / "r.h5", _record())
    with h5py.File(p, "r+") as f:
        f.attrs["format_version"] = value
    line = _error_line(_cli("check-record", p))
    assert str(p) in line and "attribute 'format_version' is" in line and shown in line
    assert "expected an integer 1..1" in line
    with pytest.raises(InputError, match="format_version"):
        read_record(p)


@pytest.mark.parametrize("name,value,needle", [
    ("sample_rate_hz", "1000", "attribute 'sample_rate_hz' is '1000'; expected a finite "
                               "number > 0"),
    ("sample_rate_hz", math.nan, "attribute 'sample_rate_hz' is nan"),
    ("trial_mass_kg", "heavy", "attribute 'trial_mass_kg' is 'heavy'"),
])
def test_text_and_nan_attributes_are_refused(tmp_path, name, value, needle):
    rec = _record("balance", trial=_trial(0.0, 0.0, 0.0, ""))
    p = _write(tmp_path / "r.h5", rec)
    with h5py.File(p, "r+") as f:
        f.attrs[name] = value
    line = _error_line(_cli("check-record", p))
    assert str(p) in line and needle in line


def test_zero_size_time_is_refused(tmp_path):
    p = _write(tmp_path / "r.h5", _record())
    with h5py.File(p, "r+") as f:
        del f["time"]
        f.create_dataset("time", data=np.zeros(0))
        f["time"].attrs["units"] = "s"
    line = _error_line(_cli("check-record", p))
    assert str(p) in line and "/time" in line and "(0,)" in line


def test_non_record_files_are_refused(tmp_path):
    folder = tmp_path / "folder.h5"
    folder.mkdir()
    binary = tmp_path / "binary.h5"
    binary.write_bytes(np.random.default_rng(1).bytes(3000))
    for p, needle in ((folder, "is a directory"), (binary, "not an HDF5 file")):
        line = _error_line(_cli("check-record", p))
        assert str(p) in line and needle in line


def test_csv_import_refuses_a_binary_file(tmp_path):
    src = tmp_path / "log.csv"
    src.write_bytes(b"time,current_x1\n\xff\xfe\x00\x81binary")
    line = _error_line(_cli("import-csv", src, "--test", "impulse", "-o", tmp_path / "r.h5"))
    assert str(src) in line and "not UTF-8" in line
    assert not (tmp_path / "r.h5").exists()


# -- balance --------------------------------------------------------------------------------
def test_balance_refuses_a_two_sample_trial_record(tmp_path):
    """A 2-sample trial record gave a correction and a '98.3 %' reduction."""
    asis = _write(tmp_path / "asis.h5", _record("balance", n=2000, fs=2000.0, speed=39.0,
                                                trial=_trial(0.0, 0.0, 0.0, "")))
    trial = _write(tmp_path / "trial.h5", _record("balance", n=2, fs=2000.0, speed=39.0,
                                                  trial=_trial(0.002)))
    out = tmp_path / "balance.h5"
    line = _error_line(_cli("balance", asis, trial, "-o", out))
    assert str(trial) in line and "trial run holds 0.0195 revolution(s)" in line
    assert "at least 10" in line
    assert not out.exists()


def test_balance_refuses_a_trial_mass_at_radius_0(tmp_path):
    """A trial mass with a radius of 0 divided by zero."""
    rec = _record("balance", n=2000, fs=2000.0, speed=39.0, trial=_trial(0.002, 0.0))
    with pytest.raises(InputError, match="trial_radius_m") as exc:
        runs_from_records([rec])
    assert "'trial_radius_m' is 0.0" in str(exc.value) and "> 0" in str(exc.value)
    p = tmp_path / "trial.h5"
    with pytest.raises(InputError, match="trial_radius_m"):
        _write(p, rec)  # the record contract refuses it too
    assert not p.exists()


def test_balance_refuses_correction_radius_0(tmp_path):
    asis = _write(tmp_path / "asis.h5", _record("balance", n=2000, fs=2000.0, speed=39.0,
                                                trial=_trial(0.0, 0.0, 0.0, "")))
    rec = _record("balance", n=2000, fs=2000.0, speed=39.0, trial=_trial(0.002))
    rec.external = rec.external * 1.5
    trial = _write(tmp_path / "trial.h5", rec)
    out = tmp_path / "balance.h5"
    for bad in ("0", "nan", "-0.04"):
        line = _error_line(_cli("balance", asis, trial, "-o", out, "--correction-radius", bad))
        assert "--correction-radius" in line and "expected a finite number > 0" in line
    assert not out.exists()
    assert _cli("balance", asis, trial, "-o", out).exit_code == 0


def test_balance_writes_no_nan_from_a_denormal_trial_mass(tmp_path):
    """A trial mass of 1e-320 kg (finite, > 0) made the influence coefficients infinite and
    the natural unbalance NaN, written into the artifact without complaint."""
    asis = _write(tmp_path / "asis.h5", _record("balance", n=2000, fs=2000.0, speed=39.0,
                                                trial=_trial(0.0, 0.0, 0.0, "")))
    rec = _record("balance", n=2000, fs=2000.0, speed=39.0, trial=_trial(1e-320))
    rec.external = rec.external * 1.5
    trial = _write(tmp_path / "trial.h5", rec)
    out = tmp_path / "balance.h5"
    line = _error_line(_cli("balance", asis, trial, "-o", out))
    assert str(trial) in line and "non-finite" in line
    assert not out.exists()


# -- model commands -------------------------------------------------------------------------
@pytest.mark.parametrize("n", ["0", "-5", "100000"])
def test_modes_bounds_n(model, n):
    line = _error_line(_cli("modes", model, "-n", n))
    assert "-n" in line and f"{n}; expected a number of modes 1..500" in line


@pytest.mark.parametrize("speed", ["-1", "1e9"])
def test_modes_refuses_a_speed_out_of_range(model, speed):
    line = _error_line(_cli("modes", model, "--speed", speed))
    assert "--speed" in line and "expected a finite rotor speed 0..100000 Hz" in line


@pytest.mark.parametrize("speed", ["nan", "inf", "-inf", "NaN Hz"])
def test_modes_refuses_a_speed_that_is_not_finite(model, speed):
    """`rotor modes --speed nan` reached LAPACK; now the option's unit parser refuses it as a
    usage error (exit 2) naming the option, the value and that it must be finite."""
    r = _cli("modes", model, "--speed", speed)
    assert r.exit_code == 2 and "Traceback" not in r.output, r.output
    assert "'--speed'" in r.output and repr(speed) in r.output and "finite" in r.output


def test_modes_accepts_the_bounds(model):
    r = _cli("modes", model, "-n", "1", "--speed", "0")
    assert r.exit_code == 0 and len(r.output.strip().splitlines()) == 2, r.output


def test_campbell_refuses_a_zero_size_dataset(model, tmp_path):
    """`zero-size array to reduction operation` on an emptied dataset."""
    p = tmp_path / "model.h5"
    p.write_bytes(model.read_bytes())
    with h5py.File(p, "r+") as f:
        del f["campbell/speeds_hz"]
        f.create_dataset("campbell/speeds_hz", data=np.zeros(0))
    out = tmp_path / "c.png"
    line = _error_line(_cli("campbell", p, "-o", out))
    assert str(p) in line and "dataset /campbell/speeds_hz is empty" in line
    assert not out.exists()


def test_model_attribute_of_the_wrong_type_is_named(model, tmp_path):
    p = tmp_path / "model.h5"
    p.write_bytes(model.read_bytes())
    with h5py.File(p, "r+") as f:
        f["members/rotor"].attrs["order"] = "one"
    line = _error_line(_cli("modes", p))
    assert str(p) in line and "attribute 'order' of /members/rotor is 'one'" in line
    assert "expected an integer >= 0" in line


def test_model_dataset_of_text_is_refused_where_numbers_are_expected(model, tmp_path):
    p = tmp_path / "model.h5"
    p.write_bytes(model.read_bytes())
    with h5py.File(p, "r+") as f:
        del f["matrices/Bf"]
        f.create_dataset("matrices/Bf", data=np.full((100, 4), "abc", dtype=object).astype(
            h5py.string_dtype()))
    line = _error_line(_cli("modes", p))
    assert str(p) in line and "dataset /matrices/Bf holds text" in line


# -- inspect --------------------------------------------------------------------------------
def test_inspect_refuses_a_binary_file(tmp_path):
    """`UnicodeDecodeError` on a binary file."""
    p = tmp_path / "junk.h5"
    p.write_bytes(b"\x89HDF\r\n\x1a\n" + np.random.default_rng(2).bytes(2000))
    line = _error_line(_cli("inspect", p))
    assert str(p) in line


def test_inspect_shows_undecodable_attributes(tmp_path):
    p = _write(tmp_path / "r.h5", _record())
    with h5py.File(p, "r+") as f:
        f.attrs["description"] = np.void(b"\xff\xfe\x00")
        f.attrs["inputs"] = "{not json"
    r = _cli("inspect", p, "--json")
    assert r.exit_code == 0, r.output
    assert "inputs: {not json" in r.output
    line = _error_line(_cli("check-record", p))
    assert str(p) in line and "attribute 'description' holds bytes that are not UTF-8" in line


def test_a_file_that_crashes_the_hdf5_library_is_exit_2(tmp_path, monkeypatch):
    """About 1 in 1000 random byte flips made the HDF5 C library itself crash (SIGSEGV)
    reading an attribute: no Python handler can catch that, so a forked child walks the
    file first. Here the child's walk is made to crash the way a corrupted file did."""
    import os
    import signal

    import rotorcli.artifacts as artifacts

    p = _write(tmp_path / "r.h5", _record())

    def crash(file: str) -> None:
        os.kill(os.getpid(), signal.SIGSEGV)

    monkeypatch.setattr(artifacts, "_walk", crash)
    monkeypatch.setattr(artifacts, "_PROBED", {})
    with pytest.raises(InputError, match=r"the HDF5 library crashed \(SIGSEGV\)"):
        read_record(p)
    for cmd in ("check-record", "inspect"):
        line = _error_line(_cli(cmd, p))
        assert str(p) in line and "crashed (SIGSEGV)" in line and "corrupted" in line
    monkeypatch.setattr(artifacts, "_walk", lambda file: None)
    monkeypatch.setattr(artifacts, "_PROBED", {})
    assert read_record(p).n == 200  # the same file, when the walk completes
