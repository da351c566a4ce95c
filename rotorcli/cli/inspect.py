"""`rotor inspect`: kind, summary and provenance of any artifact."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app
from .common import JSON_OPTION, emit_json, handle_errors


@app.command()
@handle_errors
def inspect(
    artifact: Path = typer.Argument(..., help="any rotor HDF5 artifact"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Print an artifact's kind, provenance and datasets."""
    from ..artifacts import provenance_inputs, summarize

    s = summarize(artifact)  # InputError (exit 2): missing, a folder, not HDF5, corrupted
    attrs = s["attrs"]
    typer.echo(f"{artifact}: {attrs.get('format', '?')} v{attrs.get('format_version', '?')}")
    inputs = provenance_inputs(attrs.get("inputs", "[]"))
    for k in sorted(attrs):
        if k in ("format", "format_version") or (k == "inputs" and inputs is not None):
            continue
        typer.echo(f"  {k}: {attrs[k]}")
    for i in inputs or []:
        typer.echo(f"  input: {i['path']} ({i.get('format')}) sha256 {i['sha256'][:16]}...")
    for d in s["datasets"]:
        typer.echo(f"  {d}")
    if json_out:
        emit_json(s)
