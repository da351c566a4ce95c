"""A robustness run or a sweep from start to artifact: inputs, samples, the job key, the
run with resume, the worst sample, the artifact and its figures."""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..fe.assembly import Model
from .artifact import (
    WorkFile,
    read_done,
    result_row,
    summarise,
    work_path,
    worst_index,
    write_robust,
)
from .evaluate import Problem, Sample, sensitivity_curve
from .problem import build_problem
from .spread import (
    Spread,
    combine,
    draw,
    param_entries,
    parse_range,
    parse_spread,
    read_identification,
)


@dataclass
class Inputs:
    """What a run reads: the model (and its rig text, speed range, identification) and the
    controller (a rotorcli.synth.LoadedController)."""

    model_path: str
    model: Model
    config_text: str
    speed_min_hz: float
    speed_max_hz: float
    ident: dict | None
    ctrl_path: str
    ctrl: object


def read_inputs(model_path: str | Path, ctrl_path: str | Path, force: bool = False) -> Inputs:
    """Read and cross-check the model and the controller artifacts (InputError if the
    controller was built for another model, or failed verification without ``force``)."""
    from ..artifacts import Artifact, sha256_bytes
    from ..fe.model_io import MODEL_FORMATS, read_model_artifact
    from ..synth import load_controller

    model, text, smin, smax = read_model_artifact(model_path)
    with Artifact(model_path, MODEL_FORMATS) as art:
        ident = read_identification(art)
    ctrl = load_controller(ctrl_path, force=force)
    ctrl.check_model(2 * model.n_dof, sha256_bytes(text.encode()) if text else "")
    if list(ctrl.axes) != list(model.axes):
        raise InputError(f"controller axes {ctrl.axes} are not the model's {model.axes}",
                         file=str(ctrl_path), field="/controller/axes")
    return Inputs(str(model_path), model, text, smin, smax, ident, str(ctrl_path), ctrl)


def read_spread_file(path: str | Path | None) -> tuple[list[dict], list[tuple], tuple | None]:
    """parse_spread of the file at ``path`` (nothing if None)."""
    if path is None:
        return [], [], None
    from ..yaml_safe import read_text

    return parse_spread(read_text(path), str(path))


@dataclass
class Job:
    """Everything a run needs besides the cluster. ``samples``: all of the run's samples
    (index order); ``key``: the job key (module artifact docstring)."""

    kind: str
    inputs: Inputs
    spread: Spread
    problem: Problem
    samples: list[Sample]
    seed: int
    settings: dict
    key: str = ""
    notes: list[str] = field(default_factory=list)
    rundowns: int = 0
    rundown_settings: object = None


def _key(inp: Inputs, spread: Spread, settings: dict) -> str:
    from ..artifacts import sha256_file

    blob = json.dumps({"model": sha256_file(inp.model_path),
                       "controller": sha256_file(inp.ctrl_path),
                       "spread": spread.describe(), "settings": settings}, sort_keys=True,
                      default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def _speeds(inp: Inputs, speeds: str | None, step: float) -> np.ndarray:
    from ..synth import verification_speeds

    lo, hi = (inp.speed_min_hz, inp.speed_max_hz) if speeds is None else \
        parse_range(speeds, None, "--speeds", 1e5)
    if not (np.isfinite(step) and step > 0):
        raise InputError(f"{step!r} Hz must be > 0", field="--speed-step")
    return verification_speeds(lo, hi, step)


def _problem(inp: Inputs, spread: Spread, speeds_hz: np.ndarray, max_zone: str,
             points: tuple[int, int]) -> Problem:
    from ..synth import model_unbalance

    nf, nu = points
    for v, opt in ((nf, "--freq-points"), (nu, "--unbalance-points")):
        if not (isinstance(v, int) and 10 <= v <= 20000):
            raise InputError(f"{v!r}: allowed 10 .. 20000", field=opt)
    pr = build_problem(inp.model, inp.config_text, inp.ctrl, spread, speeds_hz,
                       model_unbalance(inp.model, inp.config_text), max_zone, inp.model_path)
    pr.n_freq, pr.unb_points = nf, nu
    return pr


def robust_job(inp: Inputs, n: int, seed: int, spread_file: str | Path | None = None,
               bias: str | None = None, speeds: str | None = None, speed_step: float = 25.0,
               max_zone: str = "C", use_identification: bool = True,
               points: tuple[int, int] = (700, 151), rundowns: int = 0,
               rundown_profile: str | None = None) -> Job:
    """The Monte Carlo job: N plants drawn from the spread (module rotorcli.robust.spread);
    ``rundowns``: nonlinear run-downs on the first M of them (rotorcli.robust.rundowns)."""
    if not (isinstance(n, int) and 1 <= n <= 1_000_000):
        raise InputError(f"{n!r}: allowed 1 .. 1000000 samples", field="-n")
    entries, dists, fbias = read_spread_file(spread_file)
    b = parse_range(bias, None, "--bias") if bias is not None else fbias
    ident = inp.ident if use_identification else None
    spread = combine(ident, entries, dists, b)
    if spread.size == 0 and spread.bias is None:
        raise InputError("nothing to vary: the model has no identification with standard "
                         "errors (/identification) and neither --spread nor --bias was given",
                         file=inp.model_path)
    if spread.bias is not None:
        lim = float(np.min(inp.model.current_limit))
        if spread.bias[1] > lim:
            raise InputError(f"bias range up to {spread.bias[1]:g} A is above the current "
                             f"limit {lim:g} A", field="--bias")
    sp = _speeds(inp, speeds, speed_step)
    problem = _problem(inp, spread, sp, max_zone, points)
    samples, clipped = [], 0
    for i in range(n):
        th, ib, c = draw(spread, seed, i)
        clipped += c
        samples.append(Sample(i, tuple(float(x) for x in th), ib))
    settings = {"kind": "robust", "seed": int(seed), "speeds_hz": sp.tolist(),
                "max_zone": max_zone, "unbalance": problem.unbalance, "points": list(points)}
    job = Job("robust", inp, spread, problem, samples, int(seed), settings)
    job.key = _key(inp, spread, settings)
    if clipped:
        job.notes.append(f"{clipped} drawn factors below the floor were clipped to it")
    if not (isinstance(rundowns, int) and 0 <= rundowns <= n):
        raise InputError(f"{rundowns!r}: allowed 0 .. N = {n}", field="--rundowns")
    if rundowns:
        from .rundowns import rundown_settings

        job.rundowns = rundowns
        job.rundown_settings = rundown_settings(problem, inp.config_text, inp.ctrl,
                                                float(sp.max()), rundown_profile, seed)
    return job


def parse_vary(spec: str) -> tuple[str, float, float, int]:
    """'NAME=LO:HI[:COUNT]' -> (name, lo, hi, count; default count 3)."""
    name, _, rng = spec.partition("=")
    parts = rng.split(":")
    try:
        lo, hi = float(parts[0]), float(parts[1])
        k = int(parts[2]) if len(parts) > 2 else 3
        if len(parts) > 3:
            raise ValueError
    except (ValueError, IndexError):
        raise InputError(f"{spec!r}: expected NAME=LO:HI[:COUNT]", field="--vary") from None
    if not name or not (np.isfinite(lo) and np.isfinite(hi)) or hi < lo or not 1 <= k <= 1000:
        raise InputError(f"{spec!r}: expected NAME=LO:HI[:COUNT] with LO <= HI finite, "
                         "COUNT 1..1000", field="--vary")
    return name, lo, hi, k


def sweep_job(inp: Inputs, vary: list[str], params_file: str | Path | None = None,
              random: int | None = None, seed: int = 0, speeds: str | None = None,
              speed_step: float = 25.0, max_zone: str = "C",
              points: tuple[int, int] = (700, 151)) -> Job:
    """A grid (default) or random (``random`` samples, uniform) design over ``vary``:
    'bias_current=LO:HI:K' (A), factors 'NAME=LO:HI:K' relative to the model's value of a
    parameter of the identification or of ``params_file`` (a params or spread file), and
    factors 'weight.W=LO:HI:K' on an H-inf controller's weight W (the controller is then
    re-synthesised per sample on the model: rotorcli.robust.evaluate.redesign)."""
    if not vary:
        raise InputError("give at least one --vary NAME=LO:HI[:COUNT]", field="--vary")
    entries = []
    if params_file is not None:
        from ..yaml_safe import read_text

        entries = param_entries(read_text(params_file), str(params_file))
    spread = combine(inp.ident, entries, [("sd", 0.0)] * len(entries), None)
    names = spread.names
    specs = [parse_vary(v) for v in vary]
    seen = set()
    for nm, lo, hi, _ in specs:
        if nm in seen:
            raise InputError(f"{nm!r} is varied twice", field="--vary")
        seen.add(nm)
        if nm == "bias_current":
            lim = float(np.min(inp.model.current_limit))
            if lo < 0 or hi > lim:
                raise InputError(f"bias_current {lo:g}..{hi:g} A: allowed 0 .. {lim:g} A "
                                 "(the current limit)", field="--vary")
        elif nm.startswith("weight."):
            from ..control.weights import HINF_WEIGHTS

            if inp.ctrl.kind != "hinf":
                raise InputError(f"{nm}: weights can be swept for an H-inf controller only "
                                 f"(this one is {inp.ctrl.kind!r})", field="--vary")
            if nm.split(".", 1)[1] not in HINF_WEIGHTS:
                raise InputError(f"{nm}: allowed weights {', '.join(HINF_WEIGHTS)}",
                                 field="--vary")
            if lo <= 0:
                raise InputError(f"{nm}: factors must be > 0 (got {lo:g})", field="--vary")
        elif nm not in names:
            raise InputError(f"{nm!r} is not bias_current nor a parameter of the "
                             f"identification or --params ({', '.join(names) or 'none'})",
                             field="--vary")
        elif lo <= 0:
            raise InputError(f"{nm}: factors must be > 0 (got {lo:g})", field="--vary")
    if random is not None:
        if not 1 <= random <= 1_000_000:
            raise InputError(f"{random!r}: allowed 1 .. 1000000", field="--random")
        design = []
        for i in range(random):
            u = np.random.default_rng([int(seed), int(i)]).random(len(specs))
            design.append([lo + x * (hi - lo) for (_, lo, hi, _), x in zip(specs, u,
                                                                            strict=True)])
    else:
        axes = [np.linspace(lo, hi, k) if k > 1 else np.array([lo]) for _, lo, hi, k in specs]
        design = [list(p) for p in itertools.product(*axes)]
    wnames = tuple(nm for nm, *_ in specs if nm.startswith("weight."))
    samples = []
    for i, point in enumerate(design):
        th = spread.center.copy()
        ib = None
        wf = []
        for (nm, *_), v in zip(specs, point, strict=True):
            if nm == "bias_current":
                ib = float(v)
            elif nm.startswith("weight."):
                wf.append(float(v))
            else:
                k = names.index(nm)
                th[k] = spread.center[k] * v
        samples.append(Sample(i, tuple(float(x) for x in th), ib, tuple(wf)))
    sp = _speeds(inp, speeds, speed_step)
    problem = _problem(inp, spread, sp, max_zone, points)
    if wnames:
        from ..artifacts import Artifact

        with Artifact(inp.ctrl_path, "rotor-controller") as art:
            if "weights" not in art.f:
                raise InputError("the controller has no /weights to sweep",
                                 file=inp.ctrl_path, field="/weights")
            problem.weights_text = art.text("weights")
        problem.design_names = wnames
    settings = {"kind": "sweep", "seed": int(seed), "vary": [list(s) for s in specs],
                "random": random, "speeds_hz": sp.tolist(), "max_zone": max_zone,
                "unbalance": problem.unbalance, "points": list(points)}
    job = Job("sweep", inp, spread, problem, samples, int(seed), settings)
    job.key = _key(inp, spread, settings)
    job.settings["design"] = design
    return job


def execute(job: Job, output: str | Path, *, scheduler: str | None = None,
            workers: int | None = None, resume: bool = False,
            progress: Callable[[str, int, int], None] | None = None,
            on_start: Callable | None = None) -> tuple[list[dict], dict]:
    """Run ``job``'s samples not already done (``resume``: from the work file or the output
    of the same job), appending each to the work file as it finishes. Returns (rows of all
    samples in index order, run info)."""
    from .driver import client_for, evaluate_serial, run_dask
    from .rundowns import rundown_sample

    wp = work_path(output)
    done: dict[int, dict] = {}
    if resume:
        for p in (Path(output), wp):
            d, note = read_done(p, job.key)
            d = {i: r for i, r in d.items() if i < len(job.samples)}
            if note:
                job.notes.append(note)
            done.update(d)
    todo = [s for s in job.samples if s.index not in done]
    by_index = {s.index: s for s in job.samples}
    rows = dict(done)
    work = WorkFile(wp, job.key, job.spread.size)
    t0 = time.perf_counter()
    info: dict = {"resumed": len(done), "computed": len(todo)}
    try:
        for r in sorted(done.values(), key=lambda r: r["index"]):
            work.add(r)
        total = len(job.samples)
        if progress:
            progress("samples", len(rows), total)

        def on_result(res: dict) -> None:
            s = by_index[res["index"]]
            row = result_row(s.index, s.factor, s.bias_current, res["worker"], res["error"],
                       res["metrics"])
            work.add(row)
            rows[s.index] = row
            if progress:
                progress("samples", len(rows), total)

        rd = job.samples[:job.rundowns]
        rd_rows: list[dict] = []

        def on_rundown(res: dict) -> None:
            rd_rows.append(res)
            if progress:
                progress("run-downs", len(rd_rows), len(rd))

        if workers == 0 and not scheduler:
            evaluate_serial(job.problem, todo, on_result)
            info.update(workers=0, resubmitted=0, worker_rss_bytes={})
            if rd:
                evaluate_serial(job.problem, rd, on_rundown, rundown_sample,
                                job.rundown_settings)
        elif todo or rd:
            with client_for(scheduler, workers) as client:
                info.update(run_dask(client, job.problem, todo, on_result,
                                     job=f"rotor-{job.kind}-{job.key[:12]}",
                                     on_start=on_start))
                if rd:
                    run_dask(client, job.problem, rd, on_rundown,
                             job=f"rotor-rundown-{job.key[:12]}", func=rundown_sample,
                             extra=job.rundown_settings)
        else:
            info.update(workers=0, resubmitted=0, worker_rss_bytes={})
        info["rundown_rows"] = sorted(rd_rows, key=lambda r: r["index"])
    finally:
        work.close()
    info["seconds"] = time.perf_counter() - t0
    return [rows[i] for i in sorted(rows)], info


def worst_sample(job: Job, rows: list[dict]) -> dict:
    """The worst sample (rotorcli.robust.artifact.worst_index) as a truth YAML and its
    sensitivity curve at the speed of its peak."""
    from .truth_yaml import sample_truth

    wi = worst_index(rows)
    r = next(x for x in rows if x["index"] == wi)
    s = job.samples[wi]
    speed = r["metrics"]["sensitivity_peak_speed_hz"]
    speed = float(speed) if np.isfinite(speed) else float(job.problem.design_speed_hz)
    problem = job.problem
    if s.design:  # the controller re-synthesised for that sample (a sweep over weights)
        from .evaluate import redesign

        problem = redesign(problem, s)[0]
    f, S = sensitivity_curve(problem, s, speed)
    header = (f"worst sample {wi} of a `rotor {job.kind}` run (seed {job.seed}): "
              f"max |S| {r['metrics']['sensitivity_peak']:.4g}, "
              f"stable {bool(r['metrics']['stable'])}\nfactors: "
              + ", ".join(f"{n} {v:.4g}" for n, v in zip(job.spread.names, s.factor,
                                                          strict=True))
              + (f"\nbias current {s.bias_current:.4g} A" if s.bias_current is not None
                 else ""))
    text = ""
    if job.inputs.config_text:
        text = sample_truth(job.inputs.config_text, job.spread.entries,
                            np.asarray(s.factor), s.bias_current, job.inputs.model, header)
    return {"index": wi, "speed_hz": speed, "frequency_hz": f, "sensitivity": S,
            "truth_yaml": text}


def sibling_paths(output: str | Path) -> dict[str, Path]:
    """The files written beside the artifact: figures and the worst sample's truth YAML."""
    p = Path(output)
    stem = p.with_suffix("") if p.suffix == ".h5" else p
    return {"histograms": Path(f"{stem}.histograms.png"), "zones": Path(f"{stem}.zones.png"),
            "worst_sensitivity": Path(f"{stem}.worst_sensitivity.png"),
            "worst_truth": Path(f"{stem}.worst.yaml")}


def finish(job: Job, rows: list[dict], info: dict, output: str | Path, prov: dict) -> dict:
    """Write the artifact, the figures and the worst sample's truth YAML (all or none), remove
    the work file; returns the run's summary (the `--json` object)."""
    from ..artifacts import atomic_paths
    from ..plots import save_png
    from .figures import histograms_figure, worst_sensitivity_figure, zones_figure

    summ = summarise(rows)
    worst = worst_sample(job, rows)
    sib = sibling_paths(output)
    metrics = {k: np.array([r["metrics"][k] for r in rows]) for k in rows[0]["metrics"]}
    counts = np.array([summ["zones"][z]["count"] for z in summ["zones"]])
    title = f"rotor {job.kind}: {len(rows)} samples"
    attrs = {"kind": job.kind, "job_key": job.key, "seed": job.seed, "n_samples": len(rows),
             "spread": job.spread.describe(), "settings": job.settings, "summary": summ,
             "worst_index": worst["index"], "notes": "\n".join(job.notes),
             "run": {k: v for k, v in info.items()
                     if k not in ("worker_rss_bytes", "rundown_rows")}}
    rd_rows = info.get("rundown_rows") or []
    if rd_rows:
        from .rundowns import rundown_summary

        attrs["rundowns"] = rundown_summary(rd_rows)
    targets = [Path(output), sib["histograms"], sib["zones"], sib["worst_sensitivity"]]
    if worst["truth_yaml"]:
        targets.append(sib["worst_truth"])
    with atomic_paths(targets) as tmps:
        write_robust(tmps[0], rows, job.spread.names, attrs, prov, job.inputs.config_text,
                     worst, rd_rows)
        save_png(histograms_figure(metrics, title), tmps[1])
        save_png(zones_figure(counts, title + ": ISO 14839-3 zones"), tmps[2])
        save_png(worst_sensitivity_figure(worst["frequency_hz"], worst["sensitivity"],
                                          list(job.inputs.model.axes),
                                          f"worst sample {worst['index']} at "
                                          f"{worst['speed_hz']:g} Hz"), tmps[3])
        if worst["truth_yaml"]:
            tmps[4].write_text(worst["truth_yaml"], encoding="utf-8")
    with contextlib.suppress(OSError):
        work_path(output).unlink()
    out = {"kind": job.kind, "n_samples": len(rows), "seed": job.seed,
           "parameters": job.spread.names, "zones": summ["zones"],
           "probability_unstable": summ["probability_unstable"],
           "probability_outside_zone_b": summ["probability_outside_zone_b"],
           "probability_current_exceeded": summ["probability_current_exceeded"],
           "failed_evaluations": summ["failed_evaluations"],
           "figures": summ["figures"], "worst_index": worst["index"],
           "worst_truth": str(sib["worst_truth"]) if worst["truth_yaml"] else None,
           "output": str(output), "run": attrs["run"], "notes": job.notes}
    if rd_rows:
        out["rundowns"] = attrs["rundowns"]
    rss = info.get("worker_rss_bytes") or {}
    if rss:
        out["worker_rss_mb"] = {k: v / 2**20 for k, v in rss.items()}
    return out
