"""`rotor export`: a verified controller in a format a real-time target can run."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app
from .common import JSON_OPTION, check_output, emit_json, handle_errors, output_path


def _find_model(ctrl, model: Path | None) -> Path:
    """The model the controller was verified on: ``--model`` or the controller's recorded
    input, checked against the recorded SHA-256."""
    import json

    from ..artifacts import sha256_file
    from ..errors import InputError

    want = str(ctrl.attrs.get("model_sha256", ""))
    if model is None:
        try:
            inputs = json.loads(str(ctrl.attrs.get("inputs", "[]")))
        except ValueError:
            inputs = []
        cands = [Path(i["path"]) for i in inputs if isinstance(i, dict) and "path" in i]
        cands = [p for p in cands if p.is_file()]
        if not cands:
            raise InputError("--order re-verifies the reduced controller on the full model: "
                             "give it with --model (the recorded input is not found)",
                             file=ctrl.path, field="--model")
        model = cands[0]
    if not model.is_file():
        raise InputError("file does not exist", file=str(model), field="--model")
    if want and sha256_file(model) != want:
        raise InputError(f"this is not the model the controller was verified on (SHA-256 "
                         f"{want[:12]}...)", file=str(model), field="--model")
    return model


@app.command("export")
@handle_errors
def export(
    controller: Path = typer.Argument(..., help="controller artifact from `rotor synth`"),
    fmt: str = typer.Option(..., "--format", help="json | mat | c | sos"),
    output: Path = typer.Option(..., "-o", "--output", parser=output_path,
                                help="file to write (c: FILE.c and FILE.h)"),
    order: int = typer.Option(None, "--order", help="balanced truncation to N states, the "
                              "loop re-verified on the full model"),
    model: Path = typer.Option(None, "--model", help="model for --order's verification "
                               "(default: the controller's recorded input)"),
    name: str = typer.Option("rotor_ctrl", "--name", help="C identifier prefix (--format c)"),
    force: bool = typer.Option(False, "--force", help="export a controller that failed "
                               "verification"),
    json_out: bool = JSON_OPTION,
) -> None:
    """The discrete controller at its sample rate with channel names, units, sign
    convention, current limits and provenance; optionally reduced (--order N) and
    re-verified on the full model."""
    import numpy as np

    from ..artifacts import atomic_path, atomic_paths
    from ..control import export as X
    from ..errors import CheckFailed, InputError
    from ..synth import load_controller

    fmt = fmt.lower()
    if fmt not in X.FORMATS:
        raise InputError(f"{fmt!r}: expected one of {', '.join(X.FORMATS)}", field="--format")
    if fmt == "c":
        stem = output.with_suffix("") if output.suffix in (".c", ".h") else output
        targets = [stem.with_name(stem.name + ".c"), stem.with_name(stem.name + ".h")]
    else:
        targets = [output]
    for t in targets:
        check_output(t, [controller, model])
    if fmt == "c":
        X._c_ident(name)
    ctrl = load_controller(controller, force=force)
    summary: dict = {"controller": str(controller), "format": fmt, "kind": ctrl.kind,
                     "order": ctrl.Kd.n, "sample_rate_hz": 1.0 / float(ctrl.Kd.dt)}
    Kd = None
    ver: dict = {}
    if order is not None:
        from ..control.verify import verify_controller
        from ..fe.model_io import read_model_artifact
        from ..synth import model_unbalance

        mpath = _find_model(ctrl, model)
        m, text, _, _ = read_model_artifact(mpath)
        Kr, Kd, info = X.reduce_controller(ctrl.Kc, order, float(ctrl.Kd.dt),
                                           str(ctrl.attrs.get("discretisation", "tustin")))
        import h5py

        with h5py.File(controller, "r") as f:
            v0 = f["verification"]
            speeds = v0["speeds_hz"][()]
            max_zone = str(v0.attrs.get("max_zone", "B"))
            design = float(v0.attrs.get("design_speed_hz", 0.0))
            full_peak = float(v0["sensitivity_peak"][()].max())
            full_gm = float(v0["gain_margin_db"][()].min())
        v = verify_controller(m, (Kr.A, Kr.B, Kr.C, Kr.D), (Kd.A, Kd.B, Kd.C, Kd.D),
                              float(Kd.dt), speeds, design, max_zone=max_zone,
                              unbalance=model_unbalance(m, text))
        j_peak = np.unravel_index(np.argmax(v.sens_peak), v.sens_peak.shape)
        ver = {"reduced_from": info["order_from"], "reduced_to": info["order_to"],
               "reverified_on": str(mpath), "reverified": v.verified, "reasons": v.reasons,
               "sensitivity_peak": float(v.sens_peak.max()),
               "sensitivity_peak_hz": float(v.sens_peak_hz[j_peak]),
               "iso14839_zone": v.zone,
               "gain_margin_db": {ax: float(x) for ax, x in
                                  zip(ctrl.axes, v.gm_db.min(axis=0), strict=True)},
               "phase_margin_deg": {ax: float(x) for ax, x in
                                    zip(ctrl.axes, np.min(np.abs(v.pm_deg), axis=0),
                                        strict=True)},
               "stable_all_speeds": bool(np.all(v.stable_continuous)
                                         and np.all(v.stable_digital)),
               "unbalance_peak_m": float(v.unb_closed.max()),
               "full_order_sensitivity_peak": full_peak, "full_order_gain_margin_db": full_gm}
        if "error_bound_hinf" in info:
            ver["hinf_error_bound_a_per_m"] = info["error_bound_hinf"]
        typer.echo(f"reduced {info['order_from']} -> {info['order_to']} states (balanced "
                   f"truncation); re-verified on {mpath} at {len(speeds)} speeds:")
        for j, ax in enumerate(ctrl.axes):
            k = int(np.argmax(v.sens_peak[:, j]))
            typer.echo(f"  {ax}: |S| peak {v.sens_peak[k, j]:.3f} at "
                       f"{v.sens_peak_hz[k, j]:.1f} Hz, GM {v.gm_db[:, j].min():.1f} dB, "
                       f"PM {np.abs(v.pm_deg[:, j]).min():.1f} deg")
        typer.echo(f"  ISO 14839-3 zone {v.zone} (full order: |S| peak {full_peak:.3f}); "
                   f"{'stable' if ver['stable_all_speeds'] else 'UNSTABLE'} at every speed")
        summary["reduced"] = ver
        summary["order"] = order
        if not v.verified:
            raise CheckFailed("the reduced controller FAILED verification on the full model: "
                              + "; ".join(v.reasons) + "; nothing exported (try a larger "
                              "--order)")
    e = X.from_loaded(ctrl, Kd, ver)
    if fmt == "json":
        with atomic_path(output) as tmp:
            Path(tmp).write_text(X.to_json(e))
    elif fmt == "mat":
        with atomic_path(output) as tmp, open(tmp, "wb") as fh:
            X.write_mat(fh, e)
    elif fmt == "c":
        h, c = X.to_c(e, name)
        header = targets[1].name
        c = c.replace(f'#include "{name}.h"', f'#include "{header}"')
        with atomic_paths(targets) as (tc, th):
            Path(tc).write_text(c)
            Path(th).write_text(h)
    else:
        chans = X.to_sos(e)
        summary["sos_channels"] = len(chans)
        summary["sos_sections"] = int(sum(len(ch.sos) for ch in chans))
        with atomic_path(output) as tmp:
            Path(tmp).write_text(X.sos_json(e, chans))
    summary["written"] = [str(t) for t in targets]
    typer.echo(f"exported the {ctrl.kind} controller ({e.n} states, {1 / e.dt:g} Hz) as {fmt}:"
               f" {', '.join(map(str, targets))}")
    if json_out:
        emit_json(summary)
