"""The ``truth:`` section of a rig YAML: what the virtual rig does that the nominal model omits.

Every effect is parameterised and off by default, so an empty ``truth: {}`` is the nominal
model. Schema (SI; numbers may carry units as elsewhere in the rig YAML)::

    truth:
      supports:            # stiffness scale factors of named supports, per plane (Table 6.2)
        - {support: clamp_1a, x: 0.8, y: 1.2, rotational: true}
      cross_coupling:      # added cross-coupled stiffness at a node, N/m
        - {node: R1, kxy: 1.0e5, kyx: -1.0e5}
      bearings:
        eccentricity: {x1: 2.0e-5}      # bearing-centre offset per axis, m: static force ~ ib^2
        constant_scale: {x1: 1.05}      # scale on k0 = N^2 Ag mu0 per axis (Ky, Ki follow)
        loss_damping: 30                # N s/m at the nominal bias, growing as ib^2 (Fig. 6.12)
      amplifier: {bandwidth_hz: 1500, delay_s: 1.0e-4}
      sensors:
        internal: {noise: 1.0e-6, scale: {x1: 1.0}}      # noise RMS m; calibration gain
        external: {noise: 1.0e-6, scale: {x1: 1.6, y1: 1.7, x2: 1.4, y2: 1.4}}   # Table 4.5
        adc_lsb: 1.0e-7                  # quantisation step of the sampled readings, m
      runout:               # rotor run-out seen by both sensor sets of an end, r cos(theta + p)
        - {end: 1, amplitude: 1.5e-5, phase: 40}
      unbalance:            # the rig's actual unbalance (replaces the declared one)
        - {node: R5, mass: 0.003, radius: 0.04, phase: 120}
      aero:                 # static aerodynamic side load F = coefficient * speed^2, N/Hz^2
        - {node: R7, coefficient: 1.0e-4, angle: 90}
      touchdown: {stiffness: 1.0e8, damping: 1000, friction: 0.1, radius: 0.04}
      base_plate:           # the supports stand on a flexible plate (Section 7.3.2)
        {mass: 60.75, frequency_hz: 60, damping_ratio: 0.02, supports: [rolling_bearing_1]}
      modal_damping: 0.005  # the structure's damping made modal, in place of the members'
                            # Rayleigh damping: each undamped mode gets the larger of this
                            # ratio and its own Rayleigh ratio, the modes uncoupled (a truth
                            # whose damping the nominal model's structure cannot hold)
      support_clearance:    # a support with a dead band: its lateral spring (stiffness
                            # k, the support's kxx / kyy after any scaling) acts only
                            # beyond the gap, force -k (|u| - gap) sign(u) per plane
                            # (u the support node's displacement, relative to the base
                            # plate if it stands on one), zero inside; its damping stays
        - {support: clamp_1a, gap: 2.0e-5, planes: [x, y]}

:func:`parse_truth` validates it against the rig (support, node, axis and end names) and
raises :class:`~rotorcli.errors.InputError` naming the file and ``truth.<field>``;
:func:`virtual_rig` turns it into the model and engine settings the virtual rig runs with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ..config import (
    DAMPING,
    STIFFNESS,
    Angle,
    Count,
    Coupling,
    Disc,
    Element,
    Member,
    Name,
    Rig,
    Stiffness,
    Support,
    Unbalance,
    validation_input_error,
)
from ..config import Q as _Q
from ..errors import InputError
from ..fe.assembly import Model, assemble
from ..units import Range, brief
from .engine import Amplifier, Bearings, DeadBand, Sensors, Touchdown, contact_pairs

# -- physical ranges of the truth's numbers, SI (see rotorcli/config.py for the rig's) -------
FACTOR = Range(1e-3, 1e3)                          # stiffness and sensor scale factors
BEARING_CONSTANT_SCALE = Range(0.1, 10.0)          # on k0 = N^2 Ag mu0 of an axis
ECCENTRICITY = Range(-1e-2, 1e-2, "length")        # and below the axis's air gap
DISPLACEMENT = Range(0.0, 1e-2, "length")          # noise RMS, ADC step, run-out amplitude
LOSS_DAMPING = Range(0.0, 1e4, "damping")          # the bundled rig's is 5 N s/m at 3 A
AMPLIFIER_BANDWIDTH = Range(1.0, 1e6, "frequency")
AMPLIFIER_DELAY = Range(0.0, 0.1, "time")
TOUCHDOWN_STIFFNESS = Range(0.0, 1e10, "stiffness")  # higher ones need ever smaller steps
TOUCHDOWN_DAMPING = Range(0.0, 1e5, "damping")
TOUCHDOWN_RADIUS = Range(0.0, 10.0, "length")
FRICTION = Range(0.0, 2.0)
SLIP_VELOCITY = Range(1e-6, 10.0, "velocity")
AERO_COEFFICIENT = Range(-1.0, 1.0, "force_per_speed2")  # 1 N/Hz^2 is 22 kN at 150 Hz
PLATE_FREQUENCY = Range(0.1, 1e4, "frequency")
PLATE_MASS = Range(0.1, 1e5, "mass")
DAMPING_RATIO = Range(0.0, 1.0)
CLEARANCE_GAP = Range(0.0, 1e-2, "length")         # a support's dead band, m
ENDS = (1, 9)                                      # axis names x1 .. y9

Factor = _Q("dimensionless", FACTOR)

class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class SupportScale(_Strict):
    """Scale the stiffness of support ``support`` in the x-z (``x``) and y-z (``y``) planes.

    ``rotational``: scale the plane's rotational stiffness (krx with x, kry with y) too.
    """

    support: Name
    x: Factor = 1.0
    y: Factor = 1.0
    rotational: bool = True


class CrossCoupling(_Strict):
    node: Name
    kxy: Stiffness = 0.0
    kyx: Stiffness = 0.0


class BearingTruth(_Strict):
    eccentricity: dict[str, _Q("length", ECCENTRICITY)] = {}
    constant_scale: dict[str, _Q("dimensionless", BEARING_CONSTANT_SCALE)] = {}
    loss_damping: _Q("damping", LOSS_DAMPING) = Field(0.0, description="N s/m at the nominal "
                                                      "bias, ~ ib^2")


class AmplifierTruth(_Strict):
    bandwidth_hz: _Q("frequency", AMPLIFIER_BANDWIDTH) | None = None
    delay_s: _Q("time", AMPLIFIER_DELAY) = 0.0


class SensorSet(_Strict):
    noise: _Q("length", DISPLACEMENT) = 0.0
    scale: dict[str, Factor] = {}


class SensorTruth(_Strict):
    internal: SensorSet = SensorSet()
    external: SensorSet = SensorSet()
    adc_lsb: _Q("length", DISPLACEMENT) = 0.0


class Runout(_Strict):
    end: Count(ENDS)
    amplitude: _Q("length", DISPLACEMENT)
    phase: Angle = 0.0


class AeroLoad(_Strict):
    node: Name
    coefficient: _Q("force_per_speed2", AERO_COEFFICIENT) = Field(
        description="N/Hz^2: force = coefficient * speed^2")
    angle: Angle = 0.0


class TouchdownTruth(_Strict):
    enabled: bool = True
    stiffness: _Q("stiffness", TOUCHDOWN_STIFFNESS) = 1.0e8
    damping: _Q("damping", TOUCHDOWN_DAMPING) = 1000.0
    friction: _Q("dimensionless", FRICTION) = 0.1
    radius: _Q("length", TOUCHDOWN_RADIUS) = 0.04
    slip_velocity: _Q("velocity", SLIP_VELOCITY) = 0.01


class BasePlate(_Strict):
    """A flexible base plate: one lightly damped lateral mode under the named supports.

    The plate is a rigid lumped mass ``mass`` (kg; the thesis rig's 20 mm aluminium plate,
    1.5 x 0.75 m, is about 61 kg) on springs to ground that give it ``frequency_hz`` in x and
    y with ``damping_ratio``. The named supports (default: all named supports) then join their
    node to the plate instead of to ground (lateral stiffness and damping; their rotational
    stiffness stays to ground), and the external sensors, mounted on the plate (Section
    7.3.1), measure the rotor relative to it.
    """

    mass: _Q("mass", PLATE_MASS) = 60.75
    frequency_hz: _Q("frequency", PLATE_FREQUENCY)
    damping_ratio: _Q("dimensionless", DAMPING_RATIO) = 0.02
    supports: list[Name] | None = None


class SupportClearance(_Strict):
    """A dead band in support ``support``: in each of ``planes`` its lateral spring acts only
    beyond ``gap`` m (force -k (|u| - gap) sign(u), k the support's kxx or kyy)."""

    support: Name
    gap: _Q("length", CLEARANCE_GAP)
    planes: list[Literal["x", "y"]] = ["x", "y"]


class Truth(_Strict):
    base_plate: BasePlate | None = None
    supports: list[SupportScale] = []
    cross_coupling: list[CrossCoupling] = []
    bearings: BearingTruth = BearingTruth()
    amplifier: AmplifierTruth = AmplifierTruth()
    sensors: SensorTruth = SensorTruth()
    runout: list[Runout] = []
    unbalance: list[Unbalance] | None = None
    aero: list[AeroLoad] = []
    touchdown: TouchdownTruth = TouchdownTruth()
    modal_damping: _Q("dimensionless", DAMPING_RATIO) | None = None
    support_clearance: list[SupportClearance] = []


def parse_truth(rig: Rig, file: str = "<config>") -> Truth:
    """Validate ``rig.truth`` (None or {} -> no effects) and its references to the rig."""
    data: Any = rig.truth or {}
    try:
        truth = Truth.model_validate(data)
    except ValidationError as exc:
        raise validation_input_error(exc, file, "see rotorcli/sim/truth.py for the schema",
                                     prefix=("truth",)) from None

    def fail(field: str, msg: str) -> None:
        raise InputError(msg, file=file, field=f"truth.{field}")

    supports = [s.name for s in rig.supports]
    nodes = rig.node_member()
    rotor = rig.rotor.name
    bearing_axes = [a for b in rig.magnetic_bearings for a in b.axes]
    internal_axes = [a for s in rig.sensors.internal for a in s.axes]
    external_axes = [a for s in rig.sensors.external for a in s.axes]
    ends = sorted({a[1:] for a in bearing_axes + internal_axes + external_axes})
    for i, s in enumerate(truth.supports):
        if s.support not in supports:
            fail(f"supports[{i}].support",
                 f"unknown support {s.support!r}; named supports: {[n for n in supports if n]}")
        if s.support in [o.support for o in truth.supports[:i]]:
            fail(f"supports[{i}].support", f"support {s.support!r} is scaled twice; one entry "
                 "per support")
    for i, c in enumerate(truth.cross_coupling):
        if c.node not in nodes:
            fail(f"cross_coupling[{i}].node", f"unknown node {c.node!r}")
    for key, allowed in (("bearings.eccentricity", bearing_axes),
                         ("bearings.constant_scale", bearing_axes),
                         ("sensors.internal.scale", internal_axes),
                         ("sensors.external.scale", external_axes)):
        part, name = key.rsplit(".", 1)
        obj = getattr(truth.bearings if part == "bearings" else
                      getattr(truth.sensors, part.split(".")[1]), name)
        for ax in obj:
            if ax not in allowed:
                fail(f"{key}.{brief(ax)}", f"unknown axis {brief(ax)}; axes: {allowed}")
    for i, ro in enumerate(truth.runout):
        if str(ro.end) not in ends:
            fail(f"runout[{i}].end", f"unknown end {ro.end}; ends: {[int(e) for e in ends]}")
        if ro.end in [o.end for o in truth.runout[:i]]:
            fail(f"runout[{i}].end", f"end {ro.end} has a run-out already; one entry per end")
    gaps = {a: b.gap for b in rig.magnetic_bearings for a in b.axes}
    for ax, e in truth.bearings.eccentricity.items():
        if ax in gaps and abs(e) >= gaps[ax]:
            fail(f"bearings.eccentricity.{ax}", f"{e:g} m is not inside the air gap; allowed: "
                 f"|eccentricity| < gap = {gaps[ax]:g} m")
    for i, u in enumerate(truth.unbalance or []):
        if nodes.get(u.node) != rotor:
            fail(f"unbalance[{i}].node", f"node {u.node!r} is not a rotor node")
    for i, ae in enumerate(truth.aero):
        if nodes.get(ae.node) != rotor:
            fail(f"aero[{i}].node", f"node {ae.node!r} is not a rotor node")
    by_name = {sp.name: sp for sp in rig.supports if sp.name}
    for i, sc in enumerate(truth.support_clearance):
        key = f"support_clearance[{i}]"
        if sc.support not in by_name:
            fail(f"{key}.support", f"unknown support {sc.support!r}; named supports: "
                 f"{list(by_name)}")
        if sc.support in [o.support for o in truth.support_clearance[:i]]:
            fail(f"{key}.support", f"support {sc.support!r} has a clearance already; one "
                 "entry per support")
        if not sc.planes or len(set(sc.planes)) != len(sc.planes):
            fail(f"{key}.planes", f"{sc.planes}: give each of x, y at most once, at least one")
        (kxx, kxy), (kyx, kyy) = by_name[sc.support].lateral()[0]
        if kxy or kyx:
            fail(f"{key}.support", f"support {sc.support!r} has cross-coupled lateral "
                 f"stiffness (kxy {kxy:g}, kyx {kyx:g} N/m); a clearance acts per plane")
        for plane in sc.planes:
            if not (kxx if plane == "x" else kyy) > 0:
                fail(f"{key}.planes", f"support {sc.support!r} has no lateral stiffness in "
                     f"the {plane} plane to put a clearance in")
    if truth.base_plate is not None:
        for i, name in enumerate(truth.base_plate.supports or []):
            if name not in supports:
                fail(f"base_plate.supports[{i}]", f"unknown support {name!r}; named "
                     f"supports: {[n for n in supports if n]}")
            if name in (truth.base_plate.supports or [])[:i]:
                fail(f"base_plate.supports[{i}]", f"support {name!r} is listed twice")
        if PLATE in [m.name for m in rig.members]:
            fail("base_plate", f"the rig already has a member named {PLATE!r}")
        k, c = plate_springs(rig, truth.base_plate)
        if not (STIFFNESS.contains(k / 2) and DAMPING.contains(c / 2)):
            fail("base_plate", f"mass {truth.base_plate.mass:g} kg at "
                 f"{truth.base_plate.frequency_hz:g} Hz needs mounts of {k / 2:.3g} N/m, "
                 f"{c / 2:.3g} N s/m each; allowed: {STIFFNESS}, {DAMPING}")
    return truth


PLATE = "base_plate"
PLATE_NODES = ("PLATE_A", "PLATE_B")


def base_plate_rig(rig: Rig, truth: Truth) -> Rig:
    """A copy of ``rig`` whose named supports stand on the truth's flexible base plate.

    The plate is an extra non-rotating member: one short, very stiff element between nodes
    PLATE_A and PLATE_B carrying half the plate mass each, supported to ground so that its
    lateral mode is at ``frequency_hz``; each moved support becomes a coupling from its node
    to PLATE_A with the support's lateral stiffness and damping.
    """
    bp = truth.base_plate
    if bp is None:
        return rig
    mat, el = next(iter(rig.materials)), plate_element()
    names = set(bp.supports) if bp.supports is not None else {s.name for s in rig.supports
                                                              if s.name}
    member = Member(name=PLATE, material=mat, nodes=list(PLATE_NODES), z0=0.0, elements=[el])
    discs = list(rig.discs) + [Disc(name=f"{n}_mass", node=n, mass=bp.mass / 2, Id=0.0, Ip=0.0)
                               for n in PLATE_NODES]
    supports, couplings = [], list(rig.couplings)
    for sp in rig.supports:
        if sp.name not in names:
            supports.append(sp)
            continue
        (kxx, _), (_, kyy) = sp.lateral()[0]
        (cxx, _), (_, cyy) = sp.lateral()[1]
        couplings.append(Coupling(name=f"{sp.name}_on_plate", nodes=(sp.node, PLATE_NODES[0]),
                                  kxx=kxx, kyy=kyy, c=0.5 * (cxx + cyy)))
        krx, kry = sp.rotational()
        supports.append(sp.model_copy(update={"k": 0.0, "kxx": 0.0, "kyy": 0.0, "c": None,
                                              "cxx": 0.0, "cyy": 0.0, "kr": None,
                                              "krx": krx, "kry": kry}))
    k, c = plate_springs(rig, bp)
    # built, not validated: rotor diagnose fits plates whose mounts are beyond the ranges of
    # a written support (parse_truth holds a written plate to them)
    supports += [Support.model_construct(name=f"{n}_mount", node=n, k=k / 2, c=c / 2, kr=1e9)
                 for n in PLATE_NODES]
    return rig.model_copy(update={"members": list(rig.members) + [member], "discs": discs,
                                  "supports": supports, "couplings": couplings})


def plate_element() -> Element:
    """The plate member's one element: stiff and light next to the plate springs."""
    return Element(length=0.05, od=0.1, id=0.098)


def plate_springs(rig: Rig, bp: BasePlate) -> tuple[float, float]:
    """(k N/m, c N s/m) to ground that give the rigid plate (its element's mass included,
    of the rig's first material) its mode at ``frequency_hz`` with ``damping_ratio``."""
    el = plate_element()
    rho = rig.materials[next(iter(rig.materials))].density
    plate_mass = bp.mass + rho * el.length * math.pi / 4 * (el.od**2 - el.id**2)
    k = plate_mass * (2 * math.pi * bp.frequency_hz) ** 2
    return k, 2 * bp.damping_ratio * math.sqrt(k * plate_mass)


def scaled_supports_rig(rig: Rig, truth: Truth) -> Rig:
    """A copy of ``rig`` whose named supports carry the truth's stiffness scale factors."""
    if not truth.supports:
        return rig
    by_name = {s.support: s for s in truth.supports}
    new = []
    for sp in rig.supports:
        sc = by_name.get(sp.name) if sp.name else None
        if sc is None:
            new.append(sp)
            continue
        (kxx, kxy), (kyx, kyy) = sp.lateral()[0]
        krx, kry = sp.rotational()
        upd: dict[str, Any] = {"k": None, "kxx": kxx * sc.x, "kyy": kyy * sc.y}
        if sc.rotational:
            upd.update({"kr": None, "krx": krx * sc.x, "kry": kry * sc.y})
        new.append(sp.model_copy(update=upd))
    return rig.model_copy(update={"supports": new})


@dataclass
class VirtualRig:
    """The rig as the virtual test rig runs it: true model, structure and engine settings.

    K (n, n) structural stiffness incl. the truth's support scaling and cross-coupling (the
    linear truth: support clearances closed); bearing_constant (a,) N m^2/A^2; unbalance
    [(node, m e kg m, phase deg)]; speed2_load (n,) N/Hz^2 or None; dead_band: the support
    clearances' springs (None without any), which the engine runs on ``plant_K``.
    """

    rig: Rig
    truth: Truth
    model: Model
    K: np.ndarray
    bearings: Bearings
    amplifier: Amplifier
    sensors: Sensors
    touchdown: Touchdown
    unbalance: list[tuple[str, float, float]]
    speed2_load: np.ndarray | None
    dead_band: DeadBand | None = None

    @property
    def plant_K(self) -> np.ndarray:
        """(n, n) N/m: the stiffness the engine integrates: K without the springs of the
        supports' clearances (they act in the kernel beyond their gaps, ``dead_band``)."""
        return self.K if self.dead_band is None else self.K - self.dead_band.engaged_K()


def clearance_dead_band(rig: Rig, truth: Truth, model: Model) -> DeadBand | None:
    """The :class:`~rotorcli.sim.engine.DeadBand` of the truth's support clearances (None
    without any): per plane, the support node's DOF (minus the base plate's, if the support
    stands on it) with the support's lateral stiffness in ``rig`` (the truth's support scaling
    applied) and the gap."""
    if not truth.support_clearance:
        return None
    by_name = {sp.name: sp for sp in rig.supports if sp.name}
    bp = truth.base_plate
    on_plate = set() if bp is None else (set(bp.supports) if bp.supports is not None
                                         else set(by_name))
    rows, ks, gaps = [], [], []
    for sc in truth.support_clearance:
        sp = by_name[sc.support]
        (kxx, _), (_, kyy) = sp.lateral()[0]
        i = model.node_index[sp.node]
        for plane in sc.planes:
            off = 0 if plane == "x" else 1
            row = np.zeros(model.n_dof)
            row[i + off] = 1.0
            if sc.support in on_plate:
                row[model.node_index[PLATE_NODES[0]] + off] -= 1.0
            rows.append(row)
            ks.append(kxx if plane == "x" else kyy)
            gaps.append(sc.gap)
    return DeadBand(np.array(rows), np.array(ks, dtype=float), np.array(gaps, dtype=float))


def virtual_rig(rig: Rig, truth: Truth) -> VirtualRig:
    """Assemble the true model and the engine settings of ``truth`` (see module docstring)."""
    scaled = scaled_supports_rig(rig, truth)
    model = assemble(base_plate_rig(scaled, truth))
    if truth.base_plate is not None:  # external sensors stand on the plate (Section 7.3.1)
        ip = model.node_index[PLATE_NODES[0]]
        for r, ax in enumerate(model.external_axes):
            model.C_external[r, ip + (0 if ax[0] == "x" else 1)] -= 1.0
    if truth.modal_damping is not None:
        model.C = modal_damping_matrix(model.M, model.K, model.C, truth.modal_damping)
    K = model.K + model.K_active
    for c in truth.cross_coupling:
        i = model.node_index[c.node]
        K[i, i + 1] += c.kxy
        K[i + 1, i] += c.kyx
    axes = model.axes
    k0 = model.bearing_constant.copy()
    off = np.zeros(len(axes))
    for ax, f in truth.bearings.constant_scale.items():
        k0[axes.index(ax)] *= f
    for ax, e in truth.bearings.eccentricity.items():
        off[axes.index(ax)] = e
    ib0 = np.where(model.bias_current > 0, model.bias_current, 1.0)
    closs = truth.bearings.loss_damping / ib0**2
    bearings = Bearings(law="nonlinear", bearing_constant=k0, offset_m=off, loss_damping=closs)
    amp = Amplifier(truth.amplifier.bandwidth_hz, truth.amplifier.delay_s)
    st = truth.sensors
    int_axes = [ax for ax in axes] if model.C_internal.shape[0] == len(axes) else []
    gi = np.array([st.internal.scale.get(ax, 1.0) for ax in int_axes])
    ge = np.array([st.external.scale.get(ax, 1.0) for ax in model.external_axes])

    sensors = Sensors(internal_gain=gi, external_gain=ge, internal_noise_m=st.internal.noise,
                      external_noise_m=st.external.noise, adc_lsb_m=st.adc_lsb,
                      runout_internal=runout_rows(truth.runout, int_axes),
                      runout_external=runout_rows(truth.runout, model.external_axes))
    t = truth.touchdown
    touchdown = Touchdown(enabled=t.enabled and bool(contact_pairs(axes)), stiffness=t.stiffness,
                          damping=t.damping, friction=t.friction, radius=t.radius,
                          slip_velocity=t.slip_velocity)
    ub_src = truth.unbalance if truth.unbalance is not None else rig.unbalance
    unbalance = [(u.node, u.mass * u.radius, u.phase) for u in ub_src]
    return VirtualRig(rig, truth, model, K, bearings, amp, sensors, touchdown, unbalance,
                      speed2_load(model, truth.aero), clearance_dead_band(scaled, truth, model))


def modal_damping_matrix(M: np.ndarray, K: np.ndarray, C0: np.ndarray, ratio: float
                         ) -> np.ndarray:
    """(n, n) N s/m: modal damping in place of ``C0``: every undamped mode i of (M, K)
    (Phi mass-normalised, omega_i) gets zeta_i = max(``ratio``, its own ratio in C0,
    (Phi^T C0 Phi)_ii / (2 omega_i)), and C = M Phi diag(2 zeta_i omega_i) Phi^T M (the
    modes uncoupled; rigid-body modes, omega ~ 0, get none). The high modes keep at least
    C0's damping, so the change is in the low modes and in the coupling C0 had."""
    import scipy.linalg as sla

    w2, phi = sla.eigh(K, M)
    w = np.sqrt(np.clip(w2, 0.0, None))
    own = np.einsum("ji,jk,ki->i", phi, C0, phi) / np.where(w > 0, 2.0 * w, 1.0)
    zeta = np.maximum(ratio, own)
    Mp = M @ phi
    C = Mp @ np.diag(2.0 * zeta * w) @ Mp.T
    return 0.5 * (C + C.T)


def runout_rows(runout: list[Runout], axes: list[str]) -> np.ndarray:
    """(len(axes), 2) [amplitude m, phase rad] of each sensor axis's run-out r cos(theta + p),
    y 90 degrees behind x."""
    out = np.zeros((len(axes), 2))
    for ro in runout:
        for j, ax in enumerate(axes):
            if ax[1:] == str(ro.end):
                ph = math.radians(ro.phase) - (0.0 if ax[0] == "x" else math.pi / 2)
                out[j] = (ro.amplitude, ph)
    return out


def speed2_load(model: Model, aero: list[AeroLoad]) -> np.ndarray | None:
    """(n,) N/Hz^2: the static side loads coefficient x speed^2 at their rotor nodes, or
    None without any."""
    if not aero:
        return None
    f2 = np.zeros(model.n_dof)
    for ae in aero:
        i = model.node_index[ae.node]
        f2[i] += ae.coefficient * math.cos(math.radians(ae.angle))
        f2[i + 1] += ae.coefficient * math.sin(math.radians(ae.angle))
    return f2
