"""Fuzzing the bundled configs (issue 23): a mutated rig, truth or parameters file is either
read into a model or refused with an InputError (exit 2), never a traceback, a hang or a
non-finite number in an artifact.

Each mutation family is a named strategy below. Most examples call the loaders directly
(`load_rig` + `assemble`, `parse_truth` + `virtual_rig`, `load_params` + `check_against`);
fewer run the whole `rotor build` (and `rotor measure` for the truth). Seeded
(``derandomize``) and bounded: ROTOR_FUZZ_EXAMPLES=N sets N examples per family and config
for the direct calls and N // 10 for the CLI runs (default 40 and 3; the CLI runs are marked
slow). ROTOR_FUZZ_STATS=path
writes the counts per family (tried, refused with exit 2, accepted, tracebacks) as JSON;
they are also printed at the end of the module (pytest -s).
"""

from __future__ import annotations

import copy
import json
import math
import os
import re
import shutil
import tempfile
import traceback
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from rotorcli.cli import app
from rotorcli.config import load_rig
from rotorcli.errors import InputError
from rotorcli.fe.assembly import assemble
from rotorcli.identify.params import check_against, load_params
from rotorcli.sim.truth import parse_truth, virtual_rig
from rotorcli.units import UNITS
from rotorcli.yaml_safe import MAX_ALIAS_NODES, MAX_DEPTH

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
NAMES = ("case_study", "thesis_rig", "thesis_rig_truth", "thesis_rig_params")
RIGS = ("case_study", "thesis_rig", "thesis_rig_truth")
TEXT = {n: (CONFIGS / f"{n}.yaml").read_text() for n in NAMES}
DATA = {n: yaml.safe_load(TEXT[n]) for n in NAMES}

EXAMPLES = int(os.environ.get("ROTOR_FUZZ_EXAMPLES", "0") or 0)
DIRECT_EXAMPLES = EXAMPLES or 40
CLI_EXAMPLES = max(EXAMPLES // 10, 3)

runner = CliRunner()
STATS: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))


def fuzz_settings(n: int):
    return settings(derandomize=True, max_examples=n, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


# -- paths in the parsed configs -----------------------------------------------------------
def all_paths(node, prefix=()) -> list[tuple]:
    """Every key path of ``node`` (mappings and sequences walked), the root excluded."""
    out = []
    items = (node.items() if isinstance(node, dict) else
             enumerate(node) if isinstance(node, list) else [])
    for k, v in items:
        out.append((*prefix, k))
        out += all_paths(v, (*prefix, k))
    return out


def value_at(data, path):
    for p in path:
        data = data[p]
    return data


def is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


PATHS = {n: all_paths(DATA[n]) for n in NAMES}
KEY_PATHS = {n: [p for p in PATHS[n] if isinstance(p[-1], str)] for n in NAMES}
NUMBER_PATHS = {n: [p for p in PATHS[n] if is_number(value_at(DATA[n], p))] for n in NAMES}


def replaced(name: str, path: tuple, value) -> bytes:
    data = copy.deepcopy(DATA[name])
    value_at(data, path[:-1])[path[-1]] = copy.deepcopy(value)
    return dump(data)


def deleted(name: str, path: tuple) -> bytes:
    data = copy.deepcopy(DATA[name])
    del value_at(data, path[:-1])[path[-1]]
    return dump(data)


def dump(data) -> bytes:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True).encode()


# -- block lines of the texts (outside flow collections), for text-level mutations ----------
BLOCK_LINE = re.compile(r"^(\s*)(- )?([A-Za-z_][\w.]*):(\s.*|)$")
FLOW_PAIR = re.compile(r"(?<=[{,] )([A-Za-z_]\w*): ([^,{}\[\]\n#]+?)(?=[,}])")


def block_lines(text: str) -> list[int]:
    """Indices of the lines `key: value` / `- key: value` not inside a flow collection."""
    out, depth = [], 0
    for i, line in enumerate(text.splitlines()):
        code = line.split(" #")[0] if not line.lstrip().startswith("#") else ""
        if depth == 0 and BLOCK_LINE.match(code):
            out.append(i)
        depth += sum(code.count(c) for c in "{[") - sum(code.count(c) for c in "}]")
    return out


BLOCK = {n: block_lines(TEXT[n]) for n in NAMES}
FLOW = {n: [(i, m.start(), m.end()) for i, line in enumerate(TEXT[n].splitlines())
            for m in FLOW_PAIR.finditer(line.split(" #")[0])] for n in NAMES}


def with_line(name: str, i: int, new_lines: list[str]) -> bytes:
    lines = TEXT[name].splitlines()
    return ("\n".join(lines[:i] + new_lines + lines[i + 1:]) + "\n").encode()


def set_block_value(name: str, i: int, value_text: str) -> bytes:
    line = TEXT[name].splitlines()[i]
    m = BLOCK_LINE.match(line.split(" #")[0])
    assert m is not None
    return with_line(name, i, [f"{m.group(1)}{m.group(2) or ''}{m.group(3)}: {value_text}"])


# -- the mutation families, one named strategy each ----------------------------------------
WRONG_VALUES = [None, True, False, "text", "", [], {}, [1, 2], {"a": 1}, 7, -2.5, "R1",
                ["x1"], [[]], "2001-01-01", "true", "0x10"]
TAGGED_VALUES = ["!!float abc", "!!int abc", "!!int 1.5", "!!bool maybe", "!!timestamp x",
                 "2001-02-30", "2001-01-01 25:00:00", "!!binary x", "!!str [1]", "!!map [1]",
                 "!!set {a, a}", "!!omap [a: 1, a: 2]", "!!null x", "!python/name:os.system",
                 "!!float 1e400", "!!int 0x" + "f" * 400, "1:30:00", "0o777", "~"]
EXTREMES = [0, -0.0, -1, 1e-300, 5e-324, 1e300, 1.7976931348623157e308, math.inf, -math.inf,
            math.nan, 10**400, -(10**400), 2**63, 2**64 - 1, -(2**63), "1e400", "-1e400",
            "1e-400", 1e13, 1e6, 1e-6, 0.5, "nan", "inf"]
GARBAGE_UNITS = ["N", "furlong", "mm mm", "", "m/s", "kg", "Hz", "N/mm", "1/0", "e", "%"]
SYNTAX_TOKENS = [":", "{", "}", "[", "]", "\t", "&a ", "*a", "*undefined", "!", "!!binary ",
                 "!!python/object:os.system ", "%YAML 1.1\n", "---\n", "...\n", "'", '"', "- ",
                 "? ", "|", ">", "#", "\x00", "\x07", "\ufeff", "é", "\n", ",", "@", "`",
                 "<<: *a\n", "!!set "]


def delete_key(name: str) -> st.SearchStrategy[bytes]:
    """A key removed (required or optional, anywhere)."""
    return st.sampled_from(KEY_PATHS[name]).map(lambda p: deleted(name, p))


def wrong_type(name: str) -> st.SearchStrategy[bytes]:
    """A value (leaf or whole section) replaced by one of another type, or by a YAML value
    with an explicit tag that does not fit it (`!!float abc`, a 30 February)."""
    data_level = st.builds(lambda p, v: replaced(name, p, v), st.sampled_from(PATHS[name]),
                           st.sampled_from(WRONG_VALUES))
    tagged = st.builds(lambda i, v: set_block_value(name, i, v), st.sampled_from(BLOCK[name]),
                       st.sampled_from(TAGGED_VALUES))
    return data_level | tagged


def extreme_number(name: str) -> st.SearchStrategy[bytes]:
    """A number replaced by 0, a negative, NaN, inf, 1e400, 10**400, ... or scaled by 10**k."""
    def scaled(p, k):
        v = value_at(DATA[name], p)
        return replaced(name, p, v * 10**k if isinstance(v, int) and k >= 0 else
                        float(v) * 10.0 ** max(-300, min(k, 300)))

    extreme = st.builds(lambda p, v: replaced(name, p, v), st.sampled_from(NUMBER_PATHS[name]),
                        st.sampled_from(EXTREMES))
    return extreme | st.builds(scaled, st.sampled_from(NUMBER_PATHS[name]),
                               st.integers(-320, 320))


def unit_string(name: str) -> st.SearchStrategy[bytes]:
    """A number written with a unit: a right one, one of another dimension, or garbage."""
    units = sorted({u for table in UNITS.values() for u in table} | set(GARBAGE_UNITS))

    def with_unit(p, unit, number):
        v = value_at(DATA[name], p) if number is None else number
        return replaced(name, p, f"{v} {unit}".strip())

    return st.builds(with_unit, st.sampled_from(NUMBER_PATHS[name]), st.sampled_from(units),
                     st.sampled_from([None, None, "abc", "1e400", "-3", "0", "1e-400", "1.5.2"]))


def syntax_damage(name: str) -> st.SearchStrategy[bytes]:
    """The text cut, a span deleted, a YAML token inserted, an indentation broken."""
    text = TEXT[name]

    def damage(op, pos, span, token):
        pos = min(pos, len(text))
        if op == "truncate":
            return text[:pos]
        if op == "delete":
            return text[:pos] + text[pos + span:]
        if op == "insert":
            return text[:pos] + token + text[pos:]
        lines = text.splitlines(keepends=True)  # re-indent one line
        i = pos % len(lines)
        return "".join(lines[:i] + [" " * (span % 5) + lines[i].lstrip(" ")] + lines[i + 1:])

    return st.builds(damage, st.sampled_from(["truncate", "delete", "insert", "indent"]),
                     st.integers(0, len(text)), st.integers(1, 40),
                     st.sampled_from(SYNTAX_TOKENS)).map(lambda t: t.encode("utf-8",
                                                                            "surrogatepass"))


def duplicate_key(name: str) -> st.SearchStrategy[bytes]:
    """A key repeated in its mapping, block style (a second line) or flow style (`, k: v`)."""
    def block(i, value):
        line = TEXT[name].splitlines()[i]
        m = BLOCK_LINE.match(line.split(" #")[0])
        assert m is not None
        if m.group(2):  # `- key: v`: the copy goes after it, as `  key: v`
            keep = value if value and m.group(4).strip() else m.group(4)
            return with_line(name, i, [line, f"{m.group(1)}  {m.group(3)}:{keep}"])
        return with_line(name, i, [f"{m.group(1)}{m.group(3)}:{value or m.group(4)}", line])

    def flow(where, value):
        i, start, end = where
        line = TEXT[name].splitlines()[i]
        pair = line[start:end]
        key = pair.split(":")[0]
        return with_line(name, i, [line[:end] + f", {key}: {value or pair.split(': ', 1)[1]}"
                                   + line[end:]])

    values = st.sampled_from([None, " 1", " 0", " -1", " x"])
    strategies = [st.builds(block, st.sampled_from(BLOCK[name]), values)]
    if FLOW[name]:
        strategies.append(st.builds(flow, st.sampled_from(FLOW[name]),
                                    st.sampled_from([None, "1", "0", "x"])))
    return st.one_of(strategies)


def deep_nesting(name: str) -> st.SearchStrategy[bytes]:
    """A value replaced by flow or block nesting 1 .. 5000 levels deep."""
    def nest(i, depth, style):
        if style == "flow_list":
            return set_block_value(name, i, "[" * depth + "]" * depth)
        if style == "flow_map":
            return set_block_value(name, i, "{a: " * depth + "1" + "}" * depth)
        line = TEXT[name].splitlines()[i]
        indent = len(line) - len(line.lstrip())
        body = [" " * (indent + 2 * (k + 1)) + "a:" for k in range(min(depth, 400))]
        return with_line(name, i, [line.split(":")[0] + ":", *body])

    return st.builds(nest, st.sampled_from(BLOCK[name]),
                     st.sampled_from([1, 5, 20, MAX_DEPTH - 2, MAX_DEPTH, MAX_DEPTH + 1, 100,
                                      1000, 5000]) | st.integers(1, 300),
                     st.sampled_from(["flow_list", "flow_map", "block"]))


def bomb_text(levels: int, width: int) -> str:
    parts = ["&l0 [" + ", ".join(["lol"] * width) + "]"]
    parts += [f"&l{k} [" + ", ".join([f"*l{k - 1}"] * width) + "]" for k in range(1, levels)]
    return "[" + ", ".join(parts) + "]"


def bomb_alias_nodes(levels: int, width: int) -> int:
    """The nodes the aliases of bomb_text(levels, width) repeat (the loader's count)."""
    size, total = width + 1, 0
    for _ in range(1, levels):
        total += width * size
        size = 1 + width * size
    return total


def anchor_bomb(name: str) -> st.SearchStrategy[bytes]:
    """A value replaced by a billion-laughs bomb (levels x width), or an anchored value reused
    by an alias further down (harmless YAML)."""
    bomb = st.builds(lambda i, lv, w: set_block_value(name, i, bomb_text(lv, w)),
                     st.sampled_from(BLOCK[name]), st.integers(1, 9), st.integers(1, 10))

    def reuse(i, j):
        lo, hi = sorted((i, j))
        lines = TEXT[name].splitlines()
        a, b = (BLOCK_LINE.match(lines[k].split(" #")[0]) for k in (lo, hi))
        assert a is not None and b is not None
        if lo == hi or not a.group(4).strip() or not b.group(4).strip():
            return TEXT[name].encode()
        lines[lo] = f"{a.group(1)}{a.group(2) or ''}{a.group(3)}: &v {a.group(4).strip()}"
        lines[hi] = f"{b.group(1)}{b.group(2) or ''}{b.group(3)}: *v"
        return ("\n".join(lines) + "\n").encode()

    return bomb | st.builds(reuse, st.sampled_from(BLOCK[name]), st.sampled_from(BLOCK[name]))


def empty_or_binary(name: str) -> st.SearchStrategy[bytes]:
    """An empty or comment-only file, random bytes, another encoding, a NUL, a BOM."""
    text = TEXT[name]
    fixed = [b"", b"   \n", b"# nothing\n", b"~\n", b"null\n", b"---\n", b"...\n",
             text.encode("utf-16"), text.encode("utf-32"), (text + "é").encode("latin-1"),
             text.encode()[:-1] + b"\xc3", text.encode().replace(b"\n", b"\x00\n", 1),
             b"\x89PNG\r\n\x1a\n" + bytes(range(256)), "\ufeff".encode() + text.encode()]
    return st.sampled_from(fixed) | st.binary(min_size=1, max_size=400)


FAMILIES: dict[str, Callable[[str], st.SearchStrategy[bytes]]] = {
    f.__name__: f for f in (delete_key, wrong_type, extreme_number, unit_string, syntax_damage,
                            duplicate_key, deep_nesting, anchor_bomb, empty_or_binary)
}


# -- running one mutated file ----------------------------------------------------------------
WORK = Path(tempfile.gettempdir())  # a fresh folder per module run: _work_folder_and_counts
NOMINAL = load_rig(CONFIGS / "thesis_rig.yaml")[0]
AXES = assemble(NOMINAL).axes


def finite_matrices(model) -> bool:
    return all(np.all(np.isfinite(getattr(model, k))) for k in ("M", "K", "C", "G", "K_active",
                                                                 "C_active", "K_inactive"))


def read_directly(name: str, path: Path) -> None:
    """Load ``path`` as config ``name`` as the stages do, and check the model it gives is
    finite. Raises InputError when refused."""
    if name == "thesis_rig_params":
        params, _ = load_params(path)
        check_against(params, NOMINAL, AXES, str(path))
        return
    rig, _ = load_rig(path)
    if name == "thesis_rig_truth":
        vr = virtual_rig(rig, parse_truth(rig, str(path)))
        assert finite_matrices(vr.model) and np.all(np.isfinite(vr.K))
    else:
        assert finite_matrices(assemble(rig))


def record(family: str, outcome: str) -> None:
    STATS[family]["tried"] += 1
    STATS[family][outcome] += 1


def run_direct(family: str, name: str, content: bytes) -> InputError | None:
    path = WORK / f"{name}.yaml"
    path.write_bytes(content)
    try:
        read_directly(name, path)
    except InputError as exc:
        record(family, "refused")
        assert str(exc).startswith(f"{path}: "), str(exc)
        assert "\n" not in str(exc)
        return exc
    except BaseException:
        record(family, "traceback")
        print(f"\n{family} on {name}: traceback for\n{content[:2000]!r}\n{traceback.format_exc()}")
        raise
    record(family, "accepted")
    return None


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("family", list(FAMILIES))
def test_fuzz_loaders(family: str, name: str):
    @fuzz_settings(DIRECT_EXAMPLES)
    @given(content=FAMILIES[family](name))
    def check(content: bytes):
        run_direct(family, name, content)

    check()


# -- properties a family must have beyond "model or InputError" ---------------------------------
@fuzz_settings(DIRECT_EXAMPLES)
@given(data=st.data())
def test_every_duplicate_key_is_refused(data):
    name = data.draw(st.sampled_from(NAMES))
    exc = run_direct("duplicate_key", name, data.draw(duplicate_key(name)))
    assert exc is not None and "duplicate key" in str(exc) and "not allowed" in str(exc)


@fuzz_settings(DIRECT_EXAMPLES)
@given(data=st.data())
def test_every_bomb_beyond_the_limit_is_refused(data):
    name = data.draw(st.sampled_from(NAMES))
    levels, width = data.draw(st.integers(2, 9)), data.draw(st.integers(2, 10))
    i = data.draw(st.sampled_from(BLOCK[name]))
    exc = run_direct("anchor_bomb", name, set_block_value(name, i, bomb_text(levels, width)))
    assert exc is not None
    if bomb_alias_nodes(levels, width) > MAX_ALIAS_NODES:
        assert f"more than {MAX_ALIAS_NODES} YAML nodes" in str(exc)


@fuzz_settings(DIRECT_EXAMPLES)
@given(data=st.data())
def test_every_nesting_beyond_the_limit_is_refused(data):
    name = data.draw(st.sampled_from(NAMES))
    depth = data.draw(st.integers(MAX_DEPTH + 1, 3000))
    exc = run_direct("deep_nesting", name, set_block_value(name, data.draw(
        st.sampled_from(BLOCK[name])), "[" * depth + "]" * depth))
    assert exc is not None and "nesting" in str(exc)


# -- the whole command line --------------------------------------------------------------------
def non_finite_datasets(path: Path) -> list[str]:
    bad: list[str] = []

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset) and obj.dtype.kind in "fc":
            if not np.all(np.isfinite(obj[()])):
                bad.append(name)

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return bad


def run_cli(family: str, args: list[str], content: bytes, ok_codes: tuple[int, ...]) -> None:
    with tempfile.TemporaryDirectory(dir=WORK) as d:
        cfg, out = Path(d) / "config.yaml", Path(d) / "out.h5"
        cfg.write_bytes(content)
        res = runner.invoke(app, [args[0], str(cfg), *args[1:], "-o", str(out)])
        crashed = res.exception is not None and not isinstance(res.exception, SystemExit)
        key = f"cli_{args[0]}"
        STATS[key]["tried"] += 1
        STATS[key]["traceback" if crashed else f"exit_{res.exit_code}"] += 1
        STATS[f"{key}:{family}"]["traceback" if crashed else f"exit_{res.exit_code}"] += 1
        if crashed:
            print(f"\n{family}: traceback for\n{content[:2000]!r}")
            raise res.exception
        assert "Traceback" not in res.output
        assert res.exit_code in ok_codes, res.output
        if res.exit_code == 2:
            assert res.output.startswith(f"error: {cfg}: "), res.output
        if res.exit_code != 0:
            assert sorted(p.name for p in Path(d).iterdir()) == ["config.yaml"]
        else:
            assert non_finite_datasets(out) == []


@pytest.mark.slow
@pytest.mark.parametrize("family", list(FAMILIES))
def test_fuzz_build_cli(family: str):
    @fuzz_settings(CLI_EXAMPLES)
    @given(data=st.data())
    def check(data):
        name = data.draw(st.sampled_from(RIGS))
        run_cli(family, ["build"], data.draw(FAMILIES[family](name)), (0, 2))

    check()


@pytest.mark.slow
@pytest.mark.parametrize("family", ["extreme_number", "wrong_type", "unit_string", "delete_key"])
def test_fuzz_measure_cli(family: str):
    """The truth through a short impulse test: exit 1 (diverged) is a legitimate result."""
    @fuzz_settings(CLI_EXAMPLES)
    @given(content=FAMILIES[family]("thesis_rig_truth"))
    def check(content):
        run_cli(family, ["measure", "--test", "impulse", "--duration", "0.15"], content,
                (0, 1, 2))

    check()


@pytest.fixture(scope="module", autouse=True)
def _work_folder_and_counts():
    global WORK
    WORK = Path(tempfile.mkdtemp(prefix="rotor-fuzz-"))
    yield
    table = {k: dict(v) for k, v in sorted(STATS.items())}
    print("\nfuzz counts per family:")
    for k, v in table.items():
        print(f"  {k:32s} " + ", ".join(f"{a} {b}" for a, b in sorted(v.items())))
    if os.environ.get("ROTOR_FUZZ_STATS"):
        Path(os.environ["ROTOR_FUZZ_STATS"]).write_text(json.dumps(table, indent=1))
    shutil.rmtree(WORK, ignore_errors=True)
