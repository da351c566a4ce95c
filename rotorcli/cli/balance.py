"""`rotor balance`: influence-coefficient balancing from trial runs (Section 6.5.2)."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app
from .common import JSON_OPTION, OUT_OPTION, check_output, emit_json, handle_errors


@app.command()
@handle_errors
def balance(
    records: list[Path] = typer.Argument(..., help="balance records: as-is, trials, slow roll"),
    output: Path = OUT_OPTION,
    speed: float = typer.Option(None, "--speed", help="balance speed, Hz (default: as-is run)"),
    model: Path = typer.Option(None, "--model", help="model artifact: predict over speed"),
    channels: str = typer.Option("external", "--channels", help="external or internal"),
    radius: float = typer.Option(None, "--correction-radius", help="m (default: trial radius)"),
    rotor_mass: float = typer.Option(None, "--rotor-mass", help="kg, for the ISO grade"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Correction mass and angle per plane, predicted residual, ISO 21940-11 grade."""
    import numpy as np

    from ..artifacts import Artifact, provenance
    from ..balance import (
        best_trial_angle,
        influence_balance,
        iso_grade,
        predict_over_speed,
        split_runs,
        write_balance,
    )
    from ..balance import rotor_mass as model_rotor_mass
    from ..errors import InputError
    from ..records import read_record

    if channels not in ("external", "internal"):
        raise InputError(f"--channels {channels!r}: expected external or internal",
                         field="--channels")
    for opt, v in (("--correction-radius", radius), ("--rotor-mass", rotor_mass)):
        if v is not None and not (np.isfinite(v) and v > 0):
            raise InputError(f"{v!r}; expected a finite number > 0", field=opt)
    check_output(output, [*records, model],
                 siblings=[output.with_suffix(".png")] if model is not None else [])
    recs = [read_record(p) for p in records]
    runs, slow, target = split_runs(recs, speed, channels)
    radii = None
    if radius is not None:
        radii = {r.trial_plane: radius for r in runs if r.trial_mass_kg > 0}
    result = influence_balance(runs, slow_roll=slow, correction_radius_m=radii)
    extra: dict = {}
    config_text = None
    mass, smax = rotor_mass, None
    if model is not None:
        from ..fe.model_io import load_model

        with Artifact(model, "rotor-model") as art:
            m = load_model(art)
            config_text = art.text("config")
            smax = art.attr("speed_max_hz", float, low=0.0, low_open=True)
        for p in result.planes:
            if p not in m.node_index:
                raise InputError(f"trial plane {p!r} is not a node of the model",
                                 file=str(model), field="trial_plane")
        mass = mass or model_rotor_mass(m)
        if not (np.isfinite(mass) and mass > 0):
            raise InputError(f"rotor mass {mass!r} kg from the model's mass matrix; expected "
                             "> 0 (pass --rotor-mass)", file=str(model), field="/matrices/M")
        sp = np.linspace(0, smax, 301)
        before, after = predict_over_speed(m, result, sp)
        extra.update(prediction_speeds=sp, prediction_asis=before, prediction_correction=after)
    grade = None
    if mass:
        smax = smax or target
        v0, g0 = iso_grade(float(np.sum(np.abs(result.natural_u))), mass, smax)
        res_u = np.linalg.lstsq(result.alpha, result.predicted_residual, rcond=None)[0]
        v1, g1 = iso_grade(float(np.sum(np.abs(res_u))), mass, smax)
        grade = {"as_is": g0, "as_is_mm_s": v0, "after_correction": g1,
                 "after_correction_mm_s": v1, "rotor_mass_kg": mass, "max_speed_hz": smax}
        extra.update(iso_grade_as_is=g0, iso_grade_after=g1)
    trial_angles = {r.trial_angle_deg for r in runs if r.trial_mass_kg > 0}
    best = best_trial_angle(runs)[0] if len(trial_angles) > 2 else None
    inputs = list(records) + ([model] if model else [])
    write_balance(str(output), result, runs + ([slow] if slow else []),
                  provenance(config_text, inputs), extra)
    if "prediction_speeds" in extra:
        from ..plots import balance_prediction_figure, save_png

        png = save_png(balance_prediction_figure(extra["prediction_speeds"],
                                                 extra["prediction_asis"],
                                                 extra["prediction_correction"],
                                                 result.speed_hz, result.asis,
                                                 result.predicted_residual),
                       output.with_suffix(".png"))
        typer.echo(f"written {png}")
    planes = [{"plane": p, "correction_mass_kg": float(mk), "correction_angle_deg": float(a)}
              for p, mk, a in zip(result.planes, result.correction_mass_kg,
                                  result.correction_angle_deg, strict=True)]
    for p in planes:
        typer.echo(f"plane {p['plane']}: add {1e3 * p['correction_mass_kg']:.2f} g at "
                   f"{p['correction_angle_deg']:.1f} deg")
    for note in result.notes:
        typer.echo(f"note: {note}")
    typer.echo(f"predicted 1x reduction {100 * result.predicted_reduction:.1f}% at "
               f"{result.speed_hz:.2f} Hz; slow roll: {slow.path if slow else 'none'}")
    if json_out:
        emit_json({"planes": planes, "predicted_residual_reduction": result.predicted_reduction,
                   "iso_grade": grade, "speed_hz": result.speed_hz,
                   "best_trial_angle_deg": best, "notes": result.notes})
