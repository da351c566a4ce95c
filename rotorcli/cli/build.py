"""`rotor build`, `rotor modes`, `rotor campbell`."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app
from .common import (
    JSON_OPTION,
    OUT_OPTION,
    check_folder,
    check_output,
    emit_json,
    handle_errors,
    output_path,
    progress_bar,
)


@app.command()
@handle_errors
def build(
    config: Path = typer.Argument(..., help="rig description (YAML)"),
    output: Path = OUT_OPTION,
    json_out: bool = JSON_OPTION,
) -> None:
    """Finite-element model of the whole rig, with modes, Campbell data and responses."""
    from ..artifacts import provenance
    from ..build import build_model, summary, write_model
    from ..config import load_rig

    check_output(output, [config])
    rig, text = load_rig(config)
    with progress_bar("build") as prog:
        result = build_model(rig, text, prog, file=str(config))
    for w in result.warnings:  # issue 23: the checks of rotorcli.fe.checks
        typer.echo(f"warning: {w}", err=True)
    write_model(result, str(output), provenance(text))
    s = summary(result)
    typer.echo(f"{rig.name}: {s['states']} states, written {output}")
    for name, m in s["members"].items():
        typer.echo(f"  {name:>12s} alone: " + ", ".join(f"{f:.1f}" for f in
                                                       m["natural_frequencies_hz"][:6]) + " Hz")
    typer.echo("       coupled: " + ", ".join(f"{f:.1f}" for f in
                                              s["coupled_natural_frequencies_hz"][:6]) + " Hz")
    if json_out:
        emit_json(s)


#: bounds of `rotor modes` options
MAX_SPEED_HZ = 1e5
MAX_MODES = 500


@app.command()
@handle_errors
def modes(
    model: Path = typer.Argument(..., help="model artifact from `rotor build`"),
    speed: float = typer.Option(0.0, "--speed", help=f"rotor speed, Hz (0..{MAX_SPEED_HZ:g})"),
    n: int = typer.Option(12, "-n", help=f"number of modes (1..{MAX_MODES}, at most twice "
                          "the model's DOFs)"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Natural frequencies, damping and whirl of the coupled system at a speed."""
    import math

    import numpy as np

    from ..artifacts import Artifact
    from ..errors import InputError
    from ..fe.modal import coupled_modes
    from ..fe.model_io import load_model

    if not (math.isfinite(speed) and 0 <= speed <= MAX_SPEED_HZ):
        raise InputError(f"{speed!r} Hz; expected a finite rotor speed 0..{MAX_SPEED_HZ:g} Hz",
                         field="--speed")
    if not 1 <= n <= MAX_MODES:
        raise InputError(f"{n}; expected a number of modes 1..{MAX_MODES}", field="-n")
    with Artifact(model, "rotor-model") as art:
        m = load_model(art)
    if n > 2 * m.n_dof:
        raise InputError(f"{n}; the model has {m.n_dof} DOFs: at most {2 * m.n_dof} modes",
                         field="-n")
    try:
        md = coupled_modes(m, speed, n)
    except (np.linalg.LinAlgError, ValueError, ArithmeticError) as exc:
        raise InputError(f"its matrices have no modal solution at {speed:g} Hz ({exc}): the "
                         "model is corrupted", file=str(model)) from None
    typer.echo(f"{'mode':>4s} {'freq Hz':>10s} {'zeta':>9s} {'plane':>5s} {'whirl':>9s}")
    for i, (f, z, p, w) in enumerate(zip(md.frequency_hz, md.damping_ratio, md.plane, md.whirl,
                                         strict=True)):
        typer.echo(f"{i + 1:4d} {f:10.3f} {z:9.2e} {p:>5s} {w:>9s}")
    if json_out:
        emit_json({"speed_hz": speed, "frequency_hz": md.frequency_hz.tolist(),
                   "damping_ratio": md.damping_ratio.tolist(), "whirl": md.whirl,
                   "plane": md.plane})


@app.command("campbell")
@handle_errors
def campbell_cmd(
    model: Path = typer.Argument(..., help="model artifact from `rotor build`"),
    output: Path = typer.Option(None, "-o", "--output", help="PNG to write (default beside)",
                                parser=output_path),
    json_out: bool = JSON_OPTION,
) -> None:
    """Campbell diagram (stored data) with forward/backward whirl and critical speeds."""
    import numpy as np

    from ..artifacts import Artifact
    from ..errors import InputError
    from ..fe.modal import Campbell
    from ..plots import campbell_figure, save_png

    out = output or Path(model).with_suffix(".campbell.png")
    check_output(out, [model])
    with Artifact(model, "rotor-model") as art:
        sp = art.array("campbell/speeds_hz", (None,), kind="real", allow_empty=False)
        fr = art.array("campbell/frequency_hz", (len(sp), None), kind="real",
                       allow_empty=False)
        k = (len(sp), fr.shape[1])
        c = Campbell(sp, fr, art.array("campbell/damping_ratio", k, kind="real"),
                     art.array("campbell/whirl", k, kind="text").astype(str),
                     art.array("campbell/rotor_fraction", k, kind="real"))
        name = art.attr("rig", str, default="")
    if np.any(np.diff(sp) <= 0) or sp[0] < 0:
        raise InputError(f"dataset /campbell/speeds_hz is {sp[:4].tolist()}...; expected "
                         "increasing speeds >= 0", file=str(model), field="/campbell/speeds_hz")
    save_png(campbell_figure(c, title=f"Campbell diagram: {name}"), out)
    crit = c.critical_speeds()
    for s, w in crit:
        typer.echo(f"critical speed {s:8.2f} Hz ({w})")
    typer.echo(f"written {out}")
    if json_out:
        emit_json({"critical_speeds_hz": [{"speed_hz": s, "whirl": w} for s, w in crit],
                   "figure": str(out)})


@app.command()
@handle_errors
def figures(
    model: Path = typer.Argument(..., help="model artifact or test record"),
    outdir: Path = typer.Option(None, "-d", "--outdir", help="folder for the PNGs"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Figures of an artifact: a model's Campbell, unbalance response (Figure 3.8), singular
    values (Figure 3.7) and mode shape; a record's PRBS spectrum (6.6), impulse spectra (7.9,
    7.10), sweep gains (7.12, 7.13) or balance orbits (6.14)."""
    from ..artifacts import artifact_format
    from ..figures_model import model_figures
    from ..figures_record import record_figures

    out = check_folder(outdir or Path(model).parent, [model])
    fmt = artifact_format(model)  # issue 23: InputError if missing, not HDF5 or corrupted
    if fmt == "rotor-record":
        written = record_figures(model, out)
    elif fmt == "rotor-controller":
        from ..figures_controller import controller_figures

        written = controller_figures(model, out)
    else:
        written = model_figures(model, out)
    for p in written:
        typer.echo(f"written {p}")
    if json_out:
        emit_json({"figures": [str(p) for p in written]})
