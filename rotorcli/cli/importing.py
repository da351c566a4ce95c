"""`rotor import`: a logger's .mat (v5, v7.3), TDMS or CSV file -> a validated test record."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app
from .common import JSON_OPTION, OUT_OPTION, check_output, emit_json, handle_errors


@app.command("import")
@handle_errors
def import_cmd(
    source: Path = typer.Argument(..., help="logger file: .mat (v5 or v7.3), .tdms or .csv"),
    mapping: Path = typer.Option(..., "--map", help="mapping YAML: channel -> dataset/axis, "
                                 "unit, scale, sign (docs/import.md)"),
    output: Path = OUT_OPTION,
    kind: str = typer.Option(None, "--test", help="prbs | impulse | sweep | rundown | "
                             "balance | static (default: the mapping's `kind`)"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Convert a rig's logger file into a test record (HDF5) that passes `check-record`."""
    from ..artifacts import provenance
    from ..errors import InputError
    from ..importers import import_record, load_mapping_file
    from ..records import KINDS, write_record

    check_output(output, [source, mapping])
    if kind is not None and kind not in KINDS:
        raise InputError(f"{kind!r}; allowed: {', '.join(KINDS)}", field="--test")
    m = load_mapping_file(mapping)
    rec = import_record(source, m, kind)
    write_record(output, rec, provenance(None, [source, mapping]))
    typer.echo(f"{source}: {rec.kind} record, {rec.n} samples at {rec.sample_rate_hz:g} Hz, "
               f"axes {rec.axes}; written {output}")
    if json_out:
        emit_json({"kind": rec.kind, "samples": rec.n, "sample_rate_hz": rec.sample_rate_hz,
                   "duration_s": rec.duration_s, "axes": rec.axes,
                   "datasets": [d for d in ("current", "internal", "external", "speed",
                                            "forcing_hz") if getattr(rec, d) is not None]})
