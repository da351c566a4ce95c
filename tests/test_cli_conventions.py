"""Issue 17: a CLI that follows its own conventions (items 5, 6 and 8).

`--version`; commands listed in pipeline order; help text printed as written (no rich
markup eating "[speed]"); one option name per concept across commands; options with a unit
read through the YAML's unit table; progress that shows up outside a terminal; small output
defects (round-off damping, per-member JSON lists of equal length, touchdown at a speed).
"""

from __future__ import annotations

import inspect
import io
import json
import re
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from rotorcli.cli import PIPELINE_ORDER, app

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
runner = CliRunner()


def _run(args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def _commands() -> dict:
    """Every leaf command by its full name ("synth pd")."""
    root = typer.main.get_command(app)
    out = {}
    for name, cmd in root.commands.items():
        if hasattr(cmd, "commands"):  # a group (synth)
            out.update({f"{name} {sub}": c for sub, c in cmd.commands.items()})
        else:
            out[name] = cmd
    return out


def test_version():
    from rotorcli import __version__

    r = _run(["--version"])
    assert r.exit_code == 0 and r.stdout.strip() == f"rotor {__version__}"


def test_commands_listed_in_pipeline_order():
    r = _run(["--help"])
    assert r.exit_code == 0
    listed = re.findall(r"^  ([a-z][a-z-]*)\s", r.stdout.split("Commands:", 1)[1], flags=re.M)
    known = [c for c in listed if c in PIPELINE_ORDER]
    assert known == sorted(known, key=PIPELINE_ORDER.index)
    assert listed.index("build") == 0 and listed.index("report") > listed.index("rundown")
    assert listed[-2:] == ["inspect", "info"]  # the tools that read any artifact come last


def test_help_text_is_printed_as_written():
    """Square brackets are text, not rich markup: every help string of every option and
    argument appears in its command's --help (whitespace aside)."""
    def squash(s: str) -> str:
        return re.sub(r"\s+", "", s)

    r = _run(["import-csv", "--help"])
    assert "[external_x1..], [speed], [forcing_hz]" in re.sub(r"\s+", " ", r.stdout)
    for name, cmd in _commands().items():
        text = squash(_run([*name.split(), "--help"]).stdout)
        for p in cmd.params:
            h = getattr(p, "help", None)
            if h and "[" in h:
                assert squash(h) in text, (name, p.name, h)


def _options() -> dict[str, list]:
    """option name -> [(command, parameter)]."""
    out: dict[str, list] = {}
    for name, cmd in _commands().items():
        for p in cmd.params:
            for o in getattr(p, "opts", []):
                if o.startswith("--"):
                    out.setdefault(o, []).append((name, p))
    return out


def test_one_name_per_concept():
    opts = _options()
    # the old names of renamed concepts are gone everywhere
    for old in ("--f-max", "--to-hz", "--end-hz", "--start-speed", "--kind"):
        assert old not in opts, (old, [c for c, _ in opts[old]])
    assert {c for c, _ in opts["--cutoff-hz"]} >= {"reduce", "measure", "rundown"}
    assert {c for c, _ in opts["--end-speed"]} >= {"measure", "rundown"}
    assert {c for c, _ in opts["--top-speed"]} >= {"measure", "rundown"}
    assert {c for c, _ in opts["--test"]} >= {"measure", "import-csv"}
    # --controller names a file wherever it appears (the command function's annotation:
    # typer's own record of it differs between its versions)
    cmds = _commands()
    for cmd, p in opts["--controller"]:
        sig = inspect.signature(cmds[cmd].callback, eval_str=True)
        assert sig.parameters[p.name].annotation is Path, (cmd, sig.parameters[p.name])


def test_frequency_options_are_in_hz_and_ki_is_the_current_gain():
    for opt, uses in _options().items():
        for cmd, p in uses:
            h = (getattr(p, "help", "") or "")
            assert "rad/s" not in h or "Hz" in h.split("rad/s")[0], (cmd, opt, h)
            if opt == "--ki":
                assert "N/A" in h, (cmd, h)  # ki: the bearing current gain, as everywhere


def test_cli_units_are_the_yaml_units():
    from rotorcli.cli.common import quantity
    from rotorcli.units import UNITS, parse_quantity

    for dim in ("frequency", "stiffness", "damping", "current", "length", "mass", "time"):
        for unit, factor in UNITS[dim].items():
            if unit:
                assert quantity(dim)(f"3 {unit}") == pytest.approx(3 * factor, rel=1e-15)
                assert quantity(dim)(f"3 {unit}") == parse_quantity(f"3 {unit}", dim)
    assert quantity("frequency")("3000 rpm") == pytest.approx(50.0)
    assert quantity("frequency")("62") == 62.0  # a bare number is SI
    with pytest.raises(typer.BadParameter, match="allowed: 'Hz', 'rpm'"):
        quantity("frequency")("3 furlongs")


@pytest.fixture(scope="module")
def small_model(tmp_path_factory):
    d = tmp_path_factory.mktemp("conv")
    r = _run(["build", CONFIGS / "overhung_rig.yaml", "-o", d / "model.h5", "--json"])
    assert r.exit_code == 0, r.output
    return d / "model.h5", json.loads(r.stdout.strip().splitlines()[-1])


def test_speed_with_a_unit_is_the_same_speed(small_model):
    model, _ = small_model
    a = _run(["modes", model, "--speed", "6000 rpm", "-n", "4", "--json"])
    b = _run(["modes", model, "--speed", "100", "-n", "4", "--json"])
    assert a.exit_code == b.exit_code == 0
    ja, jb = (json.loads(x.stdout.strip().splitlines()[-1]) for x in (a, b))
    assert ja["speed_hz"] == pytest.approx(100.0)
    assert ja["frequency_hz"] == jb["frequency_hz"]
    # gyroscopics split the first rotor mode into backward and forward whirl at speed
    assert ja["whirl"][:2] == ["backward", "forward"]
    bad = _run(["modes", model, "--speed", "6000 furlongs"])
    assert bad.exit_code == 2 and "--speed" in bad.output and "rpm" in bad.output


def test_build_json_one_damping_ratio_per_frequency(small_model):
    _, s = small_model
    for name, m in s["members"].items():
        assert len(m["damping_ratio"]) == len(m["natural_frequencies_hz"]), name
        assert all(0 <= z < 1 for z in m["damping_ratio"])


def test_modes_print_no_round_off_damping():
    from rotorcli.cli.build import clean_zeta

    z = clean_zeta([-5.79e-14, 3e-15, 0.0123, -0.02])
    assert list(z) == [0.0, 0.0, 0.0123, -0.02]  # a growing mode keeps its sign


def test_measure_rundown_reports_touchdown_at_a_speed(tmp_path):
    r = _run(["measure", CONFIGS / "overhung_rig_truth.yaml", "--test", "rundown",
              "--top-speed", "9000 rpm", "--end-speed", "100", "--duration", "1.0",
              "--sample-rate", "1000", "-o", tmp_path / "rd.h5", "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout.strip().splitlines()[-1])
    if s["touchdown"]:
        assert 100.0 <= s["touchdown_speed_hz"] <= 150.0
        assert f"touchdown at {s['touchdown_speed_hz']:.1f} Hz" in r.stdout
    else:
        assert s["touchdown_speed_hz"] is None and "touchdown" not in r.stdout.splitlines()[0]


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_status_lines_every_interval_and_none_for_a_short_stage():
    from rotorcli.progress import StatusLines

    out, clock = io.StringIO(), _Clock()
    s = StatusLines("rundown", out, interval_s=5.0, clock=clock)
    for k in range(10):  # 2 s in all: nothing printed
        clock.t = 0.2 * k
        s.update("spin-up", k, 10, speed_hz=4.0 * k)
    s.finish()
    assert out.getvalue() == ""
    out, clock = io.StringIO(), _Clock()
    s = StatusLines("rundown", out, interval_s=5.0, clock=clock)
    for k in range(61):  # 60 s, an update every second: a line every 5 s
        clock.t = float(k)
        s.update("spin-up", k, 60, speed_hz=2.0 * k)
    s.finish()
    lines = out.getvalue().splitlines()
    assert len(lines) == 12 + 1 and lines[-1].startswith("rundown: done")
    assert lines[0] == "rundown: spin-up 5/60 (8%), speed 10 Hz [5 s]"


def test_progress_mode_follows_the_stream_and_the_environment(monkeypatch):
    from rotorcli.progress import mode, progress

    monkeypatch.delenv("ROTOR_PROGRESS", raising=False)
    assert mode(io.StringIO()) == "lines"

    class Tty(io.StringIO):
        def isatty(self):
            return True

    assert mode(Tty()) == "bar"
    monkeypatch.setenv("ROTOR_PROGRESS", "off")
    assert mode(Tty()) == "off"
    out = io.StringIO()
    with progress("x", stream=out) as update:
        update("a", 1, 2, cost=1.5)
    assert out.getvalue() == ""


def test_numba_kernel_is_cached_on_disk():
    """The compiled kernel is cached (numba `cache=True`): its dispatchers have a file cache
    whose directory can be written, so the compile happens once per install
    (benchmarks/bench_numba_cache.py times it in fresh processes)."""
    import os

    from rotorcli.sim import kernel

    for fn in (kernel._periods,):
        cache = fn._cache
        assert type(cache).__name__ != "NullCache", fn
        path = cache._cache_path
        assert os.access(path, os.W_OK) or not os.path.exists(path), path


def test_synth_prints_the_sensitivity_peak_with_its_frequency(small_model, tmp_path):
    """|S| peak and the frequency where it is, both as stored in the controller artifact."""
    import h5py
    import numpy as np

    model, _ = small_model
    r = _run(["synth", "pd", model, "-o", tmp_path / "pd.h5", "--speed-step", "100"])
    assert r.exit_code in (0, 1), r.output
    path = tmp_path / ("pd.h5" if r.exit_code == 0 else "pd.failed.h5")
    with h5py.File(path) as f:
        peak = f["verification/sensitivity_peak"][()]
        peak_hz = f["verification/sensitivity_peak_hz"][()]
        speeds = f["verification/speeds_hz"][()]
    for j, ax in enumerate(["x1", "y1"]):
        k = int(np.argmax(peak[:, j]))
        line = next(ln for ln in r.stdout.splitlines() if ln.strip().startswith(f"{ax}: |S|"))
        assert (f"|S| peak {peak[k, j]:.3f} at {peak_hz[k, j]:.1f} Hz "
                f"(speed {speeds[k]:g} Hz)") in line
        assert 0 < peak_hz[k, j] < 5000  # below the 10 kHz controller's Nyquist frequency


def test_defaults_follow_the_rig_not_the_thesis(thesis_rig):
    """Bias-study currents, test amplitudes and the balance speed scale with the rig's own
    bias current and first rotor mode; on the thesis rig they come out at Table 6.3's
    0, 2, 3, 4, 5 A (3 A bias) and below its first rotor mode."""
    from rotorcli.bias_study import default_currents
    from rotorcli.config import load_rig
    from rotorcli.fe.assembly import assemble
    from rotorcli.fe.modal import coupled_modes
    from rotorcli.measure import BALANCE_FRACTION, default_balance_speed

    rig, model = thesis_rig
    assert default_currents(model) == pytest.approx([0, 2, 3, 4, 5])
    ov, _ = load_rig(CONFIGS / "overhung_rig.yaml")
    om = assemble(ov)
    ib, lim = float(om.bias_current.max()), float(om.current_limit.min())
    cur = default_currents(om)
    assert cur == pytest.approx([f * ib for f in (0, 2 / 3, 1, 4 / 3, 5 / 3) if f * ib <= lim])
    for r, m in ((rig, model), (ov, om)):
        md = coupled_modes(m, 0.0, 12)
        first = md.frequency_hz[(md.rotor_fraction > 0.5) & (md.frequency_hz > 1e-3)][0]
        assert default_balance_speed(r) == pytest.approx(
            min(BALANCE_FRACTION * first, r.speed_range.max))
    assert default_balance_speed(ov) > 2 * default_balance_speed(rig)  # 125 Hz vs 44 Hz modes


def test_option_parsing_leaves_pydantic_unloaded():
    """Reading a command's options (paths, floats, strings, units, a flag) imports no
    pydantic: typer from 0.29 on coerces every option through a pydantic TypeAdapter,
    which put about 0.07 s of imports and adapters ahead of every command, on `synth
    hinf`'s serial start before its synthesis child (issue 21; pyproject.toml caps typer
    for it). A command that validates a config imports pydantic itself, later."""
    from conftest import python_stdout

    out = python_stdout(
        "import sys, typer; from rotorcli.cli import app; "
        "hinf = typer.main.get_command(app).commands['synth'].commands['hinf']; "
        "ctx = hinf.make_context('hinf', ['m.h5', '-o', 'c.h5', '--gamma-backoff', '0.2', "
        "'--cutoff-hz', '1 kHz', '--discretisation', 'zoh', '--json']); "
        "p = ctx.params; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'pydantic'), "
        "p['gamma_backoff'], p['cutoff_hz'], p['discretisation'], p['json_out'])")
    assert out == "[] 0.2 1000.0 zoh True", out
