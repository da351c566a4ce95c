"""Re-identify the structural parameters with the found effects in place (issue 6, step 3).

A parameter identification on records from a rig with an effect the model lacks (a sensor
scale error, an amplifier lag) pulls the structural factors to compensate for it. Once
`rotor diagnose` has named the effect, :func:`reidentify`:

1. builds the augmented model (:func:`.augment.augmented_model`: the effect in the
   structure, the sensor rows and the actuator) on the model under diagnosis;
2. runs `rotor identify`'s staged fit (:func:`rotorcli.identify.identify`, the parameters
   file the model was identified with) on the records at the model's bias, with the effects
   fixed: the factors now move the structure only;
3. applies the factors to the model under diagnosis (the un-augmented base), and re-fits
   the effects' own parameters on that base (the same joint least squares as the ranking,
   started from the previous values).

Steps 1-3 are repeated (at most ``MAX_PASSES``) while the diagnosis's error falls by more
than ``MIN_GAIN``: each pass starts the staged fit (+-stage_width per stage) from the last,
so factors that the effect had pulled far can come back. The result replaces the
diagnosis's final fit; the report shows the error after the effects and after the
re-identification, and the factors with their standard errors.

Degeneracy: a common factor c on every current gain ki and 1/c on both sensor sets gives
identical records, so when both sensor scales are among the effects, the ki factors are
held at their identified values (the split between ki and the sensor scales is not in the
data; the thesis calibrated the external sensors separately, Table 4.5).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ..identify import Identification, identified_model, identify, param_system, prepare
from ..identify.params import ParamsFile
from ..records import Record
from . import rank
from .augment import augmented_model
from .residual import Context


@dataclass
class Reidentification:
    """ident: the staged fit on the augmented model (theta: the factors relative to the
    model under diagnosis, accumulated over the passes; stderr of the last pass); ctx / fit:
    the context on the re-identified model under diagnosis (ctx.model, no effect) and the
    effects re-fitted there; records: the records used; skipped: {path: why} of those not
    used."""

    ident: Identification
    ctx: Context
    fit: rank.Fit
    records: list[str]
    skipped: dict[str, str]
    accepted: bool = True
    reason: str = ""


def usable(ctx: Context) -> tuple[list[Record], dict[str, str]]:
    """Records identify can fit (:func:`rotorcli.identify.prepare`'s checks: at rest, with
    external sensors, at the model's bias) and that carry an input current; the others with
    the reason."""
    ok, skipped = [], {}
    for r in ctx.records:
        try:
            prepare([(r.path, r)], ctx.model)
        except InputError as exc:
            skipped[r.path] = str(exc)
            continue
        if not np.any(np.std(r.current, axis=0) > 0):
            skipped[r.path] = "no input current"
        else:
            ok.append(r)
    return ok, skipped


MAX_PASSES = 3
MIN_GAIN = 0.02  # relative fall of the weighted residual for another pass


def without_ki(params: ParamsFile) -> ParamsFile:
    """``params`` with every stage's free kinds lacking bearing_ki."""
    from ..identify.params import KINDS

    kinds = [k for k in KINDS if k != "bearing_ki"]
    stages = [st.model_copy(update={"kinds": [k for k in (st.kinds or kinds) if k in kinds]})
              for st in params.stages]
    stages = [st for st in stages if st.kinds]
    return params.model_copy(update={"stages": stages})


def without(params: ParamsFile, names: set[str]) -> ParamsFile:
    """``params`` less the parameters ``names`` (held at the model's values)."""
    return params.model_copy(update={"parameters": [p for p in params.parameters
                                                    if p.name not in names]})


def reidentify(ctx: Context, fit: rank.Fit, params: ParamsFile,
               hold: set[str] | None = None) -> Reidentification | None:
    """Steps 1-3 of the module docstring; None if no record is usable or nothing was added.
    ``hold``: parameters kept at the model's values (those the first identification found
    not identifiable). Raises CheckFailed (from identify) if the staged fit does not
    converge."""
    from ..config import parse_rig

    if not fit.effects:
        return None
    recs, skipped = usable(ctx)
    if not recs:
        return None
    names = {e.name for e in fit.effects}
    note = ""
    if hold:
        params = without(params, hold)
    if {"internal_sensor_scale", "external_sensor_scale"} <= names:
        params = without_ki(params)
        note = ("ki held: with both sensor scales, a common factor on ki and the sensors is "
                "not in the data")
    rig = ctx.rig if ctx.rig is not None else parse_rig(ctx.rig_text)
    cur_ctx, cur_fit, out = ctx, fit, None
    cum: np.ndarray | None = None
    for _ in range(MAX_PASSES):
        aug = augmented_model(cur_ctx, cur_fit)
        ident = identify(aug, rig, params, [(r.path, r) for r in recs])
        base = identified_model(cur_ctx.model, param_system(cur_ctx.model, rig, params),
                                ident.theta)
        ctx2 = Context(model=base, records=ctx.records, rig_text=ctx.rig_text, rig=rig)
        for e in cur_fit.effects:
            e.available(ctx2)  # registers the structural builders on the new context
        start = [rank._internal(ctx2, e, p) for e, p in zip(cur_fit.effects, cur_fit.params,
                                                            strict=True)]
        fit2 = rank.fit(ctx2, cur_fit.effects, [start], rank.n_effective(ctx2, cur_fit))
        if fit2.rss >= cur_fit.rss:
            break
        gain = 1.0 - fit2.rss / cur_fit.rss
        cum = accumulate(np.ones(len(ident.theta)) if cum is None else cum, ident)
        out = Reidentification(dataclasses.replace(ident, theta=cum), ctx2, fit2,
                               [r.path for r in recs], skipped, reason=note)
        cur_ctx, cur_fit = ctx2, fit2
        if gain < MIN_GAIN:
            break
    if out is None:
        return Reidentification(ident, ctx, fit, [r.path for r in recs], skipped,
                                accepted=False,
                                reason="the re-identified model with the effects re-fitted "
                                       "leaves more residual than before: not taken")
    return out


def accumulate(cum: np.ndarray, ident: Identification) -> np.ndarray:
    """Factors relative to the model under diagnosis after one more pass: kn and ki scale the
    previous pass's values (products), the others add their nominal contribution (sums, eq.
    6.18)."""
    mult = np.isin(ident.kinds, ("bearing_kn", "bearing_ki"))
    return np.where(mult, cum * ident.theta, cum + ident.theta - 1.0)


def summary(ri: Reidentification) -> dict[str, Any]:
    """{accepted, reason, records, skipped, parameters: {name: {factor, stderr, at_bound,
    identifiable}} (factors relative to the model under diagnosis), fit_before, fit_after
    (identify's overall NRMSE on the augmented model, last pass)}."""
    i = ri.ident
    return {
        "accepted": ri.accepted, "reason": ri.reason,
        "records": ri.records, "skipped": ri.skipped,
        "parameters": {n: {"factor": float(t), "stderr": float(s), "at_bound": n in i.at_bound,
                           "identifiable": n not in i.frozen}
                       for n, t, s in zip(i.names, i.theta, i.stderr, strict=True)},
        "fit_before": i.fit_before["overall"], "fit_after": i.fit_after["overall"],
    }
