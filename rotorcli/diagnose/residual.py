"""Model prediction of a record and the residual's signatures (issue 6, step 1).

The model is reduced (:func:`rotorcli.reduce.reduce`), rebuilt at each record's mean speed
(gyroscopic term) and bias current, and discretised at the record's sample rate with a
zero-order hold on the demanded current. The effects of :mod:`.effects` enter through a
:class:`Spec`: a changed structure (re-assembled), a first-order amplifier lag and a loop delay
on the current path (exact ZOH discretisation of a fractional delay), a constant force at the
bearing axes, a gain per output channel, and for rotating records a run-out per end (1x of the
rotor angle, :func:`rotor_angle`) and a static side load growing with speed^2 (through the full
model's static compliance, :func:`static_compliance`).

Outputs per record: ``[internal x1..; external x1..]`` (N, ny) m (external only where the record
has them). Residual = measured - predicted.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
from scipy import signal

from ..errors import InputError
from ..fe.assembly import Model
from ..normalise import RECORD_FLOOR, channel_scale, rms, significant
from ..records import Record, check_axes
from ..reduce import Reduced, bearing_gains, reduce, reduced_state_space
from ..sim.bearing import cubic_force

TWO_PI = 2.0 * np.pi
ORDERS = (1.0, 2.0, 0.5, 1.0 / 3.0)  # speed-locked components looked for: 1x, 2x, 1/2x, 1/3x
NPERSEG = 512


@dataclass
class Spec:
    """What the effects add to the model's prediction.

    struct: tuple of (effect name, parameter tuple) that change the structure (re-assembled);
    bandwidth_hz: first-order amplifier corner, Hz (None: ideal); delay_s: loop delay, s;
    force_offset_m: (a,) m bearing-centre offsets (static force kn(ib) e); gain: (ny,) output
    gain per channel; extra: anything an effect needs to carry ('runout': {end: (amplitude m,
    phase rad)}; 'aero': (node, Fx, Fy) N/Hz^2; 'offset': (ny,) m constant readings at rest;
    'unbalance': [(node, m e kg m, phase rad)] rotating with the rotor).
    """

    struct: tuple = ()
    bandwidth_hz: float | None = None
    delay_s: float = 0.0
    force_offset_m: np.ndarray | None = None
    gain: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class Context:
    """The model, the records and the caches shared by every prediction.

    model: the model under diagnosis; rig_text: its YAML (``/config`` of the artifact, '' if
    none) for effects that re-assemble; records; build: (struct) -> Model for structural
    effects (set by :mod:`.effects`).
    """

    model: Model
    records: list[Record]
    rig_text: str = ""
    builders: dict[str, Callable[..., Model]] = field(default_factory=dict)
    rig: Any = None  # the parsed rig_text, once an effect needs it
    reduced_builders: dict[str, Callable[..., Reduced]] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)  # e.g. a node an effect chose
    _models: dict = field(default_factory=dict)
    _static: dict = field(default_factory=dict)
    _reduced: dict = field(default_factory=dict)
    _sim: dict = field(default_factory=dict)
    _unit: dict = field(default_factory=dict)
    _nl: dict = field(default_factory=dict)
    _measured: dict = field(default_factory=dict)
    _plants: dict = field(default_factory=dict)

    def channels(self, i: int) -> list[str]:
        rec = self.records[i]
        out = [f"internal_{a}" for a in rec.axes]
        if rec.external is not None:
            out += [f"external_{a}" for a in self.model.external_axes]
        return out

    def measured(self, i: int) -> np.ndarray:
        """(N, ny) m: the record's sensor channels in :meth:`channels` order. Stacked once per
        record (every evaluation of a fit reads it) and returned read-only."""
        rec = self.records[i]
        if rec.external is None:
            return np.asarray(rec.internal)
        hit = self._measured.get(i)
        if hit is None or hit[0] is not rec:
            y = np.hstack([rec.internal, rec.external])
            y.flags.writeable = False
            hit = self._measured[i] = (rec, y)
        return hit[1]

    def channel_scale(self, i: int) -> np.ndarray:
        """(ny,) m: the RMS of record i's measured channels, floored at RECORD_FLOOR x the
        largest (:func:`rotorcli.normalise.channel_scale`): the denominator of its per-channel
        NRMSE, and 1 / the fit's weight of each channel (a dead channel neither divides by
        zero nor outweighs the live ones by 1e12)."""
        return channel_scale(rms(self.measured(i)), RECORD_FLOOR)

    def model_for(self, struct: tuple) -> Model:
        """The model with the structural effects of ``struct`` that re-assemble it.

        A builder marked ``joint`` (one that re-assembles the rig from its YAML, and so
        cannot start from another builder's model) is called once with all of its effects'
        items ``((name, params), ...)``, so that two such effects compose (a base plate under
        anisotropic supports) instead of the last one discarding the first."""
        mstruct = tuple(s for s in struct if s[0] in self.builders)
        if mstruct not in self._models:
            model = self.model
            joint: dict[Callable[..., Model], list[tuple]] = {}
            for name, params in mstruct:
                b = self.builders[name]
                if getattr(b, "joint", False):
                    joint.setdefault(b, []).append((name, params))
            for b, items in joint.items():
                model = b(self, model, tuple(items))
            for name, params in mstruct:
                b = self.builders[name]
                if not getattr(b, "joint", False):
                    model = b(self, model, params)
            self._models[mstruct] = model
        return self._models[mstruct]

    def reduced(self, struct: tuple) -> Reduced:
        """The reduced model of ``struct``: re-assembling effects first, then the effects that
        change the reduced matrices (``reduced_builders``, e.g. a non-symmetric stiffness)."""
        if struct not in self._reduced:
            mstruct = tuple(s for s in struct if s[0] in self.builders)
            if mstruct not in self._reduced:
                self._reduced[mstruct] = reduce(self.model_for(mstruct))
            red = self._reduced[mstruct]
            for name, params in struct:
                if name in self.reduced_builders:
                    red = self.reduced_builders[name](self, red, params)
            self._reduced[struct] = red
        return self._reduced[struct]


def min_samples(n_inputs: int) -> int:
    """Samples a record needs for the H1 estimate of :func:`_frf_ratio`: more Welch segments
    (NPERSEG long, half overlapping) than current axes, else S_uu is singular; and at least two
    segments."""
    return NPERSEG + max(n_inputs, 1) * (NPERSEG // 2)


def check_records(model: Model, records: list[Record]) -> None:
    """Refuse records the diagnosis cannot simulate (InputError, exit 2)."""
    if not records:
        raise InputError("no record given", field="RECORD")
    for rec in records:
        check_axes(rec, model.axes)
        if rec.kind == "sweep":
            raise InputError("a sweep record switches one end's bearing off; diagnose "
                             "simulates records at one bias current (use prbs or impulse "
                             "records)", file=rec.path, field="kind")
        need = min_samples(np.asarray(rec.current).shape[1])
        if rec.n < need:
            raise InputError(f"{rec.n} samples ({rec.n / rec.sample_rate_hz:.3g} s); diagnose "
                             f"needs at least {need} ({need / rec.sample_rate_hz:.3g} s at this "
                             f"rate): more Welch segments of {NPERSEG} samples than current "
                             "axes for the measured/model FRF ratio", file=rec.path,
                             field="/time")
        if rec.external is not None and len(model.external_axes) != rec.external.shape[1]:
            raise InputError(f"/external has {rec.external.shape[1]} axes, the model's external"
                             f" sensors {model.external_axes}", file=rec.path, field="/external")


def mean_speed(rec: Record) -> float:
    return float(np.mean(rec.speed)) if rec.speed is not None else 0.0


def _zoh_delay(A: np.ndarray, B: np.ndarray, T: float, delay: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Exact ZOH discretisation with an input delay ``delay`` = m T + d (0 <= d < T).

    x[k+1] = Phi x[k] + Ga u[k-m] + Gb u[k-m-1]. Returns (Phi, Ga, Gb, m).
    """
    m = int(np.floor(delay / T + 1e-9))
    d = max(delay - m * T, 0.0)
    r, nu = B.shape

    def phi_gamma(t: float) -> tuple[np.ndarray, np.ndarray]:
        E = sla.expm(np.block([[A, B], [np.zeros((nu, r + nu))]]) * t)
        return E[:r, :r], E[:r, r:]

    Phi, G = phi_gamma(T)
    P1, Ga = (Phi, G) if d == 0.0 else phi_gamma(T - d)  # T - 0 is T: the same exponential
    _, G0 = phi_gamma(d) if d > 0 else (None, np.zeros_like(B))
    return Phi, Ga, P1 @ G0, m


MODAL_COND = 1e8  # above this condition number of Phi's eigenvectors, step the recursion


def _delayed(u: np.ndarray, m: int) -> np.ndarray:
    """(N, a): u delayed by m samples (zeros before)."""
    ud = np.zeros_like(u)
    if m < u.shape[0]:
        ud[m:] = u[:u.shape[0] - m]
    return ud


def _dsim_loop(Phi: np.ndarray, Ga: np.ndarray, Gb: np.ndarray, m: int, u: np.ndarray
               ) -> np.ndarray:
    """States (N, r) by stepping the recursion sample by sample (:func:`_dsim`)."""
    N = u.shape[0]
    ud = _delayed(u, m)
    w = ud @ Ga.T
    w[1:] += ud[:-1] @ Gb.T
    x = np.zeros((N, Phi.shape[0]))
    xk = np.zeros(Phi.shape[0])
    PT = Phi.T
    for k in range(N - 1):
        xk = xk @ PT + w[k]
        x[k + 1] = xk
    return x


def _dsim(Phi: np.ndarray, Ga: np.ndarray, Gb: np.ndarray, m: int, u: np.ndarray,
          C: np.ndarray | None = None) -> np.ndarray:
    """States (N, r) of x[k+1] = Phi x[k] + Ga u[k-m] + Gb u[k-m-1], x[0] = 0, or with ``C``
    (ny, r) the outputs x C^T (N, ny).

    In Phi's eigenvector basis (Phi = V diag(lam) V^-1) the recursion is one first-order
    filter per mode, z_j[k+1] = lam_j z_j[k] + (V^-1 (Ga u[k-m] + Gb u[k-m-1]))_j, all run by
    one compiled call (:func:`.modal_filter.modal_filter`, what ``scipy.signal.lfilter``
    gives per mode, bit for bit) instead of N Python steps; a real input makes a
    complex pair's modes conjugate, so one of each pair is filtered and counted twice. Round-
    off grows with cond(V) (1.5e4 on the thesis rig: 2e-13 of the peak); beyond
    ``MODAL_COND`` (a nearly defective Phi) the recursion is stepped instead."""
    lam, V = np.linalg.eig(Phi)
    if not np.all(np.isfinite(lam)) or np.linalg.cond(V) > MODAL_COND:
        x = _dsim_loop(Phi, Ga, Gb, m, u)
        return x if C is None else x @ C.T
    keep = lam.imag >= 0.0  # LAPACK returns a pair as exact conjugates, real ones with 0
    Vi = np.linalg.inv(V)[keep]
    ud = _delayed(np.asarray(u, float), m)
    q = (Vi @ Ga) @ ud.T
    if np.any(Gb):  # without a fractional delay Gb is zero: nothing to add
        q[:, 1:] += (Vi @ Gb) @ ud[:-1].T
    from .modal_filter import modal_filter

    z = modal_filter(np.ascontiguousarray(lam[keep], complex), np.ascontiguousarray(q, complex))
    if not np.iscomplexobj(q):  # every eigenvalue real: the rows are real, keep them so
        z = z.real
    Vk = V[:, keep] * np.where(lam[keep].imag > 0.0, 2.0, 1.0)[None, :]
    out = Vk if C is None else C @ Vk
    return np.real(out @ z).T


def _base_plant(ctx: Context, i: int, struct: tuple, inputs: str):
    """Continuous (A, B, C, D) of record i's plant without the amplifier lag, read-only: built
    once per (record, structure, inputs) and shared by every bandwidth and delay a fit tries
    (the same arrays :func:`rotorcli.reduce.reduced_state_space` gives)."""
    rec = ctx.records[i]
    red = ctx.reduced(struct)
    key = (i, struct, inputs)
    hit = ctx._plants.get(key)
    if hit is None or hit[0] is not rec or hit[1] is not red:
        A, B, C, D = reduced_state_space(red, mean_speed(rec), rec.bias_current_a,
                                         inputs=inputs)
        ny = len(ctx.channels(i))
        mats = (A, B, C[:ny], D[:ny])
        for X in mats:
            X.flags.writeable = False
        _limit(ctx._plants)
        hit = ctx._plants[key] = (rec, red, mats)
    return hit[2]


def _plant(ctx: Context, i: int, struct: tuple, bandwidth_hz: float | None, inputs: str):
    """Continuous (A, B, C, D) of record i's plant, the amplifier lag appended as states."""
    A, B, C, D = _base_plant(ctx, i, struct, inputs)
    if bandwidth_hz is None or inputs != "current":
        return A, B, C, D
    wb = TWO_PI * bandwidth_hz
    a = B.shape[1]
    r = A.shape[0]
    Aa = np.block([[A, B], [np.zeros((a, r)), -wb * np.eye(a)]])
    Ba = np.vstack([np.zeros((r, a)), wb * np.eye(a)])
    return Aa, Ba, np.hstack([C, D]), np.zeros_like(D)


def _limit(cache: dict, size: int = 400) -> None:
    if len(cache) > size:
        for k in list(cache)[: len(cache) // 2]:
            del cache[k]


def current_response(ctx: Context, i: int, spec: Spec) -> np.ndarray:
    """(N, ny) m: record i's demanded current through the plant, lag and delay of ``spec``."""
    key = (i, spec.struct, spec.bandwidth_hz, round(spec.delay_s, 12))
    if key not in ctx._sim:
        rec = ctx.records[i]
        A, B, C, D = _plant(ctx, i, spec.struct, spec.bandwidth_hz, "current")
        Phi, Ga, Gb, m = _zoh_delay(A, B, 1.0 / rec.sample_rate_hz, spec.delay_s)
        y = _dsim(Phi, Ga, Gb, m, np.asarray(rec.current), C)
        _limit(ctx._sim)
        ctx._sim[key] = y
    return ctx._sim[key]


def force_steps(ctx: Context, i: int, struct: tuple) -> np.ndarray:
    """(a, N, ny) m/N: outputs after a unit constant bearing force per axis from t = 0."""
    key = (i, struct)
    if key not in ctx._unit:
        rec = ctx.records[i]
        A, B, C, D = _plant(ctx, i, struct, None, "force")
        Phi, Ga, Gb, m = _zoh_delay(A, B, 1.0 / rec.sample_rate_hz, 0.0)
        G = Ga + Gb  # a constant input: both parts of the hold act from the second step
        X = np.zeros((rec.n, Phi.shape[0], B.shape[1]))
        Xk = np.zeros((Phi.shape[0], B.shape[1]))
        Xk1 = Ga.copy()  # x[1] = Ga u[0] (u[-1] = 0)
        X[1] = Xk1
        Xk = Xk1
        for k in range(1, rec.n - 1):
            Xk = Phi @ Xk + G
            X[k + 1] = Xk
        out = np.einsum("cr,nra->anc", C, X) + D.T[:, None, :]
        _limit(ctx._unit, 100)
        ctx._unit[key] = out
    return ctx._unit[key]


def bearing_kn(ctx: Context, i: int, struct: tuple = ()) -> np.ndarray:
    """(a,) N/m: negative stiffness kn at record i's bias current."""
    red = ctx.reduced(struct)
    kn, _ = bearing_gains(red.kn, red.ki, red.bias_current, red.k0, red.gap,
                          ctx.records[i].bias_current_a)
    return kn


def rotor_angle(rec: Record) -> np.ndarray:
    """(N,) rad: the rotor angle at the record's samples, zero at the start of the run (the
    record starts ``settle_s`` after it, at the record's first speed)."""
    if rec.speed is None:
        return np.zeros(rec.n)
    sp = np.asarray(rec.speed, float)
    t = np.asarray(rec.time, float)
    th = np.concatenate([[0.0], np.cumsum(0.5 * (sp[1:] + sp[:-1]) * np.diff(t))])
    settle = float(rec.attrs.get("settle_s", 0.0) or 0.0)
    return TWO_PI * (th + sp[0] * (settle + t[0]))


def channel_ends(ctx: Context, i: int) -> list[tuple[str, str]]:
    """(plane 'x'/'y', end '1', '2', ...) of each output channel of record i."""
    out = []
    for c in ctx.channels(i):
        ax = c.split("_", 1)[1]
        out.append((ax[0], ax[1:]))
    return out


def full_stiffness(ctx: Context, i: int, struct: tuple, model) -> np.ndarray:
    """(n, n) N/m: the full model's stiffness at record i's bias: structure, active
    couplings, the bearings' kn (:func:`bearing_kn`) and each effect of ``struct`` that
    adds a stiffness (its ``<name>:full_stiffness`` entry in ``ctx.extra``)."""
    kn = bearing_kn(ctx, i, struct)
    K = model.K + model.K_active - model.Bf @ np.diag(kn) @ model.Bf.T
    for name, params in struct:
        kc = ctx.extra.get(f"{name}:full_stiffness")
        if kc is not None:
            K = K + kc(model, params)
    return K


def output_matrix(ctx: Context, i: int, model) -> np.ndarray:
    """(ny, n): record i's channels (internal, then external sensors) from the full DOFs."""
    return np.vstack([model.C_internal, model.C_external])[: len(ctx.channels(i))]


def static_compliance(ctx: Context, i: int, struct: tuple, node: str) -> np.ndarray:
    """(ny, 2) m/N: static output per N of lateral force [Fx, Fy] at ``node``, record i's bias
    (the full model of ``struct``: members, supports, couplings, bearings' kn)."""
    key = (i, struct, node)
    if key not in ctx._static:
        model = ctx.model_for(struct)
        K = full_stiffness(ctx, i, struct, model)
        j = model.node_index[node]
        F = np.zeros((model.n_dof, 2))
        F[j, 0] = F[j + 1, 1] = 1.0
        Cy = output_matrix(ctx, i, model)
        _limit(ctx._static, 200)
        ctx._static[key] = Cy @ np.linalg.solve(K, F)
    return ctx._static[key]


def nonlinear_response(ctx: Context, i: int) -> np.ndarray:
    """(N, ny) m: the first-order response to the cubic part of the bearing law (eq. 5.9).

    The model is linearised (eq. 5.12); the rig's bearings are not. With u = d / g0 (d the
    gap displacement the linear model predicts under the record's current) and v = i / ib,
    eq. 5.9 is F = kn g0 (u + v + 2 u^3 + u v^2 + 3 u^2 v + ...); the cubic part, applied
    as a bearing force, gives this response (a Born approximation). On the nominal thesis
    rig it takes a noise-free PRBS record's linear-model residual from 1.4 % to 0.1 % NRMSE at
    0.05 A and from 23 % to 3.8 % at 0.2 A (the least-squares scale of the term is 1.007 and
    1.023; two noisy 0.2 A records at 3 A and 2 A are left with 1.6 %):
    without it a 0.2 A record's residual was read as a loop delay. Zero for a first-order
    reduced model (no gap rows) or a record without current or bias. Computed once per record
    on the model under diagnosis, without structural effects: what they change in this
    small term is of second order, and recomputing it for every trial structure of a fit
    doubled the diagnosis time.
    """
    struct: tuple = ()
    key = (i,)
    if key not in ctx._nl:
        rec = ctx.records[i]
        red = ctx.reduced(struct)
        cur = np.asarray(rec.current, float)
        out = np.zeros((rec.n, len(ctx.channels(i))))
        if (red.kind == "second-order" and red.Bf is not None and rec.bias_current_a > 0
                and np.any(cur != 0)):
            h = 1.0 / rec.sample_rate_hz
            A, B, _, _ = _plant(ctx, i, struct, None, "current")
            Phi, Ga, Gb, m = _zoh_delay(A, B, h, 0.0)
            r = red.Bf.shape[0]
            d = _dsim(Phi, Ga, Gb, m, cur)[:, :r] @ red.Bf
            f3 = cubic_force(d, cur, bearing_kn(ctx, i, struct), rec.bias_current_a,
                             np.where(red.gap > 0, red.gap, 1.0))
            A2, B2, C2, D2 = _plant(ctx, i, struct, None, "force")
            Phi2, Ga2, Gb2, m2 = _zoh_delay(A2, B2, h, 0.0)
            out = _dsim(Phi2, Ga2, Gb2, m2, f3, C2) + f3 @ D2.T
        _limit(ctx._nl, 100)
        ctx._nl[key] = out
    return ctx._nl[key]


def unbalance_response(ctx: Context, i: int, struct: tuple, node: str) -> np.ndarray:
    """(N, ny) complex m per kg m: record i's outputs to a unit unbalance (m e = 1 kg m at
    phase 0) at rotor ``node``; the output is Re(this x m e e^{j psi}).

    Synchronous steady state of the full model of ``struct`` at each sample's speed
    (quasi-static in the speed: the harmonic response at 48 speeds across the record,
    interpolated): q = (K - w^2 M + j w (C - w G))^-1 F w^2 e^{j theta}, with K the
    structure, active couplings and the bearings' kn at the record's bias, F =
    :func:`rotorcli.fe.assembly.unbalance_vector` and theta the rotor angle
    (:func:`rotor_angle`, the engine's convention: force m e w^2 (cos, sin)(theta + psi))."""
    from ..fe.assembly import unbalance_vector

    key = (i, struct, "unbalance", node)
    if key not in ctx._static:
        rec = ctx.records[i]
        model = ctx.model_for(struct)
        K = full_stiffness(ctx, i, struct, model)
        C = model.C + model.C_active
        F = unbalance_vector(model, node, 1.0, 0.0)
        Cy = output_matrix(ctx, i, model)
        sp = np.asarray(rec.speed if rec.speed is not None else np.zeros(rec.n), float)
        grid = np.linspace(sp.min(), sp.max(), 48) if np.ptp(sp) > 1e-9 else sp[:1]
        H = []
        for f in grid:
            w = TWO_PI * f
            D = K - w**2 * model.M + 1j * w * (C - w * model.G)
            H.append(Cy @ np.linalg.solve(D, F) * w**2)
        H = np.array(H)  # (S, ny)
        if len(grid) > 1:
            Hs = np.column_stack([np.interp(sp, grid, H[:, c].real)
                                  + 1j * np.interp(sp, grid, H[:, c].imag)
                                  for c in range(H.shape[1])])
        else:
            Hs = np.repeat(H, rec.n, axis=0)
        _limit(ctx._static, 200)
        ctx._static[key] = Hs * np.exp(1j * rotor_angle(rec))[:, None]
    return ctx._static[key]


def predict(ctx: Context, i: int, spec: Spec) -> np.ndarray:
    """(N, ny) m: the model (with the effects in ``spec``) predicting record i, including the
    bearings' own first-order nonlinearity (:func:`nonlinear_response`)."""
    y = current_response(ctx, i, spec) + nonlinear_response(ctx, i)
    if spec.force_offset_m is not None and np.any(spec.force_offset_m != 0):
        f = bearing_kn(ctx, i, spec.struct) * spec.force_offset_m
        y += np.einsum("j,jnc->nc", f, force_steps(ctx, i, spec.struct))
    rec = ctx.records[i]
    aero = spec.extra.get("aero")
    if aero is not None and rec.speed is not None:
        node, fx, fy = aero
        sp2 = np.asarray(rec.speed, float) ** 2
        y += sp2[:, None] * (static_compliance(ctx, i, spec.struct, node) @ [fx, fy])[None]
    ub = spec.extra.get("unbalance")
    if ub is not None and rec.speed is not None and mean_speed(rec) > 0.5:
        for node, me, psi in ub:
            y += np.real(unbalance_response(ctx, i, spec.struct, node) * (me * np.exp(1j * psi)))
    ro = spec.extra.get("runout")
    if ro is not None and rec.speed is not None:
        th = rotor_angle(rec)
        for c, (plane, end) in enumerate(channel_ends(ctx, i)):
            if end in ro:
                amp, ph = ro[end]
                y[:, c] += amp * np.cos(th + ph - (0.0 if plane == "x" else np.pi / 2))
    if spec.gain is not None:
        y *= spec.gain[: y.shape[1]][None, :]
    off = spec.extra.get("offset")
    if off is not None and mean_speed(rec) <= 0.5:
        y += off[: y.shape[1]][None, :]
    return y


# ------------------------------------------------------------------------------------------
# signatures


def model_modes_hz(ctx: Context, i: int, struct: tuple = ()) -> np.ndarray:
    """Damped natural frequencies (Hz, > 0.5 Hz, sorted) of record i's plant."""
    A, *_ = _plant(ctx, i, struct, None, "current")
    lam = np.linalg.eigvals(A)
    f = np.abs(lam.imag[lam.imag > 0]) / TWO_PI
    return np.sort(f[f > 0.5])


def spectrum(y: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD: (f (F,) Hz, P (F, k) m^2/Hz) of y (N, k), Hann windows of NPERSEG samples."""
    f, P = signal.welch(y, fs=fs, nperseg=min(NPERSEG, len(y)), axis=0, detrend="constant")
    return f, P


def effective_samples(r: np.ndarray, fs: float) -> float:
    """Effective number of independent samples of a coloured residual r (N, k).

    Bartlett's equivalent degrees of freedom of a Gaussian series with spectrum S:
    N_eff = N (sum S)^2 / (F sum S^2) per channel (N for white noise, N x the occupied
    fraction of the band for a narrowband one); summed over the channels.
    """
    _, P = spectrum(r, fs)
    P = P[1:]
    num = P.sum(0) ** 2
    den = P.shape[0] * (P**2).sum(0)
    ratio = np.divide(num, den, out=np.ones_like(num), where=den > 0)
    return float(r.shape[0] * np.clip(ratio, 0.0, 1.0).sum())


def coherence_bias(n: int, n_inputs: int) -> float:
    """Expected multiple coherence of a residual unrelated to the input, as Welch estimates
    it from ``n`` samples with ``n_inputs`` inputs: about n_inputs / (independent segments),
    NPERSEG long and half overlapping. A 1 s record at 2 kHz has 6 segments: with 4 current
    axes, an unrelated tone reads 0.67."""
    segs = max((n - NPERSEG) // (NPERSEG // 2) + 1, 1)
    return float(min(n_inputs / segs, 1.0))


def _coherence(u: np.ndarray, r: np.ndarray, fs: float, spectra: bool = False):
    """(k,) mean over 0-fs/2 of the multiple coherence of each residual channel with u (N, a);
    with ``spectra`` also the coherence per Welch bin, (F, k)."""
    f, Suu = signal.csd(u[:, :, None], u[:, None, :], fs=fs, nperseg=NPERSEG, axis=0)
    out = np.zeros(r.shape[1])
    full = np.zeros((len(f), r.shape[1]))
    Suu = Suu + 1e-30 * np.eye(u.shape[1])[None]
    for c in range(r.shape[1]):
        _, Sru = signal.csd(r[:, c:c + 1], u, fs=fs, nperseg=NPERSEG, axis=0)
        _, Srr = signal.welch(r[:, c], fs=fs, nperseg=NPERSEG)
        x = np.linalg.solve(Suu, Sru.conj()[..., None])[..., 0]
        coh = np.real(np.einsum("fa,fa->f", Sru, x)) / np.maximum(Srr, 1e-300)
        full[:, c] = np.clip(coh, 0, 1)
        out[c] = float(full[1:, c].mean())
    return (out, full) if spectra else out


def _frf_ratio(ctx: Context, i: int, y_meas: np.ndarray, y_pred: np.ndarray
               ) -> dict[str, Any]:
    """Measured / model gain and phase of the direct channels (current j -> internal j).

    Returns {freq_hz, ratio (F, a) complex, delay_s (phase slope), gain_slope}: estimated over
    the frequencies where the input has power (the PRBS band) by H = S_yu S_uu^-1.
    """
    rec = ctx.records[i]
    u = np.asarray(rec.current)
    a = u.shape[1]
    if np.std(u) == 0:
        return {}
    fs = rec.sample_rate_hz
    f, Suu = signal.csd(u[:, :, None], u[:, None, :], fs=fs, nperseg=NPERSEG, axis=0)
    Suu = Suu + 1e-30 * np.eye(a)[None]

    def frf(y: np.ndarray) -> np.ndarray:
        _, Syu = signal.csd(y[:, :a, None], u[:, None, :], fs=fs, nperseg=NPERSEG, axis=0)
        H = np.linalg.solve(np.swapaxes(Suu, 1, 2), np.swapaxes(Syu, 1, 2))
        return np.swapaxes(H, 1, 2)  # (F, a, a)

    Hm, Hp = frf(y_meas), frf(y_pred)
    diag_m = np.einsum("fjj->fj", Hm)
    diag_p = np.einsum("fjj->fj", Hp)
    ratio = diag_m / np.where(np.abs(diag_p) > 0, diag_p, 1.0)
    band = (f > 5.0) & (f < min(0.4 * fs, 400.0))
    ph = np.unwrap(np.angle(ratio[band]), axis=0).mean(1)
    fb = f[band]
    slope = float(np.polyfit(fb, ph, 1)[0]) if len(fb) > 2 else 0.0
    g = np.abs(ratio[band]).mean(1)
    gslope = float(np.polyfit(fb, g, 1)[0]) if len(fb) > 2 else 0.0
    return {"freq_hz": f, "ratio": ratio, "delay_s": -slope / TWO_PI,
            "gain_slope_per_hz": gslope, "gain_ratio_mean": float(g.mean()) if len(g) else 1.0}


def _peaks(f: np.ndarray, P: np.ndarray, modes_hz: np.ndarray, factor: float = 8.0,
           tol: float = 0.08) -> list[dict[str, float]]:
    """Narrowband residual peaks: bins more than ``factor`` x the channel's median PSD and
    local maxima; each with whether the model has a mode within ``tol`` (relative)."""
    out = []
    med = np.median(P[1:])
    for k in range(2, len(f) - 1):
        if P[k] > factor * med and P[k] >= P[k - 1] and P[k] >= P[k + 1]:
            dist = np.abs(modes_hz - f[k])
            near = bool(np.any(dist <= tol * f[k] + 2 * (f[1] - f[0])))
            out.append({"frequency_hz": float(f[k]), "ratio_to_floor": float(P[k] / med),
                        "model_mode_near": near,
                        "model_mode_hz": float(modes_hz[np.argmin(dist)]) if near else None})
    out.sort(key=lambda d: -d["ratio_to_floor"])
    return out[:5]


def regression_gains(ym: np.ndarray, yp: np.ndarray) -> np.ndarray:
    """(ny,) least-squares gain of measured ``ym`` on predicted ``yp`` (N, ny) per channel,
    ``<ym, yp> / <yp, yp>``; 1 (no evidence of a scale) on a channel the model predicts
    below RECORD_FLOOR x its largest channel's RMS (structurally zero: the ratio would divide
    by round-off)."""
    live = significant(rms(yp), RECORD_FLOOR)
    num = np.einsum("nc,nc->c", ym, yp)
    den = np.einsum("nc,nc->c", yp, yp)
    return np.where(live, num / np.where(live, den, 1.0), 1.0)


def signatures(ctx: Context, residuals: list[np.ndarray], preds: list[np.ndarray],
               struct: tuple = ()) -> dict[str, Any]:
    """The residual's evidence, per record and channel, and across records.

    Per record: rms, peak (m), NRMSE per channel; DC offset (m); mean coherence with the
    input; gain of measured on predicted (regression, per channel); FRF ratio phase slope as a
    delay (s); narrowband peaks with whether the model has a mode there; speed-locked
    amplitudes (m) at 1x, 2x, 1/2x, 1/3x for rotating records; x/y and end asymmetry of the
    residual rms. Across records: DC offset against ib^2 and speed^2 (slopes, m/A^2, m/Hz^2).
    """
    out: dict[str, Any] = {"records": []}
    dc_rows = []
    for i, (r, yp) in enumerate(zip(residuals, preds, strict=True)):
        rec = ctx.records[i]
        ym = ctx.measured(i)
        fs = rec.sample_rate_hz
        chans = ctx.channels(i)
        f, P = spectrum(r, fs)
        modes = model_modes_hz(ctx, i, struct)
        dc = r.mean(0)
        gains = regression_gains(ym, yp)
        sp = mean_speed(rec)
        locked = {}
        if sp > 0.5:
            t = np.asarray(rec.time)
            for o in ORDERS:
                X = np.column_stack([np.cos(TWO_PI * o * sp * t), np.sin(TWO_PI * o * sp * t),
                                     np.ones_like(t)])
                coef, *_ = np.linalg.lstsq(X, r, rcond=None)
                locked[f"{o:.3g}x"] = np.hypot(coef[0], coef[1]).tolist()
        rr = np.sqrt(np.mean((r - dc) ** 2, 0))

        def ratio(sel_a: list[int], sel_b: list[int], rr: np.ndarray = rr) -> float:
            a_, b_ = rr[sel_a].mean(), rr[sel_b].mean()
            return float(a_ / b_) if b_ > 0 else 1.0

        xs = [k for k, c in enumerate(chans) if c.split("_")[-1].startswith("x")]
        ys = [k for k, c in enumerate(chans) if c.split("_")[-1].startswith("y")]
        e1 = [k for k, c in enumerate(chans) if c.endswith("1")]
        e2 = [k for k, c in enumerate(chans) if c.endswith("2")]
        frf = _frf_ratio(ctx, i, ym, yp)
        if np.std(rec.current) > 0:
            coh_mean, coh_f = _coherence(np.asarray(rec.current), r, fs, spectra=True)
        else:
            coh_mean, coh_f = np.zeros(r.shape[1]), None
        peaks = []
        bias = coherence_bias(rec.n, np.asarray(rec.current).shape[1])
        for c in range(r.shape[1]):
            for p in _peaks(f, P[:, c], modes):
                k = int(np.argmin(np.abs(f - p["frequency_hz"])))
                raw = (float(coh_f[min(k, len(coh_f) - 1), c]) if coh_f is not None else 0.0)
                p["coherence_at_peak"] = raw
                # the estimate's bias removed: what the input's response explains there
                p["coherence_at_peak_unbiased"] = (max(raw - bias, 0.0) / (1.0 - bias)
                                                   if bias < 1.0 else 0.0)
                peaks.append({"channel": chans[c], **p})
        out["records"].append({
            "path": rec.path, "kind": rec.kind, "speed_hz": sp,
            "bias_current_a": rec.bias_current_a, "channels": chans,
            "rms_m": np.sqrt(np.mean(r**2, 0)).tolist(),
            "peak_m": np.abs(r).max(0).tolist(),
            "nrmse": (rms(r) / ctx.channel_scale(i)).tolist(),
            "dc_offset_m": dc.tolist(),
            "coherence_with_input": coh_mean.tolist(),
            "gain_measured_over_model": gains.tolist(),
            "frf_delay_s": frf.get("delay_s", 0.0),
            "frf_gain_ratio": frf.get("gain_ratio_mean", 1.0),
            "peaks": peaks,
            "model_modes_hz": modes.tolist(),
            "speed_locked_m": locked,
            "x_over_y": ratio(xs, ys) if xs and ys else 1.0,
            "end1_over_end2": ratio(e1, e2) if e1 and e2 else 1.0,
        })
        dc_rows.append((rec.bias_current_a ** 2, sp**2, dc))
    if len(dc_rows) >= 2:
        B2 = np.array([b for b, _, _ in dc_rows])
        S2 = np.array([s for _, s, _ in dc_rows])
        Y = np.array([d for *_, d in dc_rows])
        cols = [np.ones_like(B2)] + [c for c in (B2, S2) if np.ptp(c) > 0]
        coef, *_ = np.linalg.lstsq(np.column_stack(cols), Y, rcond=None)
        k = 1
        for name, c in (("dc_vs_bias2_m_per_a2", B2), ("dc_vs_speed2_m_per_hz2", S2)):
            if np.ptp(c) > 0:
                out[name] = coef[k].tolist()
                k += 1
    return out
