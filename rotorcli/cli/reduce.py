"""`rotor reduce`: a low-order model valid over the speed range, with its evidence."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app
from .common import (
    JSON_OPTION,
    OUT_OPTION,
    check_output,
    emit_json,
    handle_errors,
    progress_bar,
)


@app.command()
@handle_errors
def reduce(
    model: Path = typer.Argument(..., help="model artifact from `rotor build`"),
    output: Path = OUT_OPTION,
    cutoff_hz: float = typer.Option(1000.0, "--cutoff-hz", help="keep modes up to this, Hz"),
    method: str = typer.Option("second-order", "--method",
                               help="second-order | modal | balanced"),
    speed: float = typer.Option(0.0, "--speed",
                                help="rotor speed of the modal/balanced reduction, Hz"),
    gyro: bool = typer.Option(False, "--gyro-correction",
                              help="second-order: add gyroscopic static correction vectors"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Reduced-order model (Section 6.2), validated against the full one at min/mid/max speed."""
    from ..artifacts import provenance
    from ..errors import InputError
    from ..fe.model_io import read_model_artifact
    from ..plots import save_png
    from ..reduce import METHODS, reduce, summary, validate, validation_speeds, write_reduced
    from ..reduce_figures import singular_value_comparison_figure, step_comparison_figure

    if method not in METHODS:
        raise InputError(f"{method!r}: expected one of {', '.join(METHODS)}", field="--method")
    stem = output.with_suffix("")
    sv_png, step_png = Path(f"{stem}.sv.png"), Path(f"{stem}.step.png")
    check_output(output, [model], siblings=[sv_png, step_png])
    m, config_text, smin, smax = read_model_artifact(model)
    with progress_bar("reduce") as prog:
        prog("reduce", 0, 1)
        try:
            red = reduce(m, method, cutoff_hz, speed, gyro)
        except InputError as exc:
            if exc.file is None and exc.field is None:  # about the model: name the file
                raise InputError(str(exc), file=str(model)) from None
            raise
        prog("reduce", 1, 1)
        val = validate(m, red, validation_speeds(smin, smax), progress=prog)
    write_reduced(str(output), red, val, provenance(config_text, inputs=[model]), config_text)
    save_png(singular_value_comparison_figure(
        val.sv_freqs_hz, val.sv_full, val.sv_red, val.speeds_hz, red.cutoff_hz, val.band_hz,
        title=f"{m.name}: full ({red.states_full}) vs {red.method} ({red.states} states)"),
        sv_png)
    save_png(step_comparison_figure(val.step_t, val.step_full, val.step_red, val.step_labels,
                                    val.step_axis, val.step_force_n), step_png)
    s = summary(red, val)
    typer.echo(f"{m.name}: {red.states_full} -> {red.states} states ({red.method}, cut-off "
               f"{red.cutoff_hz:g} Hz), written {output}")
    typer.echo("  kept: " + (", ".join(red.kept_labels) if red.kept_labels else
                             ", ".join(f"{f:.1f}" for f in red.kept_hz) + " Hz"))
    for note in red.notes:
        typer.echo(f"  note: {note}")
    floor = 100 * s["floor_fraction"]
    for sp, e, p, k in zip(s["speeds_hz"], s["max_rel_error_0_200hz"],
                           s["max_pointwise_rel_error_0_200hz"], s["negligible_channels"],
                           strict=True):
        zero = (f"; {k} structurally-zero channels, < {floor:g}% of the largest peak, "
                f"measured against {floor:g}% of it") if k else ""
        typer.echo(f"  speed {sp:7.2f} Hz: max rel. error 0-{val.band_hz:g} Hz {100 * e:.3f}% "
                   f"of channel peak ({100 * p:.3f}% pointwise where |H| >= 1% of peak{zero})")
    typer.echo(f"  DC gain rel. error {s['dc_gain_rel_error']:.2e}")
    if "eigenvalue_rel_mismatch" in s:
        typer.echo(f"  kept eigenvalues reproduced to {s['eigenvalue_rel_mismatch']:.1e} rel.")
    typer.echo(f"  figures {sv_png}, {step_png}")
    if json_out:
        s["figures"] = [str(sv_png), str(step_png)]
        s["output"] = str(output)
        emit_json(s)
