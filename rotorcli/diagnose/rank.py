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
dynamic residual energy the round starts from (its residual less each channel's mean, so
that a large constant reading explained first does not dwarf a dynamic effect; the stage
passes it as ``reference_rss``): below that the change is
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
ranking rerun with it included, up to ``MAX_EFFECTS`` effects. A round in which no single
effect passes tries pairs of the strongest candidates fitted jointly (:func:`pair_step`),
their partners ranked by the linearised gain of the pair (:func:`pair_candidates`). A
winner whose Delta BIC a rival matches within ``DELTA_BIC`` is settled in the whitened
(frequency-domain) likelihood, where every band counts by its own noise
(:func:`settle_rivals`: an amplifier lag against a loop delay), or reported ambiguous. A
sensor set's scale is not fitted beside the other set's (:func:`gain_gauge`: together
they hold a gain common to every sensor, which no record tells from the model's own).
"""

from __future__ import annotations

import dataclasses
import math
import time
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
BLOCK = 128          # samples per held-out block (64 ms at 2 kHz)
Z_HELD_OUT = 3.0     # held-out gain > 3 standard errors of its block-to-block scatter
KEEP_HELD_OUT = 0.5  # and at least half the in-sample gain on the same samples
NULL_SIGMA = 3.0     # a parameter > 3 standard errors from "no effect"
BOUND_SIGMA = 2.0    # a parameter within 2 standard errors of a bound is at the bound
SINGLE_STARTS = 2    # fits per candidate at most: from the starts of least weighted RSS
PAIR_STARTS = 1      # joint fits per pair of candidates, likewise
SCREEN_FRACTION = 0.25  # a structural candidate whose linearised gain is below this share
#                         of the gain acceptance needs is not fitted (:func:`screen`)
PAIR_TOP = 3         # pairs tried when no single candidate passed (:func:`pair_step`)
SD_TOL = 0.1         # a fit stops once a step moves the parameters by < ~0.1 standard error
#                      (:func:`fit_ftol`)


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


def fit_ftol(n_eff: float, k: int) -> float:
    """Relative cost tolerance of a fit matched to the data: moving the parameters by ``c``
    standard errors from the optimum raises the RSS by about ``c^2 RSS / (n_eff - k)`` (the
    covariance of :func:`fit`), so a step that lowers the cost by less than
    ``SD_TOL^2 / (n_eff - k)`` of it is within ``SD_TOL`` standard errors of the optimum, and
    its Delta BIC within ``SD_TOL^2`` of the optimum's. Finer steps (least_squares' default
    1e-8, ~400 x finer on a record of n_eff ~ 400) only crawl along a poorly determined
    valley or towards a bound; never looser than 1e-3 nor tighter than the default."""
    return float(min(max(SD_TOL**2 / max(n_eff - k, 1.0), 1e-8), 1e-3))


def _stack(res: list[np.ndarray], w: list[np.ndarray]) -> np.ndarray:
    """Weighted residual vector; ``w`` per record (ny,) or (N, ny) (a held-out mask)."""
    return np.concatenate([(r * (wi if wi.ndim == 2 else wi[None, :])).ravel()
                           for r, wi in zip(res, w, strict=True)])


def fit(ctx: Context, effects: list[Effect], starts: list[list[np.ndarray]],
        n_eff: float, mask: list[np.ndarray] | None = None, max_nfev: int = 60,
        fixed: tuple[list[Effect], list[np.ndarray]] = ([], [])) -> Fit:
    """Least-squares fit of all parameters of ``effects`` jointly, from each start (a list of
    per-effect internal start vectors); the best fit's covariance from the Jacobian,
    ``cov = s^2 (J^T J)^-1`` with ``s^2 = RSS / (n_eff - k)`` and J scaled by sqrt(n_eff/N)
    (the residual's correlation), mapped to physical units numerically.

    ``mask``: per record a boolean (N_i,) of the samples fitted (the others are held out,
    :func:`held_out`); the returned residuals cover every sample, ``rss`` the fitted ones.
    ``fixed``: effects (and their physical parameters) held as they are, ahead of
    ``effects``; the returned Fit then holds ``effects`` only."""
    fe, fp = list(fixed[0]), list(fixed[1])
    w = weights(ctx)
    if mask is not None:
        w = [wi[None, :] * m[:, None] for wi, m in zip(w, mask, strict=True)]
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
            res, _ = evaluate(ctx, fe + effects, fp + phys(x))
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
                                max_nfev=max_nfev, ftol=fit_ftol(n_eff, len(x0)))
        nfev += sol.nfev
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None
    x = best.x
    k = len(x)
    N = len(best.fun) if mask is None else int(sum(m.sum() * r.shape[1] for m, r in zip(
        mask, (ctx.measured(i) for i in range(len(ctx.records))), strict=True)))
    rss = float(2 * best.cost)
    J = best.jac * math.sqrt(n_eff / N)
    s2 = rss / N * n_eff / max(n_eff - k, 1.0)
    cov_x = _covariance(J, s2)
    # physical sd by the derivative of to_phys at x (each effect maps its own block)
    dx = 1e-6 * np.maximum(np.abs(x), 1.0)
    p0 = np.concatenate(phys(x))
    dp = np.array([(np.concatenate(phys(x + dx[j] * np.eye(k)[j])) - p0)[j] / dx[j]
                   for j in range(k)])
    sd_x = np.sqrt(np.abs(np.diag(cov_x)))
    sd = np.abs(dp) * sd_x
    try:
        res, preds = evaluate(ctx, fe + effects, fp + phys(x))
    except (InputError, np.linalg.LinAlgError, ValueError):
        # the best point is a structure the reduction refuses: this candidate failed
        res = [ctx.measured(i) * np.nan for i in range(len(ctx.records))]
        return Fit(effects=list(effects), params=phys(x), sd=list(np.split(sd, split)),
                   rss=math.inf, residuals=res, preds=res, nfev=nfev, k=k,
                   extra={"x": x, "sd_x": sd_x})
    return Fit(effects=list(effects), params=phys(x), sd=list(np.split(sd, split)), rss=rss,
               residuals=res, preds=preds, nfev=nfev, k=k, extra={"x": x, "sd_x": sd_x})


def _covariance(J: np.ndarray, s2: float, rtol: float = 1e-10) -> np.ndarray:
    """s2 (J^T J)^-1 over the parameters the data determine, shape (k, k).

    A parameter whose Jacobian column is (numerically) zero, e.g. one part of an effect that
    no record excites, is not determined by the data: its variance is inf and it does not
    make the others' covariance singular (they are computed from the remaining columns)."""
    k = J.shape[1]
    cov = np.full((k, k), np.inf)
    norms = np.linalg.norm(J, axis=0)
    used = norms > rtol * max(float(norms.max(initial=0.0)), 1e-300)
    if not used.any():
        return cov
    Ju = J[:, used]
    try:
        sub = s2 * np.linalg.inv(Ju.T @ Ju)
    except np.linalg.LinAlgError:
        return cov
    cov[np.ix_(used, used)] = sub
    return cov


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


def folds(ctx: Context, live: list[int] | None = None
          ) -> list[tuple[list[np.ndarray], list[np.ndarray]]]:
    """Held-out folds, [(train masks, test masks)] with one boolean (N_i,) per record.

    ``live``: the records the effect changes (default all). Two live records or more: leave
    one of them out (fit on the others, test on it: an effect must carry over to another
    bias, speed or seed). One: interleaved blocks of ``BLOCK`` samples of it, even blocks
    against odd and odd against even (a fold whose training part the effect does not touch
    would leave its parameters where the fit on all data put them)."""
    n = [r.n for r in ctx.records]
    live = list(range(len(n))) if live is None else list(live)
    if len(live) >= 2:
        return [([np.full(m, k != j) for k, m in enumerate(n)],
                 [np.full(m, k == j) for k, m in enumerate(n)]) for j in live]
    out = []
    for j in live:
        even = (np.arange(n[j]) // BLOCK) % 2 == 0
        for a, b in ((even, ~even), (~even, even)):
            out.append(([a if k == j else np.zeros(m, bool) for k, m in enumerate(n)],
                        [b if k == j else np.zeros(m, bool) for k, m in enumerate(n)]))
    return out


def _block_rss(r: np.ndarray, w: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Weighted RSS of residual r (N, ny) per block of ``BLOCK`` samples where m is True."""
    e = np.sum((r * w[None, :]) ** 2, axis=1)
    idx = np.flatnonzero(m)
    if not len(idx):
        return np.zeros(0)
    blocks = idx // BLOCK
    _, inv = np.unique(blocks, return_inverse=True)
    return np.bincount(inv, weights=e[idx])


def octave_bands(n: int) -> list[np.ndarray]:
    """Bins of an n-sample block's rfft grouped into octave bands: [0], [1], [2, 3], [4..7],
    ..., the last one closed at Nyquist ([32..64] for n = 128: the Nyquist bin alone, where
    the sampled model is least exact, is no band of its own; seen: a true external sensor
    scale refused at "1 kHz"); a list of index arrays."""
    nb = n // 2 + 1
    out, lo = [np.array([0])], 1
    while lo < nb:
        hi = min(2 * lo, nb)
        if nb - hi == 1:
            hi = nb
        out.append(np.arange(lo, hi))
        lo = hi
    return out


def band_products(ra: np.ndarray, rb: np.ndarray, w: np.ndarray, m: np.ndarray
                  ) -> np.ndarray:
    """(n_blocks, n_bands): the weighted inner product Re<ra, rb> of two (N, ny) signals
    (m) per whole ``BLOCK`` of the samples where m (N,) is True and per octave band
    (:func:`octave_bands`) of the block's spectrum, summed over channels (dimensionless;
    by Parseval the bands of a block add up to its time-domain product)."""
    idx = np.flatnonzero(m)
    full = [b for b in np.unique(idx // BLOCK) if (b + 1) * BLOCK <= len(m)
            and m[b * BLOCK:(b + 1) * BLOCK].all()]
    bands = octave_bands(BLOCK)
    if not full:
        return np.zeros((0, len(bands)))
    A, B = (np.fft.rfft(np.stack([r[b * BLOCK:(b + 1) * BLOCK] * w[None, :] for b in full]),
                        axis=1) for r in (ra, rb))
    X = np.real(A * np.conj(B))
    X[:, 1:(BLOCK + 1) // 2] *= 2.0  # one-sided: the bins between DC and Nyquist count twice
    e = X.sum(axis=2) / BLOCK
    return np.stack([e[:, j].sum(axis=1) for j in bands], axis=1)


def band_support(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per octave band, the share ``a`` of an effect's change d of the residual that the
    held-out residual r0 bears out, a = <r0, d> / <d, d> (1: the data show exactly the
    change the effect predicts there, 0: none of it), and its standard error from the
    block-to-block scatter of the ratio estimate. ``num`` = <r0, d>, ``den`` = <d, d>, each
    (n_blocks, n_bands) (:func:`band_products`); returns (a, sd), each (n_bands,), sd inf
    where the effect changes nothing."""
    n = len(num)
    tot = den.sum(axis=0)
    ok = tot > 1e-12 * max(float(tot.sum()), 1e-300)
    a = np.where(ok, num.sum(axis=0) / np.where(ok, tot, 1.0), 1.0)
    e = num - a[None, :] * den
    sd = np.sqrt((e**2).sum(axis=0) * n / max(n - 1, 1)) / np.where(ok, tot, 1.0)
    return a, np.where(ok & (n >= 3), sd, np.inf)


def inconsistent_bands(a: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """(n_bands,) bool: bands where the held-out data bear out less than ``KEEP_HELD_OUT``
    of the effect's change (:func:`band_support`) and the share is more than ``Z_HELD_OUT``
    standard errors below 1 (all of it, what a real effect's change would show). One-sided:
    data that ask for more of the change than the fold's fit makes (a > 1: an effect larger
    on the held-out record) still confirm the effect there."""
    return (a < KEEP_HELD_OUT) & (1.0 - a > Z_HELD_OUT * sd)


def held_out(ctx: Context, current: Fit, eff: Effect, full: Fit, n_eff: float
             ) -> dict[str, Any]:
    """Does ``eff`` lower the error on data it was not fitted on?

    For each fold of :func:`folds` the new effect alone is re-fitted on the training samples
    (the effects already chosen held at ``current``'s parameters, so both sides of the
    comparison share them) and its residual on the test samples compared with ``current``'s,
    block by block (``BLOCK`` samples: longer than the residual's correlation): the gain per
    block d_b = RSS_current - RSS_candidate. It passes when the mean gain exceeds
    ``Z_HELD_OUT`` standard errors of the block-to-block scatter (more than the noise
    allows) and the held-out gain keeps at least ``KEEP_HELD_OUT`` of the in-sample gain of
    ``full`` (the candidate fitted on everything) on those same samples: an effect that only
    fits because it is flexible does not carry over. Records the effect does not change
    (no prediction change on them: e.g. an at-rest effect on a rotating record) do not take
    part.

    And it must hold band by band: in every octave band of the blocks' spectra the held-out
    residual must bear out at least ``KEEP_HELD_OUT`` of the change the effect makes there
    (:func:`band_support`, :func:`inconsistent_bands`; a sensor scale is one gain at every
    frequency, a lag one corner). An effect that lowers a residual it does not describe
    (a model gain error, a support dead band's amplitude-dependent modes) takes it off
    where it can and adds to it elsewhere: seen, an amplifier lag that "explained" a dead
    band's 60-110 Hz peak while the data bore out 31 % of what it changed at 125-230 Hz,
    and an internal sensor scale whose change the data bore out at 62-230 Hz and not at
    all below 47 Hz. Returns {z, gain, in_sample_gain, keep, passed, folds, band_support,
    band_sd, bands_hz, inconsistent_hz}."""
    w = weights(ctx)
    d_all: list[np.ndarray] = []
    num_all: list[np.ndarray] = []
    den_all: list[np.ndarray] = []
    g_out = g_in = 0.0
    used = 0
    start = [_internal(ctx, eff, full.params[-1])]
    changed = [i for i in range(len(ctx.records)) if not np.allclose(
        full.residuals[i], current.residuals[i], rtol=0.0,
        atol=1e-6 * ctx.channel_scale(i).max())]
    fs = ctx.records[changed[0]].sample_rate_hz if changed else 1.0
    bands_hz = [(float(b[0] * fs / BLOCK), float(b[-1] * fs / BLOCK))
                for b in octave_bands(BLOCK)]
    for train, test in folds(ctx, changed):
        live = [i for i in changed if test[i].any()]
        f = fit(ctx, [eff], [start], n_eff, mask=train, max_nfev=30,
                fixed=(current.effects, current.params))
        if not math.isfinite(f.rss):
            return {"z": -math.inf, "gain": -math.inf, "in_sample_gain": 0.0, "keep": 0.0,
                    "passed": False, "folds": used, "inconsistent_hz": []}
        used += 1
        for i in live:
            b0 = _block_rss(current.residuals[i], w[i], test[i])
            b1 = _block_rss(f.residuals[i], w[i], test[i])
            bf = _block_rss(full.residuals[i], w[i], test[i])
            d_all.append(b0 - b1)
            g_out += float(np.sum(b0 - b1))
            g_in += float(np.sum(b0 - bf))
            change = current.residuals[i] - f.residuals[i]
            num_all.append(band_products(current.residuals[i], change, w[i], test[i]))
            den_all.append(band_products(change, change, w[i], test[i]))
    d = np.concatenate(d_all) if d_all else np.zeros(0)
    if len(d) < 3:
        return {"z": 0.0, "gain": g_out, "in_sample_gain": g_in, "keep": 0.0,
                "passed": False, "folds": used, "inconsistent_hz": []}
    se = float(np.std(d, ddof=1)) / math.sqrt(len(d))
    z = float(np.mean(d) / se) if se > 0 else (math.inf if np.mean(d) > 0 else 0.0)
    keep = g_out / g_in if g_in > 0 else 0.0
    a, sd = band_support(np.concatenate(num_all), np.concatenate(den_all))
    bad = inconsistent_bands(a, sd)
    return {"z": z, "gain": g_out, "in_sample_gain": g_in, "keep": float(keep),
            "passed": bool(z > Z_HELD_OUT and keep >= KEEP_HELD_OUT and not bad.any()),
            "folds": used, "band_support": a.tolist(), "band_sd": sd.tolist(),
            "bands_hz": bands_hz,
            "inconsistent_hz": [bands_hz[j] for j in np.flatnonzero(bad)]}


def _hz(bands: list[tuple[float, float]]) -> str:
    """'0 Hz, 15.6 Hz, 31.2-46.9 Hz' for a list of (lo, hi) bands."""
    return ", ".join(f"{lo:.3g} Hz" if lo == hi else f"{lo:.3g}-{hi:.3g} Hz" for lo, hi in bands)


#: how every reason :func:`held_out_reason` gives begins (stage.blocked recognises them by it)
HELD_OUT_FAILED = "held-out check failed"


def held_out_reason(ho: dict[str, Any]) -> str:
    """Why :func:`held_out` refused a candidate, for its ``rejected_because``."""
    out = (f"{HELD_OUT_FAILED}: gain on unseen data {ho['z']:.2g} standard errors "
           f"(needs > {Z_HELD_OUT:g}), keeps {100 * ho['keep']:.2g}% of its in-sample gain "
           f"(needs >= {100 * KEEP_HELD_OUT:g}%)")
    if ho.get("inconsistent_hz"):
        out += (f"; the unseen data bear out less than {100 * KEEP_HELD_OUT:g}% of the "
                f"change it makes at "
                f"{_hz(ho['inconsistent_hz'])} (by > {Z_HELD_OUT:g} standard errors): it "
                "does not hold in every band")
    return out


def off_null(ctx: Context, eff: Effect, fit_: Fit) -> float:
    """The largest |x - null| / sd(x) over the effect's parameters (internal coordinates):
    how many standard errors the fitted effect is from "no effect" (inf if the effect has
    no null value, e.g. a base plate: then its bounds decide)."""
    null = eff.null(ctx)
    if null is None:
        return math.inf
    k = len(eff.param_names(ctx))
    x = fit_.extra.get("x")
    sdx = fit_.extra.get("sd_x")
    if x is None or sdx is None:
        return math.inf
    x, sdx = np.asarray(x)[-k:], np.asarray(sdx)[-k:]
    z = np.abs(x - np.asarray(null, float)) / np.maximum(sdx, 1e-300)
    z = z[np.isfinite(np.asarray(null, float))]
    return float(np.max(z)) if len(z) else math.inf


def rank_round(ctx: Context, current: Fit, library: list[Effect],
               sig: dict[str, Any], reference_rss: float | None = None) -> Round:
    """Fit every library effect not yet in ``current`` (jointly with it) and rank by Delta
    BIC against ``current``; ``explained`` is the RSS reduction as a fraction of
    ``reference_rss`` (the stage passes the dynamic RSS of ``current``, the residual the
    round starts from; default ``current.rss``).

    A candidate is accepted only if, besides the in-sample tests (Delta BIC, explained,
    material), its parameters are off their bounds and off "no effect" by more than their
    standard errors allow (:func:`at_bound`, :func:`off_null`) and it passes the held-out
    check (:func:`held_out`); the held-out check runs on the candidates that passed the
    others, best score first, until one passes."""
    N = sum(r.size for r in current.residuals)
    n_eff = n_effective(ctx, current)
    b0 = bic(current.rss, N, n_eff, current.k)
    prev_starts = [_internal(ctx, e, p) for e, p in zip(current.effects, current.params,
                                                         strict=True)]
    cands, fits = [], {}
    ctx.extra["current"] = (list(current.effects), list(current.params))
    for eff in library:
        if eff.name in [e.name for e in current.effects] or not eff.available(ctx):
            continue
        if gain_gauge(eff, current.effects):
            continue
        t0 = time.process_time()
        starts = [prev_starts + [s] for s in eff.initial(ctx, sig)]
        if len(starts) > SINGLE_STARTS:
            starts = best_starts(ctx, current.effects + [eff], starts, SINGLE_STARTS)
        ref = reference_rss if reference_rss is not None else current.rss
        scr = None
        if eff.name in ctx.builders:  # re-assembled per evaluation: screen first
            scr = screen(ctx, current, eff, starts[0][-1], N, n_eff, b0, ref)
        if scr is not None and scr["skip"]:
            f = scr["fit"]
        else:
            f = fit(ctx, current.effects + [eff], starts, n_eff)
        fits[eff.name] = f
        b1 = bic(f.rss, N, n_eff, f.k)
        explained = (current.rss - f.rss) / ref if ref > 0 else 0.0
        finite = math.isfinite(f.rss)
        at = at_bound(ctx, eff, f.params[-1], sd_x=_sd_x(eff, ctx, f)) if finite else []
        sigma = off_null(ctx, eff, f) if finite else 0.0
        material = finite and (current.rss - f.rss) >= MIN_ABSOLUTE**2 * N
        in_sample = bool(finite and b0 - b1 > DELTA_BIC and explained >= MIN_EXPLAINED
                         and material)
        reasons = []
        if scr is not None and scr["skip"]:
            reasons.append(f"screened out: a linearised fit from its best start would lower "
                           f"the residual by {100 * scr['gain'] / max(ref, 1e-300):.2g}% of "
                           f"the dynamic residual, < {100 * SCREEN_FRACTION:g}% of what "
                           "acceptance needs (not fitted)")
        elif not finite:
            reasons.append("the fit failed (no structure the model accepts)")
        else:
            if b0 - b1 <= DELTA_BIC:
                reasons.append(f"Delta BIC {b0 - b1:.3g} <= {DELTA_BIC:g}")
            if explained < MIN_EXPLAINED:
                reasons.append(f"explains {100 * explained:.2g}% < "
                               f"{100 * MIN_EXPLAINED:g}% of the dynamic residual")
            if not material:
                reasons.append(f"accounts for < {100 * MIN_ABSOLUTE:g}% of the signal")
            if at:
                reasons.append(f"{', '.join(at)} at a bound of the range (within its "
                               "standard error)")
            if sigma <= NULL_SIGMA:
                reasons.append(f"only {sigma:.2g} sigma from no effect (needs "
                               f"> {NULL_SIGMA:g})")
        if scr is not None and scr["skip"]:
            in_sample, at, sigma = False, [], 0.0
        cands.append({"name": eff.name, "score": b0 - b1 if finite else -math.inf,
                      "delta_bic": b0 - b1 if finite else -math.inf,
                      "explained": explained if finite else 0.0, "rss_after": f.rss,
                      "added_params": len(eff.param_names(ctx)),
                      "error_after": math.sqrt(f.rss / N) if finite else math.inf,
                      "at_bound": at, "material": bool(material), "in_sample": in_sample,
                      "sigma_from_null": sigma, "held_out": None,
                      "significant": False, "rejected_because": reasons,
                      "cpu_s": time.process_time() - t0, "nfev": f.nfev})
    cands.sort(key=lambda c: -c["score"])
    # held-out check on the candidates that passed the rest, best first, until one passes
    acc = None
    by = {e.name: e for e in library}
    for c in cands:
        if c["rejected_because"]:
            continue
        ho = held_out(ctx, current, by[c["name"]], fits[c["name"]], n_eff)
        c["held_out"] = ho
        if ho["passed"]:
            c["significant"] = True
            acc = c["name"]
            break
        c["rejected_because"].append(held_out_reason(ho))
    if acc is None:
        acc = pair_step(ctx, current, cands, fits, by, sig, n_eff, N, b0,
                        reference_rss if reference_rss is not None else current.rss)
    if acc is not None:
        acc = settle_rivals(ctx, current, cands, fits, by, acc, n_eff)
    ctx.extra.pop("current", None)
    if cands and acc is not None and cands[0]["name"] != acc:
        cands.insert(0, cands.pop([c["name"] for c in cands].index(acc)))
    return Round(current.rss, n_eff, cands, fits, acc)




def whittle_delta(ctx: Context, fa: Fit, fb: Fit) -> float:
    """Delta BIC of fit ``fa`` over fit ``fb`` (positive: ``fa`` better, same number of
    parameters) in the Whittle (frequency-domain) likelihood of their weighted residuals,
    each frequency weighted by the inverse of the residual's own smooth PSD (the mean of
    the two fits' Welch PSDs, per record and channel):
    sum_k 2 (|Rb(f_k)|^2 - |Ra(f_k)|^2) / (N fs S(f_k) / 2) over the FFT bins between DC and
    Nyquist, summed over channels and records (as the time-domain BIC counts them).

    The time-domain RSS is ruled by the band where the residual is largest (a coloured
    model error at the low modes, which both fits share); whitened, every band counts by
    its own noise, so that two effects that differ only where the residual is small (a
    first-order amplifier lag's gain roll-off vs a pure delay) are told apart there."""
    from .residual import spectrum

    w = weights(ctx)
    total = 0.0
    for i, (ra, rb) in enumerate(zip(fa.residuals, fb.residuals, strict=True)):
        fs = ctx.records[i].sample_rate_hz
        a, b = ra * w[i][None, :], rb * w[i][None, :]
        a, b = a - a.mean(axis=0), b - b.mean(axis=0)
        f, Pa = spectrum(a, fs)
        _, Pb = spectrum(b, fs)
        S = 0.5 * (Pa + Pb)
        n = a.shape[0]
        fk = np.fft.rfftfreq(n, 1.0 / fs)[1:-1]
        Xa = np.abs(np.fft.rfft(a, axis=0)[1:-1]) ** 2
        Xb = np.abs(np.fft.rfft(b, axis=0)[1:-1]) ** 2
        for c in range(a.shape[1]):
            v = n * fs * np.interp(fk, f, S[:, c]) / 2.0
            ok = v > 0
            total += float(np.sum(2.0 * (Xb[ok, c] - Xa[ok, c]) / v[ok]))
    return total


def settle_rivals(ctx: Context, current: Fit, cands: list[dict[str, Any]],
                  fits: dict[str, Fit], by: dict[str, Effect], acc: str, n_eff: float
                  ) -> str:
    """The accepted candidate ``acc`` against its rivals: candidates that pass the same
    in-sample tests with as many parameters and a Delta BIC within ``DELTA_BIC`` of it (the
    time-domain evidence does not separate them: an amplifier lag and a loop delay share
    their phase at low frequency). The whitened likelihood (:func:`whittle_delta`) decides:
    a rival better by more than ``DELTA_BIC`` there that also passes the held-out check
    (:func:`held_out`, for a single effect) is accepted instead; within ``DELTA_BIC`` both
    ways the records cannot separate them and the accepted one carries
    ``ambiguous_with`` (the stage reports it, with the record that would settle it).
    Returns the name accepted."""
    c0 = next(c for c in cands if c["name"] == acc)
    rivals = [c for c in cands if c["name"] != acc and c.get("in_sample")
              and not c["at_bound"] and not any("held-out" in r or "bound" in r or "sigma"
                                                  in r for r in c["rejected_because"])
              and c["added_params"] == c0["added_params"]
              and bool(c.get("pair")) == bool(c0.get("pair"))
              and abs(c0["delta_bic"] - c["delta_bic"]) <= DELTA_BIC]
    amb = []
    for c in sorted(rivals, key=lambda c: -c["delta_bic"]):
        d = whittle_delta(ctx, fits[c["name"]], fits[acc])
        c["whittle_over_accepted"] = d
        if d > DELTA_BIC:
            ok = True
            if not c.get("pair"):
                ho = held_out(ctx, current, by[c["name"]], fits[c["name"]], n_eff)
                c["held_out"] = ho
                ok = ho["passed"]
            if ok:
                c0["significant"] = False
                c0.setdefault("rejected_because", []).append(
                    f"whitened likelihood prefers {c['name']} by {d:.3g} (> {DELTA_BIC:g})")
                c["significant"] = True
                c["rejected_because"] = []
                return c["name"]
        elif d >= -DELTA_BIC:
            amb.append(c["name"])
    if amb:
        c0["ambiguous_with"] = amb
    return acc


def with_fixed(ctx: Context, current: Fit, effects: list[Effect], params: list[np.ndarray]
               ) -> Fit:
    """``current`` with ``effects`` added at ``params`` (not re-fitted): the comparison
    model of one member of a pair."""
    w = weights(ctx)
    res, preds = evaluate(ctx, current.effects + effects, current.params + params)
    return Fit(effects=current.effects + effects, params=current.params + params,
               sd=current.sd + [np.zeros(len(p)) for p in params],
               rss=float(np.sum(_stack(res, w) ** 2)), residuals=res, preds=preds,
               k=current.k + sum(len(p) for p in params))


def pair_step(ctx: Context, current: Fit, cands: list[dict[str, Any]], fits: dict[str, Fit],
              by: dict[str, Effect], sig: dict[str, Any], n_eff: float, N: int, b0: float,
              ref: float) -> str | None:
    """When no single candidate passed: two effects that each distort the other's fit alone
    (a base plate fitted without the sensor scale error slides to a 7 Hz plate that mimics
    the scale, and is then refused at its bounds; the scale alone explains little beside the
    plate's peak). Each of the two best candidates by Delta BIC that are strong in-sample
    (Delta BIC > ``DELTA_BIC``) is paired with every other candidate, the ``PAIR_TOP`` pairs
    of least linearised joint RSS (:func:`pair_candidates`) fitted jointly (from the best
    of their own starts and their single fits). A pair
    is accepted when the joint fit passes the in-sample tests against ``current`` and each
    member passes them against the model with the other one (Delta BIC > ``DELTA_BIC`` for
    its own parameters, off its bounds and off "no effect") and the held-out check
    (:func:`held_out`, the other member held at the joint fit). The best such pair (Delta
    BIC) is added to ``cands`` as "A+B" with its fit in ``fits``; returns that name or
    None."""
    finite = [c["name"] for c in cands if math.isfinite(c["delta_bic"])]
    strong = [c["name"] for c in cands if math.isfinite(c["delta_bic"])
              and c["delta_bic"] > DELTA_BIC][:2]
    best: tuple[float, dict[str, Any], Fit] | None = None
    prev = [_internal(ctx, e, p) for e, p in zip(current.effects, current.params, strict=True)]
    pairs = pair_candidates(ctx, current, strong, finite, fits, by, sig, prev)
    for (na, nb), starts in pairs:
        ea, eb = by[na], by[nb]
        f = fit(ctx, current.effects + [ea, eb], starts, n_eff)
        if not math.isfinite(f.rss):
            continue
        b1 = bic(f.rss, N, n_eff, f.k)
        explained = (current.rss - f.rss) / ref if ref > 0 else 0.0
        reasons = []
        if b0 - b1 <= 2 * DELTA_BIC or explained < MIN_EXPLAINED or (
                current.rss - f.rss) < MIN_ABSOLUTE**2 * N:
            reasons.append("the pair fails the in-sample tests")
        ka = len(ea.param_names(ctx))
        parts = {ea.name: (f.params[-2], f.extra["sd_x"][-ka - len(eb.param_names(ctx)):
                                                      -len(eb.param_names(ctx))]),
                 eb.name: (f.params[-1], f.extra["sd_x"][-len(eb.param_names(ctx)):])}
        for e, other in ((ea, eb), (eb, ea)):
            p, sdx = parts[e.name]
            alone = with_fixed(ctx, current, [other], [parts[other.name][0]])
            d = bic(alone.rss, N, n_eff, alone.k) - b1
            if d <= DELTA_BIC:
                reasons.append(f"{e.name}: Delta BIC {d:.3g} beside {other.name}")
            at = at_bound(ctx, e, p, sd_x=sdx)
            if at:
                reasons.append(f"{e.name}: {', '.join(at)} at a bound")
            null = e.null(ctx)
            if null is not None:
                x = _internal(ctx, e, p)
                z = np.abs(x - np.asarray(null, float)) / np.maximum(sdx, 1e-300)
                z = z[np.isfinite(np.asarray(null, float))]
                if len(z) and float(np.max(z)) <= NULL_SIGMA:
                    reasons.append(f"{e.name}: within {NULL_SIGMA:g} sigma of no effect")
            if not reasons:
                # the joint fit with ``e`` last (held_out starts from its last block)
                order = [*range(len(current.effects)), len(f.effects) - (
                    1 if e is ea else 2), len(f.effects) - (2 if e is ea else 1)]
                one = dataclasses.replace(f, effects=[f.effects[j] for j in order],
                                          params=[f.params[j] for j in order])
                ho = held_out(ctx, alone, e, one, n_eff)
                if not ho["passed"]:
                    reasons.append(f"{e.name}: held-out check failed ({ho['z']:.2g} "
                                   "standard errors" + (", not borne out at " + _hz(
                                       ho["inconsistent_hz"]) if ho.get("inconsistent_hz")
                                       else "") + ")")
        c = {"name": f"{ea.name}+{eb.name}", "score": b0 - b1, "delta_bic": b0 - b1,
             "explained": explained, "rss_after": f.rss,
             "added_params": f.k - current.k, "error_after": math.sqrt(f.rss / N),
             "at_bound": [], "material": True, "in_sample": not reasons,
             "sigma_from_null": math.inf, "held_out": None, "significant": False,
             "rejected_because": reasons, "pair": [ea.name, eb.name]}
        fits[c["name"]] = f
        cands.append(c)
        if not reasons and (best is None or b0 - b1 > best[0]):
            best = (b0 - b1, c, f)
    if best is None:
        return None
    best[1]["significant"] = True
    return best[1]["name"]


def gain_gauge(eff: Effect, others: list[Effect]) -> bool:
    """True if ``eff`` is a sensor set's scale and the other set's scale is among ``others``.

    Both sets scaled, s_int and s_ext per axis, is one set's scale (their ratio) times a
    gain common to every sensor of the axis, and a common gain is what the actuator's gain
    (the model's ki, identify's parameter) or a slowly varying gain also produce: no record
    separates the two, so the second scale would only re-distribute that model error onto
    a sensor set (seen: a correct internal scale 10 % high, and an external scale of 1.10
    "explaining" the rest; both scales on a slowly varying gain; both beside an
    eccentricity). The second set is not fitted; what is left of a common gain stays in
    the residual for the re-identification."""
    from .effects import SensorScale

    return isinstance(eff, SensorScale) and any(
        isinstance(o, SensorScale) and o.which != eff.which for o in others)


def pair_candidates(ctx: Context, current: Fit, strong: list[str], finite: list[str],
                    fits: dict[str, Fit], by: dict[str, Effect], sig: dict[str, Any],
                    prev: list[np.ndarray]) -> list[tuple[tuple[str, str], list]]:
    """The ``PAIR_TOP`` pairs (strong candidate, partner) the pair step fits, with their
    start: every finite candidate is a partner of each strong one, ranked by the
    Gauss-Newton estimate of the pair's least RSS from its best joint start
    (:func:`gn_rss`), not by the partner's own Delta BIC: beside a dominant effect that a
    partner distorts, the partner alone explains almost nothing (seen: a loop delay, Delta
    BIC -2 alone and sixth, with a 43 Hz base plate that slid to 7 Hz without it).
    Returns [((a, b), starts)], best estimate first."""
    scored = []
    seen: set[frozenset] = set()
    for na in strong:
        ea = by[na]
        sa = eff_starts(ctx, ea, sig, fits.get(na))
        for nb in finite:
            if nb == na or frozenset((na, nb)) in seen:
                continue
            seen.add(frozenset((na, nb)))
            eb = by[nb]
            if gain_gauge(eb, [ea]):
                continue
            sb = eff_starts(ctx, eb, sig, fits.get(nb))
            effs = current.effects + [ea, eb]
            starts = best_starts(ctx, effs, [prev + [a, b] for a in sa for b in sb],
                                 PAIR_STARTS)
            est = gn_rss(ctx, current, [ea, eb], starts[0][len(prev):])
            scored.append((est, (na, nb), starts))
    scored.sort(key=lambda t: t[0])
    return [(names, st) for _, names, st in scored[:PAIR_TOP]]


def gn_rss(ctx: Context, current: Fit, effects: list[Effect], x0: list[np.ndarray],
           h: float = 1e-3) -> float:
    """Gauss-Newton estimate of the least weighted RSS of ``current`` (held at its values)
    with ``effects`` added, from internal starts ``x0`` (one vector per effect): the
    residual and its forward-difference Jacobian there (k + 1 predictions), bounds
    ignored; inf where the model refuses the structure."""
    w = weights(ctx)
    bnds = [e.bounds(ctx) for e in effects]
    x0 = [np.clip(np.asarray(x, float), lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
          for x, (lo, hi) in zip(x0, bnds, strict=True)]
    sizes = [len(x) for x in x0]
    split = np.cumsum(sizes)[:-1]
    hi = np.concatenate([b[1] for b in bnds])

    def stack(x: np.ndarray) -> np.ndarray | None:
        ps = [e.to_phys(xi) for e, xi in zip(effects, np.split(x, split), strict=True)]
        try:
            res, _ = evaluate(ctx, current.effects + effects, current.params + ps)
        except (InputError, np.linalg.LinAlgError, ValueError):
            return None
        out = _stack(res, w)
        return out if np.all(np.isfinite(out)) else None

    x = np.concatenate(x0)
    r0 = stack(x)
    if r0 is None:
        return math.inf
    cols = []
    for j in range(len(x)):
        step = h if x[j] + h <= hi[j] else -h
        xj = x.copy()
        xj[j] += step
        rj = stack(xj)
        if rj is None:
            return math.inf
        cols.append((rj - r0) / step)
    J = np.column_stack(cols)
    dx, *_ = np.linalg.lstsq(J, -r0, rcond=None)
    return float(np.sum((r0 + J @ dx) ** 2))


def screen(ctx: Context, current: Fit, eff: Effect, x0: np.ndarray, N: int, n_eff: float,
           b0: float, ref: float, h: float = 1e-3) -> dict[str, Any]:
    """Linearised screen of a costly candidate (one that re-assembles the structure at every
    evaluation): the residual r0 at its best start ``x0`` (internal; the chosen effects at
    their values) and the forward-difference Jacobian J there (k + 1 evaluations instead
    of a least-squares fit's ~(k + 1) x 20) give the Gauss-Newton estimate of the least
    RSS, |r0|^2 - |proj_J r0|^2, bounds ignored. ``skip`` when the estimated gain
    (current.rss minus it) is below ``SCREEN_FRACTION`` of the least gain that passes the
    in-sample tests (Delta BIC > ``DELTA_BIC``, ``MIN_EXPLAINED`` of ``ref``,
    ``MIN_ABSOLUTE``). The starts come from a coarse search (plate frequency, support scale
    grids), so the estimate is local to the basin a fit would descend. Returns {skip, gain,
    fit (the start, as a Fit, for the ranking's table)}."""
    lo, hi = eff.bounds(ctx)
    x0 = np.clip(np.asarray(x0, float), lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
    rss_min = gn_rss(ctx, current, [eff], [x0], h)
    if not math.isfinite(rss_min):  # the model refuses the structure at or near x0
        return {"skip": False, "gain": math.nan, "fit": None}
    k_add = len(x0)
    need_bic = current.rss * (1.0 - math.exp(-(DELTA_BIC + k_add * math.log(max(n_eff, 2.0)))
                                             / max(n_eff, 1.0)))
    need = max(need_bic, MIN_EXPLAINED * ref, MIN_ABSOLUTE**2 * N)
    gain = current.rss - rss_min
    res, preds = evaluate(ctx, current.effects + [eff], current.params + [eff.to_phys(x0)])
    r0 = _stack(res, weights(ctx))
    f = Fit(effects=current.effects + [eff], params=current.params + [eff.to_phys(x0)],
            sd=current.sd + [np.full(k_add, np.inf)], rss=float(r0 @ r0), residuals=res,
            preds=preds, nfev=k_add + 1, k=current.k + k_add,
            extra={"x": np.concatenate([*(_internal(ctx, e, p) for e, p in zip(
                current.effects, current.params, strict=True)), x0]),
                   "sd_x": np.full(current.k + k_add, np.inf), "screened": True})
    return {"skip": bool(gain < SCREEN_FRACTION * need), "gain": gain, "fit": f}


def best_starts(ctx: Context, effects: list[Effect], starts: list[list[np.ndarray]],
                n: int) -> list[list[np.ndarray]]:
    """The ``n`` start vectors (internal, per effect) of least weighted RSS: one prediction
    each instead of a least-squares fit from each."""
    w = weights(ctx)
    cost = []
    for st in starts:
        lo_hi = [e.bounds(ctx) for e in effects]
        x = [np.clip(s_, lo, hi) for s_, (lo, hi) in zip(st, lo_hi, strict=True)]
        try:
            res, _ = evaluate(ctx, effects, [e.to_phys(xi) for e, xi in
                                             zip(effects, x, strict=True)])
            c = float(np.sum(_stack(res, w) ** 2))
        except (InputError, np.linalg.LinAlgError, ValueError):
            c = math.inf
        cost.append(c if math.isfinite(c) else math.inf)
    order = np.argsort(cost, kind="stable")
    return [starts[j] for j in order[:n]]


def eff_starts(ctx: Context, eff: Effect, sig: dict[str, Any], single: Fit | None
               ) -> list[np.ndarray]:
    """Internal start vectors of ``eff`` for a joint fit: its own proposals (at most two)
    and where its single fit ended."""
    out = list(eff.initial(ctx, sig))[:2]
    if single is not None and math.isfinite(single.rss):
        out.append(_internal(ctx, eff, single.params[-1]))
    return out


def _sd_x(eff: Effect, ctx: Context, f: Fit) -> np.ndarray | None:
    sdx = f.extra.get("sd_x")
    if sdx is None:
        return None
    return np.asarray(sdx)[-len(eff.param_names(ctx)):]


def at_bound(ctx: Context, eff: Effect, p: np.ndarray, tol: float = 1e-3,
             sd_x: np.ndarray | None = None) -> list[str]:
    """Names of the parameters of ``eff`` (physical values ``p``) within ``tol`` of the
    width of their range from a bound, or within ``BOUND_SIGMA`` of their standard errors
    ``sd_x`` (internal coordinates) of it, a bound that is not their "no effect" value
    (:meth:`~.effects.Effect.null`): a value the data cannot tell from such a bound (a
    sensor scale of 5) absorbs model error. A value at its "no effect" bound (an amplifier
    bandwidth of 5e4 +/- 8e4 Hz: no lag) is refused by :func:`off_null` instead. Parameters
    whose range is periodic (angles, +-720 deg) are not checked, nor a bound that is a
    physical limit of what the records resolve (:meth:`~.effects.Effect.limits`)."""
    lo, hi = eff.bounds(ctx)
    x = _internal(ctx, eff, np.asarray(p, float))
    w = np.maximum(hi - lo, 1e-300)
    margin = tol * w
    lim_lo, lim_hi = eff.limits(ctx)
    if sd_x is not None:
        # within BOUND_SIGMA standard errors of a bound; a parameter that may rest on a
        # physical limit (:meth:`~.effects.Effect.limits`) and whose standard error spans its
        # whole range is undetermined, near neither bound more than the other: only its
        # value (``tol``) can put it at one
        band = BOUND_SIGMA * np.where(np.isfinite(sd_x), sd_x, w)
        margin = np.where((band < w) | ~(lim_lo | lim_hi), np.maximum(margin, band), margin)
    null = eff.null(ctx)
    null = np.full(len(x), np.nan) if null is None else np.asarray(null, float)
    at_lo = (x - lo < margin) & ~np.isclose(null, lo) & ~lim_lo
    at_hi = (hi - x < margin) & ~np.isclose(null, hi) & ~lim_hi
    if sd_x is not None:
        # a part the data do not determine (infinite sd), left at its "no effect" value, is
        # no absorbed error: it is simply not part of the fitted effect
        idle = ~np.isfinite(sd_x) & np.isclose(x, null, atol=tol * w)
        at_lo &= ~idle
        at_hi &= ~idle
    # a part of the effect at its own "no effect" bound (no run-out at one end) is no
    # absorbed error; the whole effect at "no effect" is :func:`off_null`'s to refuse
    near = (at_lo | at_hi) & ~((lo == -720.0) & (hi == 720.0))
    return [n for n, b in zip(eff.param_names(ctx), near, strict=True) if b]


def _internal(ctx: Context, eff: Effect, p: np.ndarray) -> np.ndarray:
    """Invert ``to_phys`` (identity, scale or exp) for a start vector."""
    one = eff.to_phys(np.ones(len(p)))
    zero = eff.to_phys(np.zeros(len(p)))
    if np.allclose(zero, 1.0):  # exp
        return np.log(p)
    return (p - zero) / np.where(one - zero != 0, one - zero, 1.0)
