"""Statistics of the fitted factors: Jacobian, covariance, identifiability, and the
first-order bias by the bearing nonlinearity."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from ..fe.assembly import Model
from ..sim.bearing import cubic_force
from .data import RecordData, simulate
from .error import offset_free
from .model import ReducedSystem

# final Gauss-Newton steps of :func:`polish`: at most this many, until the predicted
# decrease of |r|^2 is below POLISH_TOL x the residual variance (0.01 standard errors)
POLISH_STEPS = 5
POLISH_TOL = 1e-4
POLISH_HALVINGS = 3


def _jacobian(fun: Callable[[np.ndarray], np.ndarray], theta: np.ndarray, idx: np.ndarray,
              r0: np.ndarray, central: bool = False, rel: float = 1e-5,
              mapper: Callable = map) -> np.ndarray:
    """Finite-difference Jacobian (m, len(idx)) of ``fun`` (m,) at ``theta`` (P,) in the
    factors ``idx``, steps ``rel`` x max(|theta_i|, 1e-3). ``mapper``: how the columns'
    evaluations are run (e.g. a thread pool's ``map``, as :func:`.fit._fd_map` gives the
    fit): each column is its own evaluations, so the same Jacobian, bit for bit, as in
    series."""
    idx = [int(i) for i in idx]

    def column(i: int) -> np.ndarray:
        step = rel * max(abs(theta[i]), 1e-3)
        tp = theta.copy()
        tp[i] += step
        if central:
            tm = theta.copy()
            tm[i] -= step
            return (fun(tp) - fun(tm)) / (2 * step)
        return (fun(tp) - r0) / step

    J = np.empty((len(r0), len(idx)))
    for c, col in enumerate(mapper(column, idx)):
        J[:, c] = col
    return J


def normal_pinv(J: np.ndarray, rcond: float = 1e-12) -> np.ndarray:
    """(J^T J)^+ (q, q) of ``J`` (m, q), from the normal matrix with its columns scaled to
    unit norm (Jacobi): the Gauss-Newton step -(J^T J)^+ J^T r of a least-squares problem
    at one m x q x q product, where an SVD or QR of the tall J costs 10-60 x more (thesis
    rig, 128000 x 27: measured 3 s and 1.9 s for the SVD and lstsq under load). Singular
    values of the scaled normal matrix below ``rcond`` x the largest (those of J below
    1e-6 x) are cut, as lstsq's rcond would."""
    A = J.T @ J
    d = np.sqrt(np.diag(A))
    d = np.where(d > 0, d, 1.0)
    return np.linalg.pinv(A / np.outer(d, d), rcond=rcond, hermitian=True) / np.outer(d, d)


def polish(fun: Callable[[np.ndarray], np.ndarray], theta: np.ndarray, J: np.ndarray,
           r0: np.ndarray, free: np.ndarray, lower: np.ndarray, upper: np.ndarray,
           max_steps: int = POLISH_STEPS, tol: float = POLISH_TOL
           ) -> tuple[np.ndarray, np.ndarray, int]:
    """Gauss-Newton steps (chord: the Jacobian ``J`` (m, P) at ``theta`` (P,) kept) on the
    ``free`` (P,) factors of the residual ``fun`` (m,), from ``r0`` = fun(theta), each
    clipped to [``lower``, ``upper``] (P,) and taken only if it lowers |r|^2 (else halved,
    at most :data:`POLISH_HALVINGS` times); until the predicted decrease
    g^T (J^T J)^+ g, g = J^T r (free columns; :func:`normal_pinv`), is below ``tol`` x s^2,
    s^2 = |r|^2 / (m - p) the residual variance (the minimum is then reached to a small
    fraction of a standard error), or ``max_steps``.

    The staged fit's trust-region solver stops on its tolerances (``gtol`` on an absolute
    gradient, the forward-difference Jacobian) a few standard errors short of the minimum
    (measured on TINY: the cost at the truth below the fitted one, the refit moving factors
    2-4 standard errors); the covariance describes the minimum, so the estimate is taken
    there (identify clips to the last stage's bounds: what a bound holds back is
    :func:`bound_shift`'s). Returns (theta, fun(theta), steps taken)."""
    f = np.nonzero(free)[0]
    theta = np.asarray(theta, float).copy()
    r = np.asarray(r0, float)
    if len(f) == 0 or max_steps <= 0:
        return theta, r, 0
    Jf = J[:, f]
    Ai = normal_pinv(Jf)
    cost = float(r @ r)
    dof = max(len(r) - len(f), 1)
    steps = 0
    for _ in range(max_steps):
        g = Jf.T @ r
        step = -Ai @ g
        if float(-g @ step) <= tol * cost / dof:  # |U^T r|^2 = g^T (J^T J)^+ g
            break
        for _ in range(POLISH_HALVINGS + 1):  # the full step, else halved
            cand = theta.copy()
            cand[f] = np.clip(theta[f] + step, lower[f], upper[f])
            rc = np.asarray(fun(cand), float)
            cc = float(rc @ rc)
            if np.isfinite(cc) and cc < cost:
                break
            step = 0.5 * step
        else:
            break
        theta, r, cost = cand, rc, cc
        steps += 1
    return theta, r, steps


def bound_shift(J: np.ndarray, r: np.ndarray, free: np.ndarray, held: np.ndarray
                ) -> np.ndarray:
    """How far (P,) the ``free`` (P,) factors' least-squares minimum moves if the factors
    ``held`` (P,) on a stage's bound were free as well: the Gauss-Newton step of both
    together from the residual ``r`` (m,) with the Jacobian ``J`` (m, P), on the free
    factors (0 elsewhere; 0 if none is held and the free ones are at their minimum).

    A factor the staged fit left on a stage's bound is that bound, not an estimate, and the
    free ones are fitted conditional on it: where the truth lies beyond the bound they are
    biased by about this much (measured on TINY: the shaft damping held on its +6 % stage
    bound against a truth 2 % further, ki 5 standard errors off). Identify adds it to their
    uncertainty as it does the nonlinearity's shift."""
    free = np.asarray(free, bool)
    both = np.nonzero(free | np.asarray(held, bool))[0]
    out = np.zeros(J.shape[1])
    if not np.any(free) or len(both) == 0:
        return out
    Jb = J[:, both]
    out[both] = -normal_pinv(Jb) @ (Jb.T @ r)
    out[~free] = 0.0
    return out


def set_by_fixed(names: list[str], corr: np.ndarray, free: np.ndarray, fixed: np.ndarray,
                 theta: np.ndarray, r_max: float,
                 kept: frozenset[tuple[int, int]] = frozenset()) -> dict[str, str]:
    """Free factors whose value the records tie to a fixed one: |r| > ``r_max`` in the
    correlation ``corr`` (P, P) of all the factors fitted together with a factor in
    ``fixed`` (P,) (frozen as not identifiable, or held on a bound), most correlated
    partner named. {name: why}. Pairs (free, fixed) in ``kept`` are left out: the fixed
    one was frozen for its correlation with that free one, which was kept to stand for
    the pair (:func:`unidentifiable`; e.g. a clamp's torsional stiffness for its lateral).

    Its standard error is conditional on the fixed factor's value, which these records
    cannot determine: the estimate moves with that value (on the thesis rig from one bias
    record, kn_x1 with r = +0.995 against the end-1 rolling bearing's stiffness, frozen on a
    stage bound at x 1.2: kn_x1 0.981 +- 0.003 against a truth of 1, measured), so it is not
    determined by these records either."""
    out: dict[str, str] = {}
    fx = np.nonzero(np.asarray(fixed, bool))[0]
    if len(fx) == 0:
        return out
    for i in np.nonzero(np.asarray(free, bool))[0]:
        r = np.where(np.isfinite(corr[i, fx]), np.abs(corr[i, fx]), 0.0)
        r[[(int(i), int(j)) in kept for j in fx]] = 0.0
        k = int(np.argmax(r))
        if r[k] > r_max:
            j = fx[k]
            out[names[i]] = (f"|r| = {r[k]:.3f} with {names[j]}, fixed at x {theta[j]:.3g} "
                             "(not determined by these records): its value follows that one")
    return out


def unidentifiable(J: np.ndarray, r0: np.ndarray, names: list[str], se_max: float,
                   r_max: float) -> dict[int, str]:
    """Columns of J (factors) that the records cannot determine, with the reason.

    From cov = s^2 (J^T J)^-1 of all the factors: for each pair with |r| > ``r_max`` (they
    trade off, e.g. clamp lateral vs torsional stiffness), most correlated first and unless
    one of them has gone already, the factor with the smaller sensitivity (larger
    conditional standard error s / sqrt((J^T J)_ii)) goes and the other is kept. Then, the
    covariance of the rest recomputed after each, while a relative standard error exceeds
    ``se_max`` the largest goes.
    """
    m, P = J.shape
    s2 = float(r0 @ r0) / max(m - P, 1)
    JtJ = J.T @ J

    def stats(cols: list[int]) -> tuple[np.ndarray, np.ndarray]:
        cov = s2 * np.linalg.pinv(JtJ[np.ix_(cols, cols)], rcond=1e-14)
        se = np.sqrt(np.maximum(np.diag(cov), 1e-300))
        return se, cov / np.outer(se, se)

    out: dict[int, str] = {}
    _, corr = stats(list(range(P)))
    pairs = sorted(((abs(corr[i, j]), i, j) for i in range(P) for j in range(i + 1, P)
                    if abs(corr[i, j]) > r_max), reverse=True)
    for r, i, j in pairs:
        if i in out or j in out:
            continue
        drop, keep = (i, j) if JtJ[i, i] < JtJ[j, j] else (j, i)
        out[drop] = f"|r| = {r:.3f} with {names[keep]}, which is kept"
    active = [i for i in range(P) if i not in out]
    while len(active) > 1:
        se, _ = stats(active)
        w = int(np.argmax(se))
        if se[w] <= se_max:
            break
        out[active[w]] = f"relative standard error {se[w]:.2f} if fitted"
        del active[w]
    return dict(sorted(out.items()))



def nonlinearity_shift(rs: ReducedSystem, theta: np.ndarray, data: list[RecordData],
                       model: Model, J: np.ndarray, free: np.ndarray) -> np.ndarray:
    """The factors' first-order shift (P,), signed, by the bearings' nonlinearity, which the
    linear test system (eq. 3.18) leaves out: fitted factor = small-signal factor + shift.

    Along an axis the force of eq. 5.9, with u = d / g0 and v = i / ib, is
    F = kn g0 (u + v + 2 u^3 + u v^2 + 3 u^2 v + ...) and the fit sees the linear part only;
    the cubic part acts as an extra current F3 / ki, and its output y3 (the test system's
    response) moves the least-squares factors by dtheta = (J^T J)^-1 J^T r3, r3 the residual
    of y3 normalised as the time residual (free factors only; frozen ones 0). d is the
    air-gap displacement at the bearing, Bf^T q, of the test system driven by the recorded
    currents (the internal sensors sit beside the bearings, not in them: on the thesis rig
    the gap moves about 1.4 x the sensor reading, so the sensor reading would give half the
    shift). With a Gaussian (u, v) this is the describing-function bias: kn by
    6 <u^2> + <v^2> + 6 <uv>, ki by 3 <u^2> + 2 <uv> (Stein's lemma), about 2-3e-4 at
    0.02 A PRBS on the thesis rig, above the noise-only standard errors of kn.
    """
    ps = rs.ps
    _, _, kn, ki = ps.matrices(theta)
    on = (model.bias_current > 0) & (np.abs(ki) > 0) & (model.gap > 0)
    if not np.any(on):
        return np.zeros(J.shape[1])
    gap_sys = replace(rs, Cy=rs.Bf.T, outputs=False)  # the gap displacements
    parts = []
    for d in data:
        _, _, kn, ki = ps.matrices(theta, d.bias_a)  # the record's group (per-bias factors)
        bs = np.ones(len(kn)) if d.bias_scale is None else d.bias_scale
        knd, kid = kn * bs**2, ki * bs
        x = simulate(gap_sys, theta, d)
        f3 = cubic_force(x - x.mean(axis=0), d.u, knd,
                         np.where(on, model.bias_current * bs, 1.0),
                         np.where(on, model.gap, 1.0))
        eq = np.where(on, f3 / np.where(on, kid, 1.0), 0.0)
        y3 = simulate(rs, theta, replace(d, u=eq, edge=None), actuator=False)
        parts.append((offset_free(y3) / d.scale).ravel() / np.sqrt(len(d.y)))
    r3 = np.concatenate(parts)
    f = np.nonzero(free)[0]
    out = np.zeros(J.shape[1])
    out[f] = np.linalg.lstsq(J[:, f], r3, rcond=None)[0]
    return out


# lag window of the HAC estimate in integrated autocorrelation times: the Bartlett window
# underestimates the long-run variance by about sum_l l rho(l) / (L tau); for an AR(1) score
# (phi 0.9, tau 19) that is 25 % at L = 2 tau, 10 % at 5 tau (tests/test_identify_honest.py)
LAG_PER_TAU = 5.0


def autocorrelation_time(g: np.ndarray, c: float = 5.0) -> float:
    """Integrated autocorrelation time (samples) of the columns of ``g`` (N, P), the largest
    over columns: tau = 1 + 2 sum_{l=1}^{M} rho(l) with Sokal's automatic window, the
    smallest M >= c tau(M) (a white sequence gives 1)."""
    n = len(g)
    if n < 4:
        return 1.0
    x = g - g.mean(axis=0)
    f = np.fft.rfft(x, 2 * n, axis=0)
    acf = np.fft.irfft(np.abs(f) ** 2, axis=0)[:n]
    var = acf[0]
    ok = var > 0
    if not np.any(ok):
        return 1.0
    rho = acf[:, ok] / var[ok]
    tau = 1.0 + 2.0 * np.cumsum(rho[1:], axis=0)
    out = 1.0
    for j in range(rho.shape[1]):
        m = np.nonzero(np.arange(1, n) >= c * tau[:, j])[0]
        out = max(out, float(tau[m[0], j]) if len(m) else float(tau[-1, j]))
    return out


def bartlett_long_run(g: np.ndarray, L: int) -> np.ndarray:
    """G_0 + sum_{l=1}^{L} (1 - l / (L + 1)) (G_l + G_l^T), G_l = sum_t g_t g_{t-l}^T, of the
    scores ``g`` (N, P), by FFT: with the zero-padded transform G^(f) (M >= 2N points) it is
    Re[G^T diag(W) conj(G)] / M, W(f) the transform of the (symmetric) lag window, exact
    and O(N log N P + N P^2) instead of O(L N P^2)."""
    n = len(g)
    if L <= 0:
        return g.T @ g
    M = 1 << int(np.ceil(np.log2(2 * n)))
    lags = np.arange(M)
    lag = np.minimum(lags, M - lags)
    w = np.where(lag <= L, 1.0 - lag / (L + 1.0), 0.0)
    W = np.fft.fft(w).real
    Gf = np.fft.fft(g, M, axis=0)
    return (Gf.T @ (W[:, None] * Gf.conj())).real / M


def score_covariance(J: np.ndarray, r: np.ndarray, layout: list[tuple[int, int]],
                     lag: int | None = None) -> tuple[np.ndarray, int]:
    """B = Var(J^T e) (P, P) estimated from the residual itself (HAC, Newey-West).

    ``J`` (m, P), ``r`` (m,): the stacked time residual, record k contributing N_k x ny rows
    in time-major order (``layout`` [(N_k, ny), ...]). Scores per sample g_t = sum_c J_tc r_tc
    (so the correlation between channels at one time is kept), per record
    B_k = G_0 + sum_{l=1}^{L} (1 - l / (L + 1)) (G_l + G_l^T), G_l = sum_t g_t g_{t-l}^T
    (Bartlett), records independent. The lag window L: ``lag``, else
    max(4 (N / 100)^(2/9), 5 tau) with tau the scores' integrated autocorrelation time
    (:func:`autocorrelation_time`), at most N / 4. Returns (B, L used).
    """
    P = J.shape[1]
    B = np.zeros((P, P))
    used = 0
    i0 = 0
    for n, ny in layout:
        rows = n * ny
        Jk = J[i0:i0 + rows].reshape(n, ny, P)
        rk = r[i0:i0 + rows].reshape(n, ny)
        i0 += rows
        g = np.einsum("tcp,tc->tp", Jk, rk)
        if lag is None:
            L = max(int(np.ceil(4 * (n / 100) ** (2 / 9))),
                    int(np.ceil(LAG_PER_TAU * autocorrelation_time(g))))
        else:
            L = int(lag)
        L = min(L, max(n // 4, 0))
        used = max(used, L)
        B += bartlett_long_run(g, L)
    return B, used


def covariance(J: np.ndarray, r0: np.ndarray, free: np.ndarray,
               layout: list[tuple[int, int]] | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Covariances (P, P) of the factors from the final Jacobian J (m, P) and residual r0:
    (reported, all). ``all`` treats every factor as fitted (its correlations are reported);
    in ``reported`` the free factors' block is conditional on the fixed ones, and a fixed
    factor's row and column are those of ``all`` (the uncertainty it would have if it were
    fitted too, which is why it was fixed).

    Without ``layout``: the textbook cov = s^2 (J^T J)^-1, s^2 = |r|^2 / (m - p). With
    ``layout`` (the residual's records, :func:`score_covariance`): the sandwich
    A^-1 B A^-1 m / (m - p), A = J^T J, B the HAC estimate of Var(J^T e), which holds for a
    coloured residual (model error, filtering) where the textbook one is too small; each
    variance is at least the textbook one (a white residual gives both alike, up to the
    HAC estimate's own noise).
    """
    f = np.nonzero(free)[0]
    m = len(r0)

    def one(cols: np.ndarray) -> np.ndarray:
        Jc = J[:, cols]
        s2 = float(r0 @ r0) / max(m - len(cols), 1)
        Ai = np.linalg.pinv(Jc.T @ Jc, rcond=1e-14)
        text = s2 * Ai
        if layout is None:
            return text
        B, _ = score_covariance(Jc, r0, layout)
        sand = Ai @ B @ Ai * m / max(m - len(cols), 1)
        d_t, d_s = np.diag(text), np.diag(sand)
        k = np.sqrt(np.maximum(d_t, 0) / np.where(d_s > 0, d_s, np.inf))
        k = np.maximum(k, 1.0)  # never below the textbook variance
        return sand * np.outer(k, k)

    P = J.shape[1]
    cov_all = one(np.arange(P))
    if len(f) < P:
        cov = cov_all.copy()
        if len(f):
            cov[np.ix_(f, f)] = one(f)
        return cov, cov_all
    return cov_all, cov_all


def final_at_bound(stages: list, theta: np.ndarray, names: list[str], tol: float = 1e-6
                   ) -> dict[str, float]:
    """Factors whose final value ``theta`` (P,) is a bound of any stage (``stages``:
    :class:`rotorcli.identify.fit.StageResult`): a stage in which the factor was free ended
    with it on that stage's lower or upper bound, and it has not moved since (a later stage
    held it fixed, or ended it there again). Such a value is the bound, not an estimate.
    Returns {name: the bound value}."""
    out: dict[str, float] = {}
    for st in stages:
        for i in np.nonzero(st.free)[0]:
            for b in (st.lower[i], st.upper[i]):
                on = abs(st.theta[i] - b) <= tol * max(abs(b), 1e-12)
                if on and abs(theta[i] - b) <= tol * max(abs(b), 1e-12):
                    out[names[i]] = float(b)
    return {n: out[n] for n in names if n in out}


# what would determine a factor the records cannot (item of issue 16: "the record that would
# determine them")
DETERMINING_RECORD = {
    "bearing_kn": "PRBS records at a second bias current (kn ~ ib^2, ki ~ ib, eq. 5.12; "
                  "identified jointly, docs/params.md)",
    "bearing_ki": "PRBS records at a second bias current (kn ~ ib^2, ki ~ ib, eq. 5.12)",
    "bearing_k0": "a longer or larger-amplitude PRBS record on that bearing's axes",
    "member_damping": "a longer PRBS record (more cycles of the member's lightly damped "
                      "modes) or a record with more current on the member's bearing",
    "support_lateral": "a record with a sensor near that support, or a PRBS that excites a "
                       "mode which bends the member at the support (a wider PRBS band)",
    "support_rotational": "a record with a sensor near that support, or a PRBS that excites "
                          "a mode which bends the member at the support (a wider PRBS band)",
    "sensor_scale": "a sensor calibration (Table 4.5), or the other sensor set on that axis "
                    "held calibrated",
}
