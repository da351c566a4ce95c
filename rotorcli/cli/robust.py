"""`rotor robust` and `rotor sweep`: a controller verified on many plants, on Dask."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app
from .common import JSON_OPTION, OUT_OPTION, check_output, emit_json, handle_errors, progress_bar

MODEL_ARG = typer.Argument(..., help="model artifact (`rotor build`, `identify` or `diagnose`)")
CTRL_ARG = typer.Argument(..., help="controller artifact (`rotor synth`)")
SCHED = typer.Option(None, "--scheduler", help="address of an existing Dask scheduler, e.g. "
                     "tcp://HOST:8786 (default: a LocalCluster on this machine)")
WORKERS = typer.Option(None, "--workers", help="LocalCluster worker processes (default: the "
                       "machine's cores; 0: no Dask, in this process)")
RESUME = typer.Option(False, "--resume", help="reuse the samples of an interrupted (or "
                      "smaller) run of the same job from OUT.partial.h5 / OUT")
SPEEDS = typer.Option(None, "--speeds", help="verification speed range MIN:MAX, Hz "
                      "(default: the model's)")
STEP = typer.Option(25.0, "--speed-step", help="verification speed step, Hz")
ZONE = typer.Option("C", "--max-zone", help="worst accepted ISO 14839-3 zone (A-D) for a "
                    "sample to count as verified")
FORCE = typer.Option(False, "--force", help="accept a controller that failed its own "
                     "verification")
FREQ_POINTS = typer.Option(700, "--freq-points", help="frequency points of each speed's "
                           "margins and sensitivity (as `rotor synth`)")
UNB_POINTS = typer.Option(151, "--unbalance-points", help="speeds of the unbalance response "
                          "(refined around its peaks)")
SEED = typer.Option(0, "--seed", help="seed of the draws (sample i depends on (seed, i) only)")


def _zone(z: str) -> str:
    from ..errors import InputError

    z = z.upper()
    if z not in ("A", "B", "C", "D"):
        raise InputError(f"{z!r}: expected A, B, C or D", field="--max-zone")
    return z


def _workers(n: int | None) -> int | None:
    from ..errors import InputError

    if n is not None and not 0 <= n <= 4096:
        raise InputError(f"{n!r}: allowed 0 .. 4096", field="--workers")
    return n


def _run(job, output: Path, scheduler, workers, resume, json_out, inputs) -> None:
    from ..artifacts import provenance
    from ..robust import execute, finish

    with progress_bar(f"{job.kind}") as prog:
        rows, info = execute(job, output, scheduler=scheduler, workers=workers,
                             resume=resume, progress=prog)
    s = finish(job, rows, info, output, provenance(job.inputs.config_text, inputs=inputs))
    z = s["zones"]
    typer.echo(f"{job.kind}: {s['n_samples']} samples ({info['resumed']} resumed, "
               f"{info['computed']} computed on {info.get('workers', 0)} workers in "
               f"{info['seconds']:.1f} s), written {output}")
    typer.echo("  ISO 14839-3 zones: " + ", ".join(f"{k} {100 * v['probability']:.1f} %"
                                                  for k, v in z.items()))
    typer.echo(f"  P(unstable) {s['probability_unstable']:.3g}, P(outside zone B) "
               f"{s['probability_outside_zone_b']:.3g}, P(current limit exceeded) "
               f"{s['probability_current_exceeded']:.3g}")
    for k in ("sensitivity_peak", "gain_margin_db", "phase_margin_deg", "unbalance_peak_m",
              "peak_current_a"):
        f = s["figures"].get(k)
        if f:
            typer.echo(f"  {k}: p5 {f['p5']:.4g}, median {f['p50']:.4g}, p95 {f['p95']:.4g}, "
                       f"max {f['max']:.4g} {f['units']}")
    if s.get("rundowns"):
        rd = s["rundowns"]
        lo, hi = rd["probability_touchdown_95"]
        typer.echo(f"  run-downs: {rd['touchdowns']} of {rd['n']} touched down "
                   f"(P {rd['probability_touchdown']:.3g}, 95 % {lo:.3g} .. {hi:.3g})")
    if s["worst_truth"]:
        typer.echo(f"  worst sample {s['worst_index']}: {s['worst_truth']}")
    for n in s["notes"]:
        typer.echo(f"  note: {n}")
    if json_out:
        emit_json(s)


@app.command("robust")
@handle_errors
def robust_cmd(
    model: Path = MODEL_ARG,
    controller: Path = CTRL_ARG,
    output: Path = OUT_OPTION,
    n: int = typer.Option(100, "-n", "--samples", help="number of plants"),
    spread: Path = typer.Option(None, "--spread", help="spread YAML (factor distributions, "
                                "bias range; docs/robust.md)"),
    bias: str = typer.Option(None, "--bias", help="bias-current range MIN:MAX, A (uniform)"),
    rundowns: int = typer.Option(0, "--rundowns", help="nonlinear run-downs on the first M "
                                 "samples (touchdown probability)"),
    rundown_profile: str = typer.Option(None, "--rundown-profile", help="spin-up profile of "
                                        "the run-downs (as `rotor rundown --profile`)"),
    no_identification: bool = typer.Option(False, "--no-identification",
                                           help="ignore the model's identified covariance"),
    seed: int = SEED,
    speeds: str = SPEEDS,
    speed_step: float = STEP,
    max_zone: str = ZONE,
    freq_points: int = FREQ_POINTS,
    unbalance_points: int = UNB_POINTS,
    scheduler: str = SCHED,
    workers: int = WORKERS,
    resume: bool = RESUME,
    force: bool = FORCE,
    json_out: bool = JSON_OPTION,
) -> None:
    """Monte Carlo robustness: the controller verified on N plants drawn from the
    identification's covariance, a --spread file and a --bias range."""
    from ..robust import read_inputs, robust_job
    from ..robust.job import sibling_paths

    check_output(output, [model, controller, spread],
                 siblings=list(sibling_paths(output).values()))
    inp = read_inputs(model, controller, force)
    job = robust_job(inp, n, seed, spread, bias, speeds, speed_step, _zone(max_zone),
                     use_identification=not no_identification,
                     points=(freq_points, unbalance_points), rundowns=rundowns,
                     rundown_profile=rundown_profile)
    _run(job, output, scheduler, _workers(workers), resume, json_out,
         [model, controller] + ([spread] if spread else []))


@app.command("sweep")
@handle_errors
def sweep_cmd(
    model: Path = MODEL_ARG,
    controller: Path = CTRL_ARG,
    output: Path = OUT_OPTION,
    vary: list[str] = typer.Option(..., "--vary", help="NAME=LO:HI[:COUNT]: bias_current "
                                   "(A), a parameter factor (relative to the model's value) or "
                                   "weight.W, a factor on an H-inf weight (re-synthesis per "
                                   "sample); repeat for a grid"),
    params: Path = typer.Option(None, "--params", help="params or spread YAML defining the "
                                "parameters (default: the model's identification)"),
    random: int = typer.Option(None, "--random", help="a random design of this many "
                               "samples (uniform in the ranges) instead of the grid"),
    seed: int = SEED,
    speeds: str = SPEEDS,
    speed_step: float = STEP,
    max_zone: str = ZONE,
    freq_points: int = FREQ_POINTS,
    unbalance_points: int = UNB_POINTS,
    scheduler: str = SCHED,
    workers: int = WORKERS,
    resume: bool = RESUME,
    force: bool = FORCE,
    json_out: bool = JSON_OPTION,
) -> None:
    """Parameter sweep: the controller verified on a grid (or random design) of plants."""
    from ..robust import read_inputs, sweep_job
    from ..robust.job import sibling_paths

    check_output(output, [model, controller, params],
                 siblings=list(sibling_paths(output).values()))
    inp = read_inputs(model, controller, force)
    job = sweep_job(inp, list(vary), params, random, seed, speeds, speed_step,
                    _zone(max_zone), (freq_points, unbalance_points))
    _run(job, output, scheduler, _workers(workers), resume, json_out,
         [model, controller] + ([params] if params else []))
