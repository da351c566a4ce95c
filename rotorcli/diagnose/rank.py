"""Fit each candidate effect to the residual, score it, rank, and add effects greedily.

Residual vector: every record and channel, each channel divided by the RMS of its measured
signal (a fixed weight, so that internal and external sensors count alike; floored at
``RECORD_FLOOR`` x the record's largest channel RMS, :mod:`rotorcli.normalise`, so that a dead
channel does not outweigh the others), concatenated.

Score: the Bayesian information criterion ``BIC = n ln(RSS / N) + k ln n`` with ``k`` the
fitted parameters and ``n`` the *effective* number of independent residual samples (Bartlett's
equivalent degrees of freedom, :func:`~.residual.effective_samples`, of the current residual,
held fixed within a round so every candidate is scored alike). A coloured residual carries far
fewer independent samples than it has samples; using N would make any tiny systematic
improvement "significant". An effect is accepted when ``Delta BIC = BIC_before - BIC_after >
DELTA_BIC`` (10: "very strong" evidence, Kass & Raftery 1995; a likelihood ratio of e^5 ~ 150
after the parameter penalty) *and* it explains at least ``MIN_EXPLAINED`` (5%) of the
dynamic residual energy of the bare model (its residual less each channel's mean: the same
yardstick in every round, so that a second effect must matter as much as a first, and one
that a large constant reading explained first does not dwarf): below that the change is
within the accuracy of the linear reduced model itself (the bearings' nonlinearity at a
0.05 A test amplitude leaves ~1%).

It must also account for at least ``MIN_ABSOLUTE`` (1 %) of the measured signal, RMS (the
weighted RSS falls by at least 1e-4 x the number of samples): below that lie the bearing
law's higher-order terms (eq. 5.9 beyond the cubic part that the prediction carries) and the
reduction's own error, which a 1 % sensor scale would otherwise "explain".

A candidate whose fitted parameter ends on a bound of its physical range (a sensor scale of
5, an eccentricity of a quarter of the gap) is not accepted: it is absorbing model error, not
explaining it; the best significant candidate within its range wins.

Greedy: the winner is added, its parameters kept as the start of a joint re-fit, and the
ranking rerun with it included, up to ``MAX_EFFECTS`` effects.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from ..errors import InputError
from .effects import Effect
from .residual import Context, Spec, effective_samples, predict

DELTA_BIC = 10.0
MIN_EXPLAINED = 0.05
MIN_ABSOLUTE = 0.01  # an effect must account for >= 1 % of the measured signal (RMS)
MAX_EFFECTS = 3


@dataclass
class Fit:
    """A set of effects with fitted parameters.

    effects; params (physical, one array per effect); sd (1-sigma, physical); rss (weighted,
    dimensionless); residuals [(N, ny) m per record]; preds likewise; nfev.
    """

    effects: list[Effect]
    params: list[np.ndarray]
    sd: list[np.ndarray]
    rss: float
    residuals: list[np.ndarray]
    preds: list[np.ndarray]
    nfev: int = 0
    k: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


def weights(ctx: Context) -> list[np.ndarray]:
    """(ny,) 1/m per record: 1 / RMS of each measured channel (floored: Context.channel_scale)."""
    return [1.0 / ctx.channel_scale(i) for i in range(len(ctx.records))]


def build_spec(ctx: Context, effects: list[Effect], params: list[np.ndarray]) -> Spec:
    spec = Spec()
    for e, p in zip(effects, params, strict=True):
        e.apply(ctx, spec, p)
    return spec


def evaluate(ctx: Context, effects: list[Effect], params: list[np.ndarray]
             ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(residuals, predictions), each [(N, ny) m per record]."""
    spec = build_spec(ctx, effects, params)
    preds = [predict(ctx, i, spec) for i in range(len(ctx.records))]
    res = [ctx.measured(i) - preds[i] for i in range(len(ctx.records))]
    return res, preds


def _stack(res: list[np.ndarray], w: list[np.ndarray]) -> np.ndarray:
    return np.concatenate([(r * wi[None, :]).ravel() for r, wi in zip(res, w, strict=True)])


def fit(ctx: Context, effects: list[Effect], starts: list[list[np.ndarray]],
        n_eff: float) -> Fit:
    """Least-squares fit of all parameters of ``effects`` jointly, from each start (a list of
    per-effect internal start vectors); the best fit's covariance from the Jacobian,
    ``cov = s^2 (J^T J)^-1`` with ``s^2 = RSS / (n_eff - k)`` and J scaled by sqrt(n_eff/N)
    (the residual's correlation), mapped to physical units numerically."""
    w = weights(ctx)
    sizes = [len(e.param_names(ctx)) for e in effects]
    lo = np.concatenate([e.bounds(ctx)[0] for e in effects])
    hi = np.concatenate([e.bounds(ctx)[1] for e in effects])
    split = np.cumsum(sizes)[:-1]

    def phys(x: np.ndarray) -> list[np.ndarray]:
        return [e.to_phys(xi) for e, xi in zip(effects, np.split(x, split), strict=True)]

    bad = None

    def fun(x: np.ndarray) -> np.ndarray:
        # a structural effect may propose a structure the reduction refuses (e.g. a support
        # scaled to a near-rigid-body mode): a large finite residual steers the fit away
        nonlocal bad
        try:
            res, _ = evaluate(ctx, effects, phys(x))
            out = _stack(res, w)
            if np.all(np.isfinite(out)):
                return out
        except (InputError, np.linalg.LinAlgError, ValueError):
            pass
        if bad is None:
            bad = 10.0 * _stack([ctx.measured(i) for i in range(len(ctx.records))], w) + 10.0
        return bad

    best = None
    nfev = 0
    for start in starts:
        x0 = np.clip(np.concatenate(start), lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = least_squares(fun, x0, bounds=(lo, hi), x_scale="jac", diff_step=1e-4,
                                max_nfev=60)
        nfev += sol.nfev
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None
    x = best.x
    k = len(x)
    N = len(best.fun)
    rss = float(2 * best.cost)
    J = best.jac * math.sqrt(n_eff / N)
    s2 = rss / N * n_eff / max(n_eff - k, 1.0)
    try:
        cov_x = s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        cov_x = np.full((k, k), np.inf)
    # physical sd by the derivative of to_phys at x (each effect maps its own block)
    dx = 1e-6 * np.maximum(np.abs(x), 1.0)
    p0 = np.concatenate(phys(x))
    dp = np.array([(np.concatenate(phys(x + dx[j] * np.eye(k)[j])) - p0)[j] / dx[j]
                   for j in range(k)])
    sd = np.abs(dp) * np.sqrt(np.abs(np.diag(cov_x)))
    try:
        res, preds = evaluate(ctx, effects, phys(x))
    except (InputError, np.linalg.LinAlgError, ValueError):
        # the best point is a structure the reduction refuses: this candidate failed
        res = [ctx.measured(i) * np.nan for i in range(len(ctx.records))]
        return Fit(effects=list(effects), params=phys(x), sd=list(np.split(sd, split)),
                   rss=math.inf, residuals=res, preds=res, nfev=nfev, k=k)
    return Fit(effects=list(effects), params=phys(x), sd=list(np.split(sd, split)), rss=rss,
               residuals=res, preds=preds, nfev=nfev, k=k)


def dynamic_rss(ctx: Context, fit_: Fit) -> float:
    """The weighted RSS of ``fit_``'s residual with each record's per-channel mean removed:
    the yardstick of ``explained`` (a large constant reading, once explained, would otherwise
    make every dynamic effect after it look negligible)."""
    w = weights(ctx)
    return float(np.sum(_stack([r - r.mean(axis=0) for r in fit_.residuals], w) ** 2))


def baseline(ctx: Context) -> Fit:
    """The model alone (no effect)."""
    w = weights(ctx)
    res, preds = evaluate(ctx, [], [])
    return Fit(effects=[], params=[], sd=[], rss=float(np.sum(_stack(res, w) ** 2)),
               residuals=res, preds=preds)


def n_effective(ctx: Context, fit_: Fit) -> float:
    w = weights(ctx)
    return sum(effective_samples(r * wi[None, :], ctx.records[i].sample_rate_hz)
               for i, (r, wi) in enumerate(zip(fit_.residuals, w, strict=True)))


def bic(rss: float, N: int, n_eff: float, k: int) -> float:
    """n_eff ln(RSS / N) + k ln(n_eff)."""
    return float(n_eff * math.log(max(rss, 1e-300) / N) + k * math.log(max(n_eff, 2.0)))


@dataclass
class Round:
    """One greedy round: the candidates, best first, and the one accepted (or None)."""

    base_rss: float
    n_eff: float
    candidates: list[dict[str, Any]]
    fits: dict[str, Fit]
    accepted: str | None


def rank_round(ctx: Context, current: Fit, library: list[Effect],
               sig: dict[str, Any], reference_rss: float | None = None) -> Round:
    """Fit every library effect not yet in ``current`` (jointly with it) and rank by Delta
    BIC against ``current``; ``explained`` is the RSS reduction as a fraction of
    ``reference_rss`` (the bare model's RSS; default ``current.rss``)."""
    N = sum(r.size for r in current.residuals)
    n_eff = n_effective(ctx, current)
    b0 = bic(current.rss, N, n_eff, current.k)
    prev_starts = [_internal(ctx, e, p) for e, p in zip(current.effects, current.params,
                                                         strict=True)]
    cands, fits = [], {}
    for eff in library:
        if eff.name in [e.name for e in current.effects] or not eff.available(ctx):
            continue
        starts = [prev_starts + [s] for s in eff.initial(ctx, sig)]
        f = fit(ctx, current.effects + [eff], starts, n_eff)
        fits[eff.name] = f
        b1 = bic(f.rss, N, n_eff, f.k)
        ref = reference_rss if reference_rss is not None else current.rss
        explained = (current.rss - f.rss) / ref if ref > 0 else 0.0
        at = at_bound(ctx, eff, f.params[-1])
        material = (current.rss - f.rss) >= MIN_ABSOLUTE**2 * N
        cands.append({"name": eff.name, "score": b0 - b1, "delta_bic": b0 - b1,
                      "explained": explained, "rss_after": f.rss,
                      "added_params": len(eff.param_names(ctx)),
                      "error_after": math.sqrt(f.rss / N) if math.isfinite(f.rss) else math.inf,
                      "at_bound": at, "material": bool(material),
                      "significant": bool(b0 - b1 > DELTA_BIC and explained >= MIN_EXPLAINED
                                          and material and not at)})
    cands.sort(key=lambda c: -c["score"])
    # the best-scoring significant candidate; one whose parameter ended on a bound of its
    # physical range is no explanation (it absorbs model error) and is passed over
    acc = next((c["name"] for c in cands if c["significant"]), None)
    if cands and acc is not None and cands[0]["name"] != acc:
        cands.insert(0, cands.pop([c["name"] for c in cands].index(acc)))
    return Round(current.rss, n_eff, cands, fits, acc)


def at_bound(ctx: Context, eff: Effect, p: np.ndarray, tol: float = 1e-3) -> list[str]:
    """Names of the parameters of ``eff`` (physical values ``p``) within ``tol`` of the
    width of their range from a bound."""
    lo, hi = eff.bounds(ctx)
    x = _internal(ctx, eff, np.asarray(p, float))
    w = np.maximum(hi - lo, 1e-300)
    near = (x - lo < tol * w) | (hi - x < tol * w)
    return [n for n, b in zip(eff.param_names(ctx), near, strict=True) if b]


def _internal(ctx: Context, eff: Effect, p: np.ndarray) -> np.ndarray:
    """Invert ``to_phys`` (identity, scale or exp) for a start vector."""
    one = eff.to_phys(np.ones(len(p)))
    zero = eff.to_phys(np.zeros(len(p)))
    if np.allclose(zero, 1.0):  # exp
        return np.log(p)
    return (p - zero) / np.where(one - zero != 0, one - zero, 1.0)
