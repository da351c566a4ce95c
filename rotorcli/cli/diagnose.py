"""`rotor diagnose`: what is left between model and measurement, named and added (issue 6)."""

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
def diagnose(
    model: Path = typer.Argument(..., help="model artifact (`rotor build`, or identified)"),
    records: list[Path] = typer.Argument(..., help="test record(s) (`rotor measure`)"),
    output: Path = OUT_OPTION,
    figures: bool = typer.Option(True, "--figures/--no-figures", help="write the residual "
                                 "spectra PNG beside the artifact"),
    params: Path = typer.Option(None, "--params", help="parameters file for the "
                                "re-identification (default: the one the model was "
                                "identified with, /identification/params_yaml)"),
    reidentify: bool = typer.Option(True, "--reidentify/--no-reidentify", help="re-identify "
                                    "the structural parameters with the chosen effects in "
                                    "place"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Simulate each record through the model, analyse the residual, fit and rank the effect
    library (BIC), add the winner(s), re-fit -> diagnosis artifact with the augmented model."""
    inputs = [model, *records]
    check_output(output, [*inputs, params], siblings=[output.with_name(  # first: its probes
        f"{output.stem}_residual_spectra.png")] if figures else [])  # run beside the imports
    from ..artifacts import Artifact, provenance
    from ..diagnose.stage import run, summary, write_diagnosis
    from ..fe.model_io import load_model
    from ..identify.params import load_params, parse_params
    from ..records import read_record

    with Artifact(model, "rotor-model") as art:
        m = load_model(art)
        text = art.text("config") if "config" in art.f else ""
        stored = (art.text("identification/params_yaml")
                  if "identification/params_yaml" in art.f else "")
        hold = ({n for n in str(art.f["identification"].attrs.get("not_identifiable", ""))
                 .split(",") if n} if "identification" in art.f else set())
    prm = None
    if reidentify and params is not None:
        prm, _ = load_params(params)
        inputs.append(params)
    elif reidentify and stored:
        prm = parse_params(stored, f"{model}:/identification/params_yaml")
    recs = [read_record(p) for p in records]
    with progress_bar("diagnose") as update:
        d = run(m, recs, rig_text=text, progress=update, params=prm, hold=hold)
    write_diagnosis(output, d, model, provenance(text, inputs))
    if figures:
        from ..diagnose.report import write_figures

        write_figures(d, output)
    s = summary(d)
    typer.echo(f"error (NRMSE, identify's definition) before {s['error_before']:.4g}, after "
               f"{s['error_after']:.4g}; static offsets {s['offset_error_before']:.3g} -> "
               f"{s['offset_error_after']:.3g}: {s['verdict']}")
    for c in d.chosen:
        ps = ", ".join(f"{k} = {v['value']:.4g} +/- {v['sd'] or float('nan'):.2g}"
                       + ("" if str(v["units"]) in ("1", "") else f" {v['units']}")
                       for k, v in c["params"].items())  # dimensionless: no unit "1"
        typer.echo(f"  {c['name']}: {ps}")
    ri = d.reidentification
    if ri is not None:
        if ri.get("accepted"):
            typer.echo(f"  re-identified with the effects in place on {len(ri['records'])} "
                       f"record(s): NRMSE {ri['fit_before']:.4g} -> {ri['fit_after']:.4g}; "
                       f"error after the effects {s['error_after_effects']:.4g} -> "
                       f"{s['error_after']:.4g}")
        else:
            typer.echo(f"  not re-identified: {ri.get('reason', '')}")
    for u in d.unexplained:
        typer.echo(f"  unexplained: {u['signature']}")
    for u in d.mode_findings:
        typer.echo(f"  finding: {u['signature']}")
    for c in s["candidates"]:
        if c["rejected_because"] and c["name"] not in s["chosen"]:
            typer.echo(f"  ruled out {c['name']}: {'; '.join(c['rejected_because'])}")
    for t in s["next_tests"]:
        typer.echo(f"  to settle the rest: {t}")
    if json_out:
        emit_json(s)
