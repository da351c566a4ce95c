"""The effect library: physical effects a model may lack, each a small parameterised extension
of the model's prediction plus the signature it leaves in the residual (Sections 6.3, 7.3).

Each :class:`Effect` has physical parameters (names, units), fitted in internal coordinates
``x`` (scaled, or log for a bandwidth) with bounds; ``apply`` adds it to a
:class:`~.residual.Spec`; ``initial`` proposes starting points from the residual signatures
(:func:`~.residual.signatures`); ``evidence`` says which part of the signature it matched.

Library:

- ``external_sensor_scale`` / ``internal_sensor_scale``: calibration gain per axis (Table 4.5);
  residual proportional to the prediction on one sensor set only.
- ``amplifier_lag``: first-order current-amplifier lag, bandwidth Hz; gain falling and phase
  lag growing with frequency.
- ``loop_delay``: pure delay of the current, s; phase lag growing linearly with frequency at
  constant gain.
- ``bearing_eccentricity``: bearing-centre offset per axis, m: static force kn(ib) e (kn ~ ib^2),
  so a DC offset that grows with bias squared, and the law linearised at the offset point
  (kn, ki raised by (e / g0)^2 terms: :func:`offset_point_gains`), taken at the fixed point
  of the fit of e through its static force (:meth:`Eccentricity.stiffness_point`).
- ``sensor_offset`` (records at rest): a constant reading per channel from the first sample,
  the same at every bias: a sensor zero error or the stopped rotor's run-out.
- ``base_plate``: the supports stand on a flexible plate (Section 7.3.2): one lightly damped
  lateral mode (frequency Hz, damping ratio, mass kg) under every named support, external
  sensors measuring relative to the plate; residual peak where the model has no mode.
  Needs the rig YAML in the model artifact (``/config``).
- ``rotor_runout`` (rotating records): a synchronous 1x component of constant amplitude and
  phase per end, seen by both sensor sets, r cos(theta + p) (y 90 degrees behind x).
- ``unbalance`` (rotating records): m e and angle per balancing plane through the model's
  synchronous response at each speed (grows with speed^2, turns at criticals; run-out does
  not).
- ``aero_load`` (rotating records): a static side force c speed^2 at an angle on one rotor
  node (chosen by a linear scan of the DC offsets against each node's static compliance); DC
  offsets growing with speed squared.
- ``cross_coupling`` (records with an input): cross-coupled stiffness kxy, kyx at the rotor's
  heaviest disc (the turbine), added to the reduced stiffness
  (it is not symmetric, so it is projected on the nominal basis rather than re-reduced);
  x/y cross-talk in the response to the input.
- ``support_anisotropy`` (records with an input): x and y stiffness scale factors of the
  named supports of each non-rotating member (e.g. the clamps of each secondary shaft;
  re-assembled); shaft resonances shifted differently per axis and end. Needs ``/config``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..fe.assembly import Model, assemble
from ..reduce import Reduced
from .residual import (
    Context,
    Spec,
    channel_ends,
    mean_speed,
    predict,
    rotor_angle,
    static_compliance,
    unbalance_response,
)

AXES_DEFAULT = ("x1", "y1", "x2", "y2")


@dataclass(frozen=True)
class Effect:
    """Base class. ``params`` names, ``units``; subclasses implement the hooks."""

    name: str = ""
    signature: str = ""

    def param_names(self, ctx: Context) -> list[str]:
        raise NotImplementedError

    def units(self, ctx: Context) -> list[str]:
        raise NotImplementedError

    def available(self, ctx: Context) -> bool:
        return True

    def initial(self, ctx: Context, sig: dict[str, Any]) -> list[np.ndarray]:
        """Starting points, internal coordinates."""
        raise NotImplementedError

    def bounds(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def to_phys(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, float)

    def null(self, ctx: Context) -> np.ndarray | None:
        """Internal coordinates of "no effect" (NaN for a parameter without one, e.g. a
        phase), or None if the effect has no such point inside its range."""
        return None

    def limits(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) boolean masks, one entry per parameter: the bounds that are a physical
        limit of what records resolve rather than the edge of a plausible range (a plate's
        damping ratio at its floor: lighter than the records resolve). A fit ending on such
        a bound absorbs no model error, so :func:`~.rank.at_bound` does not refuse it."""
        n = len(self.param_names(ctx))
        return np.zeros(n, bool), np.zeros(n, bool)

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        raise NotImplementedError

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        return self.signature

    def truth(self, ctx: Context, p: np.ndarray) -> dict[str, Any]:
        """The effect as a fragment of the virtual rig's ``truth:`` schema
        (:mod:`rotorcli.sim.truth`), physical parameters ``p``: the augmented model's
        vocabulary, so that a simulation of the augmented model runs it as the rig would."""
        raise NotImplementedError


# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SensorScale(Effect):
    """Per-axis calibration gain of one sensor set (``which`` = internal or external)."""

    which: str = "external"

    def _axes(self, ctx: Context) -> list[str]:
        return list(ctx.model.axes if self.which == "internal" else ctx.model.external_axes)

    def param_names(self, ctx: Context) -> list[str]:
        return [f"scale_{a}" for a in self._axes(ctx)]

    def units(self, ctx: Context) -> list[str]:
        return ["1"] * len(self._axes(ctx))

    def available(self, ctx: Context) -> bool:
        return self.which == "internal" or all(r.external is not None for r in ctx.records)

    def _cols(self, ctx: Context) -> np.ndarray:
        a = len(ctx.model.axes)
        n = len(self._axes(ctx))
        return np.arange(n) if self.which == "internal" else a + np.arange(n)

    def initial(self, ctx: Context, sig: dict[str, Any]) -> list[np.ndarray]:
        g = np.mean([np.asarray(r["gain_measured_over_model"])[self._cols(ctx)]
                     for r in sig["records"]], axis=0)
        return [np.clip(g, 0.25, 4.0), np.ones(len(g))]

    def bounds(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        n = len(self._axes(ctx))
        return np.full(n, 0.2), np.full(n, 5.0)

    def null(self, ctx: Context) -> np.ndarray:
        return np.ones(len(self._axes(ctx)))

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        ny = len(ctx.model.axes) + len(ctx.model.external_axes)
        g = spec.gain.copy() if spec.gain is not None else np.ones(ny)
        g[self._cols(ctx)] *= p
        spec.gain = g

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        return (f"{self.which} channels scale with the prediction (measured/model gain "
                f"{', '.join(f'{v:.3g}' for v in p)}); the other sensor set agrees")

    def truth(self, ctx: Context, p: np.ndarray) -> dict[str, Any]:
        scale = {a: float(v) for a, v in zip(self._axes(ctx), p, strict=True)}
        return {"sensors": {self.which: {"scale": scale}}}


@dataclass(frozen=True)
class AmplifierLag(Effect):
    """First-order amplifier lag; internal x = ln(bandwidth / 1 Hz)."""

    def param_names(self, ctx: Context) -> list[str]:
        return ["bandwidth_hz"]

    def units(self, ctx: Context) -> list[str]:
        return ["Hz"]

    def initial(self, ctx: Context, sig: dict[str, Any]) -> list[np.ndarray]:
        d = np.median([r["frf_delay_s"] for r in sig["records"]])
        out = [np.log([300.0]), np.log([3000.0])]
        if d > 1e-6:
            out.insert(0, np.log([np.clip(1 / (2 * np.pi * d), 20.0, 2e4)]))
        return out

    def bounds(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        return np.log([10.0]), np.log([5e4])

    def to_phys(self, x: np.ndarray) -> np.ndarray:
        return np.exp(np.asarray(x, float))

    def null(self, ctx: Context) -> np.ndarray:
        return self.bounds(ctx)[1]  # the widest bandwidth: no lag

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        spec.bandwidth_hz = float(p[0])

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        return (f"residual coherent with the input, phase lag growing with frequency and "
                f"falling gain: a first-order lag at {p[0]:.4g} Hz")

    def truth(self, ctx: Context, p: np.ndarray) -> dict[str, Any]:
        return {"amplifier": {"bandwidth_hz": float(p[0])}}


@dataclass(frozen=True)
class LoopDelay(Effect):
    """Pure loop delay of the current; internal x = delay in ms."""

    def param_names(self, ctx: Context) -> list[str]:
        return ["delay_s"]

    def units(self, ctx: Context) -> list[str]:
        return ["s"]

    def initial(self, ctx: Context, sig: dict[str, Any]) -> list[np.ndarray]:
        d = float(np.median([r["frf_delay_s"] for r in sig["records"]]))
        return [np.array([np.clip(d * 1e3, 0.0, 2.0)]), np.array([0.1])]

    def bounds(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        return np.array([0.0]), np.array([5.0])

    def to_phys(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, float) * 1e-3

    def null(self, ctx: Context) -> np.ndarray:
        return np.zeros(len(self.param_names(ctx)))

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        spec.delay_s = float(p[0])

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        return (f"residual coherent with the input, phase lag growing linearly with "
                f"frequency at constant gain: a loop delay of {p[0] * 1e6:.4g} us")

    def truth(self, ctx: Context, p: np.ndarray) -> dict[str, Any]:
        return {"amplifier": {"delay_s": float(p[0])}}


def offset_point_gains(kn: np.ndarray | float, ki: np.ndarray | float,
                       e: np.ndarray | float, g0: np.ndarray | float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(kn N/m, ki N/A) of eq. 5.9 linearised at the gap offset ``e`` m instead of at the
    magnetic centre; ``kn``, ``ki`` the centre's values (eq. 5.12, any bias), ``g0`` m the
    nominal gap; arguments broadcast, |e| < g0.

    F = k0/4 [(ib + ic)^2 / (g0 - d)^2 - (ib - ic)^2 / (g0 + d)^2]; at d = e, ic = 0:
    dF/dd = k0 ib^2 / 2 [(g0 - e)^-3 + (g0 + e)^-3] and dF/dic = k0 ib / 2 [(g0 - e)^-2
    + (g0 + e)^-2], i.e. with u = e / g0, kn(e) = kn [(1 - u)^-3 + (1 + u)^-3] / 2
    (= kn (1 + 6 u^2 + ...)) and ki(e) = ki [(1 - u)^-2 + (1 + u)^-2] / 2 (= ki (1 + 3 u^2
    + ...)): even in e, the same ratios at every bias."""
    u = np.asarray(e, float) / np.asarray(g0, float)
    rn = 0.5 * ((1.0 - u) ** -3 + (1.0 + u) ** -3)
    ri = 0.5 * ((1.0 - u) ** -2 + (1.0 + u) ** -2)
    return np.asarray(kn, float) * rn, np.asarray(ki, float) * ri


def offset_force_ratio(e: np.ndarray | float, g0: np.ndarray | float) -> np.ndarray:
    """The static force of eq. 5.9 at d = e, ic = 0 over its linear part kn e (eq. 5.12):
    k0 ib^2 g0 e / (g0^2 - e^2)^2 / (k0 ib^2 e / g0^3) = 1 / (1 - u^2)^2, u = e / g0."""
    u = np.asarray(e, float) / np.asarray(g0, float)
    return 1.0 / (1.0 - u**2) ** 2


def static_gap_offset(red: Reduced, e: np.ndarray) -> np.ndarray:
    """(a,) m: the gap displacement the static force kn e (``e`` (a,) m, kn at the reduced
    model's nominal bias) causes in the open-loop records, Bf^T (K0 - Bf diag(kn) Bf^T)^-1
    Bf (kn e): the bearings' negative stiffness pulls the rotor further off centre (thesis
    rig 6-13 % of e at 3 A, 3-6 % at 2 A; generated rig of :mod:`.cases` <= 2.6 %). The
    first-order solution of the nonlinear static equilibrium (error O((e / g0)^2)). Zero for
    a first-order reduced model (no stiffness matrix)."""
    e = np.asarray(e, float)
    if red.kind != "second-order" or red.K0 is None or red.Bf is None:
        return np.zeros_like(e)
    K = red.K0 - red.Bf @ np.diag(red.kn) @ red.Bf.T
    return red.Bf.T @ np.linalg.solve(K, red.Bf @ (red.kn * e))


def operating_offset(red: Reduced, e: np.ndarray) -> np.ndarray:
    """(a,) m: the gap offset the bearings are linearised at, e plus the static deflection
    at the model's nominal bias (:func:`static_gap_offset`; a record at another bias
    deflects a little differently, which this point leaves out)."""
    e = np.asarray(e, float)
    return e + static_gap_offset(red, e)


def _linearised_gap(gap: np.ndarray) -> np.ndarray:
    """(a,) m: each axis's nominal gap, inf where it has none (gap <= 0): there u = e / g0 = 0,
    so the offset-point functions leave that axis's kn, ki and force as they are."""
    gap = np.asarray(gap, float)
    return np.where(gap > 0, gap, np.inf)


def _ecc_reduced(ctx: Context, red: Reduced, params: tuple) -> Reduced:
    """``red`` with each axis's kn and ki linearised at its operating offset (the stiffness
    point ``params`` (a,) m plus its static deflection: :func:`operating_offset`,
    :func:`offset_point_gains`); axes without a gap row keep theirs."""
    g0 = _linearised_gap(red.gap)
    kn, ki = offset_point_gains(red.kn, red.ki, operating_offset(red, np.asarray(params)), g0)
    return dataclasses.replace(red, kn=kn, ki=ki)


POINT_PASSES = 2  # fixed-point passes of the stiffness point (the second moves e < 0.3 %)


@dataclass(frozen=True)
class Eccentricity(Effect):
    """Bearing-centre offset per axis; internal x in um. The rig's law sees d + e (eq. 5.9):
    a static force (k0 ib^2 g0 e / (g0^2 - e^2)^2, kn(ib) e to first order: a DC offset
    growing with ib^2) and, at the offset point, each axis's kn and ki raised by (e /
    g0)^2 terms (:func:`offset_point_gains`): the dynamics change too, the same ratio at
    every bias, which no sensor offset (a constant reading) or amplifier lag does.

    The bearings are linearised at the stiffness point (:meth:`stiffness_point`), a fixed
    point of the fit of e through its static force, not at each trial e of the fit: the
    stiffness change is (e / g0)^2 small, a weak lever on e that the model's own dynamic
    errors (on the generated rig, a missing modal damping that is half the clean residual)
    pull on; through it the fitted e came out 4-9 % low, at the fixed point 0.2-1.7 %.
    ``point`` (a,) m: a given stiffness point (None: the context's)."""

    point: tuple[float, ...] | None = None

    def _register(self, ctx: Context) -> None:
        ctx.reduced_builders.setdefault(self.name, _ecc_reduced)

    def stiffness_point(self, ctx: Context) -> np.ndarray:
        """(a,) m: the offset the bearings are linearised at. Unless ``point`` is given, the
        fixed point of e = fit(records | bearings linearised at e), the eccentricity alone on
        the context's records, from e = 0 (:data:`POINT_PASSES` passes); once per context."""
        if self.point is not None:
            return np.asarray(self.point, float)
        key = f"{self.name}:point"
        if key not in ctx.extra:
            from . import rank

            base = rank.baseline(ctx)
            n_eff = rank.n_effective(ctx, base)
            q = np.zeros(len(ctx.model.axes))
            for _ in range(POINT_PASSES):
                f = rank.fit(ctx, [dataclasses.replace(self, point=tuple(q))], [[q * 1e6]],
                             n_eff)
                if not np.all(np.isfinite(f.params[0])):
                    break
                q = np.asarray(f.params[0], float)
            ctx.extra[key] = q
        return ctx.extra[key]

    def available(self, ctx: Context) -> bool:
        self._register(ctx)
        return True

    def param_names(self, ctx: Context) -> list[str]:
        return [f"eccentricity_{a}" for a in ctx.model.axes]

    def units(self, ctx: Context) -> list[str]:
        return ["m"] * len(ctx.model.axes)

    def initial(self, ctx: Context, sig: dict[str, Any]) -> list[np.ndarray]:
        self._register(ctx)
        lo, hi = self.bounds(ctx)
        return [np.clip(self.stiffness_point(ctx) * 1e6, 0.99 * lo, 0.99 * hi)]

    def bounds(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        # a quarter of the nominal gap (um): beyond it the offset is a gross assembly error
        # and the linearised law (eq. 5.12) no longer holds
        g = 0.25e6 * np.where(ctx.model.gap > 0, ctx.model.gap, 1.2e-3)
        return -g, g

    def to_phys(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, float) * 1e-6

    def null(self, ctx: Context) -> np.ndarray:
        return np.zeros(len(self.param_names(ctx)))

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        self._register(ctx)
        p = np.asarray(p, float)
        q = self.stiffness_point(ctx)
        g0 = _linearised_gap(ctx.model.gap)
        # the prediction's static force is (the struct's kn, at the stiffness point) x
        # force_offset_m: the offset that makes it the law's static force at d = e
        key = (f"{self.name}:kn_ratio", tuple(q), spec.struct)
        if key not in ctx.extra:
            ctx.extra[key] = offset_point_gains(
                1.0, 1.0, operating_offset(ctx.reduced(spec.struct), q), g0)[0]
        rn = ctx.extra[key]
        e = spec.force_offset_m.copy() if spec.force_offset_m is not None else np.zeros(len(p))
        spec.force_offset_m = e + p * offset_force_ratio(p, g0) / rn
        if np.any(q != 0):
            spec.struct = spec.struct + ((self.name, tuple(float(v) for v in q)),)

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        dc = np.max([np.max(np.abs(r["dc_offset_m"])) for r in sig["records"]])
        txt = f"DC offsets up to {dc * 1e6:.3g} um not coherent with the input"
        if "dc_vs_bias2_m_per_a2" in sig:
            txt += " growing with bias current squared"
        g0 = _linearised_gap(ctx.model.gap)
        rn = offset_point_gains(1.0, 1.0, operating_offset(ctx.reduced(()), p), g0)[0]
        return (txt + "; a static bearing force kn(ib) e (kn ~ ib^2) and the bearings' "
                f"stiffness at the offset point (kn up to {100 * (rn.max() - 1):.2g} % higher)")

    def truth(self, ctx: Context, p: np.ndarray) -> dict[str, Any]:
        return {"bearings": {"eccentricity": {a: float(v) for a, v in
                                              zip(ctx.model.axes, p, strict=True)}}}


@dataclass(frozen=True)
class SensorOffset(Effect):
    """A constant reading per channel, the same in every record at rest and present from the
    first sample: a sensor zero error, or the rotor's run-out at a standstill (r cos(p) at
    the angle where it stopped, Section 6.5.2); internal x in um. A bearing eccentricity
    differs: its static force grows from the start of the record (the bias switched on) and
    with the bias squared."""

    def _at_rest(self, ctx: Context) -> list[int]:
        return [i for i, r in enumerate(ctx.records) if mean_speed(r) <= 0.5]

    def param_names(self, ctx: Context) -> list[str]:
        return [f"offset_{c.replace('internal_', 'int_').replace('external_', 'ext_')}"
                for c in ctx.channels(0)]

    def units(self, ctx: Context) -> list[str]:
        return ["m"] * len(ctx.channels(0))

    def available(self, ctx: Context) -> bool:
        rest = self._at_rest(ctx)
        return bool(rest) and len({len(ctx.channels(i)) for i in rest}) == 1

    def initial(self, ctx: Context, sig: dict[str, Any]) -> list[np.ndarray]:
        rest = self._at_rest(ctx)
        first = np.mean([_bare_residual(ctx, i)[:8].mean(axis=0) for i in rest], axis=0)
        return [first * 1e6, np.zeros(len(first))]

    def bounds(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        n = len(ctx.channels(0))
        return np.full(n, -2000.0), np.full(n, 2000.0)

    def to_phys(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, float) * 1e-6

    def null(self, ctx: Context) -> np.ndarray:
        return np.zeros(len(self.param_names(ctx)))

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        spec.extra = {**spec.extra, "offset": np.asarray(p, float)}

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        return (f"constant readings from the first sample, the same at every bias "
                f"({', '.join(f'{v * 1e6:.3g}' for v in p)} um): a sensor zero or the "
                "stopped rotor's run-out, not a force")

    def truth(self, ctx: Context, p: np.ndarray) -> dict[str, Any]:
        return {}  # a constant reading: no part of the dynamics or of the virtual rig


def transplant(ctx: Context, new: Model, moved: dict[str, str] | None = None) -> Model:
    """``new`` (re-assembled from the rig YAML with an effect) plus what the model under
    diagnosis has that the YAML's nominal assembly has not (the identified stiffness,
    damping and bearing values), on the DOFs the two share (an added member's DOFs come
    last). A nominal model passes through unchanged.

    ``moved``: {support node: node it now stands on} (a base plate): the identified change
    of such a support goes into the spring between the node and the plate, where the
    support now is. The support's part of the change at a lateral DOF is the change's row
    sum over the DOFs of that direction (a member's or coupling's stiffness and damping give
    no force under a rigid translation; a support to ground does). Left as a spring to ground
    (as before issue 15), an identified softening of a stiff clamp (factor 0.8 of 1e8 N/m)
    became a -2e7 N/m spring to ground under a plate mounted at 2e6 N/m: an unstable
    structure, every plate refused (score -inf) on any identified model."""
    from ..config import parse_rig

    if ctx.rig is None:
        ctx.rig = parse_rig(ctx.rig_text)
    if "nominal_model" not in ctx.extra:
        ctx.extra["nominal_model"] = assemble(ctx.rig)
    base: Model = ctx.extra["nominal_model"]
    m0 = ctx.model
    n = base.n_dof
    if m0.n_dof != n or new.n_dof < n or new.dof_labels[:n] != base.dof_labels:
        return new
    upd: dict[str, Any] = {}
    for k in ("M", "K", "C", "G", "K_active", "C_active", "K_inactive", "C_inactive"):
        X = getattr(new, k).copy()
        X[:n, :n] += getattr(m0, k) - getattr(base, k)
        upd[k] = X
    for k in ("C_internal", "C_external"):
        X = getattr(new, k).copy()
        X[:, :n] += getattr(m0, k) - getattr(base, k)
        upd[k] = X
    labels = list(base.dof_labels)
    lateral = [np.array([i for i, lab in enumerate(labels) if lab.endswith(f".{p}")])
               for p in ("x", "y")]
    for node, onto in (moved or {}).items():
        j, q = new.node_index[node], new.node_index[onto]
        for k in ("K", "C"):
            X, dX = upd[k], getattr(m0, k) - getattr(base, k)
            for a in (0, 1):  # x, y
                d = float(dX[j + a, lateral[a]].sum())
                X[j + a, q + a] -= d
                X[q + a, j + a] -= d
                X[q + a, q + a] += d
    for k in ("kn", "ki", "bearing_constant"):
        upd[k] = getattr(m0, k).copy()
    return dataclasses.replace(new, **upd)


PLATE_ROLE, SUPPORTS_ROLE = "plate", "supports"


def _rig_structure(ctx: Context, model: Model, items: tuple) -> Model:
    """The model with every re-assembling structural effect of ``items`` ((effect name,
    params), ...): the supports' scale factors (:class:`SupportAnisotropy`) and then the
    base plate under the (scaled) supports (:class:`BasePlatePlate`), in the virtual rig's
    order (rotorcli.sim.truth: ``base_plate_rig(scaled_supports_rig(rig))``), assembled once
    and transplanted (:func:`transplant`). Joint (:meth:`Context.model_for`): each of these
    re-assembles the rig from its YAML, so one at a time the last would discard the first."""
    from ..config import parse_rig
    from ..sim.truth import (
        PLATE_NODES,
        BasePlate,
        SupportScale,
        Truth,
        base_plate_rig,
        scaled_supports_rig,
    )

    if ctx.rig is None:
        ctx.rig = parse_rig(ctx.rig_text)
    rig = ctx.rig
    roles = ctx.extra.get("structure_roles", {})
    plate, scales = None, []
    for name, params in items:
        if roles.get(name) == PLATE_ROLE:
            f, zeta, mass = params
            plate = BasePlate(mass=mass, frequency_hz=f, damping_ratio=zeta)
        elif roles.get(name) == SUPPORTS_ROLE:
            for k, names in enumerate(_support_groups(ctx).values()):
                scales += [SupportScale(support=n, x=params[2 * k], y=params[2 * k + 1])
                           for n in names]
    truth = Truth(base_plate=plate, supports=scales)
    m = assemble(base_plate_rig(scaled_supports_rig(rig, truth), truth))
    if plate is None:
        return transplant(ctx, m)
    ip = m.node_index[PLATE_NODES[0]]
    for r, ax in enumerate(m.external_axes):
        m.C_external[r, ip + (0 if ax[0] == "x" else 1)] -= 1.0
    moved = {sp.node: PLATE_NODES[0] for sp in rig.supports if sp.name}
    return transplant(ctx, m, moved)


_rig_structure.joint = True  # type: ignore[attr-defined]


def _register(ctx: Context, name: str, role: str) -> None:
    """Effect ``name`` re-assembles the rig as ``role`` (:func:`_rig_structure`)."""
    ctx.builders.setdefault(name, _rig_structure)
    ctx.extra.setdefault("structure_roles", {})[name] = role


PLATE_GRID_HZ = tuple(float(f) for f in np.geomspace(10.0, 400.0, 14))


def _input_rss(ctx: Context, spec: Spec) -> float:
    """Weighted RSS (1 / channel RMS) of ``spec``'s prediction over the records with an
    input current; inf for a structure the reduction refuses."""
    recs = [i for i, r in enumerate(ctx.records) if np.std(r.current) > 0]
    try:
        return float(sum(np.sum(((ctx.measured(i) - predict(ctx, i, spec))
                                 / ctx.channel_scale(i)) ** 2) for i in recs))
    except Exception:  # noqa: BLE001 - a grid point the structure cannot take
        return math.inf


def _plate_builder(ctx: Context, model: Model, params: tuple) -> Model:
    """The model with a base plate of ``params`` (f Hz, zeta, mass kg) alone."""
    ctx.extra.setdefault("structure_roles", {})["base_plate"] = PLATE_ROLE
    return _rig_structure(ctx, model, (("base_plate", params),))


def _anisotropy_builder(ctx: Context, model: Model, params: tuple) -> Model:
    """The model with the support scale factors ``params`` (x, y per member) alone."""
    ctx.extra.setdefault("structure_roles", {})["support_anisotropy"] = SUPPORTS_ROLE
    return _rig_structure(ctx, model, (("support_anisotropy", params),))


def _with_current(ctx: Context, spec: Spec) -> Spec:
    """``spec`` with the effects already chosen (``ctx.extra['current']``, set by the ranking
    round: (effects, params)) applied ahead of it: a start search for a further effect must
    see the model it will be added to."""
    effects, params = ctx.extra.get("current", ([], []))
    out = Spec()
    for e, p in zip(effects, params, strict=True):
        e.apply(ctx, out, p)
    out.struct = out.struct + spec.struct
    return out


@dataclass(frozen=True)
class BasePlatePlate(Effect):
    """A flexible base plate under every named support; internal x = (ln f, ln zeta, ln m)."""

    def param_names(self, ctx: Context) -> list[str]:
        return ["frequency_hz", "damping_ratio", "mass_kg"]

    def units(self, ctx: Context) -> list[str]:
        return ["Hz", "1", "kg"]

    def available(self, ctx: Context) -> bool:
        if not ctx.rig_text:
            return False
        _register(ctx, self.name, PLATE_ROLE)
        return True

    def initial(self, ctx: Context, sig: dict[str, Any]) -> list[np.ndarray]:
        peaks = sorted((p for r in sig["records"] for p in r["peaks"]
                        if not p["model_mode_near"]), key=lambda p: -p["ratio_to_floor"])
        starts = []
        for p in peaks:
            f = p["frequency_hz"]
            if all(abs(f - s) > 0.1 * s for s in starts) and 5.0 < f < 400.0:
                starts.append(f)
        starts = starts[:2]
        # the plate's frequency on a coarse grid (the model with the effects already chosen):
        # a peak of a residual that another effect distorts (a sensor scale) may lie far
        # from the plate's mode, and a local fit from it slides to a plate that mimics that
        # effect instead
        best, fb = math.inf, 60.0
        for f in PLATE_GRID_HZ:
            key = tuple(float(f"{v:.6g}") for v in (f, 0.02, 60.0))
            r = _input_rss(ctx, _with_current(ctx, Spec(struct=((self.name, key),))))
            if r < best:
                best, fb = r, f
        if all(abs(fb - s) > 0.1 * s for s in starts):
            starts.insert(0, fb)
        return [np.log([f, 0.02, 60.0]) for f in starts[:3]]

    def bounds(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        return np.log([3.0, 0.002, 5.0]), np.log([500.0, 0.3, 1000.0])

    def limits(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        # the damping floor, 0.002, is below what a record of T ~ 1 s resolves at the
        # plate's frequencies (half-power width 2 zeta f < 1 / T), and the structure's own
        # damping (the members', modal) acts on the plate mode beside it: a plate that ends
        # there is "lightly damped", not an error absorbed (seen: 52 Hz plate, 0.002 +/- a
        # factor e^7, refused, and an external sensor scale accepted in its place)
        return np.array([False, True, False]), np.zeros(3, bool)

    def to_phys(self, x: np.ndarray) -> np.ndarray:
        return np.exp(np.asarray(x, float))

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        _register(ctx, self.name, PLATE_ROLE)
        key = tuple(float(f"{v:.6g}") for v in p)
        spec.struct = spec.struct + ((self.name, key),)

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        peaks = [p_ for r in sig["records"] for p_ in r["peaks"] if not p_["model_mode_near"]]
        where = (f"residual peak at {peaks[0]['frequency_hz']:.4g} Hz where the model has no "
                 "mode" if peaks else "residual coherent with the input")
        return (f"{where}; an extra lightly damped support mode at {p[0]:.4g} Hz "
                f"(damping {p[1]:.3g}, {p[2]:.3g} kg)")

    def truth(self, ctx: Context, p: np.ndarray) -> dict[str, Any]:
        return {"base_plate": {"frequency_hz": float(p[0]), "damping_ratio": float(p[1]),
                               "mass": float(p[2])}}


# ------------------------------------------------------------------------------------------
# speed-dependent effects (rotating records)


def _rotating(ctx: Context) -> list[int]:
    return [i for i, r in enumerate(ctx.records) if r.speed is not None and mean_speed(r) > 0.5]


def _with_input(ctx: Context) -> bool:
    return any(np.std(r.current) > 0 for r in ctx.records)


def _bare_residual(ctx: Context, i: int) -> np.ndarray:
    return ctx.measured(i) - predict(ctx, i, Spec())


def _ends(ctx: Context) -> list[str]:
    return sorted({a[1:] for a in list(ctx.model.axes) + list(ctx.model.external_axes)})


def _wrap_deg(v: np.ndarray) -> np.ndarray:
    return (np.asarray(v, float) + 180.0) % 360.0 - 180.0


@dataclass(frozen=True)
class RotorRunout(Effect):
    """Run-out per end: internal x = [amplitude um, phase deg] per end."""

    def param_names(self, ctx: Context) -> list[str]:
        return [n for e in _ends(ctx) for n in (f"amplitude_{e}", f"phase_{e}")]

    def units(self, ctx: Context) -> list[str]:
        return ["m", "deg"] * len(_ends(ctx))

    def available(self, ctx: Context) -> bool:
        return bool(_rotating(ctx))

    def initial(self, ctx: Context, sig: dict[str, Any]) -> list[np.ndarray]:
        out = []
        for e in _ends(ctx):
            rows, rhs = [], []
            for i in _rotating(ctx):
                th = rotor_angle(ctx.records[i])
                r = _bare_residual(ctx, i)
                for c, (plane, end) in enumerate(channel_ends(ctx, i)):
                    if end != e:
                        continue
                    # x: u cos th - v sin th; y: u sin th + v cos th (u + i v = a e^{ip})
                    cu, cv = ((np.cos(th), -np.sin(th)) if plane == "x"
                              else (np.sin(th), np.cos(th)))
                    rows.append(np.column_stack([cu, cv]))
                    rhs.append(r[:, c] - r[:, c].mean())
            if rows:
                (u, v), *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
            else:
                u = v = 0.0
            out += [np.hypot(u, v) * 1e6, math.degrees(math.atan2(v, u))]
        return [np.array(out)]

    def bounds(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        n = len(_ends(ctx))
        return np.tile([0.0, -720.0], n), np.tile([2000.0, 720.0], n)

    def to_phys(self, x: np.ndarray) -> np.ndarray:
        p = np.asarray(x, float).copy()
        p[0::2] *= 1e-6
        p[1::2] = _wrap_deg(p[1::2])
        return p

    def null(self, ctx: Context) -> np.ndarray:
        return np.tile([0.0, np.nan], len(_ends(ctx)))

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        spec.extra = {**spec.extra, "runout": {
            e: (float(p[2 * k]), math.radians(float(p[2 * k + 1])))
            for k, e in enumerate(_ends(ctx))}}

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        amps = ", ".join(f"end {e}: {p[2 * k] * 1e6:.3g} um at {p[2 * k + 1]:.3g} deg"
                         for k, e in enumerate(_ends(ctx)))
        return ("a synchronous 1x residual of constant amplitude and phase at every speed, on "
                f"both sensor sets of an end: rotor run-out ({amps})")

    def truth(self, ctx: Context, p: np.ndarray) -> dict[str, Any]:
        return {"runout": [{"end": int(e), "amplitude": float(p[2 * k]),
                            "phase": float(p[2 * k + 1])} for k, e in enumerate(_ends(ctx))]}


def balancing_planes(ctx: Context) -> list[str]:
    """Rotor nodes that carry an unbalance: the rig's declared unbalance nodes (its
    balancing planes), else its rotor discs (the two heaviest), else the rotor's middle
    node."""
    if "balancing_planes" not in ctx.extra:
        nodes = _rotor_nodes(ctx)
        planes: list[str] = []
        if ctx.rig_text:
            from ..config import parse_rig

            if ctx.rig is None:
                ctx.rig = parse_rig(ctx.rig_text)
            planes = list(dict.fromkeys(u.node for u in ctx.rig.unbalance if u.node in nodes))
            if not planes:
                discs = sorted((d for d in ctx.rig.discs if d.node in nodes),
                               key=lambda d: -d.mass)[:2]
                planes = [d.node for d in discs]
        ctx.extra["balancing_planes"] = planes or [nodes[len(nodes) // 2]]
    return ctx.extra["balancing_planes"]


UB_SCALE = 1e-6  # kg m per internal unit (1 g mm)


@dataclass(frozen=True)
class RotorUnbalance(Effect):
    """Unbalance m e and angle per balancing plane (:func:`balancing_planes`): internal x =
    [m e in g mm, angle deg] per plane. Its response goes through the model at each
    sample's speed (:func:`~.residual.unbalance_response`): it grows with speed^2 and turns
    at the model's critical speeds, where a run-out keeps a constant amplitude and phase
    at every speed (and is present at slow roll)."""

    def param_names(self, ctx: Context) -> list[str]:
        return [n for p in balancing_planes(ctx) for n in (f"unbalance_{p}", f"angle_{p}")]

    def units(self, ctx: Context) -> list[str]:
        return ["kg m", "deg"] * len(balancing_planes(ctx))

    def available(self, ctx: Context) -> bool:
        return bool(_rotating(ctx))

    def initial(self, ctx: Context, sig: dict[str, Any]) -> list[np.ndarray]:
        """Linear least squares of the bare residual on each plane's unit response."""
        planes = balancing_planes(ctx)
        cols, rhs = [], []
        for i in _rotating(ctx):
            w = 1.0 / ctx.channel_scale(i)
            r = _bare_residual(ctx, i)
            rhs.append(((r - r.mean(0)) * w).ravel())
            row = []
            for p in planes:
                h = unbalance_response(ctx, i, (), p) * w  # Re(h (a + j b)) = a Re h - b Im h
                row += [h.real.ravel(), -h.imag.ravel()]
            cols.append(np.column_stack(row))
        ab, *_ = np.linalg.lstsq(np.vstack(cols), np.concatenate(rhs), rcond=None)
        out = []
        for k in range(len(planes)):
            a, b = ab[2 * k], ab[2 * k + 1]
            out += [min(math.hypot(a, b) / UB_SCALE, 9e5), math.degrees(math.atan2(b, a))]
        return [np.array(out)]

    def bounds(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        n = len(balancing_planes(ctx))
        return np.tile([0.0, -720.0], n), np.tile([1e6, 720.0], n)

    def null(self, ctx: Context) -> np.ndarray:
        return np.tile([0.0, np.nan], len(balancing_planes(ctx)))

    def to_phys(self, x: np.ndarray) -> np.ndarray:
        p = np.asarray(x, float).copy()
        p[0::2] *= UB_SCALE
        p[1::2] = _wrap_deg(p[1::2])
        return p

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        spec.extra = {**spec.extra, "unbalance": [
            (n, float(p[2 * k]), math.radians(float(p[2 * k + 1])))
            for k, n in enumerate(balancing_planes(ctx))]}

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        txt = ", ".join(f"{n}: {p[2 * k] * 1e6:.3g} g mm at {p[2 * k + 1]:.3g} deg"
                        for k, n in enumerate(balancing_planes(ctx)))
        return ("a synchronous 1x residual growing with speed^2 through the model's response "
                f"(not constant, as a run-out's): unbalance ({txt})")

    def truth(self, ctx: Context, p: np.ndarray) -> dict[str, Any]:
        radius = 0.05
        return {"unbalance": [{"node": n, "mass": float(p[2 * k]) / radius, "radius": radius,
                               "phase": float(p[2 * k + 1])}
                              for k, n in enumerate(balancing_planes(ctx))]}


def _rotor_nodes(ctx: Context) -> list[str]:
    return list(ctx.model.rotor.nodes)


@dataclass(frozen=True)
class AeroLoad(Effect):
    """Static side force c speed^2 at one rotor node; internal x = [c in 1e-4 N/Hz^2, angle
    deg]. The node is chosen in :meth:`initial` (``ctx.extra['aero_node']``)."""

    def param_names(self, ctx: Context) -> list[str]:
        return ["coefficient", "angle"]

    def units(self, ctx: Context) -> list[str]:
        return ["N/Hz^2", "deg"]

    def available(self, ctx: Context) -> bool:
        return len({round(mean_speed(ctx.records[i]), 1) for i in _rotating(ctx)}) >= 2

    def _node(self, ctx: Context) -> str:
        nodes = _rotor_nodes(ctx)
        return ctx.extra.get("aero_node", nodes[len(nodes) // 2])

    def initial(self, ctx: Context, sig: dict[str, Any]) -> list[np.ndarray]:
        rot = _rotating(ctx)
        w = [1.0 / ctx.channel_scale(i) for i in rot]
        dc = [(_bare_residual(ctx, i)).mean(0) for i in rot]
        best = None
        for node in _rotor_nodes(ctx):
            A = np.vstack([wi[:, None] * mean_speed(ctx.records[i]) ** 2
                           * static_compliance(ctx, i, (), node)
                           for i, wi in zip(rot, w, strict=True)])
            b = np.concatenate([wi * d for wi, d in zip(w, dc, strict=True)])
            f, *_ = np.linalg.lstsq(A, b, rcond=None)
            rss = float(np.sum((A @ f - b) ** 2))
            if best is None or rss < best[0]:
                best = (rss, node, f)
        assert best is not None
        _, node, (fx, fy) = best
        ctx.extra["aero_node"] = node
        return [np.array([np.hypot(fx, fy) * 1e4, math.degrees(math.atan2(fy, fx))])]

    def bounds(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        return np.array([0.0, -720.0]), np.array([1e4, 720.0])

    def to_phys(self, x: np.ndarray) -> np.ndarray:
        return np.array([float(x[0]) * 1e-4, float(_wrap_deg(x[1]))])

    def null(self, ctx: Context) -> np.ndarray:
        return np.array([0.0, np.nan])

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        a = math.radians(float(p[1]))
        spec.extra = {**spec.extra, "aero": (self._node(ctx), float(p[0]) * math.cos(a),
                                             float(p[0]) * math.sin(a))}

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        return (f"DC offsets growing with speed squared across the rotating records: a static "
                f"side load {p[0]:.3g} N/Hz^2 x speed^2 at {p[1]:.3g} deg on node "
                f"{self._node(ctx)}")

    def truth(self, ctx: Context, p: np.ndarray) -> dict[str, Any]:
        return {"aero": [{"node": self._node(ctx), "coefficient": float(p[0]),
                          "angle": float(p[1])}]}


# ------------------------------------------------------------------------------------------
# structural effects seen at rest (records with an input)


def _cc_reduced(ctx: Context, red: Reduced, params: tuple) -> Reduced:
    node, kxy, kyx = params
    if red.kind != "second-order" or red.K0 is None:
        raise ValueError("cross_coupling needs a second-order reduced model")
    j = ctx.model_for(()).node_index[node]
    T = red.basis
    K0 = red.K0 + kxy * np.outer(T[j], T[j + 1]) + kyx * np.outer(T[j + 1], T[j])
    return dataclasses.replace(red, K0=K0)


def _cc_full(model: Model, params: tuple) -> np.ndarray:
    node, kxy, kyx = params
    j = model.node_index[node]
    K = np.zeros((model.n_dof, model.n_dof))
    K[j, j + 1] += kxy
    K[j + 1, j] += kyx
    return K


CC_SCALE = 1e4  # N/m per internal unit


@dataclass(frozen=True)
class CrossCouplingStiffness(Effect):
    """Cross-coupled stiffness kxy, kyx at one rotor node (:meth:`_node`); internal x in
    1e4 N/m."""

    def param_names(self, ctx: Context) -> list[str]:
        return ["kxy", "kyx"]

    def units(self, ctx: Context) -> list[str]:
        return ["N/m", "N/m"]

    def available(self, ctx: Context) -> bool:
        self._register(ctx)
        return _with_input(ctx)

    def _register(self, ctx: Context) -> None:
        ctx.reduced_builders.setdefault(self.name, _cc_reduced)
        ctx.extra.setdefault(f"{self.name}:full_stiffness", _cc_full)

    def _node(self, ctx: Context) -> str:
        """The rotor's heaviest disc (the turbine: where seal and blade-tip forces act), else
        the rotor's middle node. From the bearing-end sensors alone a cross-coupling at another
        node acting on the same modes is nearly indistinguishable (only its size changes), so
        the node is fixed rather than fitted."""
        if "cross_coupling_node" not in ctx.extra:
            nodes = _rotor_nodes(ctx)
            node = nodes[len(nodes) // 2]
            if ctx.rig_text:
                from ..config import parse_rig

                if ctx.rig is None:
                    ctx.rig = parse_rig(ctx.rig_text)
                discs = [d for d in ctx.rig.discs if d.node in nodes]
                if discs:
                    node = max(discs, key=lambda d: d.mass).node
            ctx.extra["cross_coupling_node"] = node
        return ctx.extra["cross_coupling_node"]

    def initial(self, ctx: Context, sig: dict[str, Any]) -> list[np.ndarray]:
        self._register(ctx)
        node = self._node(ctx)
        recs = [i for i, r in enumerate(ctx.records) if np.std(r.current) > 0]
        w = [1.0 / ctx.channel_scale(i) for i in recs]
        base = [predict(ctx, i, Spec()) for i in recs]
        b = np.concatenate([(wi * (ctx.measured(i) - y0)).ravel()
                            for i, wi, y0 in zip(recs, w, base, strict=True)])

        def cols(kk: tuple[float, float]) -> np.ndarray:
            spec = Spec(struct=((self.name, (node, *kk)),))
            return np.concatenate([(wi * (predict(ctx, i, spec) - y0)).ravel()
                                   for i, wi, y0 in zip(recs, w, base, strict=True)])

        # a linear estimate (small dk), then the true RSS at a few fractions of it
        dk = 1e3
        A = np.column_stack([cols((dk, 0.0)), cols((0.0, dk))]) / dk
        k, *_ = np.linalg.lstsq(A, b, rcond=None)
        k = np.clip(k, -9e6, 9e6)
        best = (float(np.sum(b**2)), np.zeros(2))
        for frac in (0.1, 0.3, 1.0):
            kk = (float(frac * k[0]), float(frac * k[1]))
            rss = float(np.sum((cols(kk) - b) ** 2))
            if math.isfinite(rss) and rss < best[0]:
                best = (rss, np.array(kk))
        return [np.clip(best[1] / CC_SCALE, -900.0, 900.0)]

    def bounds(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        return np.full(2, -1e3), np.full(2, 1e3)

    def to_phys(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, float) * CC_SCALE

    def null(self, ctx: Context) -> np.ndarray:
        return np.zeros(len(self.param_names(ctx)))

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        self._register(ctx)
        key = (self._node(ctx), float(f"{p[0]:.6g}"), float(f"{p[1]:.6g}"))
        spec.struct = spec.struct + ((self.name, key),)

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        return (f"x/y cross-talk in the response to the input that the model's symmetric "
                f"stiffness cannot give: cross-coupled stiffness kxy {p[0]:.3g}, kyx "
                f"{p[1]:.3g} N/m at node {self._node(ctx)}")

    def truth(self, ctx: Context, p: np.ndarray) -> dict[str, Any]:
        return {"cross_coupling": [{"node": self._node(ctx), "kxy": float(p[0]),
                                    "kyx": float(p[1])}]}


def _support_groups(ctx: Context) -> dict[str, list[str]]:
    """{member: [named supports on it]} for the non-rotating members."""
    from ..config import parse_rig

    if ctx.rig is None:
        ctx.rig = parse_rig(ctx.rig_text)
    members = ctx.rig.node_member()
    rotor = ctx.rig.rotor.name
    out: dict[str, list[str]] = {}
    for sp in ctx.rig.supports:
        m = members.get(sp.node)
        if sp.name and m is not None and m != rotor:
            out.setdefault(m, []).append(sp.name)
    return out


GRID = (0.4, 0.55, 0.75, 1.35, 1.8, 2.5)


@dataclass(frozen=True)
class SupportAnisotropy(Effect):
    """x and y stiffness scale of the named supports of each non-rotating member; internal
    x = ln(scale)."""

    def param_names(self, ctx: Context) -> list[str]:
        return [f"scale_{m}_{p}" for m in _support_groups(ctx) for p in ("x", "y")]

    def units(self, ctx: Context) -> list[str]:
        return ["1"] * (2 * len(_support_groups(ctx)))

    def available(self, ctx: Context) -> bool:
        if not ctx.rig_text or not _with_input(ctx) or not _support_groups(ctx):
            return False
        _register(ctx, self.name, SUPPORTS_ROLE)
        return True

    def initial(self, ctx: Context, sig: dict[str, Any]) -> list[np.ndarray]:
        """A shifted lightly damped resonance is far outside a local fit's reach, so each
        scale is first searched on a coarse grid with the others at 1 (the members and planes
        barely interact), and the best values combined."""
        _register(ctx, self.name, SUPPORTS_ROLE)
        n = 2 * len(_support_groups(ctx))
        recs = [i for i, r in enumerate(ctx.records) if np.std(r.current) > 0]
        w = [1.0 / ctx.channel_scale(i) for i in recs]

        def rss(p: np.ndarray) -> float:
            spec = _with_current(ctx, Spec(struct=((self.name, tuple(float(f"{v:.6g}")
                                                                     for v in p)),)))
            try:
                return float(sum(np.sum((wi * (ctx.measured(i) - predict(ctx, i, spec))) ** 2)
                                 for i, wi in zip(recs, w, strict=True)))
            except Exception:  # noqa: BLE001 - a grid point the structure cannot take
                return math.inf

        r1 = rss(np.ones(n))
        start = np.zeros(n)
        for j in range(n):
            best = r1
            for v in GRID:
                p = np.ones(n)
                p[j] = v
                r = rss(p)
                if r < best:
                    best, start[j] = r, math.log(v)
        return [start, np.zeros(n)] if np.any(start) else [start]

    def bounds(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        n = 2 * len(_support_groups(ctx))
        return np.full(n, math.log(0.2)), np.full(n, math.log(5.0))

    def to_phys(self, x: np.ndarray) -> np.ndarray:
        return np.exp(np.asarray(x, float))

    def null(self, ctx: Context) -> np.ndarray:
        return np.zeros(len(self.param_names(ctx)))

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        _register(ctx, self.name, SUPPORTS_ROLE)
        key = tuple(float(f"{v:.6g}") for v in p)
        spec.struct = spec.struct + ((self.name, key),)

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        g = list(_support_groups(ctx))
        txt = "; ".join(f"{m} supports x {p[2 * k]:.3g}, y {p[2 * k + 1]:.3g}"
                        for k, m in enumerate(g))
        return ("residual coherent with the input around the shaft resonances, shifted "
                f"differently per axis and end: support stiffness scaled ({txt})")

    def truth(self, ctx: Context, p: np.ndarray) -> dict[str, Any]:
        out = []
        for k, names in enumerate(_support_groups(ctx).values()):
            out += [{"support": n, "x": float(p[2 * k]), "y": float(p[2 * k + 1])}
                    for n in names]
        return {"supports": out}


def library() -> list[Effect]:
    """Every effect of the library, in a fixed order."""
    return [
        SensorScale("external_sensor_scale", "residual proportional to the prediction on the "
                    "external sensors only", which="external"),
        SensorScale("internal_sensor_scale", "residual proportional to the prediction on the "
                    "internal sensors only", which="internal"),
        AmplifierLag("amplifier_lag", "gain falling and phase lag growing with frequency"),
        LoopDelay("loop_delay", "phase lag growing linearly with frequency at constant gain"),
        Eccentricity("bearing_eccentricity", "DC offset growing with bias current squared"),
        SensorOffset("sensor_offset", "constant reading from the first sample at every bias"),
        BasePlatePlate("base_plate", "residual peak at a frequency with no model mode"),
        CrossCouplingStiffness("cross_coupling", "x/y cross-talk in the response to the input"),
        SupportAnisotropy("support_anisotropy", "shaft resonances shifted per axis and end"),
        RotorRunout("rotor_runout", "synchronous 1x of constant amplitude and phase per end"),
        RotorUnbalance("unbalance", "synchronous 1x growing with speed^2 through the model"),
        AeroLoad("aero_load", "DC offset growing with speed squared"),
    ]


def by_name(name: str) -> Effect:
    for e in library():
        if e.name == name:
            return e
    raise KeyError(name)


def describe(ctx: Context, effect: Effect, p: np.ndarray, sd: np.ndarray) -> dict[str, Any]:
    """{name, params: {name: {value, sd, units}}} of a fitted effect."""
    return {"name": effect.name, "params": {
        n: {"value": float(v), "sd": float(s) if math.isfinite(s) else None, "units": u}
        for n, v, s, u in zip(effect.param_names(ctx), p, sd, effect.units(ctx), strict=True)}}
