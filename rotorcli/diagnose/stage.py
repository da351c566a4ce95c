"""Stage `diagnose`: find what the model lacks, name it, add it, re-fit, report before/after.

Library entry :func:`run` (model + records -> :class:`Diagnosis`), :func:`write_diagnosis`
(artifact format ``rotor-diagnosis`` v1: the augmented model (:mod:`.augment`) in the model
groups of a ``rotor-model`` artifact, with the input's ``/config`` and ``/identification``,
so that `rotor synth` and `rotor rundown` take it as their model; ``/augmentation`` with the
chosen effects, their parameters and the ``truth_yaml`` section that reproduces them on the
virtual rig; ``/diagnosis`` with the ranking, errors and residual spectra) and
:func:`summary` (the `--json` object).

Unexplained residual: after the chosen effects, residual peaks more than ``PEAK_FACTOR`` x the
channel's median PSD (a white residual's Welch bins scatter within about x2.5 of the median
at 99.9%; the peak must also be a local maximum) at a frequency where the model has no mode,
or DC offsets above ``DC_FRACTION`` of the channel's RMS (floored at ``RECORD_FLOOR`` x the
record's largest channel RMS, :mod:`rotorcli.normalise`), are reported with their signature
(frequency, channel, speed dependence, coherence with the input) instead of being forced on an
effect. Nothing left and nothing accepted: "consistent with noise".
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ..artifacts import atomic_h5, write_array, write_text
from ..fe.assembly import Model
from ..identify.params import ParamsFile
from ..normalise import rms
from ..records import Record
from . import rank
from .augment import augmentation_truth, augmented_model
from .effects import Effect, describe, library
from .reidentify import reidentify
from .reidentify import summary as reid_summary
from .residual import Context, check_records, mean_speed, signatures, spectrum

FORMAT = "rotor-diagnosis"
VERSION = 1
PEAK_FACTOR = 20.0
DC_FRACTION = 0.05

Progress = Callable[[str, int, int], None]


def _noop(stage: str, i: int, n: int) -> None:
    pass


@dataclass
class Diagnosis:
    """Result of :func:`run`: baseline and final fits, greedy rounds, chosen effects (with
    parameters and 1-sigma uncertainties), signatures before/after, unexplained items."""

    ctx: Context
    before: rank.Fit
    after: rank.Fit
    rounds: list[rank.Round]
    chosen: list[dict[str, Any]]
    reasons: dict[str, str]
    sig_before: dict[str, Any]
    sig_after: dict[str, Any]
    unexplained: list[dict[str, Any]]
    consistent_with_noise: bool
    mode_findings: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    next_tests: list[str] = dataclasses.field(default_factory=list)
    model_augmented: Model | None = None
    truth_augmented: dict[str, Any] | None = None
    effects_only: rank.Fit | None = None  # the chosen effects before the re-identification
    reidentification: dict[str, Any] | None = None  # reidentify.summary, or why not


def errors(ctx: Context, fit: rank.Fit) -> list[dict[str, Any]]:
    """Per record: {path, channels, nrmse (per channel), peak_m (per channel), nrmse_total}."""
    out = []
    for i, r in enumerate(fit.residuals):
        y = ctx.measured(i)
        out.append({"path": ctx.records[i].path, "channels": ctx.channels(i),
                    "nrmse": (rms(r) / ctx.channel_scale(i)).tolist(),
                    "peak_m": np.abs(r).max(0).tolist(),
                    "nrmse_total": float(np.sqrt(np.sum(r**2) / np.sum(y**2)))})
    return out


def record_error(ctx: Context, fit: rank.Fit) -> dict[str, float]:
    """The one record-error definition, `rotor identify`'s (:mod:`rotorcli.identify.error`,
    ``fit_table``): per channel label over every record, sqrt(sum of squared offset-free
    residuals / sum of squared mean-removed measurements), the denominator floored at
    ``RECORD_FLOOR`` x the largest channel's; ``overall`` = RMS over the channels. The same
    record through the same model gives the same number in both stages (up to the two
    stages' simulations: identify's modal basis, diagnose's reduced model with the bearings'
    cubic term). Static offsets are not in it (identify eliminates one constant per
    channel); :func:`offset_error` reports them."""
    from ..identify import offset_free
    from ..identify import record_error as identify_error
    from ..normalise import RECORD_FLOOR, channel_scale

    labels0 = ctx.channels(0)
    if all(ctx.channels(i) == labels0 for i in range(len(ctx.records))):
        err = identify_error(fit.preds, [ctx.measured(i) for i in range(len(ctx.records))])
        return err.as_dict(labels0)
    # records with different channel sets (external sensors on some only): the same
    # formula, pooled per channel label
    num: dict[str, float] = {}
    den: dict[str, float] = {}
    for i, r in enumerate(fit.residuals):
        y = ctx.measured(i)
        e2 = np.sum(offset_free(r) ** 2, axis=0)
        y2 = np.sum((y - y.mean(axis=0)) ** 2, axis=0)
        for c, lab in enumerate(ctx.channels(i)):
            num[lab] = num.get(lab, 0.0) + float(e2[c])
            den[lab] = den.get(lab, 0.0) + float(y2[c])
    labels = list(num)
    e = np.sqrt([num[k] for k in labels]) / channel_scale(np.sqrt([den[k] for k in labels]),
                                                            RECORD_FLOOR)
    out = {k: float(v) for k, v in zip(labels, e, strict=True)}
    out["overall"] = float(np.sqrt(np.mean(e**2)))
    return out


def offset_error(ctx: Context, fit: rank.Fit) -> float:
    """RMS over records and channels of each channel's mean residual divided by its
    measured RMS (floored, ``Context.channel_scale``): the static part that
    :func:`record_error` leaves out (a sensor zero, a bearing eccentricity)."""
    v = [(r.mean(axis=0) / ctx.channel_scale(i)) for i, r in enumerate(fit.residuals)]
    return float(np.sqrt(np.mean(np.concatenate(v) ** 2)))


def total_error(ctx: Context, fit: rank.Fit) -> float:
    """The overall error of :func:`record_error` (NaN for a fit that failed)."""
    if not math.isfinite(fit.rss):
        return math.nan
    return record_error(ctx, fit)["overall"]


def speed_order(f_hz: float, speed_hz: float, fs: float) -> float:
    """The order of a residual peak at ``f_hz`` (a Welch bin, ``fs`` / NPERSEG wide) on a
    record at ``speed_hz``: the order-tracked order (1x, 2x, 1/2x, 1/3x: :data:`ORDERS` of
    :mod:`.residual`) when the peak's bin holds it (within 1.5 bins), else f / speed. A 1x
    component at 20 Hz falls in the 19.5 Hz bin: it is 1x, not "0.977 x speed"."""
    from .residual import NPERSEG, ORDERS

    df = fs / NPERSEG
    for o in ORDERS:
        if abs(f_hz - o * speed_hz) <= 1.5 * df:
            return float(o)
    return f_hz / speed_hz


def _unexplained(ctx: Context, sig: dict[str, Any]) -> list[dict[str, Any]]:
    items: dict[tuple, dict[str, Any]] = {}
    for i, r in enumerate(sig["records"]):
        rec = ctx.records[i]
        sp = mean_speed(rec)
        for p in r["peaks"]:
            if at_mode(p) or p["ratio_to_floor"] < PEAK_FACTOR:
                continue
            f = p["frequency_hz"]
            key = ("peak", p["channel"], round(f / 5.0))
            order = speed_order(f, sp, rec.sample_rate_hz) if sp > 0.5 else None
            it = items.setdefault(key, {
                "kind": "narrowband residual", "channel": p["channel"], "frequency_hz": f,
                "model_mode_near": bool(p["model_mode_near"]), "records": [],
                "ratio_to_floor": 0.0,
                "speed_hz": [], "speed_order": order,
                "coherence_with_input": r["coherence_with_input"][r["channels"].index(
                    p["channel"])],
            })
            it["records"].append(rec.path)
            it["speed_hz"].append(sp)
            it["ratio_to_floor"] = max(it["ratio_to_floor"], p["ratio_to_floor"])
        for c, (d, s) in enumerate(zip(r["dc_offset_m"], ctx.channel_scale(i), strict=True)):
            if abs(d) > DC_FRACTION * s:
                key = ("dc", r["channels"][c])
                it = items.setdefault(key, {"kind": "DC offset", "channel": r["channels"][c],
                                            "records": [], "offset_m": [], "speed_hz": [],
                                            "bias_current_a": []})
                it["records"].append(rec.path)
                it["offset_m"].append(float(d))
                it["speed_hz"].append(sp)
                it["bias_current_a"].append(rec.bias_current_a)
    out = list(items.values())
    for it in out:
        if it["kind"] == "narrowband residual":
            sp = it["speed_hz"]
            it["speed_dependence"] = ("records at rest: not speed-locked" if max(sp) <= 0.5
                                      else f"{it['speed_order']:.3g} x speed")
            where = ("at a model mode's frequency but not driven by the input"
                     if it["model_mode_near"] else "no model mode there")
            it["signature"] = (f"narrowband residual at {it['frequency_hz']:.4g} Hz on "
                               f"{it['channel']} ({it['ratio_to_floor']:.3g} x the floor), "
                               f"{where}, {it['speed_dependence']}; no library effect "
                               "explains it")
        else:
            it["signature"] = (f"DC offset on {it['channel']} "
                               f"({', '.join(f'{v * 1e6:.3g}' for v in it['offset_m'])} um) "
                               "not explained by the library")
    return out


def mode_members(model: Model, bias_a: float, f_hz: float) -> list[tuple[str, float]]:
    """[(member, share)] of the kinetic energy of the undamped mode of ``model`` (bearings'
    negative stiffness at ``bias_a`` A, active couplings) nearest ``f_hz``, largest first:
    the members whose parameters set that mode."""
    import scipy.linalg as sla

    from ..reduce import bearing_gains

    kn, _ = bearing_gains(model.kn, model.ki, model.bias_current, model.bearing_constant,
                          model.gap, bias_a)
    K = model.K + model.K_active - model.Bf @ np.diag(kn) @ model.Bf.T
    w2, phi = sla.eigh(K, model.M)
    j = int(np.argmin(np.abs(np.sqrt(np.abs(w2)) / (2 * np.pi) - f_hz)))
    v = phi[:, j]
    e = v * (model.M @ v)
    tot = float(np.sum(e)) or 1.0
    out = [(m.name, float(np.sum(e[m.dofs]) / tot)) for m in model.members]
    return sorted(out, key=lambda t: -t[1])


MODE_COHERENCE = 0.5
MODE_FACTOR = 10.0  # a coherent peak at a model mode 10 x the floor (white: within ~2.5 x)


def at_mode(peak: dict[str, Any]) -> bool:
    """A residual peak is the model's own mode mis-fit when the model has a mode there *and*
    the residual there is coherent with the input (>= ``MODE_COHERENCE`` once the estimate's
    bias is removed, :func:`~.residual.coherence_bias`: a response to the test current); a
    tone at a mode's frequency that the input does not drive is a disturbance, reported as
    unexplained."""
    return bool(peak["model_mode_near"]
                and peak.get("coherence_at_peak_unbiased", 1.0) >= MODE_COHERENCE)


def mode_findings(ctx: Context, sig: dict[str, Any]) -> list[dict[str, Any]]:
    """Residual peaks more than ``MODE_FACTOR`` x the floor *at* a model mode (:func:`at_mode`,
    issue 15; the bundled rig's "after" residual stood 10 x above it at two modes): the
    mode is still mis-fit (its frequency or damping), a finding with what to re-identify,
    not "nothing unexplained". One item per mode (within 5 Hz) with the channels, records,
    the largest ratio, and the members that carry the mode's kinetic energy."""
    items: dict[int, dict[str, Any]] = {}
    for i, r in enumerate(sig["records"]):
        for p in r["peaks"]:
            if not at_mode(p) or p["ratio_to_floor"] < MODE_FACTOR:
                continue
            fm = p.get("model_mode_hz") or p["frequency_hz"]
            it = items.setdefault(round(fm / 5.0), {
                "kind": "model mode mis-fit", "frequency_hz": p["frequency_hz"],
                "model_mode_hz": fm, "channels": [], "records": [], "ratio_to_floor": 0.0,
                "bias_current_a": ctx.records[i].bias_current_a})
            if p["channel"] not in it["channels"]:
                it["channels"].append(p["channel"])
            if ctx.records[i].path not in it["records"]:
                it["records"].append(ctx.records[i].path)
            it["ratio_to_floor"] = max(it["ratio_to_floor"], p["ratio_to_floor"])
    out = sorted(items.values(), key=lambda d: -d["ratio_to_floor"])
    for it in out:
        try:
            mem = mode_members(ctx.model, it["bias_current_a"], it["model_mode_hz"])
        except (np.linalg.LinAlgError, ValueError):
            mem = []
        it["members"] = [{"member": n, "energy_share": e} for n, e in mem if e > 0.05]
        who = ", ".join(f"{m['member']} ({100 * m['energy_share']:.0f}%)"
                        for m in it["members"]) or "its members"
        it["signature"] = (f"mode near {it['model_mode_hz']:.4g} Hz still mis-fit: residual "
                           f"{it['ratio_to_floor']:.3g} x the floor at {it['frequency_hz']:.4g}"
                           f" Hz on {', '.join(it['channels'])} (frequency or damping); "
                           f"re-identify the stiffness and damping factors of {who} (the "
                           "mode's kinetic energy), with a record whose band covers it")
    return out


def next_tests(ctx: Context, chosen: list[str], unexplained: list[dict[str, Any]],
               modes: list[dict[str, Any]],
               ambiguous: list[tuple[str, list[str]]] | None = None) -> list[str]:
    """What record would settle what these records cannot: the separations the library
    relies on, where the records given lack them, and the choices the records left
    ambiguous ((chosen, [rivals]) from :func:`~.rank.settle_rivals`)."""
    out = []
    for name, rivals in ambiguous or []:
        out.append(f"{name} was chosen over {' or '.join(rivals)} without decisive evidence: "
                   "a record with more input power where their predictions differ (a sweep "
                   "to higher frequency for a lag vs a delay) would settle it")
    biases = {round(r.bias_current_a, 3) for r in ctx.records}
    speeds = {round(mean_speed(r), 1) for r in ctx.records if mean_speed(r) > 0.5}
    static = {"sensor_offset", "bearing_eccentricity"}
    if len(biases) < 2 and (static & set(chosen)
                            or any(u["kind"] == "DC offset" for u in unexplained)):
        out.append("record at a second bias current: a bearing eccentricity's offset grows "
                   "as kn(ib) ~ ib^2, a sensor offset's does not")
    if len(speeds) < 2 and ({"rotor_runout", "unbalance", "aero_load"} & set(chosen)
                            or any(u.get("speed_order") for u in unexplained)):
        out.append("record at a second speed: an unbalance's response grows with speed^2 "
                   "through the model, a run-out's stays constant (and shows at slow roll)")
    if {"amplifier_lag", "loop_delay"} & set(chosen):
        out.append("a record with the current amplifier's own output measured (or a sweep to "
                   "a higher frequency) separates an amplifier lag from a loop delay")
    for m in modes:
        out.append(f"re-identify with a record whose band covers {m['model_mode_hz']:.4g} Hz "
                   "(the mode still mis-fit)")
    if any(u["kind"] == "narrowband residual" for u in unexplained):
        out.append("a record with the rotor at rest and no input current shows whether the "
                   "unexplained tone is a disturbance (still there) or a response")
    return out


def blocked(rd: rank.Round) -> dict[str, Any] | None:
    """The best candidate (Delta BIC) of round ``rd`` refused by the held-out check alone
    (it passed every in-sample test), or None."""
    out = [c for c in rd.candidates if not c.get("pair") and c["rejected_because"]
           and all(r.startswith(rank.HELD_OUT_FAILED) for r in c["rejected_because"])]
    return max(out, key=lambda c: c["delta_bic"]) if out else None


def revisit_pair(ctx: Context, prev: rank.Fit, sig: dict[str, Any], rd_prev: rank.Round,
                 name: str, lib: list[Effect]) -> rank.Round | None:
    """Round ``rd_prev`` (from ``prev``, which accepted one effect A) taken again as the pair
    A + ``name``: a candidate the next round refused by the held-out check alone (``sig``
    the signatures ``rd_prev`` started from, ``lib`` the effects).

    The held-out check holds the effects already chosen at their values, and A's were fitted
    without ``name``: when the two overlap (a run-out fitted alone takes up part of an
    unbalance's 1x response, issue 15) the newcomer is refitted beside a distorted A and
    fails on unseen data. Fitted jointly, the pair is accepted only by the pair step's own
    tests (:func:`rank.pair_step`: the joint fit's in-sample tests, each member's Delta BIC
    beside the other, bounds, "no effect", and each member's held-out check with the other
    held at the joint fit). Returns the round with the pair accepted, or None."""
    acc = rd_prev.accepted
    by = {c["name"]: c for c in rd_prev.candidates}
    if acc is None or "+" in acc or name not in by or name not in rd_prev.fits:
        return None
    cands = [dict(by[acc]), dict(by[name])]
    for c in cands:
        c["rejected_because"] = list(c["rejected_because"])
    fits = dict(rd_prev.fits)
    effects = {e.name: e for e in lib}
    N = sum(r.size for r in prev.residuals)
    n_eff = rd_prev.n_eff
    b0 = rank.bic(prev.rss, N, n_eff, prev.k)
    ctx.extra["current"] = (list(prev.effects), list(prev.params))
    try:
        got = rank.pair_step(ctx, prev, cands, fits, effects, sig, n_eff, N, b0,
                             rank.dynamic_rss(ctx, prev))
    finally:
        ctx.extra.pop("current", None)
    if got is None:
        return None
    cands.insert(0, cands.pop([c["name"] for c in cands].index(got)))
    return rank.Round(prev.rss, n_eff, cands, fits, got)


def run(model: Model, records: list[Record], rig_text: str = "",
        effects: list[Effect] | None = None, progress: Progress = _noop,
        params: ParamsFile | None = None, hold: set[str] | None = None) -> Diagnosis:
    """Diagnose ``model`` against ``records`` (see module and :mod:`.rank` docstrings);
    with ``params`` (the file the model was identified with), re-identify its structural
    factors with the chosen effects in place (:mod:`.reidentify`), ``hold`` (the factors
    the identification found not identifiable) kept at the model's values."""
    check_records(model, records)
    ctx = Context(model=model, records=records, rig_text=rig_text)
    lib = effects if effects is not None else library()
    before = rank.baseline(ctx)
    sig0 = signatures(ctx, before.residuals, before.preds)
    current, sig = before, sig0
    rounds: list[rank.Round] = []
    reasons: dict[str, str] = {}
    ambiguous: list[tuple[str, list[str]]] = []
    history: list[tuple[rank.Fit, dict[str, Any]]] = []  # (fit, signatures) before each round
    for k in range(rank.MAX_EFFECTS):
        if len(current.effects) >= rank.MAX_EFFECTS:
            break
        progress("ranking effects", k, rank.MAX_EFFECTS)
        # the yardstick of "explained": the dynamic residual this round starts from (a
        # second effect beside a dominant first, e.g. a sensor scale beside a base plate
        # that explained 96 % of the bare residual, is measured against what is left)
        ref_rss = rank.dynamic_rss(ctx, current)
        rd = rank.rank_round(ctx, current, lib, sig, reference_rss=ref_rss)
        rounds.append(rd)
        if rd.accepted is None and history:
            nb = blocked(rd)
            again = (revisit_pair(ctx, *history[-1], rounds[-2], nb["name"], lib) if nb
                     else None)
            if again is not None:
                current, sig = history.pop()
                reasons.pop(rounds[-2].accepted, None)
                rd = again
                rounds.append(rd)
        if rd.accepted is None:
            break
        history.append((current, sig))
        n_before = len(current.effects)
        current = rd.fits[rd.accepted]
        c = rd.candidates[0]
        for j in range(n_before, len(current.effects)):
            eff = current.effects[j]
            reasons[eff.name] = (f"{eff.evidence(ctx, sig, current.params[j])}; Delta BIC "
                                 f"{c['delta_bic']:.4g} (threshold {rank.DELTA_BIC:g}), "
                                 f"explains {100 * c['explained']:.3g}% of the dynamic "
                                 "residual energy left before it")
            if c.get("pair"):
                reasons[eff.name] += (f"; fitted jointly with {' and '.join(c['pair'])} "
                                      "(neither fits alone)")
            if c.get("ambiguous_with"):
                reasons[eff.name] += (f"; ambiguous: the records do not separate it from "
                                      f"{' or '.join(c['ambiguous_with'])} (Delta BIC within "
                                      f"{rank.DELTA_BIC:g} in the time and the whitened "
                                      "frequency domain)")
                ambiguous.append((c["name"], list(c["ambiguous_with"])))
            if len(rd.candidates) > 1:
                reasons[eff.name] += (f"; runner-up {rd.candidates[1]['name']} Delta BIC "
                                      f"{rd.candidates[1]['delta_bic']:.4g}")
        sig = signatures(ctx, current.residuals, current.preds, _struct(ctx, current))
    progress("ranking effects", rank.MAX_EFFECTS, rank.MAX_EFFECTS)
    effects_only, reid = None, None
    if params is not None and current.effects:
        progress("re-identifying", 0, 1)
        ri = reidentify(ctx, current, params, hold)
        progress("re-identifying", 1, 1)
        if ri is None:
            reid = {"accepted": False, "reason": "no record at rest at the model's bias with "
                    "an input current and external sensors"}
        else:
            reid = reid_summary(ri)
            if ri.accepted:
                effects_only, ctx, current = current, ri.ctx, ri.fit
                sig = signatures(ctx, current.residuals, current.preds, _struct(ctx, current))
    elif current.effects:
        reid = {"accepted": False, "reason": "no parameters file (the model artifact has no "
                "/identification/params_yaml and no --params was given)"}
    sig_after = sig if current is not before else sig0
    unexplained = _unexplained(ctx, sig_after)
    modes = mode_findings(ctx, sig_after)
    chosen = [describe(ctx, e, p, s) for e, p, s in zip(current.effects, current.params,
                                                        current.sd, strict=True)]
    for c in chosen:
        c["reason"] = reasons.get(c["name"], "")
    return Diagnosis(ctx=ctx, before=before, after=current, rounds=rounds, chosen=chosen,
                     reasons=reasons, sig_before=sig0, sig_after=sig_after,
                     unexplained=unexplained, mode_findings=modes,
                     next_tests=next_tests(ctx, [c["name"] for c in chosen], unexplained,
                                           modes, ambiguous),
                     consistent_with_noise=not chosen and not unexplained and not modes,
                     model_augmented=augmented_model(ctx, current),
                     truth_augmented=augmentation_truth(ctx, current),
                     effects_only=effects_only, reidentification=reid)


def _struct(ctx: Context, fit: rank.Fit) -> tuple:
    return rank.build_spec(ctx, fit.effects, fit.params).struct


def ranking(d: Diagnosis) -> list[dict[str, Any]]:
    """First round's candidates (vs the bare model), best first: name, score (Delta BIC),
    error_after (overall NRMSE with it), added_params, explained, significant."""
    out = []
    for c in d.rounds[0].candidates:
        f = d.rounds[0].fits[c["name"]]
        out.append({"name": c["name"], "score": c["score"], "delta_bic": c["delta_bic"],
                    "error_after": (total_error(d.ctx, f) if math.isfinite(f.rss)
                                    else None),
                    "added_params": c["added_params"],
                    "explained": c["explained"], "significant": c["significant"],
                    "sigma_from_null": c.get("sigma_from_null"),
                    "held_out": c.get("held_out"),
                    "rejected_because": c.get("rejected_because", [])})
    return out


def summary(d: Diagnosis) -> dict[str, Any]:
    """The `--json` object."""
    return {
        "candidates": ranking(d),
        "rounds": [[{k: c[k] for k in ("name", "delta_bic", "explained", "significant")}
                    for c in rd.candidates] for rd in d.rounds],
        "chosen": [c["name"] for c in d.chosen],
        "effects": d.chosen,
        "error_before": total_error(d.ctx, d.before),
        "error_after": total_error(d.ctx, d.after),
        "error_after_effects": total_error(d.ctx, d.effects_only or d.after),
        "error_definition": ("identify's: per channel over all records, offset-free residual "
                             "over mean-removed measurement, RMS over channels "
                             "(rotorcli.identify.error)"),
        "offset_error_before": offset_error(d.ctx, d.before),
        "offset_error_after": offset_error(d.ctx, d.after),
        "reidentification": d.reidentification,
        "errors_before": errors(d.ctx, d.before),
        "errors_after": errors(d.ctx, d.after),
        "unexplained": d.unexplained,
        "mode_findings": d.mode_findings,
        "next_tests": d.next_tests,
        "consistent_with_noise": d.consistent_with_noise,
        "verdict": ("residual consistent with noise: nothing added" if d.consistent_with_noise
                    else f"added {', '.join(c['name'] for c in d.chosen) or 'nothing'}"
                    + ("; structure re-identified with them in place"
                       if (d.reidentification or {}).get("accepted") else "")
                    + (f"; {len(d.unexplained)} unexplained residual(s)" if d.unexplained
                       else "")
                    + (f"; {len(d.mode_findings)} model mode(s) still mis-fit"
                       if d.mode_findings else "")),
    }


def write_diagnosis(path: str | Path, d: Diagnosis, model_path: str | Path | None,
                    prov: dict[str, Any]) -> None:
    """Write the ``rotor-diagnosis`` artifact atomically (see module docstring)."""
    import yaml

    from ..fe.model_io import save_model

    s = summary(d)
    with atomic_h5(path, FORMAT, VERSION, prov) as f:
        save_model(f, d.model_augmented if d.model_augmented is not None else d.ctx.model)
        if model_path is not None:
            with h5py.File(model_path, "r") as src:
                for k in ("config", "identification"):
                    if k in src:
                        src.copy(k, f)
                for k, v in src.attrs.items():
                    if k not in f.attrs:
                        f.attrs[k] = v
                f.attrs["model_format"] = str(src.attrs.get("format", ""))
        a = f.create_group("augmentation")
        a.attrs["effects"] = json.dumps([c["name"] for c in d.chosen])
        write_text(a, "truth_yaml", yaml.safe_dump({"truth": d.truth_augmented or {}},
                                                   sort_keys=False))
        a.attrs["note"] = ("the model groups hold the augmented model (structural effects, "
                           "sensor scale, actuator); truth_yaml holds every chosen effect in "
                           "the virtual rig's truth schema (rotorcli/sim/truth.py)")
        for c in d.chosen:
            g = a.create_group(c["name"])
            g.attrs["reason"] = c["reason"]
            for pn, pv in c["params"].items():
                write_array(g, pn, pv["value"], pv["units"],
                            sd=pv["sd"] if pv["sd"] is not None else np.nan)
        g = f.create_group("diagnosis")
        write_text(g, "summary_json", json.dumps(s, default=_json))
        g.attrs["error_before"] = s["error_before"]
        g.attrs["error_after"] = s["error_after"]
        g.attrs["consistent_with_noise"] = d.consistent_with_noise
        for name, fit in (("before", d.before), ("after", d.after)):
            e = errors(d.ctx, fit)
            eg = g.create_group(f"errors_{name}")
            for i, row in enumerate(e):
                rg = eg.create_group(f"record_{i}")
                rg.attrs["path"] = row["path"]
                write_array(rg, "channels", np.array(row["channels"], dtype=object), "1")
                write_array(rg, "nrmse", row["nrmse"], "1")
                write_array(rg, "peak_m", row["peak_m"], "m")
        sg = g.create_group("spectra")
        for i, (rb, ra) in enumerate(zip(d.before.residuals, d.after.residuals, strict=True)):
            fs = d.ctx.records[i].sample_rate_hz
            fr, Pb = spectrum(rb, fs)
            _, Pa = spectrum(ra, fs)
            rg = sg.create_group(f"record_{i}")
            write_array(rg, "frequency_hz", fr, "Hz")
            write_array(rg, "before", Pb, "m^2/Hz")
            write_array(rg, "after", Pa, "m^2/Hz")


def _json(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))
