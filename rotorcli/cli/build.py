"""`rotor build`, `rotor modes`, `rotor campbell`."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app
from .common import JSON_OPTION, OUT_OPTION, emit_json, handle_errors, progress_bar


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

    rig, text = load_rig(config)
    with progress_bar("build") as prog:
        result = build_model(rig, text, prog)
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


@app.command()
@handle_errors
def modes(
    model: Path = typer.Argument(..., help="model artifact from `rotor build`"),
    speed: float = typer.Option(0.0, "--speed", help="rotor speed, Hz"),
    n: int = typer.Option(12, "-n", help="number of modes"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Natural frequencies, damping and whirl of the coupled system at a speed."""
    from ..artifacts import Artifact
    from ..errors import InputError
    from ..fe.modal import coupled_modes
    from ..fe.model_io import load_model

    with Artifact(model, "rotor-model") as art:
        m = load_model(art)
    if speed < 0:
        raise InputError(f"--speed {speed} Hz must be >= 0", field="--speed")
    md = coupled_modes(m, speed, n)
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
    output: Path = typer.Option(None, "-o", "--output", help="PNG to write (default beside)"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Campbell diagram (stored data) with forward/backward whirl and critical speeds."""
    from ..artifacts import Artifact
    from ..fe.modal import Campbell
    from ..plots import campbell_figure, save_png

    with Artifact(model, "rotor-model") as art:
        c = Campbell(art.array("campbell/speeds_hz"), art.array("campbell/frequency_hz"),
                     art.array("campbell/damping_ratio"),
                     art.array("campbell/whirl").astype(str), art.array("campbell/rotor_fraction"))
        name = str(art.attrs().get("rig", ""))
    out = output or Path(model).with_suffix(".campbell.png")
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
    import h5py

    from ..errors import InputError
    from ..figures_model import model_figures
    from ..figures_record import record_figures

    out = outdir or Path(model).parent
    if not Path(model).exists() or not h5py.is_hdf5(model):
        raise InputError("not an HDF5 artifact", file=str(model))
    with h5py.File(model, "r") as f:
        fmt = f.attrs.get("format", "")
        fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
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
