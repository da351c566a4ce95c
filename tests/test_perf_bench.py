"""The performance harness's logic (benchmarks/perf.py, benchmarks/perf_scaling.py) on fake
timings: min/median, PASS/FAIL in both senses, the perf.json schema, the ROSS frequency gate,
the run-down's simulated seconds, the --with-make plumbing (a fake command in a fresh clone),
the numba probe's parsing and the mesh refinement. Cheap: no stage is timed here."""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"rotor_bench_{name}",
                                                  ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


perf = _load("perf")
scaling = _load("perf_scaling")


# ---------------------------------------------------------------------------- rows


def test_min_median_and_verdicts():
    row = perf.Row("identify", "rotor identify ...", perf.TARGETS["identify"],
                   runs_s=[12.0, 9.0, 30.0])
    assert row.min_s == 9.0 and row.median_s == 12.0
    perf.judge(row, row.min_s)
    assert row.status == "PASS" and row.passed is True
    perf.judge(row, 10.5)
    assert row.status == "FAIL" and row.passed is False
    # ">=" targets: a rate below the target fails, at or above passes
    t = perf.Target(50.0, "x real time", ">=")
    assert t.met(50.0) and t.met(80.0) and not t.met(49.9)
    assert t.met(None) is None and t.met(float("nan")) is None
    empty = perf.Row("help", "rotor --help", perf.TARGETS["help"])
    assert empty.min_s is None and empty.median_s is None and empty.passed is None
    assert perf.judge(empty, None).status == "not measured"


def test_summary_counts_every_row():
    t = perf.TARGETS["help"]
    rows = [perf.Row("a", "", t, status="PASS"), perf.Row("b", "", t, status="FAIL"),
            perf.Row("c", "", t, status="skipped"), perf.Row("d", "", t)]
    assert perf.summary_line(rows) == "1 of 4 targets met (1 skipped, 1 not measured)"


def test_perf_json_schema(tmp_path):
    rows = [perf.judge(perf.Row("help", "rotor --help", perf.TARGETS["help"],
                                runs_s=[0.3, 0.2, 0.4], cpu_s=[0.2, 0.2, 0.3]), 0.2)]
    data = perf.report(rows, 3, (1.0, 0.5, 0.2), (1.5, 0.6, 0.3), "2026-01-01T00:00:00Z")
    assert {"schema", "utc", "runs", "git", "machine", "summary", "stages"} <= data.keys()
    m = data["machine"]
    for k in ("cpu_count", "cpu_model", "python", "numpy", "scipy", "loadavg_start",
              "loadavg_end"):
        assert k in m
    st = data["stages"][0]
    for k in ("name", "command", "runs_s", "min_s", "median_s", "target", "pass", "notes"):
        assert k in st
    assert st["target"] == {"value": 0.5, "unit": "s", "sense": "<="}
    assert st["min_s"] == 0.2 and st["median_s"] == 0.3 and st["pass"] is True
    out = tmp_path / "perf.json"
    out.write_text(json.dumps({"scaling": {"markdown": "| x |"}}))
    perf.write_json(out, data)  # an earlier scaling table survives a run without one
    back = json.loads(out.read_text())
    assert back["scaling"] == {"markdown": "| x |"} and back["stages"][0]["name"] == "help"


def test_busy_note():
    assert perf.busy_note((1.0, 1, 1), (1.9, 1, 1), 2) == ""
    assert "busy" in perf.busy_note((5.5, 1, 1), (1.0, 1, 1), 2)


def test_parse_only():
    assert perf.parse_only(None) == list(perf.ALL)
    assert perf.parse_only("rundown,help") == ["help", "rundown"]  # table order
    assert perf.parse_only("ross") == list(perf.GROUPS["ross"])
    with pytest.raises(ValueError, match="unknown stage"):
        perf.parse_only("identfy")


# ---------------------------------------------------------------------------- ROSS gate


class FakeRoss:
    """perf_ross's interface with made-up numbers."""

    def __init__(self, ross_f, ok=True, rotor_p=1.0, ross_p=2.0):
        self.ross_f, self.ok, self.rotor_p, self.ross_p = ross_f, ok, rotor_p, ross_p

    def available(self):
        return (self.ok, "" if self.ok else "No module named 'ross'")

    def compare(self, runs=3):
        rotor_f = [10.0, 20.0, 30.0]
        rel = max(abs(a / b - 1) for a, b in zip(rotor_f, self.ross_f, strict=True))
        nodes = [20, 40, 80, 160]
        return {"frequencies_hz": {"rotor": rotor_f, "ross": self.ross_f, "max_rel_diff": rel},
                "campbell": {"speeds": 50, "rotor_s": [0.02, 0.01, 0.03],
                             "ross_s": [1.6, 1.7, 1.65]},
                "unbalance": {"frequencies": 1000, "rotor_s": [0.5, 0.6, 0.7],
                              "ross_s": [3.5, 3.6, 3.7]},
                "scaling": {"nodes": nodes, "rotor_s": [1e-3 * n ** self.rotor_p for n in nodes],
                            "ross_s": [1e-4 * n ** self.ross_p for n in nodes]}}


def test_ross_skipped_without_module_or_ross():
    rows = perf.ross_rows(3, None, "perf_ross missing")
    assert [r.status for r in rows] == ["skipped"] * 3
    assert all("ROSS not installed / perf_ross missing" in r.notes for r in rows)
    rows = perf.ross_rows(3, FakeRoss([10, 20, 30], ok=False))
    assert all(r.status == "skipped" and "No module named 'ross'" in r.notes for r in rows)


def test_the_real_perf_ross_is_skipped_without_ross():
    module, why = perf.load_perf_ross()
    if module is None:
        assert "perf_ross missing" in why
        return
    ok, _ = module.available()
    if ok:
        pytest.skip("ROSS is installed: compare() is a benchmark, not run in the tests")
    rows = perf.ross_rows(1, module)
    assert all(r.status == "skipped" and "ROSS not installed" in r.notes for r in rows)


def test_ross_failure_is_an_error_row():
    class Broken(FakeRoss):
        def compare(self, runs=3):
            raise KeyError("ross blew up")

    rows = perf.ross_rows(3, Broken([10, 20, 30]))
    assert all(r.status == "error" and "ross blew up" in r.notes for r in rows)

    class Refuses(FakeRoss):  # perf_ross's own gate raises RuntimeError with the frequencies
        def compare(self, runs=3):
            raise RuntimeError("ROSS and rotor models differ: {'rotor': [85.4], 'ross': [90.1]}")

    rows = perf.ross_rows(3, Refuses([10, 20, 30]))
    assert all(r.status == "FAIL" and r.value is None and "90.1" in r.notes for r in rows)


def test_ross_gate_refuses_a_ratio_for_another_rotor():
    rows = perf.ross_rows(3, FakeRoss([10.0, 20.0, 30.4]))  # 1.3 % off on the third
    for r in rows:
        assert r.status == "FAIL" and r.value is None and r.runs_s == []
        assert "30.4" in r.notes and "no ratio" in r.notes


def test_ross_ratios_and_growth():
    rows = {r.name: r for r in perf.ross_rows(3, FakeRoss([10.05, 20.0, 29.9]))}
    camp, unb, sc = rows["ross_campbell"], rows["ross_unbalance"], rows["ross_scaling"]
    assert camp.value == pytest.approx(1.6 / 0.01) and camp.status == "PASS"
    assert unb.value == pytest.approx(3.5 / 0.5) and unb.status == "FAIL"  # 7x < 10x
    assert sc.extra["rotor_exponent"] == pytest.approx(1.0)
    assert sc.extra["ross_exponent"] == pytest.approx(2.0)
    assert sc.status == "PASS"
    worse = {r.name: r for r in perf.ross_rows(3, FakeRoss([10, 20, 30], rotor_p=2.5))}
    assert worse["ross_scaling"].status == "FAIL"


def test_loglog_slope_of_a_power_law():
    x = [1, 2, 4, 8]
    assert perf.loglog_slope(x, [3.0 * v ** 1.7 for v in x]) == pytest.approx(1.7)


# ---------------------------------------------------------------------------- run-down


def test_engine_seconds_of_a_calibrated_rundown():
    attrs = {"spinup_profile": "ramp:2", "drag": "30:0.78", "to_hz": 150.0,
             "control_rate_hz": 10000.0, "unbalance_source": "calibrated",
             "cut_time_s": 75.0, "cut_speed_hz": 150.0, "end_hz": 0.0}
    calib = {"peak_speed_hz": 44.61, "open_loop_touchdown_hz": 43.2, "nonlinear_steps": 2}
    s = perf.engine_seconds(attrs, calib)
    coast = 30.0 * math.log((150.0 + 0.78 * 30.0) / (0.78 * 30.0))  # closed form
    assert s["detection_s"] == pytest.approx(75.0)
    # linear spin-up + 3 nonlinear trials (2 without touchdown, the third touched) to 89.22 Hz
    assert s["calibration_s"] == pytest.approx(75.0 + 3 * 89.22 / 2.0)
    assert s["recorded_s"] == pytest.approx(75.0 + coast, abs=1e-4)
    assert s["total_s"] == pytest.approx(s["calibration_s"] + 75.0 + s["recorded_s"])
    # given unbalance, touchdown at 40 Hz on spin-up: no calibration, shorter coast
    given = {**attrs, "unbalance_source": "given", "cut_time_s": 20.0, "cut_speed_hz": 40.0}
    g = perf.engine_seconds(given, {})
    assert g["calibration_s"] == 0.0
    assert g["recorded_s"] == pytest.approx(20.0 + 30.0 * math.log((40 + 23.4) / 23.4),
                                            abs=1e-4)
    stored = perf.engine_seconds({**attrs, "simulated_s": 123.0}, calib)
    assert stored["total_s"] == 123.0


# ---------------------------------------------------------------------------- numba probe


def test_numba_stats_parsing():
    line = 'PERF_PROBE {"numba_loaded": true, "compiled": 0, "loaded": 1, "functions": []}'
    assert perf.probe_stats(f"some output\n{line}\n")["loaded"] == 1
    with pytest.raises(perf.HarnessError, match="no statistics"):
        perf.probe_stats("Traceback ...")


FAKE_MAIN = """
from numba import njit
def run():
    global f, _simulate
    f = njit(lambda x: x + 1)
    f(1)
    class Res:
        info = {"simulated_s": 0.25}
    _simulate = lambda plant, duration_s, *a, **k: None if duration_s > 1 else Res()
    _engine.simulate(None, 2.5)
    _engine.simulate(None, duration_s=0.5)
    return 0
"""


def test_probe_counts_a_compile_and_the_engine_calls(tmp_path):
    """The probe's counting, run on a tiny njit function and two fake engine calls instead
    of a `rotor` command."""
    pytest.importorskip("numba")
    code = perf.PROBE.replace("from rotorcli.cli import run", FAKE_MAIN)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=tmp_path, timeout=60)
    assert r.returncode == 0, r.stderr
    stats = perf.probe_stats(r.stderr)
    assert stats["compiled"] == 1 and stats["loaded"] == 0
    assert stats["engine_s"] == [2.5, 0.25]  # the engine's own count where it gives one


# ---------------------------------------------------------------------------- --with-make


def test_make_rows_not_measured_by_default():
    rows = perf.make_rows(False)
    assert [r.status for r in rows] == ["not measured"] * 2
    assert all("--with-make" in r.notes for r in rows)


@pytest.mark.skipif(shutil.which("git") is None, reason="git not installed")
def test_make_rows_time_a_fake_command_in_a_fresh_clone(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    (repo / "marker.txt").write_text("in the clone\n")
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run([*git, "init", "-q"], check=True)
    subprocess.run([*git, "add", "marker.txt"], check=True)
    subprocess.run([*git, "commit", "-qm", "m"], check=True)
    prep = [sys.executable, "-c", "import pathlib; pathlib.Path('prepared').touch()"]
    ok = [sys.executable, "-c", "import pathlib; assert pathlib.Path('marker.txt').exists(); "
          "assert pathlib.Path('prepared').exists()"]
    bad = [sys.executable, "-c", "import sys; print('boom'); sys.exit(3)"]
    rows = perf.make_rows(True, repo, ((None, prep), ("make_reproduce", ok),
                                       ("make_test", bad)))
    r, t = rows
    assert r.status == "PASS" and len(r.runs_s) == 1 and r.runs_s[0] > 0
    assert "fresh clone" in r.notes and "after" in r.notes
    assert t.status == "error" and "exit 3" in t.notes and "boom" in t.notes
    failed = perf.make_rows(True, repo, ((None, bad), ("make_reproduce", ok)))
    assert failed[0].status == "error" and "preparation" in failed[0].notes
    assert not (repo / "clone").exists()


# ---------------------------------------------------------------------------- harness


def test_main_writes_perf_json(tmp_path, capsys, monkeypatch):
    # `help` and the make rows need no pipeline artifacts (a fresh clone has none)
    monkeypatch.setattr(perf, "TR", tmp_path / "no_results")
    out = tmp_path / "perf.json"
    assert perf.main(["--runs", "1", "--only", "help,make", "-o", str(out), "--json"]) == 0
    printed = capsys.readouterr().out.strip().splitlines()
    last = json.loads(printed[-1])
    assert json.loads(out.read_text())["stages"] == last["stages"]
    names = [s["name"] for s in last["stages"]]
    assert names == ["help", "make_reproduce", "make_test"]
    assert last["stages"][0]["status"] in ("PASS", "FAIL")
    assert len(last["stages"][0]["runs_s"]) == 1
    assert any("targets met" in line for line in printed)


# ---------------------------------------------------------------------------- scaling


def test_refine_keeps_the_named_nodes_in_place():
    from rotorcli.config import parse_rig

    data = yaml.safe_load((ROOT / "configs" / "thesis_rig.yaml").read_text())
    fine = scaling.refine_config(data, 4)
    rig0, rig4 = parse_rig(yaml.safe_dump(data)), parse_rig(yaml.safe_dump(fine))
    for m0, m4 in zip(rig0.members, rig4.members, strict=True):
        assert m4.n_elements == 4 * m0.n_elements
        assert sum(e.length * e.repeat for e in m4.elements) == pytest.approx(
            sum(e.length * e.repeat for e in m0.elements))
    # auto-named rotor: R5 (the 5th node) is now the 17th; listed shaft names are kept
    assert {d.name: d.node for d in rig4.discs}["tube_end_1"] == "R17"
    assert {d.name: d.node for d in rig4.discs}["bearing_1"] == "S6"
    assert rig4.members[1].nodes[:5] == ["S1", "S1.1", "S1.2", "S1.3", "S2"]
    assert rig4.magnetic_bearings[1].rotor_node == "R37"  # R10 -> 1 + 9 * 4


def test_refined_case_study_converges_from_above():
    """FE with consistent mass converges from above: the refined mesh's lowest coupled
    frequencies are a little lower than, and within 1 % of, the bundled mesh's."""
    from rotorcli.config import parse_rig
    from rotorcli.fe.assembly import assemble
    from rotorcli.fe.modal import coupled_modes

    data = yaml.safe_load((ROOT / "configs" / "case_study.yaml").read_text())
    f = [coupled_modes(assemble(parse_rig(yaml.safe_dump(scaling.refine_config(data, k)))),
                       0.0, 4).frequency_hz for k in (1, 2)]
    assert all(f2 <= f1 * (1 + 1e-9) for f1, f2 in zip(f[0], f[1], strict=True))
    assert max(abs(f2 / f1 - 1) for f1, f2 in zip(f[0], f[1], strict=True)) < 0.01


def test_scaling_markdown():
    row = {"factor": 2, "nodes": 50, "dof": 200, "build_s": 1.0, "modes_s": 0.01,
           "campbell_s": 0.2, "rundown_1s_s": None, "rundown_modes": None}
    md = scaling.markdown({"runs": 3, "utc": "2026-01-01T00:00:00Z", "cpu_count": 2,
                           "loadavg_start": [1.0, 1.0, 1.0], "mesh": {"case_study": [row]},
                           "states": [{"modes": 10, "states": 20, "substeps": 1,
                                       "rundown_1s_s": 0.05}]})
    assert "| case_study | x2 | 50 | 200 | 1000.0 | 10.0 | 200.0 | - | - |" in md
    cpu = {**row, "build_cpu_s": 0.5}
    md2 = scaling.markdown({"runs": 3, "utc": "-", "cpu_count": 2, "loadavg_start": [0, 0, 0],
                            "mesh": {"case_study": [cpu]}, "states": []})
    assert "| 1000.0 / 500.0 | 10.0 |" in md2
    assert "| 10 | 20 | 1 | 50.0 | 20 |" in md


def test_a_failing_measurement_is_a_dash_with_its_error():
    row = {"factor": 2, "nodes": 86, "dof": 344, "build_s": None, "modes_s": 0.02,
           "campbell_s": 0.1, "rundown_1s_s": None, "rundown_modes": None}
    assert scaling.attempt(row, "build", lambda: 1 / 0) is None
    assert scaling.attempt(row, "modes", lambda: (1.0, 1.0, None)) == (1.0, 1.0, None)
    assert row["errors"] == {"build": "ZeroDivisionError: division by zero"}
    md = scaling.markdown({"runs": 1, "utc": "-", "cpu_count": 2, "loadavg_start": [0, 0, 0],
                           "mesh": {"case_study": [row]}, "states": []})
    assert "| case_study | x2 | 86 | 344 | - | 20.0 | 100.0 | - | - |" in md
    assert "case_study x2 build: ZeroDivisionError" in md
