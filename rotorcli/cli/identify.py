"""`rotor identify` (Section 6.3) and `rotor bias-study` (Section 6.5.1, Table 6.3)."""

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
)

PARAMS_DEFAULT = Path(__file__).resolve().parents[2] / "configs" / "thesis_rig_params.yaml"


@app.command()
@handle_errors
def identify(
    model: Path = typer.Argument(..., help="model artifact from `rotor build`"),
    records: list[Path] = typer.Argument(..., help="PRBS test records (HDF5)"),
    params: Path = typer.Option(PARAMS_DEFAULT, "--params",
                                help="parameters file (configs/thesis_rig_params.yaml)"),
    output: Path = OUT_OPTION,
    cutoff_hz: float = typer.Option(1000.0, "--cutoff-hz",
                                    help="cut-off of the sibling reduced model, Hz"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Identify physical parameters from PRBS records; write the identified model (full,
    rotor-model layout, plus <stem>.reduced.h5 and <stem>.fit.png). A fit that does not
    converge is written to <stem>.failed.h5, <stem>.reduced.failed.h5 and
    <stem>.fit.failed.png instead (exit 1); the outputs are written all or none, renamed
    into place together at the end, and the two HDF5 files carry one run_id (readers refuse
    a pair from different runs).

    --json keys: parameters {name: {value, nominal, stderr, at_bound, ...}}, fit_before,
    fit_after {channel: NRMSE}, natural_frequencies_hz {member: {1x, 1y, 2x, 2y}}.
    """
    from ..artifacts import (
        Artifact,
        atomic_paths,
        checked_path,
        checked_provenance,
        new_run_id,
        provenance,
        run_set_attrs,
    )
    from ..config import parse_rig
    from ..fe.model_io import load_model
    from ..identify import (
        build_identified,
        explain_correlations,
        identified_model,
        identify,
        natural_frequencies,
        param_system,
        summary,
        write_identified,
    )
    from ..identify_figures import fit_figure
    from ..identify_params import load_params
    from ..plots import save_png
    from ..records import read_record
    from ..reduce import reduce, write_reduced

    stem = output.with_suffix("")
    check_output(output, [model, *records, params], failed=True,
                 siblings=[Path(f"{stem}.reduced.h5"), Path(f"{stem}.fit.png")])
    with Artifact(model, "rotor-model") as art:
        m = load_model(art)
        config_text = art.text("config")
    rig = parse_rig(config_text, f"{model}:/config")
    prm, params_text = load_params(params)
    recs = [(str(r), read_record(r)) for r in records]
    with progress_bar("identify") as prog:
        ident = identify(m, rig, prm, recs, progress=prog, require_convergence=False)
        ps = param_system(m, rig, prm)
        m_id = identified_model(m, ps, ident.theta)
        result = build_identified(rig, config_text, m_id)
        red = reduce(m_id, "second-order", cutoff_hz)
    freqs = natural_frequencies(m_id)
    prov = provenance(config_text + "\n---\n" + params_text,
                      inputs=[model, *records, params])
    prov = checked_provenance(prov, ident.failure)
    out, red_path, fig_path = (checked_path(p, not ident.failure) for p in
                               (output, Path(f"{stem}.reduced.h5"), Path(f"{stem}.fit.png")))
    prov = {**prov, **run_set_attrs(new_run_id(), [out, red_path])}
    rec0 = recs[0][1]
    with atomic_paths([out, red_path, fig_path]) as (tmp_out, tmp_red, tmp_fig):
        write_identified(str(tmp_out), result, ident, ps, m, prov, freqs, params_text)
        write_reduced(str(tmp_red), red, None, prov, config_text)
        save_png(fit_figure(rec0.time, rec0.current, ident_data_y(rec0, m),
                            ident.sim_before[0], ident.sim_after[0], ident.output_labels,
                            ident.fit_before, ident.fit_after), tmp_fig)
    s = summary(ident, m, ps, freqs)
    typer.echo(f"{m.name}: {len(ident.names)} parameters from {len(recs)} record(s) in "
               f"{ident.seconds:.1f} s; overall NRMSE {ident.fit_before['overall']:.4f} -> "
               f"{ident.fit_after['overall']:.4f}")
    for name, p in s["parameters"].items():
        flag = "  (at bound)" if p["at_bound"] else ""
        typer.echo(f"  {name:24s} x {p['factor']:.4f} +- {p['factor_stderr']:.4f}{flag}")
    for note in explain_correlations(ident):
        typer.echo(f"  note: {note}")
    typer.echo("  natural frequencies (Table 6.2), Hz:")
    for member, row in freqs.items():
        typer.echo(f"    {member:10s} " + "  ".join(f"{k} {v:.1f}" for k, v in row.items()))
    typer.echo(f"  written {out}, {red_path}, {fig_path}")
    s["output"] = str(out)
    s["reduced"] = str(red_path)
    s["figures"] = [str(fig_path)]
    if ident.failure:
        exit_failed_check(ident.failure, output, [out, red_path, fig_path], s, json_out)
    if json_out:
        emit_json(s)


def ident_data_y(rec, model):
    """Measured outputs (N, ny) in the identification's channel order."""
    import numpy as np

    ext = rec.external[:, [list(rec.axes).index(ax) for ax in model.external_axes]]
    return np.hstack([rec.internal, ext])


@app.command("bias-study")
@handle_errors
def bias_study(
    source: Path = typer.Argument(..., help="rig YAML with a truth: section, or a model "
                                  "artifact (its config is the virtual rig)"),
    currents: str = typer.Option("0,2,3,4,5", "--currents", help="bias currents, A"),
    output: Path = OUT_OPTION,
    duration: float = typer.Option(2.0, "--duration", help="impulse record length, s"),
    json_out: bool = JSON_OPTION,
) -> None:
    """Table 6.3: rotor and shaft natural frequencies against bias current, from impulse
    records of the virtual rig (FFT peaks) and from the model's eigenvalues."""
    import numpy as np

    from ..artifacts import Artifact, atomic_h5, provenance, write_array
    from ..bias_study import bias_study as run
    from ..bias_study import summary
    from ..config import load_rig, parse_rig
    from ..errors import InputError
    from ..fe.assembly import assemble
    from ..fe.model_io import load_model
    from ..sim.truth import parse_truth

    try:
        cur = [float(c) for c in currents.split(",") if c.strip()]
    except ValueError:
        raise InputError(f"{currents!r}: expected comma-separated numbers",
                         field="--currents") from None
    if not cur or any(not np.isfinite(c) or c < 0 for c in cur):
        raise InputError(f"{currents!r}: currents must be finite and >= 0 A", field="--currents")
    check_output(output, [source])
    if source.suffix in (".h5", ".hdf5"):
        with Artifact(source, "rotor-model") as art:
            model = load_model(art)
            text = art.text("config")
        rig = parse_rig(text, f"{source}:/config")
    else:
        rig, text = load_rig(source)
        model = assemble(rig)
    truth = parse_truth(rig, str(source))
    rows = run(rig, truth, model, cur, duration_s=duration)
    with atomic_h5(output, "rotor-bias-study", 1, provenance(text, inputs=[source])) as f:
        for name in ("bias_current_a", "model_rotor_hz", "model_shaft_hz",
                     "measured_rotor_hz", "measured_shaft_hz"):
            write_array(f, name, np.array([getattr(r, name) for r in rows]),
                        "A" if name.startswith("bias") else "Hz")
    typer.echo(f"{rig.name}: bias study (Table 6.3), written {output}")
    typer.echo("  bias A   rotor Hz (measured / model)   shaft Hz (measured / model)")
    for r in rows:
        typer.echo(f"  {r.bias_current_a:6.2f}   {r.measured_rotor_hz:8.2f} / "
                   f"{r.model_rotor_hz:8.2f}          {r.measured_shaft_hz:8.2f} / "
                   f"{r.model_shaft_hz:8.2f}")
    if json_out:
        emit_json(summary(rows))
