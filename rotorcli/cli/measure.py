"""`rotor measure` (virtual rig tests), `rotor import-csv`, `rotor check-record`."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app
from .common import JSON_OPTION, OUT_OPTION, check_output, emit_json, handle_errors, quantity

HZ = quantity("frequency")


def _list(value: str | None) -> list[str] | None:
    return [v.strip() for v in value.split(",") if v.strip()] if value else None


@app.command()
@handle_errors
def measure(
    truth: Path = typer.Argument(..., help="rig YAML with a truth: section (the virtual rig)"),
    test: str = typer.Option(..., "--test", help="prbs | impulse | sweep | rundown | balance"),
    output: Path = OUT_OPTION,
    seed: int = typer.Option(0, "--seed", help="noise and PRBS seed (deterministic)"),
    duration: float = typer.Option(None, "--duration", help="recorded duration, s"),
    bias_current: float = typer.Option(None, "--bias-current", parser=quantity("current"),
                                       help="bias current, A (default: the rig's)"),
    sample_rate: float = typer.Option(None, "--sample-rate", parser=HZ, help="record rate, Hz; "
                                      "divides the control rate (default per test)"),
    control_rate: float = typer.Option(10_000.0, "--control-rate", parser=HZ,
                                       help="control rate, Hz"),
    amplitude: float = typer.Option(None, "--amplitude", parser=quantity("current"),
                                    help="test current amplitude, A (prbs 0.2, impulse 1.0, "
                                    "sweep 0.35)"),
    axes: str = typer.Option(None, "--axes", help="prbs/impulse axes, e.g. x1,y1 (default all)"),
    impulse_width: float = typer.Option(0.005, "--impulse-width", parser=quantity("time"),
                                        help="burst length, s"),
    dwell: float = typer.Option(2.0, "--dwell", parser=quantity("time"),
                                help="sweep: time per frequency, s"),
    sweep_max: float = typer.Option(None, "--sweep-max", parser=HZ,
                                    help="sweep: top frequency, Hz (default: the rig's top "
                                    "speed)"),
    ends: str = typer.Option(None, "--ends", help="sweep: ends in turn, e.g. 1,2"),
    speed: float = typer.Option(None, "--speed", parser=HZ, help="rotor speed, Hz or e.g. "
                                "'2340 rpm' (balance: the rig's speed range midpoint)"),
    top_speed: float = typer.Option(None, "--top-speed", parser=HZ, help="rundown: the speed "
                                    "the coast-down starts from, Hz (default: speed_range.max)"),
    end_speed: float = typer.Option(0.0, "--end-speed", parser=HZ, help="rundown end, Hz"),
    settle: float = typer.Option(None, "--settle", parser=quantity("time"),
                                 help="balance: unrecorded run-in, s (5)"),
    trial_mass: float = typer.Option(0.0, "--trial-mass", parser=quantity("mass"),
                                     help="balance: trial mass, kg or e.g. '2 g'"),
    trial_radius: float = typer.Option(0.0, "--trial-radius", parser=quantity("length"),
                                       help="balance: its radius, m or e.g. '40 mm'"),
    trial_angle: float = typer.Option(0.0, "--trial-angle", parser=quantity("angle"),
                                      help="balance: its angle, deg"),
    trial_plane: str = typer.Option(None, "--trial-plane", help="balance: its rotor node"),
    cutoff_hz: float = typer.Option(3000.0, "--cutoff-hz", parser=HZ,
                                    help="modal basis cut-off, Hz"),
    description: str = typer.Option("", "--description", help="free text for the record"),
    controller: Path = typer.Option(None, "--controller", help="controller artifact from "
                                    "`rotor synth`: run the test closed loop"),
    force: bool = typer.Option(False, "--force", help="use a controller that failed "
                               "verification"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Run a thesis test on the virtual rig (nonlinear bearings, touchdown) -> test record."""
    from ..artifacts import provenance
    from ..config import load_rig
    from ..measure import MeasureOptions, summary
    from ..measure import measure as run_measure
    from ..records import write_record
    from ..sim.truth import parse_truth

    check_output(output, [truth, controller])
    rig, text = load_rig(truth)
    tr = parse_truth(rig, str(truth))
    opts = MeasureOptions(
        test=test, seed=seed, duration_s=duration, bias_current_a=bias_current,
        sample_rate_hz=sample_rate, control_rate_hz=control_rate, amplitude_a=amplitude,
        axes=_list(axes), impulse_width_s=impulse_width, dwell_s=dwell, sweep_max_hz=sweep_max,
        ends=_list(ends), speed_hz=speed, start_speed_hz=top_speed, end_speed_hz=end_speed,
        settle_s=settle, trial_mass_kg=trial_mass, trial_radius_m=trial_radius,
        trial_angle_deg=trial_angle, trial_plane=trial_plane, f_max_hz=cutoff_hz,
        description=description,
    )
    ctrl = None
    if controller is not None:
        from ..synth import load_controller

        ctrl = load_controller(controller, force=force)
    rec = run_measure(rig, tr, opts, controller=ctrl)
    write_record(output, rec, provenance(text, inputs=[controller] if ctrl else []))
    s = summary(rec)
    td = ""
    if s["touchdown"]:
        at = s.get("touchdown_speed_hz")
        td = (f", touchdown at {at:.1f} Hz ({s['touchdown_time_s']:.3f} s)"
              if at is not None else f", touchdown at {s['touchdown_time_s']:.3f} s")
    typer.echo(f"{rig.name}: {test} record, {s['samples']} samples, {s['duration_s']:.2f} s"
               f"{td}; written {output}")
    if json_out:
        emit_json(s)


@app.command("import-csv")
@handle_errors
def import_csv(
    csv_file: Path = typer.Argument(..., help="CSV log: time, current_x1.., internal_x1.., "
                                    "[external_x1..], [speed], [forcing_hz], SI units"),
    kind: str = typer.Option(..., "--test", help="prbs | impulse | sweep | rundown | balance | "
                             "static (the test the log is of, as `rotor measure --test`)"),
    output: Path = OUT_OPTION,
    rig: str = typer.Option("", "--rig", help="rig name"),
    bias_current: float = typer.Option(0.0, "--bias-current", parser=quantity("current"),
                                       help="bias current, A"),
    description: str = typer.Option("", "--description"),
    trial_mass: float = typer.Option(0.0, "--trial-mass", parser=quantity("mass"),
                                     help="balance: trial mass, kg"),
    trial_radius: float = typer.Option(0.0, "--trial-radius", parser=quantity("length"),
                                       help="balance: radius, m"),
    trial_angle: float = typer.Option(0.0, "--trial-angle", parser=quantity("angle"),
                                      help="balance: angle, deg"),
    trial_plane: str = typer.Option("", "--trial-plane", help="balance: rotor node"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Convert a rig's CSV log into a validated test record (HDF5)."""
    from ..artifacts import provenance
    from ..records import read_csv, write_record

    check_output(output, [csv_file])
    trial = None
    if kind == "balance":
        trial = {"trial_mass_kg": trial_mass, "trial_radius_m": trial_radius,
                 "trial_angle_deg": trial_angle, "trial_plane": trial_plane}
    rec = read_csv(csv_file, kind, rig=rig, bias_current_a=bias_current,
                   description=description, trial=trial)
    write_record(output, rec, provenance(None, []))
    typer.echo(f"{csv_file}: {kind} record, {rec.n} samples at {rec.sample_rate_hz:g} Hz; "
               f"written {output}")
    if json_out:
        emit_json({"kind": kind, "samples": rec.n, "sample_rate_hz": rec.sample_rate_hz,
                   "duration_s": rec.duration_s})


@app.command("check-record")
@handle_errors
def check_record(
    record: Path = typer.Argument(..., help="test record (HDF5)"),
    model: Path = typer.Option(None, "--model", help="model artifact whose axes it must match"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Validate a test record (exit 2 naming the dataset and first bad sample)."""
    from ..records import check_axes, read_record

    rec = read_record(record)
    if model is not None:
        from ..artifacts import Artifact
        from ..fe.model_io import load_model

        with Artifact(model, "rotor-model") as art:
            m = load_model(art)
        check_axes(rec, m.axes)
    typer.echo(f"{record}: valid {rec.kind} record, {rec.n} samples at {rec.sample_rate_hz:g} "
               f"Hz, axes {rec.axes}")
    if json_out:
        emit_json({"kind": rec.kind, "samples": rec.n, "sample_rate_hz": rec.sample_rate_hz,
                   "duration_s": rec.duration_s, "axes": rec.axes, "valid": True})
