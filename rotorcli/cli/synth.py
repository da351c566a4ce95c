"""`rotor synth pd|hinf`: magnetic-bearing controllers, verified on the full-order model."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app
from .common import (
    JSON_OPTION,
    OUT_OPTION,
    check_output,
    emit_json,
    exit_failed_check,
    handle_errors,
    progress_bar,
    quantity,
)

synth_app = typer.Typer(help="Controller synthesis (Section 7.2): pd (Table 7.1), hinf "
                        "(controller 2, Figure 7.6), mixsyn (controller 1).",
                        no_args_is_help=True)
app.add_typer(synth_app, name="synth")

MODEL_ARG = typer.Argument(..., help="model artifact from `rotor build`")
RATE = typer.Option(10000.0, "--sample-rate", parser=quantity("frequency"),
                    help="control sample rate, Hz (or e.g. '10 kHz')")
DISC = typer.Option("tustin", "--discretisation", help="tustin | zoh")
ZONE = typer.Option("B", "--max-zone",
                    help="worst accepted ISO 14839-3 zone of the sensitivity peak (A-D; "
                    "default B: C is restricted operation and passes only when asked)")
STEP = typer.Option(25.0, "--speed-step", parser=quantity("frequency"),
                    help="verification speed step, Hz")
UNB = typer.Option(None, "--unbalance-node", help="rotor node of the unbalance (default: "
                   "the middle rotor node)")
DESIGN_SPEED = typer.Option(0.0, "--design-speed", parser=quantity("frequency"),
                            help="design rotor speed, Hz (or e.g. '3000 rpm')")
CUTOFF = typer.Option(1000.0, "--cutoff-hz", parser=quantity("frequency"),
                      help="design model cut-off, Hz")
TIMEOUT = typer.Option(120.0, "--timeout", parser=quantity("time"),
                       help="synthesis time limit, s")


def _zone(z: str) -> str:
    from ..errors import InputError

    z = z.upper()
    if z not in ("A", "B", "C", "D"):
        raise InputError(f"{z!r}: expected A, B, C or D", field="--max-zone")
    return z


def _write(output: Path, ctrl, prov: dict) -> Path:
    """Write ``ctrl`` to ``output`` if it passed verification, else to the .failed path
    beside it (``output`` is left as it was); returns the path written."""
    from ..artifacts import checked_path, checked_provenance
    from ..synth import write_controller

    dest = checked_path(output, ctrl.verified)
    write_controller(dest, ctrl, checked_provenance(prov, "; ".join(ctrl.reasons)))
    return dest


def _report(ctrl, output: Path, written: Path, json_out: bool) -> None:
    """Print the controller's verification; exit 1 (through exit_failed_check) if it failed.
    ``output``: the path asked for; ``written``: the path the controller went to."""
    from ..synth import summary

    s = summary(ctrl)
    v = ctrl.verification
    gam = "" if s["gamma"] is None else f", gamma {s['gamma']:.4g}"
    typer.echo(f"{ctrl.kind} controller: order {ctrl.order} (before fast-mode removal "
               f"{ctrl.order_before}){gam}, {1 / ctrl.dt:g} Hz, written {written}")
    for n in ctrl.notes:
        typer.echo(f"  note: {n}")
    if v is not None:
        for sp, c, d, rho in zip(v.speeds_hz, v.stable_continuous, v.stable_digital,
                                 v.spectral_radius_digital, strict=True):
            typer.echo(f"  speed {sp:6.1f} Hz: continuous {'stable' if c else 'UNSTABLE'}, "
                       f"digital {'stable' if d else 'UNSTABLE'} (|z|max {rho:.5f})")
        for j, ax in enumerate(ctrl.axes):
            k = int(v.sens_peak[:, j].argmax())  # the speed of the largest peak
            at = (f" at {v.sens_peak_hz[k, j]:.1f} Hz (speed {v.speeds_hz[k]:g} Hz)"
                  if getattr(v, "sens_peak_hz", None) is not None else "")
            typer.echo(f"  {ax}: |S| peak {v.sens_peak[:, j].max():.3f}{at} "
                       f"({20 * __import__('math').log10(v.sens_peak[:, j].max()):.1f} dB), "
                       f"GM {v.gm_db[:, j].min():.1f} dB, PM {abs(v.pm_deg[:, j]).min():.1f} deg")
        typer.echo(f"  ISO 14839-3 zone {v.zone}; unbalance response peak "
                   f"{1e6 * v.unb_open.max():.1f} um open loop -> "
                   f"{1e6 * v.unb_closed.max():.1f} um closed")
    s["output"] = str(written)
    if not ctrl.verified:  # one JSON line only: not through handle_errors
        exit_failed_check("the controller FAILED verification: " + "; ".join(ctrl.reasons),
                          output, [written], s, json_out)
    if json_out:
        emit_json(s)


@synth_app.command("pd")
@handle_errors
def pd_cmd(
    model: Path = MODEL_ARG,
    output: Path = OUT_OPTION,
    kp: float = typer.Option(None, "--kp", parser=quantity("stiffness"),
                             help="proportional gain, N/m or e.g. '10 N/mm' (default: from "
                             "the plant, rotorcli.control.pd.plant_pd_gains)"),
    kd: float = typer.Option(None, "--kd", parser=quantity("damping"),
                             help="derivative gain, N s/m or e.g. '0.012 N s/mm' (default: "
                             "from the plant)"),
    corner: float = typer.Option(None, "--derivative-corner-hz", parser=quantity("frequency"),
                                 help="derivative filter corner, Hz or e.g. '1650 rad/s' "
                                 "(default: from the plant)"),
    integral: float = typer.Option(0.0, "--integral-gain", parser=quantity("rate"),
                                   help="integral gain as a multiple of kp, 1/s (the force "
                                   "kp * this / s; thesis: none)"),
    sample_rate: float = RATE,
    discretisation: str = DISC,
    max_zone: str = ZONE,
    speed_step: float = STEP,
    unbalance_node: str = UNB,
    json_out: bool = JSON_OPTION,
) -> None:
    """Per-axis PD with a filtered derivative (Table 7.1), force demand -> current via Ki."""
    check_output(output, [model], failed=True)  # first: its probe runs beside the imports
    from ..artifacts import provenance
    from ..control.pd import PDGains, plant_pd_gains
    from ..fe.model_io import read_model_artifact
    from ..synth import synth_pd, verification_speeds

    m, text, smin, smax = read_model_artifact(model)
    auto = plant_pd_gains(m, sample_rate)
    given = (kp, kd, corner)
    gains = PDGains(auto.kp if kp is None else kp, auto.kd if kd is None else kd,
                    auto.n if corner is None else 2 * __import__("math").pi * corner,
                    integral * (auto.kp if kp is None else kp))
    if None in given:
        gains.rule = auto.rule
    with progress_bar("synth pd") as prog:
        ctrl = synth_pd(m, text, gains,
                        verification_speeds(smin, smax, speed_step), sample_rate,
                        discretisation, _zone(max_zone), model_path=model,
                        unbalance_node=unbalance_node, progress=prog)
    _report(ctrl, output, _write(output, ctrl, provenance(text, inputs=[model])), json_out)


@synth_app.command("hinf")
@handle_errors
def hinf_cmd(
    model: Path = MODEL_ARG,
    output: Path = OUT_OPTION,
    weights: Path = typer.Option(None, "--weights", help="weights YAML (default: derived "
                                 "from the plant, rotorcli.control.weights.plant_weights; "
                                 "the thesis's controller 2 is configs/thesis_rig_weights.yaml)"),
    design_speed: float = DESIGN_SPEED,
    cutoff_hz: float = CUTOFF,
    gamma_backoff: float = typer.Option(0.1, "--gamma-backoff",
                                        help="design at (1 + this) x the best gamma"),
    gamma_rtol: float = typer.Option(0.01, "--gamma-rtol", help="bisection relative tolerance"),
    timeout: float = TIMEOUT,
    sample_rate: float = RATE,
    discretisation: str = DISC,
    max_zone: str = ZONE,
    speed_step: float = STEP,
    unbalance_node: str = UNB,
    json_out: bool = JSON_OPTION,
) -> None:
    """H-inf controller 2 (Figure 7.6, Table 7.3) with freqsep and the eq. 7.13 high-pass."""
    check_output(output, [model, weights], failed=True)  # first: its probes run beside the imports
    from ..artifacts import provenance
    from ..control.weights import load_weights
    from ..fe.model_io import read_model_artifact
    from ..synth import synth_hinf, verification_speeds

    m, text, smin, smax = read_model_artifact(model)
    if weights is not None:
        w = load_weights(weights)
    else:
        from ..control.weights import plant_weights
        from ..synth import model_unbalance

        w = plant_weights(m, model_unbalance(m, text), sample_rate)
    with progress_bar("synth hinf") as prog:
        ctrl = synth_hinf(m, text, w, verification_speeds(smin, smax, speed_step),
                          design_speed, cutoff_hz, sample_rate, discretisation, gamma_backoff,
                          gamma_rtol, timeout, _zone(max_zone), model_path=model,
                          unbalance_node=unbalance_node, progress=prog)
    inputs = [model] + ([weights] if weights is not None else [])
    _report(ctrl, output, _write(output, ctrl, provenance(text, inputs=inputs)), json_out)


@synth_app.command("mixsyn")
@handle_errors
def mixsyn_cmd(
    model: Path = MODEL_ARG,
    output: Path = OUT_OPTION,
    weights: Path = typer.Option(None, "--weights", help="YAML with W1 (required), W2, W3 "
                                 "(null to omit); default rotorcli.control.mixsyn's"),
    design_speed: float = DESIGN_SPEED,
    cutoff_hz: float = CUTOFF,
    observer_factor: float = typer.Option(5.0, "--observer-factor",
                                          help="observer poles x faster than the plant's"),
    timeout: float = TIMEOUT,
    sample_rate: float = RATE,
    discretisation: str = DISC,
    max_zone: str = ZONE,
    speed_step: float = STEP,
    unbalance_node: str = UNB,
    json_out: bool = JSON_OPTION,
) -> None:
    """H-inf controller 1: mixed sensitivity on absolute displacement with an observer."""
    check_output(output, [model, weights], failed=True)  # first: its probe runs beside the imports
    import yaml

    from ..artifacts import provenance
    from ..errors import InputError
    from ..fe.model_io import read_model_artifact
    from ..synth import synth_mixsyn, verification_speeds
    from ..yaml_safe import safe_load

    m, text, smin, smax = read_model_artifact(model)
    spec = None
    if weights is not None:
        if not weights.is_file():
            raise InputError("file does not exist", file=str(weights))
        try:
            data = safe_load(weights.read_text(encoding="utf-8"), str(weights))
        except yaml.YAMLError as exc:
            raise InputError(f"not valid YAML ({exc})", file=str(weights)) from None
        except (OSError, UnicodeDecodeError) as exc:  # issue 23: a binary file
            raise InputError(f"cannot read the file as UTF-8 text ({exc})",
                             file=str(weights)) from None
        if not isinstance(data, dict) or not isinstance(data.get("weights"), dict):
            raise InputError("expected a mapping with a 'weights' mapping", file=str(weights))
        spec = data["weights"]
    with progress_bar("synth mixsyn") as prog:
        try:
            ctrl = synth_mixsyn(m, text, spec, verification_speeds(smin, smax, speed_step),
                                design_speed, cutoff_hz, sample_rate, discretisation,
                                observer_factor, timeout, _zone(max_zone), model_path=model,
                                unbalance_node=unbalance_node, progress=prog)
        except InputError as exc:
            if weights is not None and exc.file is None:
                raise InputError(str(exc), file=str(weights)) from None
            raise
    inputs = [model] + ([weights] if weights is not None else [])
    _report(ctrl, output, _write(output, ctrl, provenance(text, inputs=inputs)), json_out)
