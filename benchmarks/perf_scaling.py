"""Scaling table (issue 21): cost of build, modes, Campbell and one run-down second against
the number of FE nodes (mesh x1, x2, x4, x8) and of the engine's reduced states.

Run: ``.venv/bin/python benchmarks/perf_scaling.py [--runs N] [--factors 1,2,4,8]
[--modes 10,20,40,80] [--json] [--no-write] [--markdown-from PERF_JSON]``;
`benchmarks/perf.py` runs it too. In-process,
library functions, min of ``--runs`` (default 3) wall times each (and the process's CPU
seconds in the JSON), after one untimed build that pays the lazy imports:

- build: :func:`rotorcli.build.build_model` (assembly, member and coupled modes, Campbell at
  the config's speeds, unbalance response, singular values: the whole `rotor build` compute);
- modes: :func:`rotorcli.fe.modal.coupled_modes` at rest, the config's ``n_modes``, on the
  assembled model;
- Campbell: :func:`rotorcli.fe.modal.campbell` at 50 speeds over the speed range;
- run-down second (thesis rig only, it has magnetic bearings): one simulated second of
  :func:`rotorcli.sim.engine.simulate` as `rotor rundown` calls it (nonlinear bearings,
  touchdown on, 10 kHz control rate, the bundled H-inf controller of
  results/thesis_rig/hinf.h5 in the loop, 75 -> 77 Hz of the 2 Hz/s spin-up), after one
  untimed call that loads the numba kernel; the plant is the modal basis up to 3 kHz (mesh
  rows) or of the given number of modes (states rows).

The mesh is refined by cutting every element of every member into k equal ones; the nodes
named in the config keep their place (auto-named nodes are renumbered, listed ones keep their
names and the new ones between them are named ``<left>.<j>``). Writes the markdown table to
``results/bench/scaling.md`` and the result into ``results/bench/perf.json`` ("scaling").
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
OUT_DIR = ROOT / "results" / "bench"
HINF = ROOT / "results" / "thesis_rig" / "hinf.h5"
RIGS = (("case_study", CONFIGS / "case_study.yaml"), ("thesis_rig", CONFIGS / "thesis_rig.yaml"))
CAMPBELL_SPEEDS = 50
NODE_KEYS = ("node", "nodes", "rotor_node", "shaft_node")
RUNDOWN_S = 1.0
RUNDOWN_FROM_HZ, RUNDOWN_RAMP_HZ_S = 75.0, 2.0
CONTROL_RATE_HZ, RECORD_RATE_HZ, F_MAX_HZ = 10_000.0, 2000.0, 3000.0


# ---------------------------------------------------------------------------- refinement


def _member_names(m: dict) -> list[str]:
    """Node names of a member dict (as rotorcli.config.Member.node_names)."""
    n = sum(int(e.get("repeat", 1)) for e in m["elements"])
    if m.get("nodes") is not None:
        return list(m["nodes"])
    prefix = m.get("node_prefix") if m.get("node_prefix") is not None else m["name"] + "."
    return [f"{prefix}{i + 1}" for i in range(n + 1)]


def refine_member(m: dict, k: int) -> tuple[dict, dict[str, str]]:
    """Member dict with each element cut in ``k`` (length / k, repeat x k) and the renaming
    {old node name: new name} that keeps every old node at its position."""
    old = _member_names(m)
    out = copy.deepcopy(m)
    out["elements"] = [{**e, "length": float(e["length"]) / k,
                        "repeat": int(e.get("repeat", 1)) * k} for e in m["elements"]]
    if m.get("nodes") is None:
        return out, {name: _member_names(out)[i * k] for i, name in enumerate(old)}
    new = []
    for a in old[:-1]:
        new += [a, *(f"{a}.{j}" for j in range(1, k))]
    out["nodes"] = [*new, old[-1]]
    return out, {name: name for name in old}


def _rename(obj, names: dict[str, str]):
    """``obj`` (YAML data) with every value under a NODE_KEYS key renamed by ``names``."""
    if isinstance(obj, dict):
        out = {}
        for key, v in obj.items():
            if key in NODE_KEYS and isinstance(v, str):
                out[key] = names.get(v, v)
            elif key in NODE_KEYS and isinstance(v, list):
                out[key] = [names.get(x, x) if isinstance(x, str) else x for x in v]
            else:
                out[key] = _rename(v, names)
        return out
    if isinstance(obj, list):
        return [_rename(v, names) for v in obj]
    return obj


def refine_config(data: dict, k: int) -> dict:
    """Rig YAML data with every member's mesh refined ``k`` times (module docstring)."""
    if k == 1:
        return copy.deepcopy(data)
    members, names = [], {}
    for m in data["members"]:
        rm, ren = refine_member(m, k)
        members.append(rm)
        names.update(ren)
    rest = _rename({key: v for key, v in data.items() if key != "members"}, names)
    return {**rest, "members": members}


# ---------------------------------------------------------------------------- timing


def best(fn: Callable[[], object], runs: int) -> tuple[float, float, object]:
    """(min wall seconds, min CPU seconds of this process over ``runs`` calls, the last
    call's value)."""
    times, cpu, value = [], [], None
    for _ in range(runs):
        c0, t0 = time.process_time(), time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(times), min(cpu), value


def rundown_second(model, config_text: str, controller, runs: int, n_modes: int | None = None
                   ) -> tuple[float, int, int]:
    """(min wall s of one simulated run-down second, modes r, RK4 substeps per period) of
    ``model`` with ``controller`` (engine Controller) as `rotor rundown` sets it up
    (rotorcli.rundown.plan_model); ``n_modes``: that many modes instead of the 3 kHz basis."""
    import numpy as np

    from rotorcli.rundown import plan_model
    from rotorcli.sim.engine import make_plant, simulate

    plan = plan_model(model, config_text, F_MAX_HZ)
    if n_modes is not None:
        plan = replace(plan, plant=make_plant(model, f_max_hz=None, n_modes=n_modes))

    def speed(t):
        return RUNDOWN_FROM_HZ + RUNDOWN_RAMP_HZ_S * np.asarray(t)

    def run(duration):
        return simulate(plan.plant, duration, control_rate_hz=CONTROL_RATE_HZ,
                        record_rate_hz=RECORD_RATE_HZ, speed_hz=speed,
                        unbalance=plan.pattern, speed2_load=plan.speed2_load,
                        bearings=plan.bearings, amplifier=plan.amplifier,
                        touchdown=plan.touchdown, sensors=plan.sensors, controller=controller)

    run(0.01)  # loads (or compiles) the numba kernel: not timed
    t, _, res = best(lambda: run(RUNDOWN_S), runs)
    return t, plan.plant.r, res.substeps


def load_hinf(path: Path = HINF):
    """The bundled H-inf controller as the engine's Controller, or None if it is missing."""
    if not path.exists():
        return None
    from rotorcli.rundown import engine_controller
    from rotorcli.synth import load_controller

    return engine_controller(load_controller(path))


def attempt(row: dict, key: str, fn: Callable[[], tuple]) -> tuple | None:
    """``fn()``, or None with the error under ``row["errors"][key]``: a stage that fails
    on one mesh is a result of the table, not a crash of it."""
    try:
        return fn()
    except Exception as exc:
        row.setdefault("errors", {})[key] = f"{type(exc).__name__}: {exc}"
        return None


def mesh_row(data: dict, k: int, runs: int, controller=None) -> dict:
    """One mesh row: nodes, DOFs and the min times (s) at refinement ``k`` (None and an
    entry in "errors" for a measurement that failed)."""
    import numpy as np

    from rotorcli.build import build_model
    from rotorcli.config import parse_rig
    from rotorcli.fe.assembly import assemble
    from rotorcli.fe.modal import campbell, coupled_modes

    text = yaml.safe_dump(refine_config(data, k), sort_keys=False)
    rig = parse_rig(text, f"<x{k}>")
    row = {"factor": k, "nodes": sum(m.n_elements + 1 for m in rig.members),
           "build_s": None, "modes_s": None, "campbell_s": None, "rundown_1s_s": None,
           "rundown_modes": None, "rundown_substeps": None}
    got = attempt(row, "build", lambda: best(lambda: build_model(rig, text), runs))
    if got is not None:
        row["build_s"], row["build_cpu_s"], result = got
        model = result.model
    else:  # the model build_model analyses: sparse above DENSE_MAX_DOF
        from rotorcli.fe import checks
        from rotorcli.fe.sparse import DENSE_MAX_DOF

        model = assemble(rig, sparse=checks.check_size(rig, None) > DENSE_MAX_DOF)
    row["dof"], row["sparse"] = model.n_dof, bool(model.is_sparse)
    n_modes = rig.analysis.n_modes
    got = attempt(row, "modes", lambda: best(lambda: coupled_modes(model, 0.0, n_modes), runs))
    if got is not None:
        row["modes_s"], row["modes_cpu_s"], _ = got
    sr = rig.speed_range
    speeds = np.linspace(sr.min, sr.max, CAMPBELL_SPEEDS)
    got = attempt(row, "campbell", lambda: best(lambda: campbell(model, speeds, n_modes), runs))
    if got is not None:
        row["campbell_s"], row["campbell_cpu_s"], _ = got
    if controller is not None and rig.magnetic_bearings:
        got = attempt(row, "rundown", lambda: rundown_second(assemble(rig), text, controller,
                                                             runs))
        if got is not None:
            row["rundown_1s_s"], row["rundown_modes"], row["rundown_substeps"] = got
    return row


def warm_up() -> None:
    """One untimed small build, so that the first row does not pay the lazy imports."""
    from rotorcli.build import build_model
    from rotorcli.config import load_rig

    build_model(*load_rig(CONFIGS / "thesis_rig.yaml"))


def states_rows(data: dict, modes: Sequence[int], runs: int, controller) -> list[dict]:
    """One run-down second of the thesis rig (x1 mesh) against the engine's modes."""
    from rotorcli.config import parse_rig
    from rotorcli.fe.assembly import assemble

    text = yaml.safe_dump(data, sort_keys=False)
    model = assemble(parse_rig(text))
    rows = []
    for r in modes:
        if r > model.n_dof:
            continue
        try:
            t, got, sub = rundown_second(model, text, controller, runs, n_modes=r)
        except Exception as exc:  # as in mesh_row
            rows.append({"modes": r, "states": 2 * r, "rundown_1s_s": None, "substeps": None,
                         "rundown_error": f"{type(exc).__name__}: {exc}"})
            continue
        rows.append({"modes": got, "states": 2 * got, "rundown_1s_s": t, "substeps": sub})
    return rows


# ---------------------------------------------------------------------------- output


def _ms(x: float | None) -> str:
    return "-" if x is None else f"{x * 1e3:.1f}"


def _wall_cpu(r: dict, key: str) -> str:
    """"wall / cpu" ms of ``key`` ("build", ...) in a mesh row; "-" when not measured."""
    wall, cpu = r.get(f"{key}_s"), r.get(f"{key}_cpu_s")
    if wall is None:
        return "-"
    return _ms(wall) if cpu is None else f"{_ms(wall)} / {_ms(cpu)}"


def markdown(result: dict) -> str:
    """The README's tables (ms; min of runs)."""
    out = [f"Mesh refinement (min of {result['runs']} runs, ms, wall / CPU; Campbell at "
           f"{CAMPBELL_SPEEDS} speeds; run-down second: 1 s simulated, H-inf loop, 10 kHz, "
           "3 kHz modal basis, wall):", "",
           "| rig | mesh | FE nodes | DOFs | build | modes | Campbell | run-down second "
           "| engine modes |", "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for rig, rows in result["mesh"].items():
        for r in rows:
            out.append(f"| {rig} | x{r['factor']} | {r['nodes']} | {r['dof']} | "
                       f"{_wall_cpu(r, 'build')} | {_wall_cpu(r, 'modes')} | "
                       f"{_wall_cpu(r, 'campbell')} | {_ms(r['rundown_1s_s'])} | "
                       f"{r['rundown_modes'] or '-'} |")
    if result["states"]:
        out += ["", "Run-down second against the engine's reduced states (thesis rig, x1 "
                "mesh; RK4 substeps per control period grow with the highest mode kept):", "",
                "| modes | states | substeps | run-down second (ms) | x real time |",
                "|---:|---:|---:|---:|---:|"]
        for r in result["states"]:
            t = r["rundown_1s_s"]
            out.append(f"| {r['modes']} | {r['states']} | {r['substeps'] or '-'} | "
                       f"{_ms(t)} | {'-' if t is None else f'{RUNDOWN_S / t:.2g}'} |")
    errors = [f"{rig} x{r['factor']} {what}: {why}" for rig, rows in result["mesh"].items()
              for r in rows for what, why in r.get("errors", {}).items()]
    errors += [f"run-down second, {r['modes']} modes: {r['rundown_error']}"
               for r in result["states"] if r.get("rundown_error")]
    if errors:
        out += ["", "Failed (shown as -): " + "; ".join(errors)]
    out += ["", f"Measured {result['utc']} on {result['cpu_count']} cores, load "
            f"{' '.join(f'{x:.2f}' for x in result['loadavg_start'])} at start."]
    return "\n".join(out)


def merge_perf_json(path: Path, result: dict) -> None:
    """Store ``result`` as "scaling" in perf.json, keeping everything else in it."""
    data = {}
    if path.exists():
        try:
            data = json.loads(path.read_text())
        except ValueError:
            data = {}
    data["scaling"] = result
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(path)


def ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x.strip()]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--factors", type=ints, default=[1, 2, 4, 8], help="mesh refinements")
    ap.add_argument("--modes", type=ints, default=[10, 20, 40, 80], help="engine modes")
    ap.add_argument("--rigs", default="case_study,thesis_rig")
    ap.add_argument("--json", action="store_true", help="print the result as JSON last")
    ap.add_argument("--no-write", action="store_true", help="write neither scaling.md nor "
                    "perf.json")
    ap.add_argument("--out-dir", type=Path, default=OUT_DIR)
    ap.add_argument("--markdown-from", type=Path, metavar="PERF_JSON",
                    help="measure nothing: print the tables of PERF_JSON's stored scaling")
    a = ap.parse_args(argv)
    if a.markdown_from is not None:
        print(markdown(json.loads(a.markdown_from.read_text())["scaling"]))
        return 0
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as `make` runs the stages
    from datetime import UTC, datetime

    result = {"utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
              "runs": a.runs, "cpu_count": os.cpu_count(),
              "loadavg_start": list(os.getloadavg()), "mesh": {}, "states": []}
    want = a.rigs.split(",")
    ctrl = load_hinf()
    warm_up()
    for name, path in RIGS:
        if name not in want:
            continue
        data = yaml.safe_load(path.read_text())
        result["mesh"][name] = []
        for k in a.factors:
            print(f"... {name} x{k}", file=sys.stderr, flush=True)
            result["mesh"][name].append(mesh_row(data, k, a.runs, ctrl))
        if name == "thesis_rig" and ctrl is not None:
            print(f"... {name} modes {a.modes}", file=sys.stderr, flush=True)
            result["states"] = states_rows(data, a.modes, a.runs, ctrl)
    result["loadavg_end"] = list(os.getloadavg())
    md = markdown(result)
    result["markdown"] = md
    print(md)
    if not a.no_write:
        a.out_dir.mkdir(parents=True, exist_ok=True)
        (a.out_dir / "scaling.md").write_text(md + "\n")
        merge_perf_json(a.out_dir / "perf.json", result)
        print(f"written {a.out_dir / 'scaling.md'} and {a.out_dir / 'perf.json'} (scaling)")
    if a.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
