"""`rotor metrics` and `rotor diff`: key numbers of a results folder and their golden check."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from . import app
from .common import JSON_OPTION, check_output, emit_json, handle_errors, output_path


@app.command()
@handle_errors
def metrics(
    results_dir: Path = typer.Argument(..., help="folder of artifacts, e.g. results/thesis_rig"),
    output: Path = typer.Option(None, "-o", "--output", help="default RESULTS_DIR/metrics.json",
                                parser=output_path),
    json_out: bool = JSON_OPTION,
) -> None:
    """Collect each artifact's key metrics into metrics.json."""
    from ..artifacts import atomic_path
    from ..metrics import collect, to_json

    out = output or results_dir / "metrics.json"
    check_output(out, sorted(results_dir.glob("*.h5")))
    m = collect(results_dir)
    doc = to_json(m)
    with atomic_path(out) as tmp:
        tmp.write_text(json.dumps(doc, indent=1, sort_keys=True))
    typer.echo(f"{sum(len(v) for v in m.values())} metrics from {len(m)} artifacts -> {out}")
    if json_out:
        emit_json(doc)


@app.command("diff")
@handle_errors
def diff_cmd(
    results_dir: Path = typer.Argument(..., help="folder (or metrics.json) of this run"),
    golden_dir: Path = typer.Argument(..., help="folder (or metrics.json) of the golden copy"),
    rtol: float = typer.Option(None, "--rtol", min=0.0,
                               help="override every numeric metric's own relative tolerance"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Compare metrics with a golden copy, each within the tolerance its kind states (see
    `rotor diff --help` and the README); exit 1 if anything moved beyond it."""
    from ..errors import CheckFailed
    from ..metrics import diff, read_metrics

    changes = diff(read_metrics(results_dir), read_metrics(golden_dir), rtol)
    bad = [c for c in changes if not c.ok]
    width = max((len(c.key) for c in changes), default=10)
    typer.echo(f"{'metric':{width}s} {'kind':10s} {'golden':>14s} {'this run':>14s} "
               f"{'rel change':>11s}  tolerance")
    for c in changes:
        mark = "" if c.ok else "  <-- beyond tolerance"
        g = f"{c.golden:.6g}" if isinstance(c.golden, float) else str(c.golden)
        v = f"{c.current:.6g}" if isinstance(c.current, float) else str(c.current)
        typer.echo(f"{c.key:{width}s} {c.kind:10s} {g:>14s} {v:>14s} {c.rel:11.2e}  "
                   f"{c.tolerance}{mark}")
    typer.echo(f"{len(changes) - len(bad)} of {len(changes)} within their tolerance")
    if json_out:
        emit_json({"n": len(changes), "failed": [c.key for c in bad]})
    if bad:
        raise CheckFailed(f"{len(bad)} metric(s) beyond tolerance: "
                          + ", ".join(c.key for c in bad[:5]))
