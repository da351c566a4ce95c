"""`rotor compare`: one test, uncontrolled and with each controller, in one figure."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app
from .common import check_output, handle_errors, output_path


@app.command()
@handle_errors
def compare(
    records: list[Path] = typer.Argument(..., help="records of one impulse or sweep test, "
                                         "or controller artifacts of one plant"),
    labels: str = typer.Option(None, "--labels", help="comma-separated, one per record"),
    signal: str = typer.Option("external", "--signal", help="external or internal sensors"),
    output: Path = typer.Option(..., "-o", "--output", help="PNG to write",
                                parser=output_path),
) -> None:
    """Figures 7.18/7.25 (impulse spectra) and 7.19/7.26 (sweep gains) of several records;
    or, given controllers, their |S|, current demand and predicted unbalance response."""
    from ..errors import InputError
    from ..figures_record import compare_figure
    from ..plots import save_png
    from ..records import read_record

    check_output(output, records)
    names = labels.split(",") if labels else [p.stem for p in records]
    if len(names) != len(records):
        raise InputError(f"{len(names)} labels for {len(records)} records", field="--labels")
    if signal not in ("external", "internal"):
        raise InputError(f"{signal!r}: expected external or internal", field="--signal")
    from ..artifacts import artifact_format

    kinds = {artifact_format(p) for p in records}
    if "rotor-controller" in kinds:
        if kinds != {"rotor-controller"}:
            raise InputError("give either records or controllers, not both",
                             file=", ".join(map(str, records)))
        from ..figures_controller import compare_controllers_figure

        try:
            fig = compare_controllers_figure(records, names)
        except ValueError as exc:
            raise InputError(str(exc)) from None
        typer.echo(f"written {save_png(fig, output)}")
        return
    recs = {n: read_record(p) for n, p in zip(names, records, strict=True)}
    try:
        fig = compare_figure(recs, signal)
    except ValueError as exc:
        raise InputError(str(exc), file=", ".join(map(str, records))) from None
    typer.echo(f"written {save_png(fig, output)}")
