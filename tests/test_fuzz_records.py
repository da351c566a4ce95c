"""Fuzzing the readers of records and artifacts (issue 23): a record or artifact that is
corrupted, truncated, byte-flipped, a directory, not HDF5, of the wrong kind, or whose
datasets and attributes are of the wrong type, shape, units or value is either read or
refused with an InputError (exit 2) naming the file; never a traceback, never a non-finite
number written into an output, and an output that is not written is left as it was.

Small valid records and artifacts are made once per module (virtual-rig PRBS, impulse and
balance records of configs/thesis_rig_truth.yaml, a build of configs/thesis_rig.yaml, its
reduction, a PD controller, a balance and a short run-down). Each mutation family is a
named strategy (:data:`MUTATIONS`); each artifact family has its readers (:data:`READERS`,
called directly) and a few commands run through the CLI (:data:`COMMANDS`, with
typer.testing.CliRunner).

Seeded (``derandomize``) and bounded: ROTOR_FUZZ_EXAMPLES=N sets N examples per mutation
and artifact family for the direct calls and N // 5 for the CLI runs (default 5 and 1, about
a minute and a half). ROTOR_FUZZ_STATS=path writes the counts per family (tried, refused with
exit 2, accepted with exit 0, tracebacks) as JSON; they are also printed at the end of the
module (pytest -s). ROTOR_FUZZ_KEEP_GOING=1 counts tracebacks instead of failing on the first
(for the statistics; the test at the end still fails if there was one). ROTOR_FUZZ_SLOW=1
adds the slower stages to the CLI runs (reduce and synth pd of a mutated model, rundown
with a mutated controller: seconds each). identify and diagnose take tens of seconds on a
valid record, so their record readers are fuzzed by direct calls only.
"""

from __future__ import annotations

import gzip
import json
import math
import os
import shutil
import traceback
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import thesis_model_copy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from rotorcli.cli import app
from rotorcli.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
TRUTH = CONFIGS / "thesis_rig_truth.yaml"

EXAMPLES = int(os.environ.get("ROTOR_FUZZ_EXAMPLES", "0") or 0)
DIRECT_EXAMPLES = EXAMPLES or 5
CLI_EXAMPLES = max(EXAMPLES // 5, 1)
KEEP_GOING = os.environ.get("ROTOR_FUZZ_KEEP_GOING") == "1"
SLOW = os.environ.get("ROTOR_FUZZ_SLOW") == "1"

runner = CliRunner()
STATS: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
TRACEBACKS: list[str] = []
_COUNTER = [0]


def fuzz_settings(n: int):
    return settings(derandomize=True, max_examples=n, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


# -- the valid starting points, made once -------------------------------------------------
#: artifact family -> the base files it is made from (name in the module's folder)
FAMILIES = {
    "record": ("prbs.h5", "impulse.h5", "asis.h5", "trial.h5"),
    "model": ("model.h5",),
    "controller": ("pd.h5",),
    "reduced": ("reduced.h5",),
    "balance": ("balance.h5",),
    "rundown": ("rundown_none.h5",),
}
#: the file name each family's artifact has in a results folder (metrics, report)
RESULT_NAME = {"model": "model.h5", "controller": "pd.h5", "reduced": "reduced.h5",
               "balance": "balance.h5", "rundown": "rundown_none.h5", "record": "prbs.h5"}


def _cli(args: list) -> object:
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def base(tmp_path_factory, thesis_model_h5):
    d = tmp_path_factory.mktemp("fuzz_base")
    thesis_model_copy(thesis_model_h5, d)  # conftest's session build of thesis_rig.yaml
    cmds = [
        ["reduce", d / "model.h5", "-o", d / "reduced.h5", "--cutoff-hz", "300"],
        ["synth", "pd", d / "model.h5", "-o", d / "pd.h5", "--speed-step", "200"],
        ["rundown", d / "model.h5", "--top-speed", "5", "-o",
         d / "rundown_none.h5", "--no-figures"],
        ["measure", TRUTH, "--test", "prbs", "--duration", "1.6", "--amplitude", "0.02",
         "--seed", "21", "-o", d / "prbs.h5"],
        ["measure", TRUTH, "--test", "impulse", "--duration", "0.25", "-o", d / "impulse.h5"],
        ["measure", TRUTH, "--test", "balance", "--speed", "39", "--duration", "0.3", "-o",
         d / "asis.h5"],
        ["measure", TRUTH, "--test", "balance", "--speed", "39", "--duration", "0.3",
         "--trial-mass", "0.002", "--trial-radius", "0.04", "--trial-plane", "R5", "-o",
         d / "trial.h5"],
        ["balance", d / "asis.h5", d / "trial.h5", "-o", d / "balance.h5"],
    ]
    for c in cmds:
        r = _cli(c)
        assert r.exit_code == 0, (c, r.output)
    from rotorcli.artifacts import Artifact
    from rotorcli.fe.model_io import load_model

    with Artifact(d / "model.h5", "rotor-model") as art:
        model = load_model(art)
        config = art.text("config")
    work = tmp_path_factory.mktemp("fuzz_work")
    b = {"dir": d, "work": work, "model": model, "config": config}
    # the non-finite values each command's output holds from valid inputs (allowed)
    b["baseline"] = {name: _nonfinite(out) for name, out in _baseline_outputs(b).items()}
    for name, made in (("reduce", "reduced.h5"), ("synth", "pd.h5"),
                       ("rundown", "rundown_none.h5")):
        b["baseline"][name] = _nonfinite(d / made)
    return b


def _baseline_outputs(b) -> dict[str, Path]:
    d, w = b["dir"], b["work"]
    outs = {}
    for name, args in (("balance", ["balance", d / "asis.h5", d / "trial.h5"]),
                       ("measure", ["measure", TRUTH, "--test", "impulse", "--duration", "0.05",
                                    "--controller", d / "pd.h5"])):
        out = w / f"baseline_{name}.h5"
        r = _cli([*args, "-o", out])
        assert r.exit_code == 0, r.output
        outs[name] = out
    return outs


def _nonfinite(path: Path) -> set[str]:
    """Where the HDF5 file at ``path`` holds a non-finite number (datasets and attributes)."""
    bad: set[str] = set()

    def check(where: str, v) -> None:
        a = np.asarray(v)
        if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
            bad.add(where)

    with h5py.File(path, "r") as f:
        for k, v in f.attrs.items():
            check(f"@{k}", v)

        def visit(name, obj):
            for k, v in obj.attrs.items():
                check(f"/{name}@{k}", v)
            if isinstance(obj, h5py.Dataset):
                check(f"/{name}", obj[()])

        f.visititems(visit)
    return bad


# -- mutations: each takes a fresh copy and returns the path to give the reader ----------
def _names(f: h5py.File, kind: str = "all") -> list[str]:
    out: list[str] = []

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset) and (
                kind == "all" or (kind == "float" and obj.dtype.kind in "fc" and obj.size)
                or (kind == "units" and "units" in obj.attrs)):
            out.append(name)
        if kind == "groups" and isinstance(obj, h5py.Group):
            out.append(name)

    f.visititems(visit)
    return sorted(out)


def _attr_sites(f: h5py.File) -> list[tuple[str, str]]:
    sites = [("/", k) for k in f.attrs]

    def visit(name, obj):
        sites.extend((name, k) for k in obj.attrs)

    f.visititems(visit)
    return sorted(sites)


def _replace(f: h5py.File, name: str, data, keep_attrs: bool = True) -> None:
    attrs = dict(f[name].attrs) if keep_attrs else {}
    del f[name]
    ds = f.create_dataset(name, data=data)
    for k, v in attrs.items():
        ds.attrs[k] = v


def m_nan_inf(p: Path, data) -> Path:
    with h5py.File(p, "r+") as f:
        name = data.draw(st.sampled_from(_names(f, "float")), label="dataset")
        a = f[name][()]
        i = data.draw(st.integers(0, a.size - 1), label="index")
        v = data.draw(st.sampled_from([math.nan, math.inf, -math.inf]), label="value")
        flat = a.reshape(-1).copy()
        flat[i] = v
        f[name][...] = flat.reshape(a.shape)
    return p


def m_non_monotonic_time(p: Path, data) -> Path:
    with h5py.File(p, "r+") as f:
        axes = [n for n in _names(f, "float") if f[n].ndim == 1 and len(f[n]) > 2 and (
            n.split("/")[-1] in ("time", "t", "speeds_hz", "speed_hz", "frequency_hz",
                                 "speed", "time_s"))]
        name = data.draw(st.sampled_from(axes or _names(f, "float")), label="axis")
        a = np.array(f[name][()]).reshape(-1)
        if len(a) < 2:
            a = np.array([1.0, 0.0])
            _replace(f, name, a)
            return p
        how = data.draw(st.sampled_from(["swap", "repeat", "reverse", "step_back"]), label="how")
        i = data.draw(st.integers(0, len(a) - 2), label="at")
        if how == "swap":
            a[i], a[i + 1] = a[i + 1], a[i]
        elif how == "repeat":
            a[i + 1] = a[i]
        elif how == "reverse":
            a = a[::-1].copy()
        else:
            a[i + 1] = a[i] - abs(a[i]) - 1.0
        f[name][...] = a.reshape(f[name].shape)
    return p


def m_wrong_shape(p: Path, data) -> Path:
    with h5py.File(p, "r+") as f:
        name = data.draw(st.sampled_from(_names(f)), label="dataset")
        a = np.asarray(f[name][()])
        how = data.draw(st.sampled_from(["drop_row", "add_row", "transpose", "flatten",
                                         "extra_axis", "scalar", "column"]), label="how")
        if a.ndim == 0 or a.size == 0:
            how = "extra_axis"
        if how == "drop_row" and a.shape[0] > 1:
            b = a[:-1]
        elif how == "add_row":
            b = np.concatenate([a, a[-1:]])
        elif how == "transpose" and a.ndim == 2 and a.shape[0] != a.shape[1]:
            b = a.T
        elif how == "scalar":
            b = a.reshape(-1)[0]
        elif how == "column" and a.ndim == 1:
            b = a[:, None]
        elif how == "flatten" and a.ndim > 1:
            b = a.reshape(-1)
        else:
            b = a[None, ...]
        b = np.asarray(b)
        if b.dtype.kind in "OS":
            b = b.astype(h5py.string_dtype())
        _replace(f, name, b)
    return p


def m_wrong_dtype(p: Path, data) -> Path:
    with h5py.File(p, "r+") as f:
        name = data.draw(st.sampled_from(_names(f)), label="dataset")
        a = np.asarray(f[name][()])
        how = data.draw(st.sampled_from(["text", "complex", "bool", "int8", "compound"]),
                        label="how")
        if a.dtype.kind in "OS":
            b = np.zeros(a.shape)
        elif how == "text":
            b = np.full(a.shape, "abc", dtype=object).astype(h5py.string_dtype())
        elif how == "complex":
            b = a.astype(complex) + 1j
        elif how == "bool":
            b = a != 0
        elif how == "int8":
            b = np.clip(np.nan_to_num(a.real if a.dtype.kind == "c" else a), -100, 100).astype(
                np.int8)
        else:
            b = np.zeros(a.shape, dtype=[("re", "f8"), ("im", "f8")])
        _replace(f, name, b)
    return p


def m_wrong_units(p: Path, data) -> Path:
    with h5py.File(p, "r+") as f:
        names = _names(f, "units")
        name = data.draw(st.sampled_from(names), label="dataset")
        v = data.draw(st.sampled_from(["furlong", "delete", 3.0, "array", "bytes", ""]),
                      label="units")
        if v == "delete":
            del f[name].attrs["units"]
        elif v == "array":
            f[name].attrs["units"] = np.array(["m", "s"], dtype=h5py.string_dtype())
        elif v == "bytes":
            f[name].attrs["units"] = np.void(b"\xff\xfe\x00")
        else:
            f[name].attrs["units"] = v
    return p


def m_missing_dataset(p: Path, data) -> Path:
    with h5py.File(p, "r+") as f:
        name = data.draw(st.sampled_from(_names(f) + _names(f, "groups")), label="dataset")
        del f[name]
    return p


def m_missing_attribute(p: Path, data) -> Path:
    with h5py.File(p, "r+") as f:
        where, k = data.draw(st.sampled_from(_attr_sites(f)), label="attribute")
        del f[where].attrs[k]
    return p


def m_array_attribute(p: Path, data) -> Path:
    with h5py.File(p, "r+") as f:
        where, k = data.draw(st.sampled_from(_attr_sites(f)), label="attribute")
        v = f[where].attrs[k]
        f[where].attrs[k] = (np.array([v, v]) if np.ndim(v) == 0 and not isinstance(v, str)
                             else np.array([str(v), str(v)], dtype=h5py.string_dtype())
                             if np.ndim(v) == 0 else np.zeros((2, 2)))
    return p


def m_attribute_type(p: Path, data) -> Path:
    with h5py.File(p, "r+") as f:
        where, k = data.draw(st.sampled_from(_attr_sites(f)), label="attribute")
        v = data.draw(st.sampled_from(["one", math.nan, math.inf, -1.0, True, 0, 1e300, "",
                                       "bytes"]), label="value")
        f[where].attrs[k] = np.void(b"\xff\xfe") if v == "bytes" else v
    return p


def m_format_version(p: Path, data) -> Path:
    v = data.draw(st.sampled_from([1.5, "one", math.nan, 0, 99, -1, True, "array", 1.0,
                                   "1"]), label="format_version")
    with h5py.File(p, "r+") as f:
        f.attrs["format_version"] = np.array([1, 1]) if v == "array" else v
    return p


def m_truncated(p: Path, data) -> Path:
    raw = p.read_bytes()
    frac = data.draw(st.floats(0.0, 0.999), label="fraction")
    p.write_bytes(raw[:int(frac * len(raw))])
    return p


def m_byte_flips(p: Path, data) -> Path:
    raw = bytearray(p.read_bytes())
    k = data.draw(st.integers(1, 24), label="flips")
    for _ in range(k):
        i = data.draw(st.integers(0, len(raw) - 1), label="at")
        raw[i] ^= data.draw(st.integers(1, 255), label="xor")
    p.write_bytes(bytes(raw))
    return p


def m_directory(p: Path, data) -> Path:
    p.unlink()
    p.mkdir()
    if data.draw(st.booleans(), label="not_empty"):
        (p / "x.h5").write_bytes(b"\x89HDF\r\n\x1a\n")
    return p


def m_not_hdf5(p: Path, data) -> Path:
    how = data.draw(st.sampled_from(["random", "text", "empty", "png", "hdf5_signature",
                                     "gzip"]), label="how")
    rng = np.random.default_rng(data.draw(st.integers(0, 2**16), label="seed"))
    raw = p.read_bytes()
    p.write_bytes({"random": rng.bytes(4096), "text": b"time,current_x1\n0,1\n",
                   "empty": b"", "png": b"\x89PNG\r\n\x1a\n" + rng.bytes(100),
                   "hdf5_signature": b"\x89HDF\r\n\x1a\n" + rng.bytes(2000),
                   "gzip": gzip.compress(raw)}[how])
    return p


def m_wrong_kind(p: Path, data) -> Path:
    how = data.draw(st.sampled_from(["other_file", "format_attr"]), label="how")
    if how == "format_attr":
        fmt = data.draw(st.sampled_from(["rotor-record", "rotor-model", "rotor-controller",
                                         "rotor-reduced", "rotor-balance", "rotor-rundown",
                                         "rotor-diagnosis", "something-else"]), label="format")
        with h5py.File(p, "r+") as f:
            f.attrs["format"] = fmt
        return p
    other = data.draw(st.sampled_from(sorted(n for ns in FAMILIES.values() for n in ns)),
                      label="other")
    shutil.copyfile(p.parent.parent / "base" / other, p)
    return p


def m_zero_size(p: Path, data) -> Path:
    with h5py.File(p, "r+") as f:
        name = data.draw(st.sampled_from(_names(f)), label="dataset")
        a = np.asarray(f[name][()])
        shape = (0,) + a.shape[1:] if a.ndim else (0,)
        b = np.zeros(shape, dtype=a.dtype if a.dtype.kind != "O" else float)
        _replace(f, name, b)
    return p


MUTATIONS: dict[str, Callable] = {
    "nan_inf": m_nan_inf, "non_monotonic_time": m_non_monotonic_time,
    "wrong_shape": m_wrong_shape, "wrong_dtype": m_wrong_dtype, "wrong_units": m_wrong_units,
    "missing_dataset": m_missing_dataset, "missing_attribute": m_missing_attribute,
    "array_attribute": m_array_attribute, "attribute_type": m_attribute_type,
    "format_version": m_format_version, "truncated": m_truncated, "byte_flips": m_byte_flips,
    "directory": m_directory, "not_hdf5": m_not_hdf5, "wrong_kind": m_wrong_kind,
    "zero_size": m_zero_size,
}


def _mutated(b, family: str, mutation: str, data) -> tuple[Path, str]:
    """A fresh mutated copy of one of ``family``'s base files: (path, base name).

    Each example is a results tree of its own, ``work/caseN/``: the rig folder ``rig/``
    holding the mutated file, beside ``base/``, a link to the valid base files (a report
    of the tree reads both, and only those: the same inputs whatever the order the
    examples ran in)."""
    src = data.draw(st.sampled_from(FAMILIES[family]), label="base")
    _COUNTER[0] += 1
    tree = b["work"] / f"case{_COUNTER[0]}"
    d = tree / "rig"
    d.mkdir(parents=True)
    (tree / "base").symlink_to(b["dir"])
    p = d / RESULT_NAME[family] if family != "record" else d / src
    shutil.copyfile(b["dir"] / src, p)
    return MUTATIONS[mutation](p, data), src


# -- the readers ----------------------------------------------------------------------------
def r_read_record(b, p, src):
    from rotorcli.records import read_record

    read_record(p)


def r_identify(b, p, src):
    from rotorcli.identify import check_frf_records, check_sample_rates, prepare
    from rotorcli.records import read_record

    data = prepare([(str(p), read_record(p))], b["model"])
    check_sample_rates(data, 1000.0, 450.0)
    check_frf_records(data, 0.5, b["model"].axes)


def r_diagnose(b, p, src):
    from rotorcli.diagnose.reidentify import usable  # noqa: F401  (imports cleanly)
    from rotorcli.diagnose.residual import check_records
    from rotorcli.records import read_record

    check_records(b["model"], [read_record(p)])


def r_balance(b, p, src):
    from rotorcli.balance import influence_balance, split_runs
    from rotorcli.records import read_record

    partner = b["dir"] / ("trial.h5" if src != "trial.h5" else "asis.h5")
    runs, slow, _ = split_runs([read_record(p), read_record(partner)], None, "external")
    res = influence_balance(runs, slow_roll=slow)
    assert np.all(np.isfinite(res.correction_mass_kg)) and np.isfinite(res.predicted_reduction)


def r_model(b, p, src):
    from rotorcli.fe.model_io import read_model_artifact

    m, text, smin, smax = read_model_artifact(p)
    assert math.isfinite(smin) and math.isfinite(smax)


def r_model_stage(b, p, src):
    """What identify, diagnose, balance --model and modes do with a model artifact."""
    from rotorcli.artifacts import Artifact
    from rotorcli.fe.model_io import load_model

    with Artifact(p, "rotor-model") as art:
        load_model(art)
        art.text("config")


def r_controller(b, p, src):
    from rotorcli.artifacts import sha256_bytes
    from rotorcli.rundown import check_controller, engine_controller
    from rotorcli.synth import load_controller

    ctrl = load_controller(p, force=True)
    check_controller(ctrl, b["model"], sha256_bytes(b["config"].encode()), 10_000.0)
    engine_controller(ctrl)


def r_reduced(b, p, src):
    from rotorcli.artifacts import Artifact
    from rotorcli.reduce import load_reduced

    with Artifact(p, "rotor-reduced") as art:
        load_reduced(art)


def r_metrics(b, p, src):
    from rotorcli.metrics import collect, to_json

    m = collect(p.parent)
    text = json.dumps(to_json(m))
    assert "NaN" not in text and "Infinity" not in text, "a non-finite metric"


def r_thesis(b, p, src):
    from rotorcli.thesis import artifact_rows, rundown_rows

    artifact_rows(p.parent)
    rundown_rows(p.parent)


def r_inspect(b, p, src):
    from rotorcli.artifacts import summarize

    json.dumps(summarize(p), default=str)


READERS: dict[str, list[Callable]] = {
    "record": [r_read_record, r_identify, r_diagnose, r_balance, r_inspect],
    "model": [r_model, r_model_stage, r_metrics, r_inspect],
    "controller": [r_controller, r_metrics, r_thesis, r_inspect],
    "reduced": [r_reduced, r_metrics, r_thesis, r_inspect],
    "balance": [r_metrics, r_inspect],
    "rundown": [r_metrics, r_thesis, r_inspect],
}


def _outcome(key: str, fn: Callable, what: str) -> str:
    """Run ``fn``; count and return 'exit0', 'exit2' or 'traceback' under ``key``."""
    STATS[key]["tried"] += 1
    try:
        fn()
    except InputError as exc:
        assert str(exc).strip() and "\n" not in str(exc), f"{what}: not one line: {exc}"
        STATS[key]["exit2"] += 1
        return "exit2"
    except Exception:
        STATS[key]["traceback"] += 1
        tb = f"{what}:\n{traceback.format_exc()}"
        TRACEBACKS.append(tb)
        if not KEEP_GOING:
            raise AssertionError(tb) from None
        return "traceback"
    STATS[key]["exit0"] += 1
    return "exit0"


@pytest.mark.parametrize("mutation", sorted(MUTATIONS))
@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_readers_refuse_or_read(base, family, mutation):
    @fuzz_settings(DIRECT_EXAMPLES)
    @given(data=st.data())
    def run(data):
        p, src = _mutated(base, family, mutation, data)
        for reader in READERS[family]:
            _outcome(f"{family}:{mutation}", lambda r=reader: r(base, p, src),
                     f"{reader.__name__} on {mutation} of {src} ({p})")

    run()


# -- through the CLI ----------------------------------------------------------------------
def _commands(b, family: str, p: Path, src: str, out: Path) -> list[tuple[str, list]]:
    d = b["dir"]
    if family == "record":
        partner = d / ("trial.h5" if src != "trial.h5" else "asis.h5")
        return [("check-record", ["check-record", p, "--model", d / "model.h5"]),
                ("balance", ["balance", p, partner, "-o", out])]
    if family == "model":
        slow = [("reduce", ["reduce", p, "-o", out, "--cutoff-hz", "300"]),
                ("synth", ["synth", "pd", p, "-o", out.with_name("pd.h5"), "--speed-step",
                           "200"])] if SLOW else []
        return [("modes", ["modes", p, "-n", "6"]), ("campbell", ["campbell", p, "-o",
                                                                   out.with_suffix(".png")]),
                ("inspect", ["inspect", p, "--json"]), *slow]
    if family == "controller":
        slow = [("rundown", ["rundown", d / "model.h5", "--controller", p, "--force",
                             "--top-speed", "5", "--no-figures", "-o", out])] if SLOW else []
        return [("measure", ["measure", TRUTH, "--test", "impulse", "--duration", "0.05",
                             "--controller", p, "--force", "-o", out]),
                ("inspect", ["inspect", p]), *slow]
    return [("metrics", ["metrics", p.parent, "-o", out.with_suffix(".json")]),
            ("report", ["report", p.parent.parent, "-o", out.with_suffix(".html")]),
            ("inspect", ["inspect", p])]


SENTINEL = b"previous output, must survive a refused run\n"


@pytest.mark.parametrize("mutation", sorted(MUTATIONS))
@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_cli_exit_0_or_2(base, family, mutation):
    @fuzz_settings(CLI_EXAMPLES)
    @given(data=st.data())
    def run(data):
        p, src = _mutated(base, family, mutation, data)
        tree = p.parent.parent
        outdir = b_out = tree.with_name(f"{tree.name}_out")  # outside the tree reported on
        outdir.mkdir()
        for name, args in _commands(base, family, p, src, b_out / "out.h5"):
            outs = [a for a in args if isinstance(a, Path) and a.parent == outdir]
            for o in outs:
                o.write_bytes(SENTINEL)
            key = f"cli:{family}:{mutation}"

            def invoke(args=args, outs=outs, name=name):
                r = _cli(args)
                if r.exception is not None and not isinstance(r.exception, SystemExit):
                    raise AssertionError("".join(traceback.format_exception(r.exception)))
                assert r.exit_code in (0, 2), f"exit {r.exit_code}: {r.output}"
                assert "Traceback" not in r.output, r.output
                if r.exit_code == 2:
                    assert len([ln for ln in r.output.splitlines()
                                if ln.startswith("error:")]) == 1, r.output
                    for o in outs:
                        assert o.read_bytes() == SENTINEL, f"{o} changed by a refused run"
                    raise InputError(r.output.strip().splitlines()[-1])
                for o in outs:
                    if o.suffix == ".h5":
                        extra = _nonfinite(o) - base["baseline"].get(name, set())
                        assert not extra, f"non-finite values written into {o}: {extra}"
                    if o.suffix == ".json":
                        assert "NaN" not in o.read_text() and "Infinity" not in o.read_text()

            _outcome(key, invoke, f"rotor {' '.join(map(str, args))} on {mutation} of {src}")

    run()


def test_zz_no_tracebacks_and_stats():
    """The statistics (printed, and written to $ROTOR_FUZZ_STATS); no traceback anywhere."""
    fams: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for key, c in STATS.items():
        fam = ":".join(key.split(":")[:-1])
        for k, v in c.items():
            fams[fam][k] += v
    doc = {"per_family": {k: dict(v) for k, v in sorted(fams.items())},
           "per_family_and_mutation": {k: dict(v) for k, v in sorted(STATS.items())},
           "direct_examples": DIRECT_EXAMPLES, "cli_examples": CLI_EXAMPLES,
           "tracebacks": TRACEBACKS}
    print(json.dumps(doc["per_family"], indent=1))
    if os.environ.get("ROTOR_FUZZ_STATS"):
        Path(os.environ["ROTOR_FUZZ_STATS"]).write_text(json.dumps(doc, indent=1))
    assert not TRACEBACKS, f"{len(TRACEBACKS)} traceback(s); first:\n{TRACEBACKS[0]}"
