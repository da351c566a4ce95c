"""The summary, notes and artifact of `rotor identify`."""

from __future__ import annotations

import numpy as np

from ..config import Rig
from ..fe.assembly import Model
from .fit import Identification
from .model import ParamSystem


def summary(ident: Identification, model: Model, ps: ParamSystem,
            freqs: dict[str, dict[str, float]]) -> dict:
    """The `--json` object (see the CLI help)."""
    params = {}
    for i, name in enumerate(ident.names):
        nominal, unit = _nominal(model, ps, i)
        status = ident.status(name)
        estimated = status in ("estimated", "undetermined")
        params[name] = {"value": float(ident.theta[i] * nominal), "nominal": float(nominal),
                        "stderr": float(ident.stderr[i] * abs(nominal)) if estimated else None,
                        "factor": float(ident.theta[i]),
                        "factor_stderr": float(ident.stderr[i]) if estimated else None,
                        "units": unit,
                        "status": status,
                        "at_bound": status == "at_bound",
                        "bound": ident.bound_values.get(name),
                        "identifiable": status == "estimated",
                        "reason": (ident.frozen.get(name) or ident.undetermined.get(name)
                                   or ("the value is a stage bound: not estimated"
                                       if status == "at_bound" else "")),
                        "nonlinearity_correction": float(
                            -ident.nonlinearity_shift[i] * nominal
                            if ident.nonlinearity_shift is not None else 0.0)}
    return {
        "parameters": params,
        "fit_before": ident.fit_before,
        "fit_after": ident.fit_after,
        "natural_frequencies_hz": freqs,
        "correlated_pairs": [{"a": a, "b": b, "r": r} for a, b, r in ident.correlated_pairs()],
        "not_identifiable": [{"name": n, "reason": why} for n, why in
                             {**ident.frozen, **ident.undetermined}.items()],
        "at_bound": dict(ident.bound_values),
        "stages": [{"stage": s.index, "domain": s.domain, "cost": s.cost, "nfev": s.nfev,
                    "at_bound": s.at_bound, "seconds": round(s.seconds, 3),
                    "basis_modes": s.basis_modes, "basis_error": s.basis_error}
                   for s in ident.stages],
        "basis_error": ident.basis_error,
        "seconds": round(ident.seconds, 3),
        "bearing_constants": bearing_constants(ident, model),
    }


def bearing_constants(ident: Identification, model: Model) -> list[dict]:
    """Per bearing axis and bias group: the bearing constant k0 (N m^2 / A^2) and gap g0 (m)
    that the identified kn and ki imply together through eq. 5.12 (kn = k0 ib^2 / g0^3,
    ki = k0 ib / g0^2, so k0 = ib ki^3 / kn^2 and g0 = ib ki / kn), with first-order
    standard errors from the factors' covariance (d ln k0 = 3 d ln ki - 2 d ln kn,
    d ln g0 = d ln ki - d ln kn); ``k0_from_ki`` = ki g0_nominal^2 / ib is the value ki
    alone gives at the nominal gap (what the identified model keeps). Axes whose kn and ki
    are both factors; standard errors None unless both are estimated. One row per bias
    with ``bearings_per_bias`` (that bias's factors), else one at the model's bias."""
    ps = ident.system
    if ps is None:
        return []
    out = []
    group = (ps.bias_group if ps.bias_group is not None
             else np.full(len(ident.names), np.nan))
    biases = sorted({float(g) for g in group if np.isfinite(g)}) or [None]
    for j, ax in enumerate(model.axes):
        ib0 = float(model.bias_current[j])
        if not (ib0 > 0 and model.gap[j] > 0 and model.kn[j] > 0 and model.ki[j] > 0):
            continue
        for b in biases:
            def one(kind: str, j: int = j, b: float | None = b) -> int | None:
                hit = [i for i in range(len(ident.names)) if ps.kinds[i] == kind
                       and (ps.dkn if kind == "bearing_kn" else ps.dki)[i, j] != 0
                       and (b is None or not np.isfinite(group[i])
                            or abs(group[i] - b) <= 0.01 * b)]
                return hit[0] if len(hit) == 1 else None
            i_kn, i_ki = one("bearing_kn"), one("bearing_ki")
            if i_kn is None or i_ki is None:
                continue
            ib = ib0 if b is None else b
            sc = ib / ib0
            kn = ident.theta[i_kn] * model.kn[j] * sc**2
            ki = ident.theta[i_ki] * model.ki[j] * sc
            k0 = ib * ki**3 / kn**2
            g0 = ib * ki / kn
            row = {"axis": ax, "bias_a": ib, "kn": float(kn), "ki": float(ki),
                   "k0": float(k0), "g0_m": float(g0),
                   "k0_from_ki": float(ki * model.gap[j] ** 2 / ib),
                   "k0_nominal": float(model.bearing_constant[j]),
                   "g0_nominal_m": float(model.gap[j]),
                   "factors": [ident.names[i_kn], ident.names[i_ki]],
                   "k0_stderr": None, "g0_stderr_m": None}
            est = [ident.status(ident.names[i]) in ("estimated", "undetermined")
                   for i in (i_kn, i_ki)]
            if all(est):
                a = ident.stderr[i_kn] / ident.theta[i_kn]
                c = ident.stderr[i_ki] / ident.theta[i_ki]
                r = ident.correlation[i_kn, i_ki]
                r = float(r) if np.isfinite(r) else 0.0
                vk = 9 * c**2 + 4 * a**2 - 12 * r * a * c
                vg = c**2 + a**2 - 2 * r * a * c
                row["k0_stderr"] = float(k0 * np.sqrt(max(vk, 0.0)))
                row["g0_stderr_m"] = float(g0 * np.sqrt(max(vg, 0.0)))
            out.append(row)
    return out


def _nominal(model: Model, ps: ParamSystem, i: int) -> tuple[float, str]:
    """A representative nominal value of factor i: the mean of what it scales, with units."""
    kind = ps.kinds[i]
    # a per-bias bearing factor (bearings_per_bias): its nominal is the eq. 5.12 law's
    s = 1.0
    if ps.bias_group is not None and np.isfinite(ps.bias_group[i]) and ps.bias_ref > 0:
        s = float(ps.bias_group[i]) / ps.bias_ref
    if kind == "bearing_kn":
        v = ps.dkn[i][ps.dkn[i] != 0]
        return float(np.mean(v)) * s**2, "N/m"
    if kind == "bearing_ki":
        v = ps.dki[i][ps.dki[i] != 0]
        return float(np.mean(v)) * s, "N/A"
    if kind == "member_damping":
        return 1.0, "1 (factor on Rayleigh damping)"
    if kind == "sensor_scale":
        return 1.0, "1 (factor on the sensor gain)"
    d = np.diag(ps.dK[i])
    return float(np.mean(d[d != 0])), "N/m" if kind == "support_lateral" else "N m/rad"


def parameter_line(ident: Identification, i: int) -> str:
    """One row of the printed table: ``x 1.0123 +- 0.0045`` for an estimated factor,
    ``at bound (x 1.20): not estimated`` or ``x 0.98: not identifiable from these records``
    for the others (no +- figure: there is none to trust)."""
    name = ident.names[i]
    status = ident.status(name)
    if status == "at_bound":
        return f"at bound (x {ident.bound_values[name]:.2f}): not estimated"
    if status in ("frozen", "undetermined"):
        return f"x {ident.theta[i]:.4f}: not identifiable from these records"
    return f"x {ident.theta[i]:.4f} +- {ident.stderr[i]:.4f}"


def explain_correlations(ident: Identification, max_pairs: int = 5) -> list[str]:
    """Plain-language notes: why each factor is not estimated (and which record would
    determine it), then the strongest correlations among the estimated factors (at most
    ``max_pairs``; Section 6.3: lateral and torsional clamp stiffness trade off)."""
    notes = []
    for n, why in ident.frozen.items():
        if n not in ident.bound_values:
            notes.append(f"{n} is not identifiable from these records ({why}): fixed at x "
                         f"{ident.theta[ident.names.index(n)]:.4f} after the first time "
                         "stage")
    for n, why in ident.undetermined.items():
        notes.append(f"{n} is not identifiable from these records: {why}")
    if ident.bound_values:
        notes.append("on a stage bound, not estimated (a wider stage_width, or more records, "
                     "would let them move): " + ", ".join(ident.bound_values))
    kinds = dict(zip(ident.names, ident.kinds, strict=True))
    pairs = [(a, b, r) for a, b, r in ident.correlated_pairs()
             if ident.identifiable(a) and ident.identifiable(b)]
    pairs.sort(key=lambda t: -abs(t[2]))
    for a, b, r in pairs[:max_pairs]:
        pair = {kinds[a], kinds[b]}
        why = ("lateral and torsional support stiffness trade off: the data cannot separate "
               "them" if pair == {"support_lateral", "support_rotational"} else
               "the data cannot separate them well")
        notes.append(f"{a} and {b} are strongly correlated (r = {r:+.3f}): {why}; their "
                     "standard errors include it")
    if len(pairs) > max_pairs:
        notes.append(f"{len(pairs) - max_pairs} more correlated pairs (|r| > 0.9) are in the "
                     "--json output (correlated_pairs)")
    return notes


# ------------------------------------------------------------------------------------------
# artifacts
def build_identified(rig: Rig, config_text: str, model_id: Model):
    """A :class:`rotorcli.build.BuildResult` (modes, Campbell, unbalance, SVs) of the
    identified model, computed exactly as `rotor build` does for an assembled rig."""
    from ..build import build_model

    return build_model(rig, config_text, model=model_id)


def write_identified(path: str, result, ident: Identification, ps: ParamSystem,
                     model: Model, prov: dict, freqs: dict[str, dict[str, float]],
                     params_text: str = "") -> None:
    """Write the identified model as a `rotor-model` artifact plus an /identification group
    (factors, nominal values, standard errors, correlation, stages, fit), atomically."""
    from ..artifacts import atomic_path, h5_image, write_array, write_text
    from ..build import write_model

    with atomic_path(path) as tmp:
        write_model(result, str(tmp), prov)
        with h5_image(tmp, "a") as f:  # in memory: a disk error is one clean OSError
            f.attrs["identified"] = True
            g = f.create_group("identification")
            g.attrs["note"] = ("value = factor x nominal (eq. 6.18-6.19), small-signal (the "
                               "fitted factor less nonlinearity_shift); stderr from the "
                               "sandwich (HAC) covariance of the final time-domain stage "
                               "plus, in quadrature, the shift's uncertainty; at_bound and "
                               "not-identifiable factors are not estimates (docs/params.md)")
            g.attrs["not_identifiable"] = ",".join(
                n for n in ident.names if ident.status(n) in ("frozen", "undetermined"))
            if params_text:  # for `rotor diagnose` to re-identify with an effect in place
                write_text(g, "params_yaml", params_text)
            write_array(g, "identifiable", np.array([ident.identifiable(n)
                                                     for n in ident.names]), "1")
            write_array(g, "names", np.array(ident.names, dtype=object), "1")
            write_array(g, "kinds", np.array(ident.kinds, dtype=object), "1")
            write_array(g, "factor", ident.theta, "1")
            write_array(g, "factor_stderr", ident.stderr, "1")
            write_array(g, "nonlinearity_shift", ident.nonlinearity_shift
                        if ident.nonlinearity_shift is not None else np.zeros(len(ident.names)),
                        "1", note="fitted factor - reported (small-signal) factor: the "
                        "first-order bias of the linear fit by the bearing nonlinearity")
            nom = [_nominal(model, ps, i) for i in range(len(ident.names))]
            write_array(g, "nominal", np.array([v for v, _ in nom]), "mixed",
                        units_each=np.array([u for _, u in nom], dtype=object))
            write_array(g, "correlation", ident.correlation, "1")
            write_array(g, "at_bound", np.array([n in ident.at_bound for n in ident.names]),
                        "1")
            write_array(g, "output_labels", np.array(ident.output_labels, dtype=object), "1")
            for key in ("fit_before", "fit_after"):
                fit = getattr(ident, key)
                write_array(g, key, np.array([fit[k] for k in ident.output_labels]), "1",
                            note="NRMSE per output channel")
                g.attrs[f"{key}_overall"] = fit["overall"]
            g.attrs["basis_error"] = ident.basis_error
            g.attrs["seconds"] = ident.seconds
            s = g.create_group("stages")
            for st in ident.stages:
                gs = s.create_group(str(st.index))
                gs.attrs.update(domain=st.domain, cost=st.cost, nfev=st.nfev,
                                basis_modes=st.basis_modes, basis_error=st.basis_error,
                                message=st.message, at_bound=",".join(st.at_bound))
                write_array(gs, "factor", st.theta, "1")
                write_array(gs, "lower", st.lower, "1")
                write_array(gs, "upper", st.upper, "1")
            nf = g.create_group("natural_frequencies")
            for member, row in freqs.items():
                gm = nf.create_group(member)
                for k, v in row.items():
                    gm.attrs[k] = v
