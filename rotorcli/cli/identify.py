"""`rotor identify` (Section 6.3) and `rotor bias-study` (Section 6.5.1, Table 6.3)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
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
    output_path,
    progress_bar,
)


@app.command()
@handle_errors
def identify(
    model: Path = typer.Argument(..., help="model artifact from `rotor build`"),
    records: list[Path] = typer.Argument(None, help="PRBS test records (HDF5), at one or "
                                         "several bias currents"),
    params: Path | None = typer.Option(
        None, "--params", help="parameters file (docs/params.md); default: derived from the "
        "model (every bearing axis, member damping, support group), see --write-params"),
    write_params: Path | None = typer.Option(
        None, "--write-params", help="write the parameters derived from the model to this "
        "YAML file for editing, and stop (no records needed)"),
    output: Path = typer.Option(None, "-o", "--output", parser=output_path,
                                help="artifact to write (HDF5); needed unless --write-params"),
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

    Records at several bias currents are fitted jointly (kn ~ ib^2, ki ~ ib, eq. 5.12).

    --json keys: parameters {name: {value, nominal, stderr, factor, factor_stderr, status,
    at_bound, bound, identifiable, reason, ...}} (stderr null when not estimated),
    fit_before, fit_after {channel: NRMSE, overall}, natural_frequencies_hz {member: {1x, 1y,
    2x, 2y}}, not_identifiable, at_bound, params_source.
    """
    from ..errors import InputError

    records = list(records or [])
    if write_params is not None:  # the checks first: their probes run beside the imports
        check_output(write_params, [model], option="--write-params")
    else:
        if output is None:
            raise InputError("missing option -o / --output (the identified model's path)",
                             field="--output")
        stem = output.with_suffix("")
        check_output(output, [model, *records, *([params] if params else [])], failed=True,
                     siblings=[Path(f"{stem}.reduced.h5"), Path(f"{stem}.fit.png")])
    from ..artifacts import (
        Artifact,
        atomic_path,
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
    from ..identify.artifact import parameter_line
    from ..identify.defaults import default_params
    from ..identify.params import check_against, load_params
    from ..records import read_record
    from ..reduce import reduce, write_reduced

    with Artifact(model, "rotor-model") as art:
        m = load_model(art)
        config_text = art.text("config")
    rig = parse_rig(config_text, f"{model}:/config")
    if write_params is not None:
        band = _band([read_record(r) for r in records], m) if records else None
        d = default_params(m, rig, str(model), band)
        with atomic_path(write_params) as tmp:
            Path(tmp).write_text(d.text)
        typer.echo(f"{m.name}: {len(d.params.parameters)} parameters derived from {model}, "
                   f"written {write_params}")
        for note in d.notes:
            typer.echo(f"  note: {note}")
        if json_out:
            emit_json({"params": str(write_params), "parameters":
                       [p.name for p in d.params.parameters], "notes": d.notes})
        return
    if params is not None:
        prm, params_text = load_params(params)
        check_against(prm, rig, list(m.axes), str(params))
        source = str(params)
    if not records:
        raise InputError("no record given: identify needs at least one PRBS record",
                         field="RECORDS")
    recs = [(str(r), read_record(r)) for r in records]
    if params is None:
        d = default_params(m, rig, str(model), _band([r for _, r in recs], m))
        prm, params_text = d.params, d.text
        source = "derived from the model (no --params; `--write-params FILE` writes it)"
        typer.echo(f"{m.name}: no --params given: {len(prm.parameters)} parameters derived "
                   "from the model (bearing kn, ki per axis, member damping, support groups "
                   "per member end); `rotor identify --write-params params.yaml MODEL` "
                   "writes them for editing")
    with progress_bar("identify") as prog:
        ident = identify(m, rig, prm, recs, progress=prog, require_convergence=False)
        ps = ident.system if ident.system is not None else param_system(m, rig, prm)
        m_id = identified_model(m, ps, ident.theta)
        # the identified model's build (modes, Campbell, unbalance, SVs: LAPACK, which
        # releases the GIL) on a second thread while this one reduces it and draws the
        # fit figure (matplotlib): the same results, the two side by side on two cores
        # (rotor build's modules loaded here, not beside an import on this thread; matplotlib,
        # 0.6 s of imports, only now: beside the build, not before the fit)
        from .. import build as _build  # noqa: F401

        pool = ThreadPoolExecutor(1, thread_name_prefix="identify-build")
        built = pool.submit(build_identified, rig, config_text, m_id)
        try:
            from ..identify.figures import fit_figure
            from ..plots import save_png

            red = reduce(m_id, "second-order", cutoff_hz)
            freqs = natural_frequencies(m_id)
            rec0 = recs[0][1]
            fig = fit_figure(rec0.time, rec0.current, ident_data_y(rec0, m),
                             ident.sim_before[0], ident.sim_after[0], ident.output_labels,
                             ident.fit_before, ident.fit_after)
        except BaseException:
            built.cancel()
            pool.shutdown(wait=True)
            raise
    prov = provenance(config_text + "\n---\n" + params_text,
                      inputs=[model, *records, *([params] if params else [])])
    prov = checked_provenance(prov, ident.failure)
    out, red_path, fig_path = (checked_path(p, not ident.failure) for p in
                               (output, Path(f"{stem}.reduced.h5"), Path(f"{stem}.fit.png")))
    prov = {**prov, **run_set_attrs(new_run_id(), [out, red_path])}
    try:
        with atomic_paths([out, red_path, fig_path]) as (tmp_out, tmp_red, tmp_fig):
            save_png(fig, tmp_fig)  # drawn while the build finishes
            result = built.result()
            write_identified(str(tmp_out), result, ident, ps, m, prov, freqs, params_text)
            write_reduced(str(tmp_red), red, None, prov, config_text)
    finally:
        pool.shutdown(wait=True)
    s = summary(ident, m, ps, freqs)
    s["params_source"] = source
    biases = sorted({float(r.bias_current_a) for _, r in recs})
    typer.echo(f"{m.name}: {len(ident.names)} parameters from {len(recs)} record(s) at bias "
               + ", ".join(f"{b:g}" for b in biases)
               + f" A in {ident.seconds:.1f} s; overall NRMSE "
               f"{ident.fit_before['overall']:.4f} -> {ident.fit_after['overall']:.4f}")
    for i, name in enumerate(ident.names):
        typer.echo(f"  {name:28s} {parameter_line(ident, i)}")
    for row in s.get("bearing_constants", []):
        se = (f" +- {row['k0_stderr']:.4g}" if row["k0_stderr"] is not None else "")
        typer.echo(f"  k0 {row['axis']} at {row['bias_a']:g} A (from kn and ki, eq. 5.12): "
                   f"{row['k0']:.4g}{se} N m^2/A^2, g0 {row['g0_m'] * 1e3:.4g} mm "
                   f"(nominal {row['k0_nominal']:.4g}, {row['g0_nominal_m'] * 1e3:.4g} mm)")
    for note in explain_correlations(ident):
        typer.echo(f"  note: {note}")
    typer.echo("  natural frequencies of each member alone, Hz:")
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


def _band(recs, model) -> dict[str, float]:
    """The frequency stages' band of the derived parameters from the records (the lowest
    rate, the shortest duration, the PRBS clock)."""
    from ..identify.defaults import frequency_band

    fs = min(float(r.sample_rate_hz) for r in recs)
    dur = min(r.n / float(r.sample_rate_hz) for r in recs)
    clocks = [float(r.attrs.get("prbs_clock_hz", 0) or 0) for r in recs]
    clock = min([c for c in clocks if c > 0], default=0.0)
    return frequency_band(fs, dur, clock or None, len(model.axes))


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
    currents: str = typer.Option(None, "--currents", help="bias currents, A (default: 0, "
                                 "2/3, 1, 4/3, 5/3 x the rig's bias, up to its current limit)"),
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
        cur = [float(c) for c in currents.split(",") if c.strip()] if currents else []
    except ValueError:
        raise InputError(f"{currents!r}: expected comma-separated numbers",
                         field="--currents") from None
    if currents is not None and (not cur or any(not np.isfinite(c) or c < 0 for c in cur)):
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
    if currents is None:
        from ..bias_study import default_currents

        cur = default_currents(model)
    rows = run(rig, truth, model, cur, duration_s=duration)
    with atomic_h5(output, "rotor-bias-study", 1, provenance(text, inputs=[source])) as f:
        for name in ("bias_current_a", "model_rotor_hz", "model_shaft_hz",
                     "measured_rotor_hz", "measured_shaft_hz"):
            write_array(f, name, np.array([getattr(r, name) for r in rows]),
                        "A" if name.startswith("bias") else "Hz")
    typer.echo(f"{rig.name}: bias study{' (Table 6.3)' if rig.reference == 'thesis_ch6' else ''}, "
               f"written {output}")
    typer.echo("  bias A   rotor Hz (measured / model)   shaft Hz (measured / model)")
    for r in rows:
        typer.echo(f"  {r.bias_current_a:6.2f}   {r.measured_rotor_hz:8.2f} / "
                   f"{r.model_rotor_hz:8.2f}          {r.measured_shaft_hz:8.2f} / "
                   f"{r.model_shaft_hz:8.2f}")
    if json_out:
        emit_json(summary(rows, rig.reference))
