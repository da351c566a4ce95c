"""Bad YAML never gets a traceback or a silently wrong model (issue 23).

One test per finding of the fuzzing of the bundled configs: each bad file makes `rotor build`
(`rotor measure` for a truth, the parameters loader for `rotor identify --params`) exit 2 with
one line naming the file and the field, and write nothing.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rotorcli.cli import app
from rotorcli.config import MAX_BUILD_FLOP, MAX_NODES, load_rig, parse_rig
from rotorcli.errors import InputError
from rotorcli.identify.params import load_params
from rotorcli.yaml_safe import MAX_ALIAS_NODES, MAX_DEPTH, MAX_FILE_BYTES

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
RIG = (CONFIGS / "thesis_rig.yaml").read_text()
TRUTH = (CONFIGS / "thesis_rig_truth.yaml").read_text()
PARAMS = (CONFIGS / "thesis_rig_params.yaml").read_text()

runner = CliRunner()


def edited(text: str, old: str, new: str) -> str:
    assert text.count(old) >= 1, old
    return text.replace(old, new, 1)


def build(tmp_path: Path, content: str | bytes):
    """`rotor build` of ``content``: (config path, output path, result)."""
    cfg = tmp_path / "rig.yaml"
    if isinstance(content, bytes):
        cfg.write_bytes(content)
    else:
        cfg.write_text(content)
    out = tmp_path / "model.h5"
    return cfg, out, runner.invoke(app, ["build", str(cfg), "-o", str(out)])


def assert_refused(res, cfg: Path, out: Path, *needles: str) -> str:
    """Exit 2, one line `error: <file>: ...` with every needle, no traceback, nothing written."""
    msg = res.output
    assert res.exit_code == 2, msg
    assert isinstance(res.exception, SystemExit), res.exception  # not an uncaught error
    assert "Traceback" not in msg
    assert msg.startswith(f"error: {cfg}: "), msg
    assert len(msg.strip().splitlines()) == 1, msg
    for needle in needles:
        assert needle in msg, (needle, msg)
    assert not out.exists()
    assert sorted(p.name for p in cfg.parent.iterdir()) == [cfg.name]  # no temporary file
    return msg


# -- the findings, one test each -----------------------------------------------------------
def test_duplicate_material_key_is_refused(tmp_path):
    """A second `steel:` used to give the whole rig E = 1 Pa."""
    text = edited(RIG, "  steel: {E: 2.1e+11, density: 7850}\n",
                  "  steel: {E: 2.1e+11, density: 7850}\n  steel: {E: 1, density: 7850}\n")
    cfg, out, res = build(tmp_path, text)
    line = text.splitlines().index("  steel: {E: 1, density: 7850}") + 1
    assert_refused(res, cfg, out, "materials.steel: ", f"line {line}, ", "duplicate key 'steel'",
                   f"first at line {line - 1}", "duplicate keys are not allowed")


def test_duplicate_mass_key_is_refused(tmp_path):
    """A repeated `mass:` used to give 100 kg instead of 1 (last one won)."""
    text = edited(RIG, "{name: turbine, node: R7, mass: 1.0,",
                  "{name: turbine, node: R7, mass: 1.0, mass: 100,")
    cfg, out, res = build(tmp_path, text)
    assert_refused(res, cfg, out, "discs[2].mass: ", "duplicate key 'mass'",
                   "duplicate keys are not allowed")


def test_duplicate_key_in_a_block_mapping_is_refused(tmp_path):
    text = edited(RIG, "  n_modes: 12\n", "  n_modes: 12\n  n_modes: 100\n")
    cfg, out, res = build(tmp_path, text)
    assert_refused(res, cfg, out, "analysis.n_modes: ", "duplicate key 'n_modes'")


def test_duplicate_support_name_is_refused(tmp_path):
    """README: duplicate names are refused; a support's name was not checked."""
    text = edited(RIG, "{name: rolling_bearing_2,", "{name: rolling_bearing_1,")
    cfg, out, res = build(tmp_path, text)
    assert_refused(res, cfg, out, "supports[1].name: ", "duplicate name 'rolling_bearing_1'")


@pytest.mark.parametrize("kind,old,new,field", [
    ("disc", "{name: tube_end_2,", "{name: tube_end_1,", "discs[1].name"),
    ("member", "  - name: shaft_2 ", "  - name: shaft_1 ", "members[2].name"),
    ("coupling", "{name: control_stiffness_2,", "{name: control_stiffness_1,",
     "couplings[1].name"),
    ("bearing", "{name: mb_2,", "{name: mb_1,", "magnetic_bearings[1].name"),
    ("sensor", "{name: external_2,", "{name: external_1,", "sensors.external[1].name"),
])
def test_duplicate_names_are_refused(tmp_path, kind, old, new, field):
    cfg, out, res = build(tmp_path, edited(RIG, old, new))
    assert_refused(res, cfg, out, f"{field}: duplicate name")


def billion_laughs(levels: int = 9, width: int = 10) -> str:
    lines = ["  - &l0 [lol, lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for i in range(1, levels):
        lines.append(f"  - &l{i} [" + ", ".join([f"*l{i - 1}"] * width) + "]")
    return "description:\n" + "\n".join(lines) + "\n"


def test_anchor_bomb_is_refused_quickly(tmp_path):
    """Nine lines that expand to 10**9 strings."""
    text = edited(RIG, "description: Chapter 6 test rig, nominal model\n", billion_laughs())
    t0 = time.perf_counter()
    cfg, out, res = build(tmp_path, text)
    assert time.perf_counter() - t0 < 10
    assert_refused(res, cfg, out, "description[", f"more than {MAX_ALIAS_NODES} YAML nodes",
                   "alias")


def test_recursive_alias_is_refused(tmp_path):
    cfg, out, res = build(tmp_path, edited(RIG, "description: Chapter 6 test rig, nominal model",
                                           "description: &d [x, *d]"))
    assert_refused(res, cfg, out, "description[1]: ", "recursive aliases are not allowed")


def test_a_few_aliases_are_still_read():
    """Aliases below the limit are YAML as usual: the same rig as written out."""
    text = edited(RIG, "  steel: {E: 2.1e+11, density: 7850}", "  steel: &steel {E: 2.1e+11, "
                  "density: 7850}\n  steel_copy: *steel")
    rig = parse_rig(text, "rig.yaml")
    assert rig.materials["steel_copy"] == rig.materials["steel"]


@pytest.mark.parametrize("depth", [MAX_DEPTH + 1, 200, 5000])
def test_deep_nesting_is_refused(tmp_path, depth):
    text = edited(RIG, "description: Chapter 6 test rig, nominal model",
                  "description: " + "[" * depth + "]" * depth)
    cfg, out, res = build(tmp_path, text)
    msg = assert_refused(res, cfg, out, "nesting")
    if depth < 1000:  # deeper, libyaml's own scanner limit refuses it first (no key path)
        assert "description[0][0]" in msg and f"deeper than {MAX_DEPTH} levels" in msg


def test_deep_block_nesting_is_refused(tmp_path):
    nested = "".join("  " * (i + 1) + "a:\n" for i in range(MAX_DEPTH + 5))
    text = edited(RIG, "description: Chapter 6 test rig, nominal model\n",
                  "description:\n" + nested)
    cfg, out, res = build(tmp_path, text)
    assert_refused(res, cfg, out, "description.a.a.a", f"deeper than {MAX_DEPTH} levels")


def test_nesting_within_the_limit_is_only_a_schema_error(tmp_path):
    text = edited(RIG, "description: Chapter 6 test rig, nominal model",
                  "description: " + "[" * 20 + "]" * 20)
    cfg, out, res = build(tmp_path, text)
    assert_refused(res, cfg, out, "description: ", "valid string")


@pytest.mark.parametrize("literal", ["1e400", "1.0e+400", "-1e400", ".inf", "-.inf", ".nan"])
def test_non_finite_modulus_is_refused(tmp_path, literal):
    """`1e400` is YAML text that float() reads as inf; 1.0e+400 is YAML's own inf."""
    cfg, out, res = build(tmp_path, edited(RIG, "E: 2.1e+11", f"E: {literal}"))
    assert_refused(res, cfg, out, "materials.steel.E: ", "not a finite number")


def test_huge_int_is_refused(tmp_path):
    """10**400 written as an integer: `float()` of it raised OverflowError (a traceback)."""
    cfg, out, res = build(tmp_path, edited(RIG, "density: 7850", "density: 1" + "0" * 400))
    assert_refused(res, cfg, out, "materials.steel.density: ", "too large for a number")


def test_int_with_too_many_digits_is_refused(tmp_path):
    """More digits than Python converts (4300): PyYAML's int() raised ValueError."""
    cfg, out, res = build(tmp_path, edited(RIG, "density: 7850", "density: 1" + "0" * 5000))
    assert_refused(res, cfg, out, "materials.steel.density: ", "too many digits")


@pytest.mark.parametrize("literal", [".nan", ".inf", "1e400"])
def test_nan_z0_is_refused(tmp_path, literal):
    """A member's z0 was a plain float: NaN and inf were stored in the artifact."""
    cfg, out, res = build(tmp_path, edited(RIG, "z0: -0.17", f"z0: {literal}"))
    assert_refused(res, cfg, out, "members[1].z0: ", "not a finite number")


def test_1e308_unbalance_is_refused(tmp_path):
    """It filled the response with inf and NaN, exit 0."""
    cfg, out, res = build(tmp_path, edited(RIG, "mass: 0.005, radius", "mass: 1.0e+308, radius"))
    assert_refused(res, cfg, out, "unbalance[0].mass: ", "allowed: 1e-06 .. 1e+06 kg")


def test_unbalance_beyond_one_kg_m_is_refused(tmp_path):
    cfg, out, res = build(tmp_path, edited(RIG, "mass: 0.005, radius: 0.04",
                                           "mass: 50, radius: 0.04"))
    assert_refused(res, cfg, out, "unbalance[0]: ", "2 kg m", "allowed: up to 1 kg m")


@pytest.mark.parametrize("content", ["", "\n\n", "# only a comment\n", "~\n", "---\n"])
def test_empty_file_is_refused(tmp_path, content):
    cfg, out, res = build(tmp_path, content)
    assert_refused(res, cfg, out, "the file is empty")


@pytest.mark.parametrize("content,needle", [
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "not UTF-8 text (byte 0x89 at offset 0)"),
    (b"name: rig\x00\x01\x02", "NUL byte at offset 9"),
    ("name: caf\u00e9\n".encode("latin-1"), "not UTF-8 text"),
    (RIG.encode("utf-16"), "not UTF-8 text"),
])
def test_binary_file_is_refused(tmp_path, content, needle):
    cfg, out, res = build(tmp_path, content)
    assert_refused(res, cfg, out, needle, "binary")


def test_syntax_error_is_refused(tmp_path):
    """An unclosed flow mapping: libyaml finds it at the next top-level key."""
    text = edited(RIG, "materials:", "materials: [{")
    line = next(i for i, s in enumerate(text.splitlines(), 1) if s.startswith("members:"))
    cfg, out, res = build(tmp_path, text)
    assert_refused(res, cfg, out, f"line {line}, column 1: not valid YAML: did not find "
                   "expected ',' or '}'")


def test_too_large_a_file_is_refused(tmp_path):
    padding = "# " + "x" * 98 + "\n"
    text = RIG + padding * (MAX_FILE_BYTES // len(padding) + 1)
    cfg, out, res = build(tmp_path, text)
    assert_refused(res, cfg, out, f"larger than {MAX_FILE_BYTES} bytes")


def test_not_a_mapping_is_refused(tmp_path):
    cfg, out, res = build(tmp_path, "- name: rig\n")
    assert_refused(res, cfg, out, "top level must be a mapping of rig fields, not a list")


# -- numbers: ranges, units, counts --------------------------------------------------------
@pytest.mark.parametrize("old,new,needle", [
    ("E: 2.1e+11", "E: 1.0e+14", "materials.steel.E: value 100000000000000.0: out of range; "
     "allowed: 100000 .. 1e+13 Pa"),
    ("E: 2.1e+11", "E: 1000", "allowed: 100000 .. 1e+13 Pa"),
    ("density: 7850", "density: 0.5", "materials.steel.density: value 0.5: out of range; "
     "allowed: 1 .. 100000 kg/m^3"),
    ("{length: 0.12, od: 0.09, id: 0.08}", "{length: 1000, od: 0.09, id: 0.08}",
     "members[0].elements[0].length: value 1000: out of range; allowed: 0.0001 .. 100 m"),
    ("{length: 0.12, od: 0.09, id: 0.08}", "{length: -0.12, od: 0.09, id: 0.08}",
     "members[0].elements[0].length: value -0.12: must be > 0; allowed: 0.0001 .. 100 m"),
    ("{name: turbine, node: R7, mass: 1.0,", "{name: turbine, node: R7, mass: 2.0e+6,",
     "discs[2].mass: value 2000000.0: out of range; allowed: 1e-06 .. 1e+06 kg"),
    ("{name: rolling_bearing_1, node: R1, k: 2.0e+8", "{name: rolling_bearing_1, node: R1, "
     "k: -2.0e+8", "supports[0].k: value -200000000.0: must be >= 0; allowed: 0 .. 1e+14 N/m"),
    ("speed_range: {min: 0, max: 150}", "speed_range: {min: 0, max: 2.0e+5}",
     "speed_range.max: value 200000.0: out of range; allowed: 0 .. 100000 Hz"),
    ("bias_current: 3.0, current_limit: 6.0", "bias_current: 7.0, current_limit: 6.0",
     "magnetic_bearings[0]: bias_current 7 A is above current_limit 6 A"),
    ("turns: 120,", "turns: 120.5,", "magnetic_bearings[0].turns: value 120.5: expected a "
     "whole number; allowed: 1 .. 100000"),
    ("campbell_speeds: 100", "campbell_speeds: 10000", "analysis.campbell_speeds: value 10000: "
     "out of range; allowed: 2 .. 2000"),
    ("campbell_speeds: 100", "campbell_speeds: true", "analysis.campbell_speeds: value True: "
     "expected a whole number"),
    ("sv_points: 600", "sv_points: 1.0e+300", "analysis.sv_points: value 1e+300: out of "
     "range; allowed: 2 .. 20000"),
    ("sv_points: 600", "sv_points: .inf", "analysis.sv_points: value inf: expected a whole "
     "number; allowed: 2 .. 20000"),
    ("n_modes: 12", "n_modes: -3", "analysis.n_modes: value -3: out of range; allowed: 1 .. 200"),
    ("damping: {stiffness: 3.4e-5}   #", "damping: {stiffness: 1}   #",
     "members[0].damping.stiffness: value 1: out of range; allowed: 0 .. 0.01 s"),
    ("phase: 0}", "phase: 1.0e+20}", "unbalance[0].phase: value 1e+20: out of range; "
     "allowed: -3600 .. 3600 deg"),
    ("k: 2.0e+8, kr: 50}", "k: \"10 N\", kr: 50}", "supports[0].k: value '10 N': unit 'N' is "
     "not a stiffness unit; allowed: 'N/m', 'N/mm'"),
    ("gap: 0.7e-3,", "gap: abc mm,", "magnetic_bearings[0].gap: value 'abc mm': cannot be read "
     "as '<number> <unit>'"),
    ("gap: 0.7e-3,", "gap: \"1e400 mm\",", "magnetic_bearings[0].gap: value '1e400 mm': not a "
     "finite number"),
])
def test_out_of_range_numbers_are_refused_with_the_allowed_range(tmp_path, old, new, needle):
    cfg, out, res = build(tmp_path, edited(RIG, old, new))
    assert_refused(res, cfg, out, needle)


def test_unit_strings_still_work():
    """'10 N/mm' and friends convert to SI; the same rig as written in SI."""
    text = (RIG.replace("k: 2.0e+8, kr: 50}", "k: \"2e5 N/mm\", kr: \"50 N m/rad\"}")
            .replace("gap: 0.7e-3,", "gap: 0.7 mm,").replace("E: 2.1e+11", "E: 210 GPa")
            .replace("speed_range: {min: 0, max: 150}", "speed_range: {min: 0, max: 9000 rpm}"))
    rig, si = parse_rig(text, "rig.yaml"), parse_rig(RIG, "rig.yaml")
    assert rig.supports[0].k == pytest.approx(si.supports[0].k, rel=1e-12)
    assert rig.supports[0].kr == si.supports[0].kr == 50
    assert rig.magnetic_bearings[0].gap == pytest.approx(si.magnetic_bearings[0].gap, rel=1e-12)
    assert rig.materials["steel"].E == pytest.approx(si.materials["steel"].E, rel=1e-12)
    assert rig.speed_range.max == pytest.approx(150.0, rel=1e-12)


def test_counts_are_whole_numbers():
    rig = parse_rig(edited(RIG, "campbell_speeds: 100", "campbell_speeds: 100.0"), "rig.yaml")
    assert rig.analysis.campbell_speeds == 100 and isinstance(rig.analysis.campbell_speeds, int)
    for bad in ("100.5", ".nan", "'100'", "[100]"):
        with pytest.raises(InputError, match="campbell_speeds: .*expected a whole number"):
            parse_rig(edited(RIG, "campbell_speeds: 100", f"campbell_speeds: {bad}"), "rig.yaml")


def test_too_big_an_analysis_is_refused_before_it_runs(tmp_path):
    """Allowed counts that together would take minutes (2000 Campbell speeds, each a
    200-state eigenproblem for 200 modes): refused at once, naming what to reduce."""
    text = edited(edited(RIG, "n_modes: 12", "n_modes: 200"), "campbell_speeds: 100",
                  "campbell_speeds: 2000")
    t0 = time.perf_counter()
    cfg, out, res = build(tmp_path, text)
    assert time.perf_counter() - t0 < 10
    msg = assert_refused(res, cfg, out, "analysis: ", f"allowed: up to {MAX_BUILD_FLOP:.0e}",
                         "campbell_speeds")
    need = float(re.search(r"about (\S+) floating-point operations", msg).group(1))
    assert MAX_BUILD_FLOP < need < 2 * MAX_BUILD_FLOP  # Campbell: 2000 x 25 x 200^3 = 4e11
    ok = edited(edited(RIG, "n_modes: 12", "n_modes: 200"), "campbell_speeds: 100",
                "campbell_speeds: 1000")  # half of it is within the budget
    assert parse_rig(ok, "rig.yaml").analysis.campbell_speeds == 1000


def test_too_many_nodes_are_refused(tmp_path):
    """Refused before any node name is made (a 1 MiB file can ask for 3e7 of them)."""
    row = "{length: 0.001, od: 0.09, id: 0.08, repeat: 1000}"
    text = edited(RIG, "{length: 0.12, od: 0.09, id: 0.08}     # R1-R2",
                  f"{row}\n      - {row}\n      - {row}  # R1-R2")
    cfg, out, res = build(tmp_path, text)
    assert_refused(res, cfg, out, "members[0].elements: ", f"more than {MAX_NODES} nodes")


def test_the_bundled_configs_are_within_every_limit():
    for name in ("case_study", "thesis_rig", "thesis_rig_truth"):
        rig, text = load_rig(CONFIGS / f"{name}.yaml")
        assert rig.name and text.startswith("#")
    assert load_params(CONFIGS / "thesis_rig_params.yaml")[0].parameters


# -- the truth (rotor measure) and the parameters file (rotor identify --params) ----------------
def measure(tmp_path: Path, text: str):
    cfg = tmp_path / "truth.yaml"
    cfg.write_text(text)
    out = tmp_path / "record.h5"
    return cfg, out, runner.invoke(app, ["measure", str(cfg), "--test", "impulse",
                                         "--duration", "0.05", "-o", str(out)])


@pytest.mark.parametrize("old,new,needle", [
    ("    loss_damping: 5 ", "    loss_damping: 5\n    loss_damping: 50 ",
     "truth.bearings.loss_damping: line "),
    ("    - {node: R7, coefficient: 4.0e-5, angle: 90}",
     "    - {node: R7, coefficient: .nan, angle: 90}",
     "truth.aero[0].coefficient: value nan: not a finite number"),
    ("touchdown: {stiffness: 1.0e+8,", "touchdown: {stiffness: 1.0e+20,",
     "truth.touchdown.stiffness: value 1e+20: out of range; allowed: 0 .. 1e+10 N/m"),
    ("    - {support: clamp_1b, x: 0.6, y: 1.6}", "    - {support: clamp_1a, x: 0.6, y: 9}",
     "truth.supports[1].support: support 'clamp_1a' is scaled twice"),
    ("    - {end: 2, amplitude: 0.8e-5, phase: -60}",
     "    - {end: 1, amplitude: 0.8e-5, phase: -60}",
     "truth.runout[1].end: end 1 has a run-out already"),
    ("eccentricity: {x1: 1.0e-5,", "eccentricity: {x1: 1.0e-3,",
     "truth.bearings.eccentricity.x1: 0.001 m is not inside the air gap"),
    ("  amplifier: {bandwidth_hz: 2000, delay_s: 1.0e-4}",
     "  amplifier: {bandwidth_hz: 2000, delay_s: .inf}",
     "truth.amplifier.delay_s: value inf: not a finite number"),
])
def test_bad_truth_is_refused_by_measure(tmp_path, old, new, needle):
    cfg, out, res = measure(tmp_path, edited(TRUTH, old, new))
    assert_refused(res, cfg, out, needle)


def test_the_base_plate_mounts_must_be_in_range():
    text = TRUTH + "  base_plate: {mass: 1.0e+5, frequency_hz: 5000}\n"
    from rotorcli.sim.truth import parse_truth

    rig = parse_rig(text, "truth.yaml")
    with pytest.raises(InputError, match=r"truth\.base_plate: .* allowed: 0 \.\. 1e\+14 N/m"):
        parse_truth(rig, "truth.yaml")


def load_params_text(tmp_path: Path, text: str):
    p = tmp_path / "params.yaml"
    p.write_text(text)
    return p, lambda: load_params(p)


@pytest.mark.parametrize("old,new,needle", [
    ("stage_width: 0.2 ", "stage_width: 0.2\nstage_width: 0.9 ",
     "stage_width: line 13, column 1: duplicate key 'stage_width' (first at line 12, "
     "column 1)"),
    ("  - {name: kn_x1, kind: bearing_kn, axes: [x1]}",
     "  - {name: kn_x1, kind: bearing_kn, axes: [x1], bounds: [0.5, .inf]}",
     "parameters[0].bounds[1]: value inf: not a finite number"),
    ("max_extra_stages: 0 ", "max_extra_stages: 1" + "0" * 400 + " ",
     "max_extra_stages: value <an integer of"),
    ("frequency: {f_min_hz: 5,", "frequency: {f_min_hz: 500,",
     "frequency: f_min_hz = 500 Hz must be below f_max_hz = 450 Hz"),
    ("basis_max_hz: 2500", "basis_max_hz: 1e400", "basis_max_hz: value '1e400': not a finite"),
])
def test_bad_params_are_refused(tmp_path, old, new, needle):
    path, load = load_params_text(tmp_path, edited(PARAMS, old, new))
    with pytest.raises(InputError) as err:
        load()
    assert str(err.value).startswith(f"{path}: ") and needle in str(err.value), str(err.value)


@pytest.fixture(scope="module")
def small_model(tmp_path_factory) -> Path:
    """configs/thesis_rig.yaml with few analysis points, built."""
    d = tmp_path_factory.mktemp("model")
    cfg = d / "rig.yaml"
    cfg.write_text(RIG.replace("campbell_speeds: 100", "campbell_speeds: 3")
                   .replace("response_speeds: 1000", "response_speeds: 5")
                   .replace("sv_points: 600", "sv_points: 5"))
    res = runner.invoke(app, ["build", str(cfg), "-o", str(d / "model.h5")])
    assert res.exit_code == 0, res.output
    return d / "model.h5"


def test_identify_refuses_a_duplicate_key_in_params(tmp_path, small_model):
    cfg = tmp_path / "params.yaml"
    cfg.write_text(edited(PARAMS, "  - {name: kn_x1, kind: bearing_kn, axes: [x1]}",
                          "  - {name: kn_x1, kind: bearing_kn, axes: [x1], axes: [y1]}"))
    out = tmp_path / "identified.h5"
    res = runner.invoke(app, ["identify", str(small_model), str(tmp_path / "no_record.h5"),
                              "--params", str(cfg), "-o", str(out)])
    assert res.exit_code == 2, res.output
    assert res.output.startswith(f"error: {cfg}: parameters[0].axes: line ")
    assert "duplicate key 'axes'" in res.output and "Traceback" not in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["params.yaml"]


def test_weights_file_goes_through_the_safe_loader():
    """A controller weights file (synth --weights) is user YAML too: a repeated key is refused,
    not silently taken last-one-wins."""
    from rotorcli.control.weights import parse_weights
    from rotorcli.errors import InputError

    text = "kind: hinf\nweights:\n  sensor: {gain: 3.7e+3}\n  sensor: {gain: 1}\n"
    with pytest.raises(InputError) as exc:
        parse_weights(text, "w.yaml")
    assert "w.yaml" in str(exc.value) and "duplicate" in str(exc.value)
    assert "sensor" in str(exc.value)
