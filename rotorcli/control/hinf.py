"""H-infinity "controller 2" of the thesis (Section 7.2.3, Figure 7.6, Table 7.3, eq. 7.12-7.13).

Augmented plant (Figure 7.6), each weight ``W(s) I`` per bearing axis:

    exogenous w = [d1 (a, unbalance, through W_UNBAL -> rotor force N),
                   d2 (a, sensor noise, through W_NOISE -> m)]
    control   u (a, current demand, A)
    errors    z = [e1 = W_SENS rel (a), e2 = W_ROTOR abs (e), e3 = W_ACT u (a)]
    measured  y = rel + W_NOISE d2 (a, m)

``rel`` = relative rotor-minus-shaft displacement at the internal sensors, ``abs`` =
absolute rotor displacement at the external sensors (not measured: the controller acts as
its own observer). Controller ``u = K(s) y`` (positive-feedback convention, the sign is in K).

Synthesis: well-posedness checked first (:func:`check_well_posed`: D12 full column rank, D21
full row rank, no imaginary-axis invariant zeros of P12 / P21, stabilisability and
detectability), so an ill-posed weight set fails in milliseconds instead of hanging inside
SLICOT. Then a gamma bisection over SLICOT ``sb10fd`` (:func:`bisect_gamma`) in which a
gamma counts as achieved only if the *computed* closed-loop H-inf norm (SLICOT ``ab13dd``,
cross-checked by a frequency sweep: at every step, or, as `synth hinf` runs it, on the best
controller and the backed-off one, :func:`bisect_and_back_off`) is within ``accept`` of it:
the gamma a solver reports is not trusted; a gamma below a lower bound of every achievable
norm (Parrott's, pointwise on the plant's frequency response, :func:`parrott_bound`) is
counted failed without the sb10fd call (so the controller kept is the same; 7 of 11 calls
saved on the thesis design). Run in a child process with a time limit (:func:`synthesise`;
with the back-off of :func:`design_at_backoff`, :func:`synthesise_design`), while the parent
does the work that does not need the controller. Signals are scaled (y in mm, state
balancing ``tb01id``) for conditioning; the controller is scaled back.

Post-processing as the thesis: removal of the dynamics faster than 1e4 rad/s by a
slow/fast decomposition keeping the steady-state gain (:func:`freqsep`, MATLAB ``freqsep``
equivalent), multiplication by the high-pass 0.7 (s + 50)/(s + 80) (eq. 7.13), then
discretisation (:func:`discretise`).
"""

from __future__ import annotations

import multiprocessing as mp
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ..errors import CheckFailed, InputError
from . import ss as _ss
from .ss import SS
from .verify import Plant
from .weights import TF, Weights, diag_ss

Y_SCALE = 1e3  # the design works with y in mm



@dataclass
class Augmented:
    """The augmented plant P (Figure 7.4) and its partition sizes."""

    P: SS
    nw: int
    nz: int
    nu: int
    ny: int
    labels_w: list[str]
    labels_z: list[str]

    def parts(self):
        A, B, C, D = self.P.A, self.P.B, self.P.C, self.P.D
        nw, nz = self.nw, self.nz
        return (A, B[:, :nw], B[:, nw:], C[:nz], C[nz:], D[:nz, :nw], D[:nz, nw:],
                D[nz:, :nw], D[nz:, nw:])


def augmented_plant(plant: Plant, weights: Weights, axes: list[str],
                    external_axes: list[str]) -> Augmented:
    """Figure 7.6's augmented plant from ``plant`` (SI) and the weights (diag per axis)."""
    a, e = len(axes), len(external_axes)
    Wu = diag_ss(weights.tfs["unbalance"], a)
    Wn = diag_ss(weights.tfs["noise"], a)
    Ws = diag_ss(weights.tfs["sensor"], a)
    Wr = diag_ss(weights.tfs["rotor"], e)
    Wa = diag_ss(weights.tfs["actuator"], a)
    nG = plant.n
    sizes = [nG] + [w[0].shape[0] for w in (Wu, Wn, Ws, Wr, Wa)]
    off = np.concatenate([[0], np.cumsum(sizes)])
    sl = [slice(off[i], off[i + 1]) for i in range(len(sizes))]
    N = int(off[-1])
    nw, nu = 2 * a, a
    nz, ny = a + e + a, a
    A = np.zeros((N, N))
    B = np.zeros((N, nw + nu))
    C = np.zeros((nz + ny, N))
    D = np.zeros((nz + ny, nw + nu))
    iG, iU, iN, iS, iR, iA = sl
    d1, d2, u = slice(0, a), slice(a, 2 * a), slice(2 * a, 3 * a)
    z1, z2, z3, yy = slice(0, a), slice(a, a + e), slice(a + e, nz), slice(nz, nz + ny)
    # plant driven by the weighted unbalance force and the current
    A[iG, iG] = plant.A
    A[iG, iU] = plant.Bd @ Wu[2]
    B[iG, d1] = plant.Bd @ Wu[3]
    B[iG, u] = plant.Bu
    A[iU, iU] = Wu[0]
    B[iU, d1] = Wu[1]
    A[iN, iN] = Wn[0]
    B[iN, d2] = Wn[1]
    A[iS, iS] = Ws[0]
    A[iS, iG] = Ws[1] @ plant.Crel
    A[iR, iR] = Wr[0]
    A[iR, iG] = Wr[1] @ plant.Cabs
    A[iA, iA] = Wa[0]
    B[iA, u] = Wa[1]
    C[z1, iS] = Ws[2]
    C[z1, iG] = Ws[3] @ plant.Crel
    C[z2, iR] = Wr[2]
    C[z2, iG] = Wr[3] @ plant.Cabs
    C[z3, iA] = Wa[2]
    D[z3, u] = Wa[3]
    C[yy, iG] = plant.Crel
    C[yy, iN] = Wn[2]
    D[yy, d2] = Wn[3]
    return Augmented(SS(A, B, C, D), nw, nz, nu, ny,
                     [f"d1_{x}" for x in axes] + [f"d2_{x}" for x in axes],
                     [f"e1_{x}" for x in axes] + [f"e2_{x}" for x in external_axes]
                     + [f"e3_{x}" for x in axes])


# --------------------------------------------------------------------------------------------
# well-posedness


def _rank_ok(M: np.ndarray, full: int, rtol: float = 1e-9) -> tuple[bool, float]:
    s = np.linalg.svd(M, compute_uv=False)
    if len(s) < full or s[0] == 0:
        return False, 0.0
    ratio = float(s[full - 1] / s[0])
    return ratio > rtol, ratio


def _axis_modes(A: np.ndarray, X: np.ndarray, rows: bool, where: str, tol: float) -> list[complex]:
    """Eigenvalues lam of ``A`` on (or within ``tol`` relative of) the imaginary axis at which
    the PBH matrix [A - lam I; X] (rows=False) or [A - lam I, X] (rows=True) loses rank."""
    lam = np.linalg.eigvals(A)
    scale = max(np.linalg.norm(A, 2), np.linalg.norm(X, 2), 1.0)
    bad = []
    for lm in lam:
        if abs(lm.real) > tol * max(1.0, abs(lm)):
            continue
        Mx = A - lm * np.eye(A.shape[0])
        pbh = np.hstack([Mx, X]) if rows else np.vstack([Mx, X])
        s = np.linalg.svd(pbh, compute_uv=False)
        if s[-1] < 1e-9 * scale:
            bad.append(complex(lm))
    return bad


def _unstable_modes(A: np.ndarray, X: np.ndarray, rows: bool) -> list[complex]:
    lam = np.linalg.eigvals(A)
    scale = max(np.linalg.norm(A, 2), np.linalg.norm(X, 2), 1.0)
    bad = []
    for lm in lam[lam.real >= 0]:
        Mx = A - lm * np.eye(A.shape[0])
        pbh = np.hstack([Mx, X]) if rows else np.vstack([Mx, X])
        if np.linalg.svd(pbh, compute_uv=False)[-1] < 1e-9 * scale:
            bad.append(complex(lm))
    return bad


def invariant_zeros(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Invariant zeros of (A, B, C, D): the finite generalised eigenvalues of the Rosenbrock
    pencil ``[[A, B], [C, D]] - s [[I, 0], [0, 0]]``. A non-square pencil is squared by a
    random orthogonal compression; every candidate is then confirmed by the rank drop of the
    full, uncompressed pencil, so the compression cannot add zeros."""
    n, m = B.shape
    p = C.shape[0]
    S = np.block([[A, B], [C, D]])
    E = np.zeros_like(S)
    E[:n, :n] = np.eye(n)
    rng = np.random.default_rng(0)
    if p > m:  # tall: compress rows
        Q = np.linalg.qr(rng.standard_normal((n + p, n + m)))[0].T
        Ss, Es = Q @ S, Q @ E
    elif p < m:  # wide: compress columns
        Q = np.linalg.qr(rng.standard_normal((n + m, n + p)))[0]
        Ss, Es = S @ Q, E @ Q
    else:
        Ss, Es = S, E
    ev = sla.eig(Ss, Es, right=False)
    ev = ev[np.isfinite(ev)]
    scale = max(np.linalg.norm(S, 2), 1.0)
    keep = []
    for z in ev:
        s = np.linalg.svd(S - z * E, compute_uv=False)
        if s[min(S.shape) - 1] < 1e-8 * scale:
            keep.append(z)
    return np.array(keep, dtype=complex)


def check_well_posed(aug: Augmented, axis_tol: float = 1e-7) -> dict:
    """Raise InputError (exit 2) unless the H-inf problem is regular (sb10fd's A1-A4).

    Checks: D12 full column rank; D21 full row rank; [A - jw I, B2; C1, D12] full column rank
    and [A - jw I, B1; C2, D21] full row rank for all w (no imaginary-axis invariant zeros
    of P12 / P21: with D12 of full column rank the former are the unobservable modes of
    (C1 - D12 D12^+ C1, A - B2 D12^+ C1), found by PBH tests at the eigenvalues on the axis;
    the dual for P21); (A, B2) stabilisable and (C2, A) detectable.
    """
    A, B1, B2, C1, C2, D11, D12, D21, D22 = aug.parts()
    info: dict = {}
    ok, r12 = _rank_ok(D12, D12.shape[1])
    info["D12_rank_ratio"] = r12
    if D12.shape[0] < D12.shape[1] or not ok:
        raise InputError(
            f"D12 (errors from the control input, {D12.shape[0]}x{D12.shape[1]}) is not of full "
            f"column rank (sigma_min/sigma_max = {r12:.2e}): the control effort is not "
            "penalised at high frequency, the problem is singular (sb10fd would fail or hang). "
            "Give weights.actuator a nonzero high-frequency gain (a biproper W_ACT)",
            field="weights.actuator")
    ok, r21 = _rank_ok(D21.T, D21.shape[0])
    info["D21_rank_ratio"] = r21
    if D21.shape[1] < D21.shape[0] or not ok:
        raise InputError(
            f"D21 (measurement from the exogenous inputs, {D21.shape[0]}x{D21.shape[1]}) is "
            f"not of full row rank (sigma_min/sigma_max = {r21:.2e}): noise-free measurements "
            "make the problem singular. Give weights.noise a nonzero high-frequency gain",
            field="weights.noise")
    if np.any(D22 != 0):
        raise InputError("D22 is nonzero (the plant must be strictly proper)")
    P12inv = np.linalg.pinv(D12)
    zA = _axis_modes(A - B2 @ P12inv @ C1, C1 - D12 @ P12inv @ C1, rows=False,
                     where="P12", tol=axis_tol)
    if zA:
        raise InputError(
            "P12 (errors from the control input) has invariant zeros on the imaginary axis at "
            + ", ".join(f"{z:.4g}" for z in zA) + " rad/s: a weight on e1/e2/e3 vanishes "
            "where the plant cannot act, or a weight has a pole/zero on the axis; the "
            "H-inf problem is not regular", field="weights")
    P21inv = np.linalg.pinv(D21)
    zB = _axis_modes(A - B1 @ P21inv @ C2, B1 - B1 @ P21inv @ D21, rows=True,
                     where="P21", tol=axis_tol)
    if zB:
        raise InputError(
            "P21 (measurement from the disturbances) has invariant zeros on the imaginary axis "
            "at " + ", ".join(f"{z:.4g}" for z in zB) + " rad/s: the disturbance and noise "
            "weights vanish together there (e.g. W_NOISE with a zero where W_UNBAL has one); "
            "the H-inf problem is not regular", field="weights")
    bad = _unstable_modes(A, B2, rows=True)
    if bad:
        raise InputError("(A, B2) is not stabilisable: unstable modes " +
                         ", ".join(f"{z:.4g}" for z in bad) + " cannot be moved by u "
                         "(an unstable weight?)", field="weights")
    bad = _unstable_modes(A, C2.T.T, rows=False)
    if bad:
        raise InputError("(C2, A) is not detectable: unstable modes " +
                         ", ".join(f"{z:.4g}" for z in bad) + " are not seen by y",
                         field="weights")
    info["jw_zeros_P12"] = 0
    info["jw_zeros_P21"] = 0
    return info


# --------------------------------------------------------------------------------------------
# closed loop, norms, bisection


def lft(aug: Augmented, K: SS) -> SS:
    """Lower LFT F_l(P, K) with u = K y (:func:`rotorcli.control.ss.lft`, python-control's
    ``StateSpace.lft``, whose convention F_l = P11 + P12 K (I - P22 K)^-1 P21 is this
    package's positive feedback)."""
    if np.any(aug.P.D[aug.nz:, aug.nw:] != 0):
        raise ValueError("lft needs D22 = 0")
    return _ss.lft(aug.P, K, nu=aug.nu, ny=aug.ny)


def hinf_norm(sys: SS, sweep: int = 400) -> float:
    """H-inf norm of a stable continuous system: SLICOT ab13dd, cross-checked (and bounded
    below) by the largest singular value on a frequency sweep that includes the pole
    frequencies. inf if unstable."""
    lam = sys.poles()
    if sys.n and np.max(lam.real) >= 0:
        return float("inf")
    return _checked_norm(sys, lam, _ab13dd(sys), sweep)


def ab13dd_norm(sys: SS, sweep: int = 400) -> float:
    """H-inf norm of a stable continuous system by SLICOT ab13dd alone, inf if unstable;
    :func:`hinf_norm` (with its sweep) only where ab13dd fails. The sweep bounds the norm
    below, so it can only raise ab13dd's value: this is :func:`hinf_norm` whenever ab13dd
    is right (on the bundled designs the sweep stays 5e-6 to 2e-4 below it), at less than
    half the cost on the design plant."""
    lam = sys.poles()
    if sys.n and np.max(lam.real) >= 0:
        return float("inf")
    val = _ab13dd(sys)
    if sys.n and np.isfinite(val) and val > 0:
        return float(val)
    return _checked_norm(sys, lam, val, sweep)


def _ab13dd(sys: SS) -> float:
    """SLICOT ab13dd's H-inf norm of the stable ``sys``; 0 if it fails (or no states)."""
    import slycot

    n, m, p = sys.n, sys.B.shape[1], sys.C.shape[0]
    val = 0.0
    if n:
        try:
            val, _ = slycot.ab13dd("C", "I", "S", "D", n, m, p, sys.A, np.eye(n), sys.B,
                                   sys.C, sys.D)
        except Exception:  # noqa: BLE001 - fall back on the sweep
            val = 0.0
    return val


def _checked_norm(sys: SS, lam: np.ndarray, val: float, sweep: int) -> float:
    """max(``val``, the largest singular value on the sweep and at DC) of the stable
    ``sys`` with poles ``lam``."""
    n = sys.n
    wmax = max(10 * float(np.abs(lam).max()) if n else 1.0, 1.0)
    w = np.concatenate([np.logspace(-2, np.log10(wmax), sweep), np.abs(lam.imag)])
    from .verify import ss_frf

    H = ss_frf(sys.A, sys.B, sys.C, sys.D, 1j * w)
    sv = np.linalg.svd(H, compute_uv=False)[:, 0].max()
    sv0 = np.linalg.svd(sys.dcgain(), compute_uv=False)[0] if n else 0.0
    return float(max(val, sv, sv0))


def confirmed_norm(sys: SS, known: float, sweep: int = 400) -> float:
    """:func:`hinf_norm` of the stable ``sys`` when SLICOT ab13dd's norm ``known`` of it,
    or of a similar realisation (the same loop on the scaled plant, :func:`scale_plant`:
    equal norms, to rounding), was already computed: max(``known``, the sweep); inf if
    unstable. One ab13dd call fewer than :func:`hinf_norm` (the sweep's cross-check is
    the same)."""
    lam = sys.poles()
    if sys.n and np.max(lam.real) >= 0:
        return float("inf")
    return _checked_norm(sys, lam, known, sweep)


#: relative margin by which a gamma must lie below :func:`parrott_bound` to be counted as
#: failed without an sb10fd call (far above the bound's rounding error, ~1e-14 here)
FLOOR_SLACK = 1e-6


def parrott_bound(aug: Augmented, points: int = 60, refine: int = 41, top: int = 3
                  ) -> float:
    """A lower bound on the closed-loop H-inf norm that any controller achieves on
    ``aug``: at every frequency the closed loop is P11 + P12 Q P21 for some matrix Q
    (Q = K (I - P22 K)^-1 at s = j w), and by Parrott's theorem no Q takes its largest
    singular value below max(sigma(U^H P11), sigma(P11 V)), U (V) an orthonormal basis
    of the complement of the range of P12 (of the row space of P21). Evaluated at the
    plant's pole frequencies and ``points`` log-spaced ones (1e-2 to 10 x the largest
    |pole| rad/s), then on ``refine`` points within +-5 % of the ``top`` largest values;
    the sup over any set of frequencies is a lower bound of the norm. Cost: one
    frequency response of P (a few ms on the 54-state design plant)."""
    from .verify import ss_frf

    P = aug.P
    lam = np.linalg.eigvals(P.A) if P.n else np.zeros(0, complex)
    wmax = max(10 * float(np.abs(lam).max()) if P.n else 1.0, 1.0)
    w = np.unique(np.concatenate([np.logspace(-2, np.log10(wmax), points),
                                  np.abs(lam.imag[lam.imag > 0])]))
    nz, nw = aug.nz, aug.nw

    def values(ws: np.ndarray) -> np.ndarray:
        Hf = ss_frf(P.A, P.B, P.C, P.D, 1j * ws)
        P11, P12, P21 = Hf[:, :nz, :nw], Hf[:, :nz, nw:], Hf[:, nz:, :nw]
        U = np.linalg.svd(P12)[0][:, :, aug.nu:]  # (f, nz, nz - nu), orthogonal to P12
        Vh = np.linalg.svd(P21)[2][:, aug.ny:, :]  # (f, nw - ny, nw), orthogonal to P21'
        out = np.zeros(len(ws))
        if U.shape[2]:
            out = np.linalg.svd(np.conj(np.swapaxes(U, 1, 2)) @ P11, compute_uv=False)[:, 0]
        if Vh.shape[1]:
            out = np.maximum(out, np.linalg.svd(P11 @ np.conj(np.swapaxes(Vh, 1, 2)),
                                                compute_uv=False)[:, 0])
        return out

    v = values(w)
    near = w[np.argsort(v)[-top:]]
    w2 = (near[:, None] * (1 + 0.05 * np.linspace(-1, 1, refine))[None]).ravel()
    return float(max(v.max(), values(w2).max()))


def _sb10fd(aug: Augmented, gamma: float) -> SS | None:
    import slycot
    from slycot.exceptions import SlycotArithmeticError, SlycotParameterError

    P = aug.P
    try:
        Ak, Bk, Ck, Dk, _ = slycot.sb10fd(P.n, aug.nw + aug.nu, aug.nz + aug.ny, aug.nu,
                                          aug.ny, gamma, P.A, P.B, P.C, P.D)
    except (SlycotArithmeticError, SlycotParameterError, ValueError, ArithmeticError):
        return None
    K = SS(np.asarray(Ak), np.asarray(Bk), np.asarray(Ck), np.asarray(Dk))
    if not all(np.all(np.isfinite(x)) for x in (K.A, K.B, K.C, K.D)):
        return None
    return K


@dataclass
class Bisection:
    K: SS
    gamma: float  # achieved closed-loop H-inf norm
    gamma_requested: float
    lower: float  # largest gamma found infeasible (or not met, or below ``floor``)
    history: list[tuple[float, float]] = field(default_factory=list)  # (requested, achieved)
    seconds: float = 0.0
    floor: float = float("nan")  # the lower bound given (:func:`parrott_bound`), nan if none
    skipped: list[float] = field(default_factory=list)  # gammas counted failed by ``floor``


def bisect_gamma(aug: Augmented, rtol: float = 1e-2, accept: float = 1e-3,
                 gamma0: float = 1.0, max_iter: int = 60, swept: bool = True,
                 floor: float | None = None) -> Bisection:
    """Gamma bisection over sb10fd; a gamma is kept only when the achieved closed-loop norm
    is <= gamma (1 + accept). Stops when upper/lower < 1 + rtol. Raises CheckFailed if no
    gamma up to 1e12 works. ``swept``: each achieved norm by :func:`hinf_norm` (ab13dd and
    the sweep), else by :func:`ab13dd_norm` (then the caller confirms the result with
    :func:`hinf_norm`, as :func:`bisect_and_back_off` does). ``floor``: a lower bound of
    every achievable norm (:func:`parrott_bound`); a gamma with gamma (1 + accept) below it
    (by :data:`FLOOR_SLACK`) would be refused whatever sb10fd returned, so it is counted
    as failed without the call (``Bisection.skipped``): the same gammas are tried, the
    same controllers kept, as without it."""
    t0 = time.perf_counter()
    hist: list[tuple[float, float]] = []
    skipped: list[float] = []
    norm = hinf_norm if swept else ab13dd_norm
    cut = float("-inf") if floor is None else float(floor) * (1 - FLOOR_SLACK)

    def attempt(g: float) -> tuple[SS | None, float]:
        if g * (1 + accept) < cut:
            skipped.append(float(g))
            return None, float("inf")
        K = _sb10fd(aug, g)
        if K is None:
            hist.append((g, float("nan")))
            return None, float("inf")
        nrm = norm(lft(aug, K))
        hist.append((g, nrm))
        return (K, nrm) if nrm <= g * (1 + accept) else (None, nrm)

    best: tuple[SS, float, float] | None = None
    g = gamma0
    lo = 0.0
    for _ in range(max_iter):
        K, nrm = attempt(g)
        if K is not None:
            best = (K, nrm, g)
            break
        lo = g
        g *= 10.0
        if g > 1e12:
            break
    if best is None:
        raise CheckFailed("H-inf synthesis found no admissible controller for gamma up to "
                          f"1e12 (tries: {hist[-5:]})")
    if lo == 0.0:  # search downwards for a failing gamma
        g = best[1] / 10.0
        for _ in range(max_iter):
            K, nrm = attempt(g)
            if K is None:
                lo = g
                break
            best = (K, nrm, g)
            g = nrm / 10.0
            if g < 1e-12:
                lo = g
                break
    hi = best[1]
    for _ in range(max_iter):
        if hi <= lo * (1 + rtol):
            break
        g = np.sqrt(lo * hi)
        K, nrm = attempt(g)
        if K is not None:
            best = (K, nrm, g)
            hi = min(hi, nrm)
        else:
            lo = g
    return Bisection(best[0], best[1], best[2], lo, hist, time.perf_counter() - t0,
                     float("nan") if floor is None else float(floor), skipped)


@dataclass
class Design:
    """The bisection's result and the controller chosen from it (:func:`design_at_backoff`).

    ``K``: the controller of the unscaled plant (the backed-off one if that worked, else
    the bisection's best); ``gamma_opt``: the achieved closed-loop H-inf norm of the best,
    unscaled plant; ``gamma``: that of ``K``; ``target``: the backed-off gamma asked of
    sb10fd (nan without back-off); ``backoff_norm``: the achieved norm of its controller on
    the scaled plant (inf if sb10fd failed, nan without back-off); ``backed_off``: whether
    ``K`` is the backed-off controller."""

    bisection: Bisection
    K: SS
    gamma_opt: float
    gamma: float
    target: float = float("nan")
    backoff_norm: float = float("nan")
    backed_off: bool = False


def design_at_backoff(bis: Bisection, scaled: Augmented, aug: Augmented, backoff: float,
                      y_scale: float = Y_SCALE, gamma_opt: float | None = None) -> Design:
    """From the bisection ``bis`` on the ``scaled`` plant (:func:`scale_plant` of ``aug``):
    the best controller unscaled and its norm on ``aug`` (``gamma_opt`` if already
    computed), then, if ``backoff`` > 0, sb10fd at gamma = (1 + backoff) x that norm, kept
    when its achieved norm on the scaled plant is within 1e-3 of the target (a near-optimal
    H-inf controller is fragile). That norm is ab13dd's (:func:`ab13dd_norm`), confirmed by
    the sweep on ``aug`` (:func:`confirmed_norm`: the reported norm, which the sweep may
    only raise): kept only if that is within the same bound too (to 1e-9: the scaled and
    unscaled loops' norms differ by rounding)."""
    K = unscale_controller(bis.K, y_scale)
    gamma = hinf_norm(lft(aug, K)) if gamma_opt is None else gamma_opt
    out = Design(bis, K, gamma, gamma)
    if backoff > 0:
        out.target = gamma * (1 + backoff)
        bound = out.target * (1 + 1e-3)
        Kb = _sb10fd(scaled, out.target)
        out.backoff_norm = ab13dd_norm(lft(scaled, Kb)) if Kb is not None else float("inf")
        if Kb is not None and out.backoff_norm <= bound:
            Ku = unscale_controller(Kb, y_scale)
            g_b = confirmed_norm(lft(aug, Ku), out.backoff_norm)
            if g_b <= bound * (1 + CONFIRM_RTOL):
                out.K, out.gamma, out.backed_off = Ku, g_b, True
            else:  # the sweep found more than ab13dd: not kept
                out.backoff_norm = g_b
    return out


#: relative slack of a norm confirmed on the unscaled plant against a bound met on the
#: scaled one (the two loops are similar: their norms differ by rounding, ~1e-13 here)
CONFIRM_RTOL = 1e-9


def bisect_and_back_off(scaled: Augmented, aug: Augmented, rtol: float = 1e-2,
                        accept: float = 1e-3, backoff: float = 0.1) -> Design:
    """:func:`bisect_gamma` on ``scaled`` with ab13dd's norms (``swept=False``) and the
    floor :func:`parrott_bound` (the gammas below it are not asked of sb10fd), its best
    controller's norm on ``aug`` by :func:`hinf_norm` (the reported ``gamma_opt``, which
    sets the back-off's target: computed on ``aug`` itself, since a rounding-level change of
    the target changes the backed-off controller at the 1e-11 level), then
    :func:`design_at_backoff`. If the sweep raised that norm above ab13dd's (ab13dd fell
    short on the best controller), the bisection is repeated with the swept norm at every
    step (``swept=True``, the slower original). The sweep only guards ab13dd: where ab13dd
    is right, the gammas tried, the controllers and the norms are the same as with
    ``swept=True`` (a shortfall on a controller the bisection later improved on is not
    looked for: it could change the gammas tried, not the validity of the result)."""
    floor = _floor(scaled)
    bis = bisect_gamma(scaled, rtol, accept, swept=False, floor=floor)
    gamma = hinf_norm(lft(aug, unscale_controller(bis.K)))
    if gamma > bis.gamma * (1 + CONFIRM_RTOL):
        t = bis.seconds
        bis = bisect_gamma(scaled, rtol, accept, swept=True, floor=floor)
        bis.seconds += t
        gamma = None
    return design_at_backoff(bis, scaled, aug, backoff, gamma_opt=gamma)


def _floor(aug: Augmented) -> float | None:
    """:func:`parrott_bound` of ``aug`` if it is a finite number, else None (no floor: the
    bound only saves sb10fd calls, so a failed evaluation costs only them)."""
    try:
        with np.errstate(all="ignore"):
            val = parrott_bound(aug)
    except (np.linalg.LinAlgError, ValueError, FloatingPointError):
        return None
    return val if np.isfinite(val) else None


def _bisect_and_back_off(scaled: Augmented, aug: Augmented, rtol: float, accept: float,
                         backoff: float, then=None, early=None):
    """:func:`bisect_and_back_off`; with ``then`` and ``early`` (callables; :class:`LimitedJob`
    with ``early=True`` gives ``early``): the design is handed to ``early`` at once (to
    the parent), then the result is ``then(design)`` (None if that raised: optional work
    does not fail the design)."""
    des = bisect_and_back_off(scaled, aug, rtol, accept, backoff)
    if then is None or early is None:
        return des
    early(des)
    try:
        return then(des)
    except Exception:  # noqa: BLE001 - the parent does that work itself then
        return None


def _child(conn, fn, args: tuple, early: bool = False) -> None:
    """Run ``fn(*args)`` (with ``early=``, a callable sending its argument to the parent at
    once, if ``early``) and send ("ok", value, s) or ("error", exc, s); ("early", value, s)
    messages come first."""
    import signal

    # the parent's handler (rotorcli.artifacts: raise Interrupted) is not for the child: the
    # parent ends it with SIGTERM at the time limit, and it has nothing to clean up
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    t0 = time.monotonic()
    try:
        if early:
            value = fn(*args, early=lambda v: conn.send(("early", v, time.monotonic() - t0)))
        else:
            value = fn(*args)
        conn.send(("ok", value, time.monotonic() - t0))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        conn.send(("error", exc, time.monotonic() - t0))
    finally:
        conn.close()


def synthesise(aug: Augmented, rtol: float = 1e-2, accept: float = 1e-3,
               timeout_s: float = 120.0, while_waiting=None) -> Bisection:
    """:func:`bisect_gamma` in a child process (:func:`run_limited`); CheckFailed if it
    takes over ``timeout_s``."""
    return run_limited(bisect_gamma, (aug, rtol, accept), timeout_s, while_waiting)


def synthesise_design(scaled: Augmented, aug: Augmented, backoff: float,
                      rtol: float = 1e-2, accept: float = 1e-3, timeout_s: float = 120.0,
                      while_waiting=None):
    """:func:`bisect_gamma` on ``scaled`` and :func:`design_at_backoff` in a child process
    (:func:`run_limited`: the time limit covers the back-off's sb10fd call too): the
    :class:`Design`."""
    return start_design(scaled, aug, backoff, rtol, accept, timeout_s).wait(while_waiting)


def run_limited(fn, args: tuple, timeout_s: float = 120.0, while_waiting=None):
    """``fn(*args)`` in a child process (:class:`LimitedJob`); its result (pickled back),
    its error re-raised here, CheckFailed if it takes over ``timeout_s`` s or dies.
    ``while_waiting``: run in this process while the child works (:meth:`LimitedJob.wait`)."""
    return LimitedJob(fn, args, timeout_s).wait(while_waiting)


class LimitedJob:
    """``fn(*args)`` started in a child process with a time limit of ``timeout_s`` s from
    now; :meth:`wait` for its result, :meth:`cancel` to stop it.

    The child is forked where the platform can (Linux: no re-import, about a millisecond)
    and spawned elsewhere (then ``fn`` and ``args`` must pickle). A process, not a thread:
    SLICOT's routines can hang inside one Fortran call, which only the end of a process
    stops (a thread cannot be stopped, and slycot's wrappers never release the GIL, so a
    thread would not even run beside the parent)."""

    def __init__(self, fn, args: tuple, timeout_s: float = 120.0, early: bool = False
                 ) -> None:
        try:
            ctx = mp.get_context("fork")
        except ValueError:
            ctx = mp.get_context("spawn")
        self.timeout_s = timeout_s
        self._parent, child = ctx.Pipe(duplex=False)
        _widen_pipe(child)
        self._proc = ctx.Process(target=_child, args=(child, fn, args, early), daemon=True)
        self._t0 = time.monotonic()
        self._proc.start()
        child.close()

    def wait(self, while_waiting=None):
        """The child's result (its error re-raised here); CheckFailed past the time limit
        (counted from the start) or if the child died. ``while_waiting``: a callable run
        in this process first (work that does not need the result, on the other core);
        if it raises, the child is stopped and the error propagates; a hung child is
        noticed when it returns. A result the child took longer than the limit to reach
        (it finished while ``while_waiting`` ran) counts as past the limit. Ends the
        child, but after an early message (``early=True``: the child's first result, sent
        while it goes on): then the child runs on and the next :meth:`wait` gives its final
        result (the same time limit, counted from the start)."""
        proc, parent = self._proc, self._parent
        done = keep = False
        late = CheckFailed(f"H-inf synthesis did not finish within {self.timeout_s:g} s; the "
                           "problem may be badly scaled or nearly singular (check the "
                           "weights)")
        try:
            if while_waiting is not None:
                while_waiting()
            left = self.timeout_s - (time.monotonic() - self._t0)
            if not parent.poll(max(0.0, left)):
                raise late
            status, value, took = parent.recv()
            done = status != "early"
            if took > self.timeout_s:
                raise late
            keep = not done
        except EOFError:
            raise CheckFailed("the H-inf synthesis process died (exit code "
                              f"{proc.exitcode})") from None
        finally:
            if done:  # it has sent its result and is exiting: let it
                proc.join(5)
            if not keep:
                self.cancel()
        if status == "error":
            raise value
        return value

    def cancel(self) -> None:
        """Stop the child (if it still runs) and release the pipe."""
        if self._proc.is_alive():
            self._proc.terminate()
        self._proc.join(5)
        self._parent.close()


def start_design(scaled: Augmented, aug: Augmented, backoff: float, rtol: float = 1e-2,
                 accept: float = 1e-3, timeout_s: float = 120.0, then=None) -> LimitedJob:
    """:func:`synthesise_design` started, not waited for: its :class:`LimitedJob`. With
    ``then`` (a callable of the design, run in the child once the design is done; a forked
    child only): the job's first :meth:`LimitedJob.wait` gives the design as soon as it is
    done, the second ``then(design)`` (None if it raised), while this process goes on."""
    return LimitedJob(_bisect_and_back_off, (scaled, aug, rtol, accept, backoff, then),
                      timeout_s, early=then is not None)


def _widen_pipe(conn, size: int = 1 << 20) -> None:
    """Let the pipe of ``conn`` hold ``size`` bytes (Linux F_SETPIPE_SZ; elsewhere, or if
    refused, it stays as it is): a child's early message (a design, ~0.1 MB) is then written
    without waiting for the parent to read it, so the child goes on with its work at once."""
    try:
        import fcntl

        fcntl.fcntl(conn.fileno(), getattr(fcntl, "F_SETPIPE_SZ", 1031), size)
    except (ImportError, OSError, ValueError, AttributeError):
        pass


def scale_plant(aug: Augmented, y_scale: float = Y_SCALE) -> tuple[Augmented, np.ndarray]:
    """Measurements scaled by ``y_scale`` (m -> mm) and the states balanced (SLICOT tb01id).
    Returns the scaled plant and the state scaling; the controller of the scaled plant maps
    y_s = y_scale y to u, so K = K_s diag(y_scale) (see :func:`unscale_controller`)."""
    import slycot

    P = aug.P
    C = P.C.copy()
    D = P.D.copy()
    C[aug.nz:] *= y_scale
    D[aug.nz:] *= y_scale
    try:
        _, A, B, C, sc = slycot.tb01id(P.n, P.B.shape[1], P.C.shape[0], 0.0, P.A.copy(),
                                       P.B.copy(), C, job="A")
    except Exception:  # noqa: BLE001 - balancing is only an aid
        A, B, sc = P.A, P.B, np.ones(P.n)
    return Augmented(SS(A, B, C, D), aug.nw, aug.nz, aug.nu, aug.ny, aug.labels_w,
                     aug.labels_z), np.asarray(sc)


def unscale_controller(K: SS, y_scale: float = Y_SCALE) -> SS:
    return SS(K.A, K.B * y_scale, K.C, K.D * y_scale)


# --------------------------------------------------------------------------------------------
# post-processing


def freqsep(K: SS, wc: float) -> tuple[SS, SS, dict]:
    """Slow/fast decomposition K = K_slow + K_fast about |pole| = ``wc`` rad/s.

    Ordered real Schur form (slow poles first), then the Sylvester equation
    ``A11 X - X A22 + A12 = 0`` block-diagonalises it. The returned slow part carries
    ``D + dcgain(K_fast)`` so the steady-state gain is kept (the fast part's own D is that
    total's complement: ``K_fast`` here has D = -C2 A22^-1 B2 removed, i.e. it is zero at DC).
    """
    n = K.n
    if n == 0:
        return K, SS(np.zeros((0, 0)), np.zeros((0, K.B.shape[1])),
                     np.zeros((K.C.shape[0], 0)), np.zeros_like(K.D)), {"removed": 0}
    T, Z, k = sla.schur(K.A, output="real", sort=lambda re, im: np.hypot(re, im) < wc)
    A11, A12, A22 = T[:k, :k], T[:k, k:], T[k:, k:]
    X = sla.solve_sylvester(A11, -A22, -A12) if 0 < k < n else np.zeros((k, n - k))
    Bz = Z.T @ K.B
    Cz = K.C @ Z
    B1 = Bz[:k] - X @ Bz[k:]
    B2 = Bz[k:]
    C1 = Cz[:, :k]
    C2 = Cz[:, :k] @ X + Cz[:, k:]
    fast_poles = np.linalg.eigvals(A22) if n - k else np.zeros(0, complex)
    info = {"removed": int(n - k), "kept": int(k),
            "fast_poles_rad_s": fast_poles,
            "fast_unstable": int(np.sum(fast_poles.real >= 0)),
            "sylvester_norm": float(np.linalg.norm(X)) if X.size else 0.0}
    if n - k:
        g_fast = -C2 @ np.linalg.solve(A22, B2)
    else:
        g_fast = np.zeros_like(K.D)
    slow = SS(A11, B1, C1, K.D + g_fast)
    fast = SS(A22, B2, C2, -g_fast)
    return slow, fast, info


def series_siso(K: SS, tf: TF) -> SS:
    """``tf(s) I K(s)``: the SISO filter applied to each controller output (eq. 7.13)."""
    Af, Bf, Cf, Df = diag_ss(tf, K.C.shape[0])
    A = np.block([[K.A, np.zeros((K.n, Af.shape[0]))], [Bf @ K.C, Af]])
    B = np.vstack([K.B, Bf @ K.D])
    C = np.hstack([Df @ K.C, Cf])
    return SS(A, B, C, Df @ K.D)


def discretise(K: SS, dt: float, method: str = "tustin") -> SS:
    """Discrete controller at sample time ``dt`` s (``tustin`` or ``zoh``), by
    :func:`rotorcli.control.ss.c2d` (python-control's ``c2d``)."""
    if method not in ("tustin", "zoh"):
        raise InputError(f"{method!r}: expected tustin or zoh", field="--discretisation")
    if K.n == 0:
        return SS(K.A, K.B, K.C, K.D, dt, inputs=K.input_labels, outputs=K.output_labels)
    return _ss.c2d(K, dt, method=method)


# --------------------------------------------------------------------------------------------
# singular values of the weighted channels (MATLAB-style sigma plots)

#: (error block, its weight, unit) and (exogenous block, its weight, unit) of Figure 7.6
SIGMA_Z = (("e1", "sensor", "m (relative)"), ("e2", "rotor", "m (absolute)"),
           ("e3", "actuator", "A"))
SIGMA_W = (("d1", "unbalance", "N"), ("d2", "noise", "m"))


def channel_sigma(aug: Augmented, K: SS, weights: Weights, gamma: float,
                  freqs_hz: np.ndarray) -> dict:
    """Largest singular value of each unweighted closed-loop channel z <- w of Figure 7.6
    with controller ``K`` on the design plant, and the bound the design imposes on it,
    gamma / (|W_z(jw)| |W_w(jw)|) (the weights are scalar x I, so sigma(W_z T W_w) =
    |W_z| |W_w| sigma(T)). Returns {"e1_d1": (sigma (f,), bound (f,), label), ...}."""
    return sigma_bounds(channel_sigma_parts(aug, K, weights, freqs_hz), gamma)


def sigma_bounds(parts: dict, gamma: float) -> dict:
    """:func:`channel_sigma` from :func:`channel_sigma_parts`' ``parts`` and ``gamma``:
    each bound gamma / scale (the same arithmetic as in one piece, so the same values bit
    for bit)."""
    out = {}
    for k, (sv, scale, label) in parts.items():
        with np.errstate(divide="ignore", invalid="ignore"):
            out[k] = (sv, gamma / scale, label)
    return out


def channel_sigma_parts(aug: Augmented, K: SS, weights: Weights, freqs_hz: np.ndarray
                        ) -> dict:
    """The part of :func:`channel_sigma` that needs no gamma (so that the synthesis child
    can compute it while this process computes the norm): {"e1_d1": (sigma (f,), scale
    (f,) = |W_z(jw)| |W_w(jw)|, label), ...}."""
    from .verify import ss_frf

    cl = lft(aug, K)
    w = 2 * np.pi * np.asarray(freqs_hz, float)
    H = ss_frf(cl.A, cl.B, cl.C, cl.D, 1j * w)
    a = aug.nu
    e = aug.nz - 2 * a
    zsl = {"e1": slice(0, a), "e2": slice(a, a + e), "e3": slice(a + e, aug.nz)}
    wsl = {"d1": slice(0, a), "d2": slice(a, 2 * a)}
    out = {}
    for z, wz, uz in SIGMA_Z:
        for d, wd, ud in SIGMA_W:
            blk = H[:, zsl[z], wsl[d]]
            sv = np.linalg.svd(blk, compute_uv=False)[:, 0]
            scale = np.abs(weights.tfs[wz](1j * w)) * np.abs(weights.tfs[wd](1j * w))
            with np.errstate(divide="ignore", invalid="ignore"):
                out[f"{z}_{d}"] = (sv / scale, scale, f"{z} ({wz}) <- {d} ({wd}), {uz}/{ud}")
    return out
