"""`rotor report`: one self-contained HTML file of a results folder."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app
from .common import JSON_OPTION, check_output, emit_json, handle_errors, output_path


@app.command()
@handle_errors
def report(
    results_dir: Path = typer.Argument(..., help="results folder holding one folder per rig"),
    output: Path = typer.Option(..., "-o", "--output", help="HTML file to write",
                                parser=output_path),
    json_out: bool = JSON_OPTION,
) -> None:
    """Thesis-against-this-run tables, every figure embedded, and provenance."""
    from ..report import write_report

    check_output(output, [*results_dir.glob("*/*.h5"), *results_dir.glob("*/*.png")])
    out = write_report(results_dir, output)
    typer.echo(f"written {out}")
    if json_out:
        emit_json({"report": str(out), "bytes": out.stat().st_size})
