"""`rotor inspect`: kind, summary and provenance of any artifact."""

from __future__ import annotations

import json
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
    from ..artifacts import summarize
    from ..errors import InputError

    if not artifact.exists():
        raise InputError("file does not exist", file=str(artifact))
    s = summarize(artifact)
    attrs = s["attrs"]
    typer.echo(f"{artifact}: {attrs.get('format', '?')} v{attrs.get('format_version', '?')}")
    for k in sorted(attrs):
        if k in ("format", "format_version", "inputs"):
            continue
        typer.echo(f"  {k}: {attrs[k]}")
    for i in json.loads(attrs.get("inputs", "[]") or "[]"):
        typer.echo(f"  input: {i['path']} ({i.get('format')}) sha256 {i['sha256'][:16]}...")
    for d in s["datasets"]:
        typer.echo(f"  {d}")
    if json_out:
        emit_json(s)
