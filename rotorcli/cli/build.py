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
    quantity,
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


#: a damping ratio below this is the round-off of an undamped mode's eigenvalue: shown as 0
ZETA_ROUNDOFF = 1e-9


def clean_zeta(zeta):
    """Damping ratios with the round-off of undamped modes (|zeta| < ZETA_ROUNDOFF, e.g.
    -5.8e-14) set to 0; a real negative damping (a growing mode) is kept."""
    import numpy as np

    z = np.asarray(zeta, dtype=float).copy()
    z[np.abs(z) < ZETA_ROUNDOFF] = 0.0
    return z


#: bounds of `rotor modes` options
MAX_SPEED_HZ = 1e5
MAX_MODES = 500


@app.command()
@handle_errors
def modes(
    model: Path = typer.Argument(..., help="model artifact from `rotor build`"),
    speed: float = typer.Option(0.0, "--speed", parser=quantity("frequency"),
                                help=f"rotor speed, Hz (0..{MAX_SPEED_HZ:g}) or e.g. "
                                "'3000 rpm'"),
    n: int = typer.Option(12, "-n", help=f"number of modes (1..{MAX_MODES}, at most twice "
                          "the model's DOFs)"),
    plot: str = typer.Option(None, "--plot", help="modes to draw, e.g. 1,2,5: both planes "
                             "and a 3-D orbit view, as modes_<speed>Hz.png and "
                             "modes_<speed>Hz_3d.png"),
    outdir: Path = typer.Option(None, "-d", "--outdir", help="folder for the --plot PNGs "
                                "(default: the model's)"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Natural frequencies, damping and whirl of the coupled system at a speed; with
    --plot the chosen mode shapes."""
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
    chosen = _mode_list(plot, n)
    pngs = []
    if chosen:
        folder = check_folder(outdir or Path(model).parent, [model])
        pngs = [folder / f"modes_{speed:g}Hz.png", folder / f"modes_{speed:g}Hz_3d.png"]
        for p in pngs:
            check_output(p, [model])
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
    zeta = clean_zeta(md.damping_ratio)
    typer.echo(f"{'mode':>4s} {'freq Hz':>10s} {'zeta':>9s} {'plane':>5s} {'whirl':>9s}")
    for i, (f, z, p, w) in enumerate(zip(md.frequency_hz, zeta, md.plane, md.whirl,
                                         strict=True)):
        typer.echo(f"{i + 1:4d} {f:10.3f} {z:9.2e} {p:>5s} {w:>9s}")
    if chosen:
        from ..figures_model import mode_shape_data
        from ..plots import mode_orbits_3d_figure, mode_planes_figure, save_png

        if max(chosen) > len(md.frequency_hz):
            raise InputError(f"mode {max(chosen)}; the solution has {len(md.frequency_hz)} "
                             "modes", field="--plot")
        data = mode_shape_data(m, md, chosen)
        save_png(mode_planes_figure(data, speed), pngs[0])
        save_png(mode_orbits_3d_figure(data, speed), pngs[1])
        for p in pngs:
            typer.echo(f"written {p}")
    if json_out:
        emit_json({"speed_hz": speed, "frequency_hz": md.frequency_hz.tolist(),
                   "damping_ratio": zeta.tolist(), "whirl": md.whirl,
                   "plane": md.plane, "figures": [str(p) for p in pngs]})


def _mode_list(text: str | None, n: int) -> list[int]:
    """``--plot 1,2,5`` as mode numbers 1..n (at most 6), or [] without it."""
    from ..errors import InputError

    if text is None:
        return []
    try:
        out = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{text!r}; expected mode numbers like 1,2,5", field="--plot") from None
    if not out or len(out) > 6 or any(not 1 <= k <= n for k in out):
        raise InputError(f"{text!r}; expected 1 to 6 mode numbers, each 1..{n} (-n)",
                         field="--plot")
    return list(dict.fromkeys(out))


def _operating_range(text: str | None) -> tuple[float, float] | None:
    """``--operating MIN:MAX`` (Hz) parsed and checked, or None."""
    import math

    from ..errors import InputError

    if text is None:
        return None
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise InputError(f"{text!r}; expected MIN:MAX in Hz, e.g. 40:60",
                         field="--operating") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi <= MAX_SPEED_HZ):
        raise InputError(f"{text!r}; expected 0 <= MIN <= MAX <= {MAX_SPEED_HZ:g} Hz",
                         field="--operating")
    return lo, hi


@app.command("campbell")
@handle_errors
def campbell_cmd(
    model: Path = typer.Argument(..., help="model artifact from `rotor build`"),
    output: Path = typer.Option(None, "-o", "--output", help="PNG of the Campbell diagram "
                                "to write (none without it)", parser=output_path),
    operating: str = typer.Option(None, "--operating", help="operating speed range MIN:MAX, "
                                  "Hz, for the API 684 separation margins (default: the "
                                  "rig's speed_range)"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Critical speeds with their API 684 amplification factor and separation margin; the
    Campbell diagram (stored data) with whirl, operating range and criticals with `-o`."""
    import numpy as np

    from ..artifacts import Artifact
    from ..errors import InputError
    from ..fe.modal import Campbell
    from ..figures_model import api684_of_model
    from ..plots import campbell_figure, save_png

    op = _operating_range(operating)
    if output is not None:
        check_output(output, [model])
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
                             "increasing speeds >= 0", file=str(model),
                             field="/campbell/speeds_hz")
        crit, op = api684_of_model(art, c, op)
    typer.echo(f"operating range {op[0]:g}..{op[1]:g} Hz; API 684 amplification factor (AF) "
               "and separation margin (SM)")
    typer.echo(f"{'critical Hz':>11s} {'whirl':>9s} {'zeta':>9s} {'AF modal':>9s} "
               f"{'AF 1x':>8s} {'SM %':>8s} {'req. %':>7s}  verdict")
    for cr in crit:
        typer.echo(f"{cr.speed_hz:11.2f} {cr.whirl:>9s} {cr.damping_ratio:9.2e} "
                   f"{cr.af_modal:9.3g} {cr.af_half_power:8.3g} {100 * cr.margin:8.1f} "
                   f"{100 * cr.required:7.1f}  {'ok' if cr.ok else 'MARGIN NOT MET'} "
                   f"({cr.position} the operating range)")
    if output is not None:
        save_png(campbell_figure(c, title=f"Campbell diagram: {name}", operating=op,
                                 criticals=crit), output)
        typer.echo(f"written {output}")
    if json_out:
        emit_json({"critical_speeds_hz": [{"speed_hz": cr.speed_hz, "whirl": cr.whirl}
                                          for cr in crit],
                   "operating_range_hz": list(op),
                   "api684": [cr.as_json() for cr in crit],
                   "figure": None if output is None else str(output)})


@app.command()
@handle_errors
def figures(
    model: Path = typer.Argument(..., help="model artifact or test record"),
    outdir: Path = typer.Option(None, "-d", "--outdir", help="folder for the PNGs"),
    rig_model: Path = typer.Option(None, "--model", help="record figures: the rig's model "
                                   "artifact, for the bearing clearance circle on orbits"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Figures of an artifact: a model's Campbell (operating range, API 684 AF), unbalance
    response (Figure 3.8) and at each probe, singular values (Figure 3.7) and mode shapes; a
    record's PRBS spectrum (6.6), impulse spectra (7.9, 7.10), sweep gains (7.12, 7.13),
    balance orbits (6.14) or run-down analysis (cascade, 1x Bode and polar, orbits)."""
    from ..artifacts import artifact_format
    from ..figures_model import model_clearance, model_figures
    from ..figures_record import record_figures

    out = check_folder(outdir or Path(model).parent, [model])
    fmt = artifact_format(model)  # issue 23: InputError if missing, not HDF5 or corrupted
    clearance = model_clearance(rig_model) if rig_model else None
    if fmt == "rotor-record":
        written = record_figures(model, out, clearance)
    elif fmt == "rotor-rundown":
        from ..figures_record import rundown_artifact_figures

        written = rundown_artifact_figures(model, out, clearance)
    elif fmt == "rotor-controller":
        from ..figures_controller import controller_figures

        written = controller_figures(model, out)
    else:
        written = model_figures(model, out)
    for p in written:
        typer.echo(f"written {p}")
    if json_out:
        emit_json({"figures": [str(p) for p in written]})
