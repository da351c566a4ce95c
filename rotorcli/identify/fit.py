"""The staged driver of `rotor identify` (see the package docstring)."""

from __future__ import annotations

import inspect
import os
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

try:  # scipy's own step rules of its '2-point' differences: see fd_jacobian
    from scipy.optimize._numdiff import _adjust_scheme_to_bounds, _compute_absolute_step
except ImportError:  # pragma: no cover - a scipy that moved them: its own differences
    _adjust_scheme_to_bounds = _compute_absolute_step = None

from ..config import Rig
from ..errors import CheckFailed, InputError
from ..fe.assembly import Model
from ..records import Record
from .data import (
    RecordData,
    check_frf_records,
    check_sample_rates,
    prepare,
    simulate,
    welch_frf,
    welch_h,
)
from .error import fit_table
from .model import (
    ParamSystem,
    ReducedSystem,
    basis_error,
    param_system,
    per_bias_system,
    reduced_system,
)
from .params import ParamsFile
from .stats import (
    DETERMINING_RECORD,
    _jacobian,
    bound_shift,
    covariance,
    final_at_bound,
    nonlinearity_shift,
    polish,
    set_by_fixed,
    unidentifiable,
)

CORRELATED = 0.9  # |r| above which a pair of parameters is flagged
NONLINEARITY_SHIFT_UNCERTAINTY = 0.2  # relative uncertainty of the first-order shift
MIN_SNR, MAX_SNR = 3.0, 30.0  # FRF bins below MIN_SNR are left out; weights capped at MAX
Progress = Callable[..., None]
#: seconds between two progress reports from inside a stage's fit
REPORT_EVERY_S = 0.5


def _noop(stage: str, i: int, n: int, **info: object) -> None:
    pass


# fitting
@dataclass
class StageResult:
    index: int
    domain: str
    theta_start: np.ndarray
    theta: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    free: np.ndarray  # (P,) bool
    at_bound: list[str]
    cost: float
    nfev: int
    basis_modes: int
    basis_error: float
    seconds: float
    message: str


@dataclass
class Identification:
    """Result of :func:`identify`; values are factors on the nominal quantities."""

    names: list[str]
    kinds: list[str]
    theta: np.ndarray  # (P,)
    stderr: np.ndarray  # (P,) standard errors of the factors
    correlation: np.ndarray  # (P, P)
    at_bound: list[str]
    stages: list[StageResult]
    fit_before: dict[str, float]
    fit_after: dict[str, float]
    output_labels: list[str]
    sim_before: list[np.ndarray] = field(default_factory=list)
    sim_after: list[np.ndarray] = field(default_factory=list)
    seconds: float = 0.0
    basis_error: float = 0.0
    frozen: dict[str, str] = field(default_factory=dict)  # not identifiable: name -> why
    # (P,) factor shift by the bearing nonlinearity removed from theta (zeros: not removed)
    nonlinearity_shift: np.ndarray | None = None
    failure: str = ""  # why the fit failed its check ('' = converged); see identify()
    # name -> the stage bound its value sits on (:func:`final_at_bound`): not estimated
    bound_values: dict[str, float] = field(default_factory=dict)
    # fitted, but not determined by these records: name -> why and what record would
    undetermined: dict[str, str] = field(default_factory=dict)
    # the parametrised system fitted (its factors are ``names``; with ``bearings_per_bias``
    # it has the per-bias copies of the bearing factors, :func:`.model.per_bias_system`)
    system: ParamSystem | None = None

    def status(self, name: str) -> str:
        """'at_bound' (its value is a stage's bound), 'frozen' (fixed after the first time
        stage: not identifiable), 'undetermined' (fitted, not determined) or 'estimated'."""
        if name in self.bound_values:
            return "at_bound"
        if name in self.frozen:
            return "frozen"
        if name in self.undetermined:
            return "undetermined"
        return "estimated"

    def identifiable(self, name: str) -> bool:
        """True only for a factor estimated from these records with a usable interval."""
        return self.status(name) == "estimated"

    def correlated_pairs(self, threshold: float = CORRELATED) -> list[tuple[str, str, float]]:
        out = []
        P = len(self.names)
        for i in range(P):
            for j in range(i + 1, P):
                r = self.correlation[i, j]
                if np.isfinite(r) and abs(r) > threshold:
                    out.append((self.names[i], self.names[j], float(r)))
        return out



#: largest condition number of [f J] with its columns scaled to unit norm for which
#: :func:`stacked_r` takes R from the Gram matrix (relative error about eps cond^2, 2e-4 at
#: 1e6; the thesis rig's stages reach 2.8e3); above it, Householder QR (eps cond)
GRAM_MAX_COND = 1e6


def stacked_r(f: np.ndarray, J: np.ndarray) -> np.ndarray:
    """R (n + 1, n + 1), upper triangular with R[0, 0] = |f| >= 0, such that
    R^T R = [f J]^T [f J] for the residual ``f`` (m,) and its Jacobian ``J`` (m, n): the R
    of a QR factorisation of [f J] without its Q. From the Cholesky factor of the Gram
    matrix (one m x (n + 1)^2 product, no copy of J); where that fails or is inaccurate
    (a rank-deficient or ill-conditioned J: :data:`GRAM_MAX_COND`), from LAPACK's
    Householder QR of [f J], rows signed so the diagonal is >= 0."""
    Jt = J.T  # (n, m): the finite differences' own layout (fd_jacobian), C-contiguous
    n = Jt.shape[0]
    G = np.empty((n + 1, n + 1))
    G[0, 0] = f @ f
    G[1:, 0] = G[0, 1:] = Jt @ f
    G[1:, 1:] = Jt @ Jt.T
    try:
        R = np.linalg.cholesky(G).T
        d = np.sqrt(np.diag(G))
        if np.all(d > 0) and np.linalg.cond(R / d) < GRAM_MAX_COND:
            return R
    except np.linalg.LinAlgError:
        pass
    R = np.linalg.qr(np.column_stack([f, J]), mode="r")
    sign = np.where(np.diag(R) < 0, -1.0, 1.0)
    return R * sign[:, None]


class _Compressed:
    """A stage's least-squares problem, m residuals (128000 on the thesis rig) as n + 1,
    for scipy's trust-region-reflective solver: the same iterates to rounding, without its
    O(m n^2) SVD and O(m n) scalings and copies of the m x n Jacobian each iteration.

    At the point x of the latest Jacobian, [f J] = Q R (:func:`stacked_r`) and the solver
    is given f~ = R[:, 0] = |f| e_1 and J~ = R[:, 1:]: then J~^T J~ = J^T J,
    J~^T f~ = J^T f and |J~ p + f~| = |J p + f| for every step p, which is all the solver
    uses of them (its model, gradient, column scales and SVD's s, V and U^T f). At a trial
    point it uses only the cost, so :meth:`fun` returns |f(x)| e_1 (same norm); an accepted
    point's f~ is that, and :meth:`jac` there forms the R whose first column it is (R[0, 0]
    = |f|). ``fun``, ``jac``: those of :func:`fd_jacobian` (full m-vectors and m x n).
    After the fit, :meth:`full` gives the full residual and Jacobian at its solution."""

    def __init__(self, fun: _LastEval, jac: Callable[[np.ndarray], np.ndarray]) -> None:
        self.last, self.full_jac = fun, jac
        self.x: np.ndarray | None = None
        self.J: np.ndarray | None = None

    def fun(self, x: np.ndarray) -> np.ndarray:
        """|f(x)| e_1 (n + 1,)."""
        f = self.last(x)
        out = np.zeros(np.size(x) + 1)
        out[0] = np.sqrt(f @ f)
        return out

    def jac(self, x: np.ndarray) -> np.ndarray:
        """R[:, 1:] (n + 1, n) of [f J] at ``x`` (:func:`stacked_r`)."""
        J = self.full_jac(x)
        self.x, self.J = np.array(x, copy=True), J
        return stacked_r(self.last.at(x), J)[:, 1:]

    def full(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f (m,), J (m, n)) at ``x``: the latest Jacobian's if it was taken there."""
        if self.J is None or self.x is None or not np.array_equal(x, self.x):
            self.jac(x)
        assert self.J is not None
        return self.last.at(x), self.J


#: relative change of a stage's cost 0.5 |r|^2 per iteration below which it stops (scipy's
#: ftol). A time stage's cost sets the estimate: 1e-8 of it is about 1e-3 x the rise s^2 / 2
#: that one standard error of a factor makes over its 1.3e5 residuals (thesis rig). A
#: frequency stage is a start for the time stages only (kept if it lowers the time-domain
#: error): 1e-5 of its cost, the last iterations' steps (of 1e-3 to 1e-2 of a factor)
#: are far inside the next stage's +-stage_width box and the time stage refits them.
STAGE_FTOL = {"time": 1e-8, "frequency": 1e-5}
#: most threads that evaluate a stage's finite-difference Jacobian columns (:func:`_fd_map`)
MAX_FD_WORKERS = 4
#: relative step of the stages' forward differences (scipy's ``diff_step``)
DIFF_STEP = 1e-4


def fd_workers() -> int:
    """Threads for the finite-difference columns: the CPUs this process may use, at most
    :data:`MAX_FD_WORKERS`."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - a platform without affinity masks
        n = os.cpu_count() or 1
    return max(1, min(n, MAX_FD_WORKERS))


@contextmanager
def _fd_map() -> Iterator[dict[str, object]]:
    """``least_squares`` keyword arguments that evaluate the finite-difference columns of its
    Jacobian on :func:`fd_workers` threads (``workers``, scipy >= 1.16; the records' modal
    scans and LAPACK release the GIL): the same columns as in series, in the same order,
    so the same fit. {} with one CPU or an older scipy."""
    n = fd_workers()
    if n < 2 or "workers" not in inspect.signature(least_squares).parameters:
        yield {}
        return
    with ThreadPoolExecutor(n, thread_name_prefix="identify-fd") as pool:
        yield {"workers": pool.map}


class _LastEval:
    """``fun`` that remembers its latest argument and value (the solver's own evaluations,
    on one thread): the forward differences of :func:`fd_jacobian` start from it."""

    def __init__(self, fun: Callable[[np.ndarray], np.ndarray]) -> None:
        self.fun = fun
        self.x: np.ndarray | None = None
        self.f: np.ndarray | None = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        f = np.atleast_1d(self.fun(x))
        self.x, self.f = np.array(x, copy=True), f
        return f

    def at(self, x: np.ndarray) -> np.ndarray:
        """fun(x): the remembered value if ``x`` is the latest argument."""
        if self.x is None or not np.array_equal(x, self.x):
            return self(x)
        assert self.f is not None
        return self.f


def fd_jacobian(fun: Callable[[np.ndarray], np.ndarray], lower: np.ndarray,
                upper: np.ndarray, diff_step: float, mapper: Callable = map
                ) -> tuple[Callable, Callable] | None:
    """(fun', jac) for ``least_squares(fun', x0, jac=jac, ...)``: scipy's '2-point'
    Jacobian (m, n) with ``diff_step`` within ``bounds=(lower, upper)``, the same steps
    (scipy's own step rules), the same columns (f(x + h_i e_i) - f(x)) / dx_i and the same
    memory layout (a transposed (n, m) array), so the same fit bit for bit; but each
    column is differenced and stored on the thread that evaluated it (``mapper``, e.g.
    :func:`_fd_map`'s pool) instead of in series on the solver's thread afterwards (two
    passes and a copy of the m x n matrix: about 20 ms an iteration on the thesis rig's
    128000 x 23, a third of the iteration). ``fun'`` is ``fun`` remembering its latest
    value, from which the differences start. None where scipy's step rules are not
    importable (the caller then passes jac='2-point')."""
    if _compute_absolute_step is None or _adjust_scheme_to_bounds is None:
        return None
    last = _LastEval(fun)
    lb = np.asarray(lower, float)
    ub = np.asarray(upper, float)

    def jac(x: np.ndarray) -> np.ndarray:
        x0 = np.asarray(x, float)
        f0 = last.at(x0)
        h = _compute_absolute_step(diff_step, x0, f0, "2-point")
        h, _ = _adjust_scheme_to_bounds(x0, h, 1, "1-sided", lb, ub)
        Jt = np.empty((x0.size, f0.size))

        def column(i: int) -> None:
            x1 = np.copy(x0)
            x1[i] = x0[i] + h[i]
            df = np.atleast_1d(fun(x1)) - f0
            np.divide(df, (x0[i] + h[i]) - x0[i], out=Jt[i])

        for _ in mapper(column, range(x0.size)):
            pass
        return Jt.T

    return last, jac


def _residual_time(rs: ReducedSystem, theta: np.ndarray, data: list[RecordData]) -> np.ndarray:
    """The time stages' residual (sum_k N_k ny,): per record, the offset-free output error
    (:func:`.error.offset_free`) over each channel's scale, / sqrt(N_k), time-major. (In
    place on the simulated outputs and into one output array: the same numbers as
    ``np.concatenate`` of the per-record expressions.)"""
    out = np.empty(sum(d.y.size for d in data))
    i0 = 0
    for d in data:
        e = simulate(rs, theta, d)  # a fresh (N, ny) array, worked on in place
        e -= d.y
        e -= e.mean(axis=0)
        e /= d.scale
        e /= np.sqrt(len(d.y))
        out[i0:i0 + e.size] = e.ravel()
        i0 += e.size
    return out


@dataclass(frozen=True)
class _FreqTarget:
    """What a frequency stage's residual takes of one record's measured FRF, fixed for the
    stage (:func:`_freq_target`): H_safe (F, ny, a) the measured H (zeros replaced by
    1e-300), w (F, ny, a) the bins' weights, sigma (F, ny, a) m/A, floor (F, ny, a) m/A
    = |H| with the noise bias removed, plus sigma."""

    H_safe: np.ndarray
    w: np.ndarray
    sigma: np.ndarray
    floor: np.ndarray


def _freq_target(d: RecordData) -> _FreqTarget:
    """:class:`_FreqTarget` of record ``d`` (its ``frf``, with the stage's ``model_weight``)."""
    assert d.frf is not None
    snr = d.frf.model_weight if d.frf.model_weight is not None else d.frf.weight
    w = np.where(snr >= MIN_SNR, np.minimum(snr, MAX_SNR), 0.0)
    w = w / np.sqrt(max(np.sum(w**2), 1e-300))
    sg = d.frf.sigma
    hm = np.sqrt(np.maximum(np.abs(d.frf.H) ** 2 - sg**2, 0.0))  # noise bias removed
    return _FreqTarget(np.where(d.frf.H == 0, 1e-300, d.frf.H), w, sg, hm + sg)


def _residual_freq(rs: ReducedSystem, theta: np.ndarray, data: list[RecordData],
                   opts, targets: list[_FreqTarget] | None = None) -> np.ndarray:
    """The frequency stages' residual: per record, the weighted log-magnitude and phase
    error of the simulated outputs' H1 estimate against the measured one (module
    docstring). ``targets``: :func:`_freq_target` of each record, computed once per stage
    (the same numbers; default: from ``data`` on each call)."""
    parts = []
    if targets is None:
        targets = [_freq_target(d) for d in data]
    for d, tg in zip(data, targets, strict=True):
        ys = simulate(rs, theta, d)
        Hs = welch_h(d.u, ys, d.fs, opts.segment_s, opts.f_min_hz, opts.f_max_hz)
        ratio = Hs / tg.H_safe
        lm = np.log((np.abs(Hs) + tg.sigma) / tg.floor)
        ph = np.angle(ratio) * opts.phase_weight
        parts += [(tg.w * lm).ravel(), (tg.w * ph).ravel()]
    return np.concatenate(parts)


def _reporting(fun: Callable[[np.ndarray], np.ndarray], progress: Progress, stage: str,
               budget: int) -> Callable[[np.ndarray], np.ndarray]:
    """``fun`` that reports, at most every :data:`REPORT_EVERY_S`, how many residual
    evaluations (finite-difference Jacobian columns included) it has made of the stage's
    ``budget`` and the cost 0.5 sum(r^2) of the latest one."""
    count = [0]
    last = [time.perf_counter()]
    main = threading.main_thread()  # the progress callback is called from it only

    def wrapped(x: np.ndarray) -> np.ndarray:
        r = fun(x)
        count[0] += 1  # (a race of the worker threads only miscounts the progress)
        now = time.perf_counter()
        if now - last[0] >= REPORT_EVERY_S and threading.current_thread() is main:
            last[0] = now
            progress(stage, min(count[0], budget), budget, nfev=count[0],
                     cost=float(0.5 * np.sum(r * r)))
        return r

    return wrapped


def identify(model: Model, rig: Rig, params: ParamsFile, records: list[tuple[str, Record]],
             progress: Progress = _noop, require_convergence: bool = True) -> Identification:
    """Fit the factors of ``params`` to ``records`` in stages (module docstring).

    Raises InputError for bad inputs and CheckFailed if the final fit does not converge;
    with ``require_convergence`` False the unconverged fit is returned instead, with the
    reason in ``failure`` (for `rotor identify` to write it under the .failed names).
    """
    t0 = time.perf_counter()
    ps = param_system(model, rig, params)
    fo = params.frequency
    if fo.f_min_hz >= fo.f_max_hz:
        raise InputError(f"f_min_hz {fo.f_min_hz:g} must be below f_max_hz {fo.f_max_hz:g}",
                         field="frequency")
    data = prepare(records, model, any_bias=True)
    check_sample_rates(data, params.basis_max_hz, fo.f_max_hz)
    if any(s.domain == "frequency" for s in params.stages):
        check_frf_records(data, fo.segment_s, model.axes)
    src = list(range(len(ps.names)))
    if params.bearings_per_bias:
        ib = float(np.max(model.bias_current)) if len(model.bias_current) else 0.0
        ps, src = per_bias_system(ps, [d.bias_a for d in data], ib)
    P = len(ps.names)
    lo_abs = np.array([params.parameters[j].bounds[0] for j in src])
    hi_abs = np.array([params.parameters[j].bounds[1] for j in src])
    widen_ok = np.array([params.parameters[j].widen for j in src])
    kinds = np.array(ps.kinds)
    theta = np.ones(P)
    width = np.full(P, params.stage_width)

    rs0 = reduced_system(ps, theta, params.basis_max_hz)
    before, sims_before = fit_table(rs0, theta, data)
    for d, sim in zip(data, sims_before, strict=True):  # issue 23: bad input, not exit 1
        if not (np.all(np.isfinite(sim)) and np.all(np.isfinite(d.scale))):
            raise InputError("the nominal model's response to this record's currents is not "
                             "finite: its currents or displacements are far out of any "
                             "physical range", file=d.name, field="/current")
    if any(d.frf is None for d in data) and any(s.domain == "frequency" for s in params.stages):
        for d in data:
            try:
                d.frf = welch_frf(d.u, d.y, d.fs, fo.segment_s, fo.f_min_hz, fo.f_max_hz)
            except np.linalg.LinAlgError:  # issue 23: input cross-spectrum singular
                raise InputError("the currents do not excite the axes independently (their "
                                 "cross-spectrum S_uu is singular): use a PRBS record of "
                                 "every axis", file=d.name, field="/current") from None

    stages = list(params.stages)
    frozen: dict[int, str] = {}
    extra = 0
    results: list[StageResult] = []
    rs = rs0
    k = 0
    res = None
    while k < len(stages):
        st = stages[k]
        ts = time.perf_counter()
        progress(f"stage {k + 1} ({st.domain})", 0, 1)
        rs = rs0 if k == 0 else reduced_system(ps, theta, params.basis_max_hz)
        free = np.ones(P, bool) if st.kinds is None else np.isin(kinds, st.kinds)
        free[list(frozen)] = False
        if not np.any(free):
            raise InputError(f"stage {k + 1} frees no parameter (kinds {st.kinds})",
                             field=f"stages[{k}]")
        lower = np.maximum(theta * (1 - width), lo_abs)
        upper = np.minimum(theta * (1 + width), hi_abs)
        fi = np.nonzero(free)[0]
        x0 = np.clip(theta[fi], lower[fi] + 1e-12, upper[fi] - 1e-12)

        def full(x: np.ndarray, fi: np.ndarray = fi, base: np.ndarray = theta.copy()
                 ) -> np.ndarray:
            th = base.copy()
            th[fi] = x
            return th

        if st.domain == "time":
            def fun(x: np.ndarray, rs: ReducedSystem = rs) -> np.ndarray:
                return _residual_time(rs, full(x), data)
        else:
            for d in data:  # weights from the starting model, not the noisy |H|
                assert d.frf is not None
                H0 = welch_frf(d.u, simulate(rs, theta, d), d.fs, fo.segment_s, fo.f_min_hz,
                               fo.f_max_hz).H
                d.frf.model_weight = np.abs(H0) / d.frf.sigma

            targets = [_freq_target(d) for d in data]

            def fun(x: np.ndarray, rs: ReducedSystem = rs,
                    targets: list[_FreqTarget] = targets) -> np.ndarray:
                return _residual_freq(rs, full(x), data, fo, targets)
        budget = params.max_nfev * (1 + len(fi) // 10) * (len(fi) + 1)
        fun = _reporting(fun, progress, f"stage {k + 1} ({st.domain})", budget)
        try:
            with _fd_map() as workers:
                fd = fd_jacobian(fun, lower[fi], upper[fi], DIFF_STEP,
                                 workers.get("workers", map))
                cp = None if fd is None else _Compressed(*fd)
                how = (dict(jac="2-point", diff_step=DIFF_STEP, **workers) if cp is None
                       else dict(jac=cp.jac))
                res = least_squares(fun if cp is None else cp.fun, x0,
                                    bounds=(lower[fi], upper[fi]), x_scale="jac",
                                    max_nfev=params.max_nfev * (1 + len(fi) // 10),
                                    xtol=1e-6, ftol=STAGE_FTOL[st.domain], gtol=1e-8, **how)
                if cp is not None:  # the full residual and Jacobian, not the compressed
                    res.fun, res.jac = cp.full(res.x)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise CheckFailed(f"stage {k + 1} ({st.domain}) failed: {exc}") from None
        theta_start = theta.copy()
        theta = full(res.x)
        message = str(res.message)
        if st.domain == "frequency":
            # kept only if it lowers the final criterion, the time-domain output error (a
            # factor the FRF cannot resolve, e.g. a damping below the bin width, may wander)
            c0, c1 = (float(np.sum(_residual_time(rs, t, data) ** 2)) for t in
                      (theta_start, theta))
            if c1 > c0:
                theta = theta_start.copy()
                message += (f"; rejected: the time-domain error rose from {c0:.4g} to "
                            f"{c1:.4g}, the stage's start is kept")
        tol = 1e-6
        hit = [i for i in fi if (theta[i] <= lower[i] * (1 + tol) and lower[i] > lo_abs[i])
               or (theta[i] >= upper[i] * (1 - tol) and upper[i] < hi_abs[i])]
        hit_abs = [i for i in fi if theta[i] <= lo_abs[i] * (1 + tol)
                   or theta[i] >= hi_abs[i] * (1 - tol)]
        at = sorted(set(hit) | set(hit_abs))
        width = np.full(P, params.stage_width)
        widen = [i for i in hit if widen_ok[i]]
        width[widen] = params.stage_width * params.widen_factor
        results.append(StageResult(
            k + 1, st.domain, theta_start, theta.copy(), lower, upper, free,
            [ps.names[i] for i in at], float(res.cost), int(res.nfev), rs.r,
            basis_error(rs, theta, min(fo.f_max_hz * 2, params.basis_max_hz)),
            time.perf_counter() - ts, message))
        progress(f"stage {k + 1} ({st.domain})", budget, budget, cost=float(res.cost),
                 nfev=int(res.nfev))
        if (params.freeze_unidentifiable and st.domain == "time" and not frozen
                and k + 1 < len(stages)):
            # which factors can these records determine at all? (the first time stage's
            # final Jacobian; those that cannot be are fixed at their current values)
            cand = fi
            bad = unidentifiable(np.asarray(res.jac), np.asarray(res.fun),
                                 [ps.names[i] for i in cand], params.unidentifiable_stderr,
                                 params.unidentifiable_correlation)
            frozen = {int(cand[c]): why for c, why in bad.items()}
        if (k == len(stages) - 1 and widen and st.domain == "time"
                and extra < params.max_extra_stages):
            stages.append(st)
            extra += 1
        k += 1

    assert res is not None
    failure = "" if res.status > 0 else f"the final stage did not converge: {res.message}"
    if failure and require_convergence:
        raise CheckFailed(failure)
    # standard errors from the final (time-domain) Jacobian on all parameters
    rs_fin = reduced_system(ps, theta, params.basis_max_hz)

    def ffun(th: np.ndarray) -> np.ndarray:
        return _residual_time(rs_fin, th, data)

    r0 = ffun(theta)
    with _fd_map() as workers:  # its 2 P columns on the fit's threads: the same J
        J = _jacobian(ffun, theta, np.arange(P), r0, central=True,
                      mapper=workers.get("workers", map))
    # a factor on a bound of any stage is that bound, not an estimate: held fixed (as the
    # frozen ones) in the covariance of the others
    bound = final_at_bound(results, theta, ps.names)
    fr = np.array([i not in frozen and ps.names[i] not in bound for i in range(P)])
    if results[-1].domain == "time":  # the staged solver stops short of the minimum
        last = results[-1]
        theta, r0, n_gn = polish(ffun, theta, J, r0, fr, np.maximum(last.lower, lo_abs),
                                 np.minimum(last.upper, hi_abs))
        if n_gn:
            last.message += f"; then {n_gn} Gauss-Newton step(s) on the final Jacobian"
    # what the factors held on a stage bound (not an absolute one) hold back of the others
    held = np.array([ps.names[i] in bound and i not in frozen
                     and lo_abs[i] * (1 + 1e-6) < theta[i] < hi_abs[i] * (1 - 1e-6)
                     for i in range(P)])
    held_shift = bound_shift(J, r0, fr, held)
    layout = [(len(d.y), d.y.shape[1]) for d in data]
    cov, cov_all = covariance(J, r0, fr, layout)
    shift = nonlinearity_shift(rs_fin, theta, data, model, J, fr)
    se_stat = np.sqrt(np.maximum(np.diag(cov), 0.0))
    if params.small_signal:
        theta = np.clip(theta - shift, lo_abs, hi_abs)
        se = np.sqrt(se_stat**2 + held_shift**2
                     + (NONLINEARITY_SHIFT_UNCERTAINTY * shift) ** 2)
    else:
        se = np.sqrt(se_stat**2 + held_shift**2 + shift**2)
    se_all = np.sqrt(np.maximum(np.diag(cov_all), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_all / np.outer(se_all, se_all)
    if not np.all(np.isfinite(theta)):
        raise CheckFailed("the fit produced non-finite parameters")
    cov_rep = cov * np.outer(se / np.where(se_stat > 0, se_stat, 1.0),
                             se / np.where(se_stat > 0, se_stat, 1.0))
    undetermined = undetermined_factors(
        ps.names, ps.kinds, se, corr, cov_rep, fr, lo_abs, hi_abs,
        params.unidentifiable_correlation, cost=lambda th: float(np.sum(ffun(th) ** 2)),
        theta=theta, J=J)
    tied = set_by_fixed(ps.names, corr, fr & np.array([n not in undetermined
                                                       for n in ps.names]),
                        ~fr, theta, params.unidentifiable_correlation,
                        frozenset((i, j) for j, why in frozen.items() for i in range(P)
                                  if f"with {ps.names[i]}, which is kept" in why))
    for n, why in tied.items():  # names the record that would determine it, as the rest
        undetermined[n] = why + "; would be determined by " + DETERMINING_RECORD.get(
            ps.kinds[ps.names.index(n)], "another record")
    undetermined = {n: undetermined[n] for n in ps.names if n in undetermined}
    after, sims_after = fit_table(rs_fin, theta, data)
    return Identification(
        names=ps.names, kinds=ps.kinds, theta=theta, stderr=se, correlation=corr,
        at_bound=list(bound), stages=results, fit_before=before, fit_after=after,
        output_labels=ps.output_labels, sim_before=sims_before, sim_after=sims_after,
        seconds=time.perf_counter() - t0,
        basis_error=basis_error(rs_fin, theta, min(fo.f_max_hz * 2, params.basis_max_hz)),
        frozen={ps.names[i]: why for i, why in sorted(frozen.items())},
        bound_values=bound, undetermined=undetermined,
        nonlinearity_shift=shift if params.small_signal else np.zeros(P), failure=failure,
        system=ps)




def undetermined_factors(names: list[str], kinds: list[str], se: np.ndarray, corr: np.ndarray,
                         cov: np.ndarray, free: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                         r_max: float, cost: Callable[[np.ndarray], float] | None = None,
                         theta: np.ndarray | None = None, J: np.ndarray | None = None
                         ) -> dict[str, str]:
    """Fitted factors these records do not determine, with the reason and the record that
    would:

    - the 2-sigma interval (4 se wide) is wider than the factor's whole range [lo, hi];
    - a pair with |r| > ``r_max`` along which the cost is flat: profiled at +-2 sigma along
      the pair's major axis v (``cost``, the time-domain cost |r|^2 at ``theta``), the mean
      rise is below a quarter of the quadratic model's |J v|^2 (the valley is flatter than
      the covariance says, so the interval is not to be trusted); the less certain of the
      two is named. A correlated pair whose cost rises as predicted is determined: its
      standard errors already include the trade-off.
    """
    out: dict[str, str] = {}
    f = np.nonzero(free)[0]
    for i in f:
        if 4.0 * se[i] > hi[i] - lo[i]:
            out[names[i]] = (f"its 2-sigma interval (+-{2 * se[i]:.3g}) is wider than its "
                             f"range [{lo[i]:g}, {hi[i]:g}]")
    if cost is not None and theta is not None and J is not None:
        c0 = cost(theta)
        for a in f:
            for b in f:
                if (b <= a or not np.isfinite(corr[a, b]) or abs(corr[a, b]) <= r_max
                        or names[a] in out or names[b] in out):
                    continue
                blk = cov[np.ix_([a, b], [a, b])]
                w, V = np.linalg.eigh(blk)
                v = np.zeros(len(theta))
                v[[a, b]] = V[:, -1] * 2.0 * np.sqrt(max(w[-1], 0.0))
                pred = float(np.sum((J @ v) ** 2))
                rise = 0.5 * (cost(np.clip(theta + v, lo, hi)) + cost(np.clip(theta - v, lo, hi))
                              ) - c0
                if pred > 0 and rise < 0.25 * pred:
                    w_ = a if se[a] >= se[b] else b
                    o = b if w_ == a else a
                    out[names[w_]] = (f"the cost is flat along it and {names[o]} "
                                      f"(r = {corr[a, b]:+.3f}; at 2 sigma it rises "
                                      f"{rise / pred:.2f} x the quadratic model's)")
    for n in list(out):
        out[n] += "; would be determined by " + DETERMINING_RECORD.get(
            kinds[names.index(n)], "another record")
    return {n: out[n] for n in names if n in out}
