"""Stage `identify`: fit physical parameters of the model to PRBS test records (Section 6.3).

The test system of eq. 6.18-6.19 is linear in the factors theta (see
:mod:`rotorcli.identify_params`)::

    K(theta) = K0 + sum_i (theta_i - 1) dK_i,  C(theta) = C0 + sum_i (theta_i - 1) dC_i,
    kn(theta), ki(theta) per bearing axis,
    M q'' + C q' + (K - Bf diag(kn) Bf^T) q = Bf diag(ki) i                     (eq. 3.18)

It is simulated on a fixed modal basis (undamped modes of the stage's starting model up to
``basis_max_hz`` plus the static deflections under the bearing forces, Rayleigh-Ritz; the
deltas are projected once per stage) and fitted by bounded nonlinear least squares
(``scipy.optimize.least_squares``) to the internal and external sensors together:

- frequency stages: H1 FRFs (Welch, Hann, 50 % overlap) of the measured and the simulated
  outputs to the recorded currents, log-magnitude error with the bin's noise floor added
  to both, log((|H_sim| + sigma_H) / (|H| + sigma_H)), plus (weighted) phase error,
  weighted by each bin's signal-to-noise ratio |H| / sigma_H (the floor keeps a bin of an
  entry the model has as exactly zero, e.g. x to y at rest, from dominating the cost with
  log(1e-12): it pulled a nominal fit 10-20 % off). The simulated FRF goes through the same
  estimator so that leakage biases both alike; the window's smoothing widens the basin of
  convergence that the time-domain output error of lightly damped modes lacks;
- time stages: output error (ZOH discretisation at the record's rate, exact convolution
  with the discrete impulse response from rest), each channel normalised by its RMS.

Each stage bounds every free factor to +-``stage_width`` about its previous value (inside
the factor's absolute bounds); a factor that ends on a stage bound and may ``widen`` gets
``widen_factor`` x the width in the next stage, and time stages are repeated (up to
``max_extra_stages``) while that happens.

With ``freeze_unidentifiable``, after the first time stage (at a fitted point, so that
s^2 is close to the noise level) the factors these records cannot determine are fixed at
their current values for the remaining stages and reported as not identifiable
(:func:`unidentifiable`: a pair with |r| > ``unidentifiable_correlation`` keeps its better
determined member; then relative standard errors above ``unidentifiable_stderr`` go).

Small-signal factors: the linear test system fitted to records of a nonlinear bearing
(eq. 5.9) finds the describing-function kn, ki at the test amplitude, not the tangent values
of eq. 5.12 that control design needs. With ``small_signal`` (default) the reported factors
are the fitted ones less their first-order nonlinearity shift (:func:`nonlinearity_shift`,
from the fitted model's own gap displacements; on the thesis rig at 0.02 A it reproduces the
noise-free fit's kn bias within 10 %, +2.0 to +3.3e-4), and ``NONLINEARITY_SHIFT_UNCERTAINTY``
x the shift enters the standard error in quadrature; without it the fitted factors are
reported and the whole shift enters the standard error.

Standard errors: from the final time-domain Jacobian, cov = s^2 (J^T J)^-1 with
s^2 = |r|^2 / (m - p) (free factors conditional on the frozen ones), plus the nonlinearity
part above. Not used: a sandwich or an effective-sample-count (N / tau) correction, because
the time residual of these records is white (integrated autocorrelation time 0.7-1.2
samples, Newey-West ratios 0.7-1.5): the model error is a deterministic bias of the factors,
not a coloured noise. Calibration (tests/test_identify.py): over noise realisations on a
nominal truth the moves divided by these standard errors have RMS 0.4-1.0 per factor.

PRBS records at a rate that the PRBS clock does not divide (5 kHz, 400 Hz clock): the
current switches between samples (:func:`prbs_edges`) and :func:`simulate` integrates the
step at its true time instead of the next sample's.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg as sla
from scipy.optimize import least_squares
from scipy.signal import lfilter

from .config import Rig
from .errors import CheckFailed, InputError
from .fe.assembly import PHI, THETA, Model, X, Y, assemble
from .fe.modal import member_modes
from .identify_params import ParamsFile, check_against
from .normalise import RECORD_FLOOR, channel_scale
from .records import Record, check_axes
from .sim.bearing import cubic_force

TWO_PI = 2.0 * np.pi
CORRELATED = 0.9  # |r| above which a pair of parameters is flagged
NONLINEARITY_SHIFT_UNCERTAINTY = 0.2  # relative uncertainty of the first-order shift
MIN_SNR, MAX_SNR = 3.0, 30.0  # FRF bins below MIN_SNR are left out; weights capped at MAX
Progress = Callable[[str, int, int], None]


def _noop(stage: str, i: int, n: int) -> None:
    pass


# ------------------------------------------------------------------------------------------
# the parametrised system (eq. 6.18-6.19)
@dataclass
class ParamSystem:
    """Full-order matrices and the delta patterns of each factor. n DOFs, a axes, P params.

    M, K0, C0 (n, n) SI with the active couplings and no bearings; Bf (n, a); kn0, ki0 (a,)
    N/m, N/A; Cy (ny, n) output rows [internal; external] m; dK, dC (P, n, n); dkn, dki
    (P, a) (nominal contribution of each factor: the change per unit change of theta);
    bandwidth_hz, delay_s: the model's current actuator (demand -> coil current), e.g. found
    by `rotor diagnose`.
    """

    names: list[str]
    kinds: list[str]
    M: np.ndarray
    K0: np.ndarray
    C0: np.ndarray
    Bf: np.ndarray
    kn0: np.ndarray
    ki0: np.ndarray
    Cy: np.ndarray
    dK: np.ndarray
    dC: np.ndarray
    dkn: np.ndarray
    dki: np.ndarray
    output_labels: list[str]
    bandwidth_hz: float | None = None  # the model's current actuator (None / 0: ideal)
    delay_s: float = 0.0

    def matrices(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                   np.ndarray]:
        """(K (n, n) without bearings, C (n, n), kn (a,), ki (a,)) at factors ``theta``."""
        d = np.asarray(theta, float) - 1.0
        K = self.K0 + np.tensordot(d, self.dK, 1)
        C = self.C0 + np.tensordot(d, self.dC, 1)
        return K, C, self.kn0 + d @ self.dkn, self.ki0 + d @ self.dki

    def stiffness(self, theta: np.ndarray) -> np.ndarray:
        """Total stiffness K - Bf diag(kn) Bf^T (n, n), N/m."""
        K, _, kn, _ = self.matrices(theta)
        return K - (self.Bf * kn) @ self.Bf.T


def _plane_dofs(n: int, plane: str) -> np.ndarray:
    idx = np.arange(n)
    a, b = (X, PHI) if plane == "x" else (Y, THETA)
    return (idx % 4 == a) | (idx % 4 == b)


def param_system(model: Model, rig: Rig, params: ParamsFile) -> ParamSystem:
    """Delta patterns of ``params`` on ``model`` (whose rig description is ``rig``)."""
    check_against(params, rig, list(model.axes))
    n, a = model.n_dof, len(model.axes)
    P = len(params.parameters)
    dK, dC = np.zeros((P, n, n)), np.zeros((P, n, n))
    dkn, dki = np.zeros((P, a)), np.zeros((P, a))
    supports = {s.name: s for s in rig.supports if s.name}
    C_base = None
    for i, p in enumerate(params.parameters):
        if p.kind in ("bearing_kn", "bearing_ki"):
            for ax in p.axes:
                j = model.axes.index(ax)
                if p.kind == "bearing_kn":
                    dkn[i, j] = model.kn[j]
                else:
                    dki[i, j] = model.ki[j]
        elif p.kind == "member_damping":
            if C_base is None:
                C_base = assemble(rig).C
            members = [m.model_copy(update={"damping": m.damping.model_copy(update={
                "mass": 2 * m.damping.mass, "stiffness": 2 * m.damping.stiffness})})
                if m.name == p.member else m for m in rig.members]
            dCm = assemble(rig.model_copy(update={"members": members})).C - C_base
            if dCm.shape[0] < n:  # the model has DOFs the YAML does not (an added member)
                dCm = np.pad(dCm, ((0, n - dCm.shape[0]), (0, n - dCm.shape[0])))
            mask = np.zeros(n, bool)
            for pl in p.planes:
                mask |= _plane_dofs(n, pl)
            dC[i] = dCm * np.outer(mask, mask)
        else:
            for s in p.supports:
                sp = supports[s]
                k = model.node_index[sp.node]
                (kxx, _), (_, kyy) = sp.lateral()[0]
                krx, kry = sp.rotational()
                for pl in p.planes:
                    if p.kind == "support_lateral":
                        dof, val = (k + X, kxx) if pl == "x" else (k + Y, kyy)
                    else:
                        dof, val = (k + PHI, krx) if pl == "x" else (k + THETA, kry)
                    dK[i, dof, dof] += val
        if not (np.any(dK[i]) or np.any(dC[i]) or np.any(dkn[i]) or np.any(dki[i])):
            raise InputError(f"parameter {p.name!r} scales a quantity that is zero in the "
                             "nominal model", field=f"parameters[{i}]")
    labels = ([f"internal_{ax}" for ax in model.axes]
              + [f"external_{ax}" for ax in model.external_axes])
    return ParamSystem(
        names=[p.name for p in params.parameters], kinds=[p.kind for p in params.parameters],
        M=model.M, K0=model.K + model.K_active, C0=model.C + model.C_active, Bf=model.Bf,
        kn0=model.kn.copy(), ki0=model.ki.copy(), Cy=np.vstack([model.C_internal,
                                                                model.C_external]),
        dK=dK, dC=dC, dkn=dkn, dki=dki, output_labels=labels,
        bandwidth_hz=model.amplifier_bandwidth_hz or None, delay_s=float(model.loop_delay_s))


# ------------------------------------------------------------------------------------------
# reduced test system on a fixed basis
@dataclass
class ReducedSystem:
    """The test system projected on a fixed M-orthonormal basis Phi (n, r)."""

    ps: ParamSystem
    Phi: np.ndarray
    K0: np.ndarray  # (r, r)
    C0: np.ndarray
    dK: np.ndarray  # (P, r, r)
    dC: np.ndarray
    Bf: np.ndarray  # (r, a)
    Cy: np.ndarray  # (ny, r)

    @property
    def r(self) -> int:
        return self.Phi.shape[1]

    def matrices(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K (r, r) incl. bearings, C (r, r), B (r, a) per A) at ``theta``; M_r = I."""
        d = np.asarray(theta, float) - 1.0
        ps = self.ps
        kn = ps.kn0 + d @ ps.dkn
        ki = ps.ki0 + d @ ps.dki
        K = self.K0 + np.tensordot(d, self.dK, 1) - (self.Bf * kn) @ self.Bf.T
        C = self.C0 + np.tensordot(d, self.dC, 1)
        return K, C, self.Bf * ki

    def eigen(self, theta: np.ndarray, actuator: bool = True
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Modal form of the first-order system: (lambda (m,) rad/s, Cv (ny, m), W (m, a))
        with x = V z, Cv = [Cy 0] V and W = V^-1 B; m = 2r, plus a lag state per axis when
        the actuator has a bandwidth (and ``actuator``): i' = w_c (i_demand - i)."""
        K, C, B = self.matrices(theta)
        r = self.r
        a = B.shape[1]
        bw = self.ps.bandwidth_hz if actuator else None
        if bw:
            wc = TWO_PI * bw
            A = np.block([[np.zeros((r, r)), np.eye(r), np.zeros((r, a))],
                          [-K, -C, B],
                          [np.zeros((a, 2 * r)), -wc * np.eye(a)]])
            Bin = np.vstack([np.zeros((2 * r, a)), wc * np.eye(a)])
        else:
            A = np.block([[np.zeros((r, r)), np.eye(r)], [-K, -C]])
            Bin = np.vstack([np.zeros_like(B), B])
        lam, V = sla.eig(A)
        W = np.linalg.solve(V, Bin)
        return lam, self.Cy @ V[:r], W


def reduced_system(ps: ParamSystem, theta: np.ndarray, max_hz: float) -> ReducedSystem:
    """Basis: undamped modes of the model at ``theta`` up to ``max_hz`` plus the static
    deflections K^-1 Bf, orthonormalised and diagonalised (Rayleigh-Ritz)."""
    Kt = ps.stiffness(theta)
    Kt = 0.5 * (Kt + Kt.T)  # the basis of a non-symmetric K (cross-coupling): its sym part
    w2, V = sla.eigh(Kt, ps.M)
    keep = w2 <= (TWO_PI * max_hz) ** 2
    if not np.any(keep):
        raise InputError(f"no mode below basis_max_hz = {max_hz:g} Hz", field="basis_max_hz")
    try:
        S = np.linalg.solve(Kt, ps.Bf)
    except np.linalg.LinAlgError:
        S = np.zeros((Kt.shape[0], 0))
    T = np.hstack([V[:, keep], S])
    Q, _ = np.linalg.qr(T)
    w2r, Vr = sla.eigh(Q.T @ Kt @ Q, Q.T @ ps.M @ Q)
    Phi = Q @ Vr  # M-orthonormal
    P = len(ps.names)

    def proj(X: np.ndarray) -> np.ndarray:
        return Phi.T @ X @ Phi

    return ReducedSystem(
        ps=ps, Phi=Phi, K0=proj(ps.K0), C0=proj(ps.C0),
        dK=np.array([proj(ps.dK[i]) for i in range(P)]).reshape(P, Phi.shape[1], -1),
        dC=np.array([proj(ps.dC[i]) for i in range(P)]).reshape(P, Phi.shape[1], -1),
        Bf=Phi.T @ ps.Bf, Cy=ps.Cy @ Phi)


def basis_error(rs: ReducedSystem, theta: np.ndarray, band_hz: float) -> float:
    """Largest relative error of the reduced undamped natural frequencies below ``band_hz``
    against the full model's, at ``theta``."""
    Kt = rs.ps.stiffness(theta)
    Kt = 0.5 * (Kt + Kt.T)
    wf = np.sqrt(np.abs(sla.eigh(Kt, rs.ps.M, eigvals_only=True)))
    K, _, _ = rs.matrices(theta)
    wr = np.sqrt(np.abs(np.linalg.eigvalsh(0.5 * (K + K.T))))
    f = wf[wf <= TWO_PI * band_hz]
    if len(f) == 0:
        return 0.0
    wr = np.sort(wr)[:len(f)]
    return float(np.max(np.abs(wr - f) / np.maximum(f, 1e-9)))


# ------------------------------------------------------------------------------------------
# data
@dataclass
class RecordData:
    """One record prepared for fitting: u (N, a) A, y (N, ny) m, fs Hz."""

    name: str
    u: np.ndarray
    y: np.ndarray
    fs: float
    # (ny,) RMS of each measured channel (mean removed), m, floored at RECORD_FLOOR x the
    # largest channel's (normalise.channel_scale): the fit's per-channel weights are 1 / scale
    scale: np.ndarray
    frf: FRF | None = None
    time: np.ndarray | None = None
    edge: np.ndarray | None = None  # (N - 1,) switch time of u between samples, / h (0, 1]


@dataclass
class FRF:
    """H1 estimate: freq_hz (F,), H (F, ny, a) m/A, weight (F, ny, a) = |H| / sigma_H,
    sigma (F, ny, a) m/A the standard error of H."""

    freq_hz: np.ndarray
    H: np.ndarray
    weight: np.ndarray
    sigma: np.ndarray
    # (F, ny, a) |H_model| / sigma of the stage's starting model (set per frequency stage)
    model_weight: np.ndarray | None = None


def prepare(records: list[tuple[str, Record]], model: Model) -> list[RecordData]:
    """Check each record against the model (axes, external sensors) and prepare it."""
    out = []
    rates = set()
    for name, rec in records:
        try:
            check_axes(rec, model.axes)
        except InputError as exc:
            raise InputError(str(exc).split(": ", 1)[-1], file=name) from None
        if rec.external is None or sorted(model.external_axes) != sorted(rec.axes):
            raise InputError("the record has no external sensors matching the model's "
                             f"{model.external_axes}", file=name)
        ext = rec.external[:, [list(rec.axes).index(ax) for ax in model.external_axes]]
        if rec.speed is not None and np.any(rec.speed > 0):
            raise InputError("identification uses standstill records (speed 0)", file=name)
        if rec.n < 64:
            raise InputError(f"only {rec.n} samples; at least 64 are needed", file=name)
        ib = float(np.max(model.bias_current)) if len(model.bias_current) else 0.0
        if abs(rec.bias_current_a - ib) > 0.01 * max(ib, 1e-9):
            raise InputError(f"bias_current_a = {rec.bias_current_a:g} A, the model's bearings "
                             f"are linearised at {ib:g} A (kn ~ ib^2, ki ~ ib): identify from "
                             "records at the model's bias", file=name, field="bias_current_a")
        rates.add(rec.sample_rate_hz)
        y = np.hstack([rec.internal, ext])
        u = rec.current.astype(float)
        out.append(RecordData(name, u, y, float(rec.sample_rate_hz),
                              channel_scale(np.std(y, axis=0), RECORD_FLOOR), time=rec.time,
                              edge=prbs_edges(rec, u)))
    return out


def prbs_edges(rec: Record, u: np.ndarray) -> np.ndarray | None:
    """Where, within each sample interval, a PRBS record's current really switched.

    The PRBS is held for 1/prbs_clock_hz s and switches on the control clock (the record's
    ``control_rate_hz``), which need not be a multiple of the clock at the record's rate:
    at 5 kHz a 400 Hz clock edge falls every 12.5 samples, so every other edge is half a
    sample before the recorded step. Simulating the recorded current as a ZOH at the
    record's rate moves those edges by h/2 (a delay of 0.1 ms, 16 deg at 450 Hz, on half
    the edges: a model error that doubles the nominal model's NRMSE floor). Returns, for
    each interval [t_k, t_k+1] in which u changes, the switch time (t_s - t_k) / h in
    (0, 1], else 1 (a plain ZOH); None when the record carries no PRBS clock or every edge
    is on the record's grid.
    """
    clock = float(rec.attrs.get("prbs_clock_hz", 0) or 0)
    ctrl = float(rec.attrs.get("control_rate_hz", 0) or 0)
    if rec.kind != "prbs" or clock <= 0 or ctrl <= 0 or len(u) < 2:
        return None
    fs = float(rec.sample_rate_hz)
    h = 1.0 / fs
    frac = np.ones(len(u) - 1)
    j = np.nonzero(np.any(np.diff(u, axis=0) != 0, axis=1))[0]
    t1 = (j + 1) * h  # the record's clock starts with the test signal (t = 0)
    m = np.floor(t1 * clock + 1e-9)  # the clock bit held at t_j+1
    ts = np.ceil(m / clock * ctrl - 1e-6) / ctrl  # its first control tick
    f = (ts - j * h) / h
    ok = (f > 1e-9) & (f <= 1.0 + 1e-9)
    frac[j[ok]] = np.minimum(f[ok], 1.0)
    frac = np.round(frac, 9)
    return None if np.all(frac == 1.0) else frac


def check_frf_records(data: list[RecordData], segment_s: float, axes: list[str]) -> None:
    """(issue 23) Refuse a record too short or too poor for the H1 estimate of the frequency
    stages (:func:`welch_frf`): it needs more Welch segments than input axes (their S_uu is
    singular otherwise) and a current that moves on every axis."""
    for d in data:
        n, a = d.u.shape
        L = int(min(round(segment_s * d.fs), n // 2))
        step = max(L // 2, 1)
        segments = (n - L) // step + 1 if L > 0 else 0
        if segments <= a:
            raise InputError(f"{n} samples ({n / d.fs:.3g} s) give {segments} Welch segment(s) "
                             f"of segment_s = {segment_s:g} s; the frequency stages need more "
                             f"than {a} (the input axes): record at least "
                             f"{segment_s * (1 + a / 2):.3g} s", file=d.name, field="/time")
        quiet = [axes[j] if j < len(axes) else str(j) for j in range(a)
                 if not np.std(d.u[:, j]) > 0]
        if quiet:
            raise InputError(f"the current is constant on axis {', '.join(quiet)}: the "
                             "identification needs a test current on every axis (a PRBS "
                             "record)", file=d.name, field="/current")


def check_sample_rates(data: list[RecordData], basis_max_hz: float, f_max_hz: float) -> None:
    """The records' Nyquist frequency must cover the frequency stage band."""
    for d in data:
        if f_max_hz >= d.fs / 2:
            raise InputError(f"sample rate {d.fs:g} Hz: its Nyquist frequency is below the "
                             f"fitted band's upper limit {f_max_hz:g} Hz", file=d.name)


def delayed_input(u: np.ndarray, edge: np.ndarray | None, h: float, delay_s: float
                  ) -> tuple[np.ndarray, np.ndarray | None]:
    """The held current ``u`` (N, a) (switching inside interval k at ``edge[k]`` x h, or at
    its end) delayed by ``delay_s``: (u', edge') in the same form, u'(t) = u(t - delay).
    Needs at most one switch per interval, as a PRBS or a sample-held signal has."""
    if delay_s <= 0:
        return u, edge
    n = len(u)
    f = np.ones(n - 1) if edge is None else edge
    j = np.nonzero(np.any(np.diff(u, axis=0) != 0, axis=1))[0]
    t_new = (j + f[j]) * h + delay_s  # switch times, delayed
    k = np.ceil(t_new / h - 1e-9).astype(int) - 1  # interval that now holds each switch
    ok = k < n - 1
    j, t_new, k = j[ok], t_new[ok], k[ok]
    if len(np.unique(k)) < len(k):
        raise InputError("the current switches twice within a sample interval after the "
                         "delay: cannot be simulated exactly", field="loop_delay_s")
    # u'_m = u after every switch with t_new <= t_m, else the initial value
    idx = np.searchsorted(t_new, np.arange(n) * h + 1e-12 * h, side="right")
    values = np.vstack([u[:1], u[j + 1]])
    u2 = values[idx]
    e2 = np.ones(n - 1)
    e2[k] = np.round((t_new - k * h) / h, 9)
    return u2, (None if np.all(e2 == 1.0) else e2)


def simulate(rs: ReducedSystem, theta: np.ndarray, d: RecordData,
             actuator: bool = True) -> np.ndarray:
    """Outputs (N, ny) m of the reduced test system from rest to the record's currents.

    ZOH at the record's rate h = 1/fs, mode by mode (x = V z):
    z_{k+1} = e^{lambda h} z_k + (e^{lambda h} - 1)/lambda W u_k, y_k = Re(Cv z_k); a
    complex pair is run once and doubled, real modes once. Where the current switched
    inside the interval, at t_k + delta (``d.edge``, :func:`prbs_edges`), the exact
    increment adds (e^{lambda (h - delta)} - 1)/lambda W (u_{k+1} - u_k). The model's
    actuator (``actuator``): its lag as a state per axis, its delay by moving every switch
    of the current (:func:`delayed_input`).
    """
    lam, Cv, W = rs.eigen(theta, actuator)
    h = 1.0 / d.fs
    if actuator and rs.ps.delay_s > 0:
        u2, e2 = delayed_input(d.u, d.edge, h, rs.ps.delay_s)
        d = replace(d, u=u2, edge=e2)
    n = d.u.shape[0]
    e1 = np.exp(lam * h)
    small = np.abs(lam) < 1e-9
    g = np.where(small, h, (e1 - 1.0) / np.where(small, 1.0, lam))
    up = lam.imag > 1e-9 * np.maximum(np.abs(lam), 1.0)
    real = np.abs(lam.imag) <= 1e-9 * np.maximum(np.abs(lam), 1.0)
    sel = np.nonzero(up | real)[0]
    fac = np.where(up[sel], 2.0, 1.0)
    v = d.u @ (g[sel, None] * W[sel]).T  # (N, m) modal inputs
    if d.edge is not None:
        du = np.diff(d.u, axis=0)
        for f in np.unique(d.edge[d.edge < 1.0]):
            mask = d.edge == f
            g2 = (np.exp(lam[sel] * h * (1.0 - f)) - 1.0) / np.where(small[sel], 1.0, lam[sel])
            g2 = np.where(small[sel], h * (1.0 - f), g2)
            v[:-1][mask] += du[mask] @ (g2[:, None] * W[sel]).T
    z = np.empty((n, len(sel)), dtype=complex)
    for j, k in enumerate(sel):
        z[:, j] = lfilter([0.0, 1.0], [1.0, -e1[k]], v[:, j])
    return (z @ (Cv[:, sel] * fac).T).real


def welch_frf(u: np.ndarray, y: np.ndarray, fs: float, segment_s: float, f_lo: float,
              f_hi: float) -> FRF:
    """MIMO H1 = S_yu S_uu^-1 (Welch: Hann, 50 % overlap) on [f_lo, f_hi] Hz, with the
    per-bin standard error sigma^2 = S_nn,o [S_uu^-1]_aa / (n_segments - a) and weight
    |H_oa| / sigma. S_nn = S_yy - H S_uu H^* is the residual of a fit of a inputs to
    n_segments averages: it has n_segments - a degrees of freedom (with n_segments in the
    denominator, 4 inputs and 7 segments, sigma came out 0.65 x too small and 2 % of the
    bins of a structurally zero x-to-y entry passed as significant)."""
    n = len(u)
    L = int(min(round(segment_s * fs), n // 2))
    step = max(L // 2, 1)
    starts = np.arange(0, n - L + 1, step)
    w = np.hanning(L)
    idx = starts[:, None] + np.arange(L)[None, :]
    Uf = np.fft.rfft((u[idx] - u[idx].mean(axis=1, keepdims=True)) * w[None, :, None], axis=1)
    Yf = np.fft.rfft((y[idx] - y[idx].mean(axis=1, keepdims=True)) * w[None, :, None], axis=1)
    f = np.fft.rfftfreq(L, 1.0 / fs)
    sel = (f >= f_lo) & (f <= f_hi)
    Uf, Yf, f = Uf[:, sel], Yf[:, sel], f[sel]
    Suu = np.einsum("sfa,sfb->fab", Uf, Uf.conj()) / len(starts)
    Syu = np.einsum("sfo,sfb->fob", Yf, Uf.conj()) / len(starts)
    Syy = np.einsum("sfo,sfo->fo", Yf, Yf.conj()).real / len(starts)
    Suu_inv = np.linalg.inv(Suu)
    H = Syu @ Suu_inv
    Spred = np.einsum("foa,fab,fob->fo", H, Suu, H.conj()).real
    Snn = np.maximum(Syy - Spred, 1e-12 * Syy.max())
    dof = max(len(starts) - u.shape[1], 1)
    var = Snn[:, :, None] * np.real(np.einsum("faa->fa", Suu_inv))[:, None, :] / dof
    sigma = np.sqrt(var)
    return FRF(f, H, np.abs(H) / sigma, sigma)


# ------------------------------------------------------------------------------------------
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

    def correlated_pairs(self, threshold: float = CORRELATED) -> list[tuple[str, str, float]]:
        out = []
        P = len(self.names)
        for i in range(P):
            for j in range(i + 1, P):
                r = self.correlation[i, j]
                if np.isfinite(r) and abs(r) > threshold:
                    out.append((self.names[i], self.names[j], float(r)))
        return out


def offset_free(e: np.ndarray) -> np.ndarray:
    """The output error (N, ny) with its per-channel mean removed.

    The rig's sensors read relative to their initial readings (Section 7.1), and a static
    offset (bearing eccentricity, sensor zero) is no dynamics to identify: one constant per
    channel is eliminated from the fit; `rotor diagnose` looks at the offsets themselves.
    """
    return e - e.mean(axis=0)


def nrmse(y_sim: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per channel ||y_sim - y|| / scale, (ny,), of records y_sim, y (N, ny) m; scale =
    max(||y - mean(y)||, RECORD_FLOOR x the largest channel's) (a dead channel is measured
    against the floor, :func:`rotorcli.normalise.channel_scale`)."""
    den = np.sqrt(np.sum((y - y.mean(axis=0)) ** 2, axis=0))
    return np.sqrt(np.sum((y_sim - y) ** 2, axis=0)) / channel_scale(den, RECORD_FLOOR)


def fit_table(rs: ReducedSystem, theta: np.ndarray, data: list[RecordData]
              ) -> tuple[dict[str, float], list[np.ndarray]]:
    """NRMSE per channel over all records (and 'overall' = RMS over channels), with sims.

    Per channel sqrt(sum of squared offset-free errors / sum of squared mean-removed
    measurements), the denominator floored at RECORD_FLOOR x the largest channel's
    (:func:`rotorcli.normalise.channel_scale`), so that a dead channel does not read its own
    round-off as an error."""
    sims = [simulate(rs, theta, d) for d in data]
    num = sum(np.sum(offset_free(s - d.y) ** 2, axis=0) for s, d in zip(sims, data, strict=True))
    den = sum(np.sum((d.y - d.y.mean(axis=0)) ** 2, axis=0) for d in data)
    e = np.sqrt(num) / channel_scale(np.sqrt(den), RECORD_FLOOR)
    out = {lab: float(v) for lab, v in zip(rs.ps.output_labels, e, strict=True)}
    out["overall"] = float(np.sqrt(np.mean(e**2)))
    return out, sims


def _residual_time(rs: ReducedSystem, theta: np.ndarray, data: list[RecordData]) -> np.ndarray:
    parts = []
    for d in data:
        e = offset_free(simulate(rs, theta, d) - d.y) / d.scale
        parts.append(e.ravel() / np.sqrt(len(d.y)))
    return np.concatenate(parts)


def _residual_freq(rs: ReducedSystem, theta: np.ndarray, data: list[RecordData],
                   opts) -> np.ndarray:
    parts = []
    for d in data:
        assert d.frf is not None
        ys = simulate(rs, theta, d)
        Hs = welch_frf(d.u, ys, d.fs, opts.segment_s, opts.f_min_hz, opts.f_max_hz).H
        ratio = Hs / np.where(d.frf.H == 0, 1e-300, d.frf.H)
        snr = d.frf.model_weight if d.frf.model_weight is not None else d.frf.weight
        w = np.where(snr >= MIN_SNR, np.minimum(snr, MAX_SNR), 0.0)
        w = w / np.sqrt(max(np.sum(w**2), 1e-300))
        sg = d.frf.sigma
        hm = np.sqrt(np.maximum(np.abs(d.frf.H) ** 2 - sg**2, 0.0))  # noise bias removed
        lm = np.log((np.abs(Hs) + sg) / (hm + sg))
        ph = np.angle(ratio) * opts.phase_weight
        parts += [(w * lm).ravel(), (w * ph).ravel()]
    return np.concatenate(parts)


def _jacobian(fun: Callable[[np.ndarray], np.ndarray], theta: np.ndarray, idx: np.ndarray,
              r0: np.ndarray, central: bool = False, rel: float = 1e-5) -> np.ndarray:
    """Finite-difference Jacobian of ``fun`` at ``theta`` in the factors ``idx``."""
    J = np.empty((len(r0), len(idx)))
    for c, i in enumerate(idx):
        step = rel * max(abs(theta[i]), 1e-3)
        tp = theta.copy()
        tp[i] += step
        if central:
            tm = theta.copy()
            tm[i] -= step
            J[:, c] = (fun(tp) - fun(tm)) / (2 * step)
        else:
            J[:, c] = (fun(tp) - r0) / step
    return J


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
    data = prepare(records, model)
    check_sample_rates(data, params.basis_max_hz, fo.f_max_hz)
    if any(s.domain == "frequency" for s in params.stages):
        check_frf_records(data, fo.segment_s, model.axes)
    P = len(ps.names)
    lo_abs = np.array([p.bounds[0] for p in params.parameters])
    hi_abs = np.array([p.bounds[1] for p in params.parameters])
    widen_ok = np.array([p.widen for p in params.parameters])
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

            def fun(x: np.ndarray, rs: ReducedSystem = rs) -> np.ndarray:
                return _residual_freq(rs, full(x), data, fo)
        try:
            res = least_squares(fun, x0, bounds=(lower[fi], upper[fi]), x_scale="jac",
                                diff_step=1e-4, max_nfev=params.max_nfev * (1 + len(fi) // 10),
                                xtol=1e-6, ftol=1e-8, gtol=1e-8)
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
        progress(f"stage {k + 1} ({st.domain})", 1, 1)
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
    J = _jacobian(ffun, theta, np.arange(P), r0, central=True)
    fr = np.array([i not in frozen for i in range(P)])
    cov, cov_all = covariance(J, r0, fr)
    shift = nonlinearity_shift(rs_fin, theta, data, model, J, fr)
    se_stat = np.sqrt(np.maximum(np.diag(cov), 0.0))
    if params.small_signal:
        theta = np.clip(theta - shift, lo_abs, hi_abs)
        se = np.sqrt(se_stat**2 + (NONLINEARITY_SHIFT_UNCERTAINTY * shift) ** 2)
    else:
        se = np.sqrt(se_stat**2 + shift**2)
    se_all = np.sqrt(np.maximum(np.diag(cov_all), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_all / np.outer(se_all, se_all)
    if not np.all(np.isfinite(theta)):
        raise CheckFailed("the fit produced non-finite parameters")
    after, sims_after = fit_table(rs_fin, theta, data)
    last = results[-1]
    return Identification(
        names=ps.names, kinds=ps.kinds, theta=theta, stderr=se, correlation=corr,
        at_bound=last.at_bound, stages=results, fit_before=before, fit_after=after,
        output_labels=ps.output_labels, sim_before=sims_before, sim_after=sims_after,
        seconds=time.perf_counter() - t0,
        basis_error=basis_error(rs_fin, theta, min(fo.f_max_hz * 2, params.basis_max_hz)),
        frozen={ps.names[i]: why for i, why in sorted(frozen.items())},
        nonlinearity_shift=shift if params.small_signal else np.zeros(P), failure=failure)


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
    gap_sys = replace(rs, Cy=rs.Bf.T)  # the gap displacements (through the actuator)
    parts = []
    for d in data:
        x = simulate(gap_sys, theta, d)
        f3 = cubic_force(x - x.mean(axis=0), d.u, kn, np.where(on, model.bias_current, 1.0),
                         np.where(on, model.gap, 1.0))
        eq = np.where(on, f3 / np.where(on, ki, 1.0), 0.0)
        y3 = simulate(rs, theta, replace(d, u=eq, edge=None), actuator=False)
        parts.append((offset_free(y3) / d.scale).ravel() / np.sqrt(len(d.y)))
    r3 = np.concatenate(parts)
    f = np.nonzero(free)[0]
    out = np.zeros(J.shape[1])
    out[f] = np.linalg.lstsq(J[:, f], r3, rcond=None)[0]
    return out


def covariance(J: np.ndarray, r0: np.ndarray, free: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Covariances (P, P) of the factors from the final Jacobian J (m, P) and residual r0:
    (reported, all). ``all`` treats every factor as fitted (its correlations are reported);
    in ``reported`` the free factors' block is conditional on the frozen ones (fixed at
    nominal), and a frozen factor's row and column are those of ``all`` (the uncertainty it
    would have if it were fitted too, which is why it was frozen).
    """
    P = J.shape[1]
    s2 = float(r0 @ r0) / max(len(r0) - int(np.sum(free)), 1)
    cov = s2 * np.linalg.pinv(J.T @ J, rcond=1e-14)
    f = np.nonzero(free)[0]
    if len(f) < P:
        cov_f = s2 * np.linalg.pinv(J[:, f].T @ J[:, f], rcond=1e-14)
        cov_all, cov = cov, cov.copy()
        cov[np.ix_(f, f)] = cov_f
        return cov, cov_all
    return cov, cov


# ------------------------------------------------------------------------------------------
# the identified model
def identified_model(model: Model, ps: ParamSystem, theta: np.ndarray) -> Model:
    """``model`` with K, C, kn, ki at factors ``theta`` (couplings unchanged).

    The bearing constant k0 is re-derived from the identified ki (k0 = ki g0^2 / ib) where
    the bias is positive, so that eq. 5.12 rescaling with the bias keeps the identified ki.
    """
    K, C, kn, ki = ps.matrices(theta)
    K = K - model.K_active
    C = C - model.C_active
    k0 = np.where(model.bias_current > 0,
                  ki * model.gap**2 / np.where(model.bias_current > 0, model.bias_current, 1),
                  model.bearing_constant)
    return replace(model, K=K, C=C, kn=kn, ki=ki, bearing_constant=k0)


def natural_frequencies(model: Model, n_modes: int = 12) -> dict[str, dict[str, float]]:
    """Table 6.2: first and second natural frequency (Hz) of each member alone per plane,
    keys '1x', '1y', '2x', '2y' (member modes: its elements, discs and supports)."""
    out: dict[str, dict[str, float]] = {}
    for m in model.members:
        modes = member_modes(model, m.name, n_modes)
        row: dict[str, float] = {}
        for pl in ("x", "y"):
            f = sorted(float(v) for v, p, z in zip(modes.frequency_hz, modes.plane,
                                                   modes.damping_ratio, strict=True)
                       if p == pl and v > 0.5 and z < 1.0)
            for i, v in enumerate(f[:2]):
                row[f"{i + 1}{pl}"] = v
        out[m.name] = row
    return out


def summary(ident: Identification, model: Model, ps: ParamSystem,
            freqs: dict[str, dict[str, float]]) -> dict:
    """The `--json` object (see the CLI help)."""
    params = {}
    for i, name in enumerate(ident.names):
        nominal, unit = _nominal(model, ps, i)
        params[name] = {"value": float(ident.theta[i] * nominal), "nominal": float(nominal),
                        "stderr": float(ident.stderr[i] * abs(nominal)),
                        "factor": float(ident.theta[i]),
                        "factor_stderr": float(ident.stderr[i]), "units": unit,
                        "at_bound": name in ident.at_bound,
                        "identifiable": name not in ident.frozen,
                        "nonlinearity_correction": float(
                            -ident.nonlinearity_shift[i] * nominal
                            if ident.nonlinearity_shift is not None else 0.0)}
    return {
        "parameters": params,
        "fit_before": ident.fit_before,
        "fit_after": ident.fit_after,
        "natural_frequencies_hz": freqs,
        "correlated_pairs": [{"a": a, "b": b, "r": r} for a, b, r in ident.correlated_pairs()],
        "not_identifiable": [{"name": n, "reason": why} for n, why in ident.frozen.items()],
        "stages": [{"stage": s.index, "domain": s.domain, "cost": s.cost, "nfev": s.nfev,
                    "at_bound": s.at_bound, "seconds": round(s.seconds, 3),
                    "basis_modes": s.basis_modes, "basis_error": s.basis_error}
                   for s in ident.stages],
        "basis_error": ident.basis_error,
        "seconds": round(ident.seconds, 3),
    }


def _nominal(model: Model, ps: ParamSystem, i: int) -> tuple[float, str]:
    """A representative nominal value of factor i: the mean of what it scales, with units."""
    kind = ps.kinds[i]
    if kind == "bearing_kn":
        v = ps.dkn[i][ps.dkn[i] != 0]
        return float(np.mean(v)), "N/m"
    if kind == "bearing_ki":
        v = ps.dki[i][ps.dki[i] != 0]
        return float(np.mean(v)), "N/A"
    if kind == "member_damping":
        return 1.0, "1 (factor on Rayleigh damping)"
    d = np.diag(ps.dK[i])
    return float(np.mean(d[d != 0])), "N/m" if kind == "support_lateral" else "N m/rad"


def explain_correlations(ident: Identification) -> list[str]:
    """Plain-language notes on strongly correlated pairs (Section 6.3: lateral and torsional
    clamp stiffness can be played off against each other)."""
    notes = [f"{n} is not identifiable from these records ({why}): fixed at x "
             f"{ident.theta[ident.names.index(n)]:.4f} after the first time stage"
             for n, why in ident.frozen.items()]
    kinds = dict(zip(ident.names, ident.kinds, strict=True))
    for a, b, r in ident.correlated_pairs():
        pair = {kinds[a], kinds[b]}
        why = ("lateral and torsional support stiffness trade off: the data cannot separate "
               "them" if pair == {"support_lateral", "support_rotational"} else
               "the data cannot separate them well")
        notes.append(f"{a} and {b} are strongly correlated (r = {r:+.3f}): {why}")
    return notes


# ------------------------------------------------------------------------------------------
# artifacts
def build_identified(rig: Rig, config_text: str, model_id: Model):
    """A :class:`rotorcli.build.BuildResult` (modes, Campbell, unbalance, SVs) of the
    identified model, computed exactly as `rotor build` does for an assembled rig."""
    from .build import build_model

    return build_model(rig, config_text, model=model_id)


def write_identified(path: str, result, ident: Identification, ps: ParamSystem,
                     model: Model, prov: dict, freqs: dict[str, dict[str, float]],
                     params_text: str = "") -> None:
    """Write the identified model as a `rotor-model` artifact plus an /identification group
    (factors, nominal values, standard errors, correlation, stages, fit), atomically."""
    from .artifacts import atomic_path, h5_image, write_array, write_text
    from .build import write_model

    with atomic_path(path) as tmp:
        write_model(result, str(tmp), prov)
        with h5_image(tmp, "a") as f:  # in memory: a disk error is one clean OSError
            f.attrs["identified"] = True
            g = f.create_group("identification")
            g.attrs["note"] = ("value = factor x nominal (eq. 6.18-6.19), small-signal (the "
                               "fitted factor less nonlinearity_shift); stderr from "
                               "cov = s^2 (J^T J)^-1 of the final time-domain stage plus, "
                               "in quadrature, the shift's uncertainty")
            g.attrs["not_identifiable"] = ",".join(ident.frozen)
            if params_text:  # for `rotor diagnose` to re-identify with an effect in place
                write_text(g, "params_yaml", params_text)
            write_array(g, "identifiable", np.array([n not in ident.frozen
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
