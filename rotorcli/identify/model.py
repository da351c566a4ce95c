"""The parametrised test system (eq. 6.18-6.19), its reduction on a fixed modal basis,
and the identified model."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sla

from ..config import Rig
from ..errors import InputError
from ..fe.assembly import PHI, THETA, Model, X, Y, assemble
from ..fe.modal import member_modes
from .params import ParamsFile, check_against

TWO_PI = 2.0 * np.pi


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
    # (P,) bias current (A) at which each bearing factor applies (``bearings_per_bias``:
    # :func:`per_bias_system`); NaN: at every bias. None: every factor at every bias
    bias_group: np.ndarray | None = None
    bias_ref: float = 0.0  # the model's bias current, A (the group of the base factors)
    # (P, ny) each factor's contribution to the output rows' gains (sensor_scale; None: none)
    dsy: np.ndarray | None = None

    def sensor_gain(self, theta: np.ndarray) -> np.ndarray:
        """(ny,) gain of each output row at ``theta`` (1 without sensor_scale factors)."""
        ny = self.Cy.shape[0]
        if self.dsy is None:
            return np.ones(ny)
        d = np.asarray(theta, float)[:len(self.names)] - 1.0
        return 1.0 + d @ self.dsy

    def active(self, theta: np.ndarray, bias_a: float | None = None) -> np.ndarray:
        """theta - 1 (P,) with the factors that do not apply at bias ``bias_a`` (A; None or
        0: the model's bias) set to 0: a per-bias bearing factor acts only on records at
        its own bias."""
        d = np.asarray(theta, float) - 1.0
        if self.bias_group is None:
            return d
        b = bias_a if bias_a else self.bias_ref
        g = self.bias_group
        on = np.isnan(g) | (np.abs(np.nan_to_num(g) - b) <= 0.01 * max(abs(b), 1e-9))
        return np.where(on, d, 0.0)

    def matrices(self, theta: np.ndarray, bias_a: float | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(K (n, n) without bearings, C (n, n), kn (a,), ki (a,)) at factors ``theta``
        (kn, ki at the model's bias: the factors of the group ``bias_a``, :meth:`active`)."""
        d = self.active(theta, bias_a)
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
    ny = len(model.axes) + len(model.external_axes)
    dsy = np.zeros((P, ny))
    supports = {s.name: s for s in rig.supports if s.name}
    C_base = None
    for i, p in enumerate(params.parameters):
        if p.kind == "sensor_scale":
            for ax in p.axes:
                if p.sensor == "internal":
                    dsy[i, list(model.axes).index(ax)] = 1.0
                elif ax in model.external_axes:
                    dsy[i, len(model.axes) + list(model.external_axes).index(ax)] = 1.0
        elif p.kind in ("bearing_kn", "bearing_ki"):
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
        if not (np.any(dK[i]) or np.any(dC[i]) or np.any(dkn[i]) or np.any(dki[i])
                or np.any(dsy[i])):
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
        bandwidth_hz=model.amplifier_bandwidth_hz or None, delay_s=float(model.loop_delay_s),
        dsy=dsy if np.any(dsy) else None)


def per_bias_system(ps: ParamSystem, biases: list[float], ib_model: float
                    ) -> tuple[ParamSystem, list[int]]:
    """``ps`` with its bearing factors free per bias (``bearings_per_bias``): the bearing_kn
    and bearing_ki factors apply at the model's bias ``ib_model`` (A) only, and a copy of
    each, named ``NAME@<ib>A``, at each other bias in ``biases`` (A) instead of the joint
    eq. 5.12 law (a copy's factor multiplies the law-scaled nominal kn (ib / ib_model)^2,
    ki (ib / ib_model)). Returns (the system, the index in ``ps`` of each factor's source)."""
    others = sorted({round(float(b), 9) for b in biases
                     if b > 0 and abs(b - ib_model) > 0.01 * max(ib_model, 1e-9)})
    bearing = [i for i, k in enumerate(ps.kinds) if k in ("bearing_kn", "bearing_ki")]
    src = list(range(len(ps.names)))
    group = np.full(len(ps.names), np.nan)
    group[bearing] = ib_model
    names, kinds = list(ps.names), list(ps.kinds)
    for b in others:
        for i in bearing:
            src.append(i)
            names.append(f"{ps.names[i]}@{b:g}A")
            kinds.append(ps.kinds[i])
        group = np.concatenate([group, np.full(len(bearing), b)])
    s = np.array(src)
    return replace(ps, names=names, kinds=kinds, dK=ps.dK[s], dC=ps.dC[s], dkn=ps.dkn[s],
                   dki=ps.dki[s], bias_group=group, bias_ref=float(ib_model),
                   dsy=None if ps.dsy is None else ps.dsy[s]), src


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
    outputs: bool = True  # Cy is the sensors' (their sensor_scale gains apply), not e.g. gaps

    @property
    def r(self) -> int:
        return self.Phi.shape[1]

    def matrices(self, theta: np.ndarray, bias_scale: np.ndarray | None = None,
                 bias_a: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K (r, r) incl. bearings, C (r, r), B (r, a) per A) at ``theta``; M_r = I.

        ``bias_scale`` (a,): a record's bias current over the model's, per axis: with the
        axis's bearing constant k0 and gap g0 fixed, kn = k0 ib^2 / g0^3 scales by its
        square and ki = k0 ib / g0^2 by it (eq. 5.12), so the factors stay those of the
        model's bias and records at several biases are fitted jointly. ``bias_a``: the
        record's bias current, A, for per-bias bearing factors (:meth:`ParamSystem.active`)."""
        ps = self.ps
        d = ps.active(theta, bias_a)
        kn = ps.kn0 + d @ ps.dkn
        ki = ps.ki0 + d @ ps.dki
        if bias_scale is not None:
            kn = kn * bias_scale**2
            ki = ki * bias_scale
        K = self.K0 + np.tensordot(d, self.dK, 1) - (self.Bf * kn) @ self.Bf.T
        C = self.C0 + np.tensordot(d, self.dC, 1)
        return K, C, self.Bf * ki

    def eigen(self, theta: np.ndarray, actuator: bool = True,
              bias_scale: np.ndarray | None = None, bias_a: float | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Modal form of the first-order system: (lambda (m,) rad/s, Cv (ny, m), W (m, a))
        with x = V z, Cv = [Cy 0] V and W = V^-1 B; m = 2r, plus a lag state per axis when
        the actuator has a bandwidth (and ``actuator``): i' = w_c (i_demand - i)."""
        K, C, B = self.matrices(theta, bias_scale, bias_a)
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
            A = np.zeros((2 * r, 2 * r))
            A[:r, r:] = np.eye(r)
            A[r:, :r] = -K
            A[r:, r:] = -C
            Bin = np.vstack([np.zeros_like(B), B])
        lam, V = sla.eig(A, overwrite_a=True, check_finite=False)
        W = np.linalg.solve(V, Bin)
        Cv = self.Cy @ V[:r]
        if self.outputs and self.ps.dsy is not None:
            Cv = Cv * self.ps.sensor_gain(theta)[:, None]
        return lam, Cv, W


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



# the identified model
def identified_model(model: Model, ps: ParamSystem, theta: np.ndarray) -> Model:
    """``model`` with K, C, kn, ki at factors ``theta`` (couplings unchanged).

    The bearing constant k0 is re-derived from the identified ki (k0 = ki g0^2 / ib) where
    the bias is positive, so that eq. 5.12 rescaling with the bias keeps the identified ki.
    Identified sensor gains (sensor_scale) scale the sensors' output rows.
    A ``theta`` longer than ``ps``'s factors (``bearings_per_bias``: the per-bias copies come
    after the model's own factors, :func:`per_bias_system`) is taken at the model's bias.
    """
    K, C, kn, ki = ps.matrices(np.asarray(theta, float)[:len(ps.names)])
    gain = ps.sensor_gain(theta)
    a = len(model.axes)
    model = replace(model, C_internal=model.C_internal * gain[:a, None],
                    C_external=model.C_external * gain[a:, None])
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


