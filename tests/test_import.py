"""`rotor import` (rotorcli/importers): a logger's .mat (v5 and v7.3), TDMS and CSV files,
written here in each format with a logger's own channel names, units, scales and signs, come
back as the same record (round trip), which passes `check-record`; mapping mistakes are
exit 2 naming the mapping file and key."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from rotorcli.cli import app
from rotorcli.records import read_record

runner = CliRunner()
AXES = ["x1", "y1", "x2", "y2"]
FS = 2000.0
N = 1200
VOLT_PER_M = 7870.0  # a proximity probe of 7.87 V/mm
#: logger channel -> (dataset, axis, unit, scale, sign); raw = SI * sign / (scale * unit)
CHANNELS = {
    **{f"MB_I{a}": ("current", a, "mA", 1.0, 1) for a in AXES},
    **{f"Int_{a}": ("internal", a, "mm", 1.0, 1) for a in AXES},
    **{f"Prox_{a}": ("external", a, "V", 1 / VOLT_PER_M, -1) for a in AXES},
    "Tacho": ("speed", None, "rpm", 1.0, 1),
}
UNIT = {"mA": 1e-3, "mm": 1e-3, "V": 1.0, "rpm": 1 / 60}


def truth() -> dict[str, np.ndarray]:
    """A run-down-like record in SI: speed falling 40 -> 20 Hz, 1x orbits and currents."""
    t = np.arange(N) / FS
    speed = 40.0 - 20.0 * t / t[-1]
    theta = 2 * np.pi * np.cumsum(speed) / FS
    rng = np.random.default_rng(3)
    out = {"time": t, "speed": speed}
    for ds, amp in (("current", 0.2), ("internal", 20e-6), ("external", 30e-6)):
        out[ds] = np.column_stack([amp * np.cos(theta + k) + amp * 0.01 * rng.standard_normal(N)
                                   for k in range(4)])
    return out


def raw_channels(tr: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    raw = {"t_ms": tr["time"] * 1e3}
    for name, (ds, axis, unit, scale, sign) in CHANNELS.items():
        si = tr[ds] if axis is None else tr[ds][:, AXES.index(axis)]
        raw[name] = si * sign / (scale * UNIT[unit])
    return raw


def mapping(prefix: str = "") -> dict:
    ch = {}
    for name, (ds, axis, unit, scale, sign) in CHANNELS.items():
        spec = {"dataset": ds, "unit": unit}
        if axis:
            spec["axis"] = axis
        if scale != 1.0:
            spec["scale"] = scale
        if sign != 1:
            spec["sign"] = sign
        ch[prefix + name] = spec
    return {"kind": "rundown", "time": {"channel": prefix + "t_ms", "unit": "ms"},
            "attrs": {"rig": "my_logger_rig", "bias_current_a": 2.5}, "channels": ch}


def write_mat5(path: Path, raw):
    from scipy.io import savemat

    savemat(path, {"data": {k: v[:, None] for k, v in raw.items()}})  # column vectors
    return "data."


def write_mat73(path: Path, raw):
    """As MATLAB -v7.3 stores them: an HDF5 file, a struct as a group, a column vector as a
    (1, N) dataset (column-major)."""
    with h5py.File(path, "w", userblock_size=512) as f:
        g = f.create_group("log")
        for k, v in raw.items():
            g.create_dataset(k, data=v[None, :])
    return "log."


def write_tdms(path: Path, raw):
    from nptdms import ChannelObject, TdmsWriter

    with TdmsWriter(str(path)) as w:
        w.write_segment([ChannelObject("Run1", k, v, properties={"wf_increment": 1 / FS})
                         for k, v in raw.items()])
    return ""


def write_csv(path: Path, raw):
    names = list(raw)
    rows = np.column_stack([raw[k] for k in names])
    with open(path, "w") as fh:
        fh.write(",".join(names) + "\n")
        for r in rows:
            fh.write(",".join(repr(float(v)) for v in r) + "\n")
    return ""


@pytest.mark.parametrize("fmt,writer", [("mat", write_mat5), ("mat", write_mat73),
                                        ("tdms", write_tdms), ("csv", write_csv)],
                         ids=["mat-v5", "mat-v7.3", "tdms", "csv"])
def test_import_round_trip(tmp_path, fmt, writer):
    tr = truth()
    src = tmp_path / f"log.{fmt}"
    prefix = writer(src, raw_channels(tr))
    mp = tmp_path / "map.yaml"
    mp.write_text(yaml.safe_dump(mapping(prefix)))
    out = tmp_path / "rec.h5"
    res = runner.invoke(app, ["import", str(src), "--map", str(mp), "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    js = json.loads(res.stdout.strip().splitlines()[-1])
    assert js["axes"] == AXES and js["samples"] == N and abs(js["sample_rate_hz"] - FS) < 1e-6
    res = runner.invoke(app, ["check-record", str(out)])
    assert res.exit_code == 0 and "valid rundown record" in res.output
    rec = read_record(out)
    assert rec.axes == AXES and rec.bias_current_a == 2.5 and rec.rig == "my_logger_rig"
    np.testing.assert_allclose(rec.time, tr["time"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.speed, tr["speed"], rtol=1e-12)
    for ds in ("current", "internal", "external"):  # sign, scale and unit undone
        np.testing.assert_allclose(getattr(rec, ds), tr[ds], rtol=1e-9, atol=1e-15)


def test_import_tdms_rate_from_wf_increment(tmp_path):
    """No time channel: the TDMS channels' wf_increment gives the sample rate."""
    tr = truth()
    src = tmp_path / "log.tdms"
    write_tdms(src, raw_channels(tr))
    m = mapping()
    del m["time"]
    mp = tmp_path / "map.yaml"
    mp.write_text(yaml.safe_dump(m))
    out = tmp_path / "rec.h5"
    res = runner.invoke(app, ["import", str(src), "--map", str(mp), "-o", str(out)])
    assert res.exit_code == 0, res.output
    rec = read_record(out)
    assert abs(rec.sample_rate_hz - FS) < 1e-9
    np.testing.assert_allclose(rec.time, tr["time"], atol=1e-12)


@pytest.mark.parametrize("edit,needle", [
    (lambda m: m["channels"].__setitem__("nope", {"dataset": "current", "axis": "x1"}),
     "already mapped"),
    (lambda m: m["channels"]["Tacho"].__setitem__("unit", "furlong"), "channels.Tacho.unit"),
    (lambda m: m["channels"]["MB_Ix1"].__setitem__("sign", 2), "channels.MB_Ix1.sign"),
    (lambda m: m["channels"]["Prox_x1"].pop("scale"), "needs a scale"),
    (lambda m: m.__setitem__("kind", "walk"), "kind"),
    (lambda m: m["channels"].pop("Int_y2"), "every axis needs one channel"),
    (lambda m: m["channels"].__setitem__("Ghost", m["channels"].pop("Tacho")),
     "channel 'Ghost'"),
])
def test_import_refuses_bad_mappings(tmp_path, edit, needle):
    src = tmp_path / "log.csv"
    write_csv(src, raw_channels(truth()))
    m = mapping()
    edit(m)
    mp = tmp_path / "map.yaml"
    mp.write_text(yaml.safe_dump(m))
    out = tmp_path / "rec.h5"
    res = runner.invoke(app, ["import", str(src), "--map", str(mp), "-o", str(out)])
    assert res.exit_code == 2 and needle in res.output, res.output
    assert "Traceback" not in res.output and not out.exists()


def test_import_refuses_unknown_or_broken_files(tmp_path):
    mp = tmp_path / "map.yaml"
    mp.write_text(yaml.safe_dump(mapping()))
    for name, data in (("log.xlsx", b"PK\x03\x04"), ("log.tdms", b"not tdms at all"),
                       ("log.mat", b"not a mat file, no header" * 10)):
        p = tmp_path / name
        p.write_bytes(data)
        res = runner.invoke(app, ["import", str(p), "--map", str(mp), "-o",
                                  str(tmp_path / "r.h5")])
        assert res.exit_code == 2 and name in res.output and "Traceback" not in res.output, (
            name, res.output)
