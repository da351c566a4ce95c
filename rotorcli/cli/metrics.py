"""`rotor metrics` and `rotor diff`: key numbers of a results folder and their golden check."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from . import app
from .common import JSON_OPTION, emit_json, handle_errors


@app.command()
@handle_errors
def metrics(
    results_dir: Path = typer.Argument(..., help="folder of artifacts, e.g. results/thesis_rig"),
    output: Path = typer.Option(None, "-o", "--output", help="default RESULTS_DIR/metrics.json"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Collect each artifact's key metrics into metrics.json."""
    import os
    import tempfile

    from ..metrics import collect

    m = collect(results_dir)
    out = output or results_dir / "metrics.json"
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.")
    with os.fdopen(fd, "w") as fh:
        json.dump(m, fh, indent=1, sort_keys=True)
    os.replace(tmp, out)
    typer.echo(f"{sum(len(v) for v in m.values())} metrics from {len(m)} artifacts -> {out}")
    if json_out:
        emit_json(m)


@app.command("diff")
@handle_errors
def diff_cmd(
    results_dir: Path = typer.Argument(..., help="folder (or metrics.json) of this run"),
    golden_dir: Path = typer.Argument(..., help="folder (or metrics.json) of the golden copy"),
    rtol: float = typer.Option(1e-3, "--rtol", help="relative tolerance"),
    atol: float = typer.Option(1e-12, "--atol", help="absolute tolerance"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Compare metrics with a golden copy; exit 1 if anything moved beyond tolerance."""
    from ..errors import CheckFailed
    from ..metrics import diff, read_metrics

    changes = diff(read_metrics(results_dir), read_metrics(golden_dir), rtol, atol)
    bad = [c for c in changes if not c.ok]
    width = max((len(c.key) for c in changes), default=10)
    typer.echo(f"{'metric':{width}s} {'golden':>14s} {'this run':>14s} {'rel change':>11s}")
    for c in changes:
        mark = "" if c.ok else "  <-- beyond tolerance"
        g = f"{c.golden:.6g}" if isinstance(c.golden, float) else str(c.golden)
        v = f"{c.current:.6g}" if isinstance(c.current, float) else str(c.current)
        typer.echo(f"{c.key:{width}s} {g:>14s} {v:>14s} {c.rel:11.2e}{mark}")
    typer.echo(f"{len(changes) - len(bad)} of {len(changes)} within rtol={rtol:g}")
    if json_out:
        emit_json({"n": len(changes), "failed": [c.key for c in bad]})
    if bad:
        raise CheckFailed(f"{len(bad)} metric(s) beyond tolerance: "
                          + ", ".join(c.key for c in bad[:5]))
