"""`rotor rundown`: spin-up to a target speed or touchdown, then coast-down (Section 7.3)."""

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
    quantity,
)


@app.command()
@handle_errors
def rundown(
    model: Path = typer.Argument(..., help="model artifact from `rotor build` or `rotor "
                                 "identify`, or a diagnosis (`rotor diagnose`): its "
                                 "augmented model and effects"),
    output: Path = OUT_OPTION,
    controller: Path = typer.Option(None, "--controller", help="controller artifact from "
                                    "`rotor synth` (omit it: open loop)"),
    truth: Path = typer.Option(None, "--truth", help="rig YAML with a truth: section: run on "
                               "the virtual rig instead of the model itself"),
    unbalance: list[str] = typer.Option(None, "--unbalance", help="NODE:KG:M:DEG (repeat); "
                                        "default: calibrated to touch down uncontrolled near "
                                        "the critical"),
    top_speed: float = typer.Option(None, "--top-speed", parser=quantity("frequency"),
                                    help="spin-up target, Hz or e.g. '6000 rpm' (default: "
                                    "the model's speed_max_hz)"),
    end_speed: float = typer.Option(0.0, "--end-speed", parser=quantity("frequency"),
                                    help="coast-down ends at this speed, Hz or e.g. '600 rpm'"),
    profile: str = typer.Option("ramp:2", "--profile", help="spin-up: ramp:RATE_HZ_PER_S or "
                                "turbine:A0_HZ_PER_S:FREE_HZ"),
    drag: str = typer.Option("30:0.78", "--drag", help="coast-down drag TAU_S:D0_HZ_PER_S "
                             "(dOmega/dt = -(d0 + Omega/tau))"),
    margin: float = typer.Option(1.25, "--margin", help="default unbalance: linear peak / "
                                 "clearance"),
    seed: int = typer.Option(0, "--seed", help="noise seed (deterministic)"),
    sample_rate: float = typer.Option(2000.0, "--sample-rate", parser=quantity("frequency"),
                                      help="record rate, Hz"),
    control_rate: float = typer.Option(10_000.0, "--control-rate",
                                       parser=quantity("frequency"), help="control rate, Hz"),
    cutoff_hz: float = typer.Option(3000.0, "--cutoff-hz", parser=quantity("frequency"),
                                    help="modal basis cut-off, Hz"),
    calibration: Path = typer.Option(None, "--calibration", help="reuse the calibrated "
                                     "unbalance of an earlier run-down artifact of the same "
                                     "rig, model and options (e.g. the uncontrolled one): no "
                                     "calibration runs"),
    force: bool = typer.Option(False, "--force", help="use a controller that failed "
                               "verification"),
    figures: bool = typer.Option(True, "--figures/--no-figures", help="write the PNGs beside "
                                 "the artifact"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Spin the unbalanced rotor up (to --top-speed or the first touchdown), cut the drive and let
    it coast down; with or without a controller -> run-down artifact and figures."""
    from ..errors import InputError

    stem = output.with_suffix("")
    if calibration is not None and unbalance:
        raise InputError("give --unbalance or --calibration, not both", field="--calibration")
    check_output(output, [model, truth, controller, calibration],  # first: its probes run
                 siblings=[Path(f"{stem}_waterfall.png"), Path(f"{stem}_phase.png")]
                 if figures else [])  # beside the imports
    from ..artifacts import Artifact, provenance, sha256_bytes
    from ..fe.model_io import MODEL_FORMATS, load_model
    from ..rundown import (
        RundownOptions,
        check_controller,
        check_options,
        parse_unbalance,
        plan_model,
        plan_truth,
        run_rundown,
        summary,
        write_rundown,
    )

    augmentation = None
    with Artifact(model, MODEL_FORMATS) as art:
        m = load_model(art)
        text = art.text("config") if "config" in art.f else ""
        at = art.attrs()
        if "augmentation/truth_yaml" in art.f:
            import yaml

            try:  # issue 23: a tampered truth_yaml is bad input
                augmentation = (yaml.safe_load(art.text("augmentation/truth_yaml")) or {}).get(
                    "truth") or {}
            except yaml.YAMLError as exc:
                raise InputError(f"dataset /augmentation/truth_yaml is not valid YAML ({exc})",
                                 file=str(model)) from None
            if not isinstance(augmentation, dict):
                raise InputError("dataset /augmentation/truth_yaml: 'truth' is not a mapping",
                                 file=str(model))
    try:
        smax = float(at.get("speed_max_hz"))
    except (TypeError, ValueError):
        raise InputError("attribute speed_max_hz is missing or not a number",
                         file=str(model)) from None
    opts = RundownOptions(to_hz=top_speed, end_hz=end_speed, profile=profile, drag=drag,
                          unbalance=parse_unbalance(unbalance, m) if unbalance else None,
                          margin=margin, seed=seed, sample_rate_hz=sample_rate,
                          control_rate_hz=control_rate, f_max_hz=cutoff_hz)
    check_options(opts, smax)
    ctrl, kind, inputs = None, "none", [model]
    if controller is not None:
        from ..synth import load_controller

        ctrl = load_controller(controller, force=force)
        check_controller(ctrl, m, sha256_bytes(text.encode()), control_rate)
        kind = ctrl.kind
        inputs.append(Path(controller))
    prov_text = text
    if truth is not None:
        from ..config import load_rig
        from ..sim.truth import parse_truth, virtual_rig

        rig, prov_text = load_rig(truth)
        vr = virtual_rig(rig, parse_truth(rig, str(truth)))
        from ..measure import nominal_states

        n_dof = nominal_states(rig) // 2  # its nominal DOFs: a truth's base plate is extra
        if list(vr.model.axes) != list(m.axes) or n_dof != m.n_dof:
            raise InputError(f"the truth rig ({n_dof} nominal DOFs, axes {vr.model.axes}) is "
                             f"not the model's ({m.n_dof} DOFs, axes {m.axes})", file=str(truth))
        plan = plan_truth(vr, cutoff_hz)
        inputs.append(truth)
    else:
        plan = plan_model(m, text, cutoff_hz, augmentation)
    if calibration is not None:
        opts.reuse = read_calibration(calibration, opts, smax, sha256_bytes(prov_text.encode()),
                                      model)
        inputs.append(calibration)
    with progress_bar("rundown") as prog:
        res = run_rundown(plan, opts, smax, ctrl, kind, progress=prog)
    extra = {"model": str(model), "controller_path": "" if ctrl is None else str(controller),
             "truth": "" if truth is None else str(truth)}
    write_rundown(output, res, provenance(prov_text, inputs=inputs), extra)
    pngs = write_figures(res, output) if figures else []
    s = summary(res)
    td = (f"touchdown at {s['touchdown_speed_hz']:.1f} Hz on spin-up"
          if s["touchdown_speed_hz"] is not None else "no touchdown on spin-up")
    typer.echo(f"rundown ({kind}): {td}, max speed {s['max_speed_reached_hz']:.1f} Hz, max "
               f"current {s['max_current_a']:.3g} A, max rotor amplitude "
               f"{s['max_rotor_amplitude_m'] * 1e6:.0f} um; written {output}"
               + (f" and {len(pngs)} figures" if pngs else ""))
    for line in res.summary_text.splitlines()[1:]:
        typer.echo(f"  {line}")
    typer.echo(f"  engine: {s['engine_calls']} run(s), {s['simulated_s']:.1f} s simulated")
    if json_out:
        s["figures"] = [str(p) for p in pngs]
        emit_json(s)


def read_calibration(path: Path, opts, speed_max_hz: float, config_sha256: str, model: Path):
    """(unbalance, calibration facts, path) of the run-down artifact ``path`` for a run with
    ``opts`` on the plant of ``config_sha256`` and the model artifact ``model``
    (:func:`rotorcli.rundown.reused_calibration` checks that they match)."""
    from ..artifacts import Artifact, provenance_inputs, sha256_file
    from ..rundown import FORMAT, reused_calibration
    from ..sim import profile as P

    with Artifact(path, FORMAT) as art:
        attrs = dict(art.f.attrs)
        calib = dict(art.f["calibration"].attrs) if "calibration" in art.f else {}
        g = art.f["unbalance"] if "unbalance" in art.f else None
        unb = ([] if g is None else list(zip(
            [x.decode() if isinstance(x, bytes) else str(x) for x in g["node"][()]],
            g["me"][()], g["phase"][()], strict=True)))
    ins = provenance_inputs(attrs.get("inputs")) or [{}]
    attrs["model_sha256"] = ins[0].get("sha256", "")
    want = {"spinup_profile": P.parse_spinup(opts.profile).spec,
            "drag": P.parse_drag(opts.drag).spec,
            "to_hz": float(opts.to_hz if opts.to_hz is not None else speed_max_hz),
            "margin": float(opts.margin), "seed": int(opts.seed),
            "control_rate_hz": float(opts.control_rate_hz), "f_max_hz": float(opts.f_max_hz),
            "config_sha256": config_sha256, "model_sha256": sha256_file(model)}
    return reused_calibration(attrs, calib, unb, want, str(path))


def write_figures(res, output: Path) -> list[Path]:
    """The run's PNGs beside ``output``: <stem>_waterfall.png, <stem>_phase.png and
    <stem>_axis_<axis>.png per bearing axis."""
    from ..plots import save_png
    from ..rundown_figures import axis_panels_figure, phase_figure, waterfall_figure

    out = Path(output)
    stem = out.with_suffix("")
    bd = res.bands["coastdown"] if len(res.bands["coastdown"].speed_hz) else res.bands["spinup"]
    paths = [save_png(waterfall_figure(bd.speed_hz, bd.orbit_external_m, res.ends,
                                       f"{res.controller}: external orbit against speed "
                                       "(coast-down)"), f"{stem}_waterfall.png")]
    up = res.bands["spinup"]
    paths.append(save_png(phase_figure(up.speed_hz, up.amp_external_m, up.phase_external_deg,
                                       res.external_axes, f"{res.controller}: 1x external "
                                       "response on spin-up"), f"{stem}_phase.png"))
    for j, ax in enumerate(res.axes):
        ext = (res.external[:, res.external_axes.index(ax)] if ax in res.external_axes
               else None)
        paths.append(save_png(axis_panels_figure(res.time, res.internal[:, j], ext,
                                                 res.current[:, j], res.speed_hz, ax,
                                                 res.cut_time_s, res.touchdown_time_s),
                              f"{stem}_axis_{ax}.png"))
    return paths
