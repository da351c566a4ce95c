"""Rig description: the YAML schema, its validation, and clear errors.

A rig is one rotating rotor plus any number of non-rotating secondary shafts, joined by
couplings (eq. 3.19) and magnetic bearings (eq. 5.9-5.12), supported to ground, fitted with
discs, unbalance and sensors. All numbers are SI; a field may also be written with an explicit
unit (``"10 N/mm"``, see :mod:`rotorcli.units`).

``load_rig(path)`` returns a validated :class:`Rig` or raises :class:`~rotorcli.errors.InputError`
naming the file, the YAML path of the field, the value and what is allowed.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)

from .errors import InputError
from .limits import (
    ANGLE,
    AXIAL_POSITION,
    BEARING_STIFFNESS,
    BIAS_CURRENT,
    BORE,
    CAMPBELL_SPEEDS,
    CROSS_DAMPING,
    CROSS_STIFFNESS,
    CURRENT_GAIN,
    CURRENT_LIMIT,
    DAMPING,
    DENSITY,
    DIAMETER,
    ELEMENT_LENGTH,
    GAP,
    INERTIA,
    MASS,
    MAX_BUILD_FLOP,
    MAX_NODES,
    MAX_RESPONSE_VALUES,
    MAX_UNBALANCE,
    MODULUS,
    N_MODES,
    NAME_MAX,
    POLE_AREA,
    RAYLEIGH_MASS,
    RAYLEIGH_STIFFNESS,
    REPEAT,
    RESPONSE_SPEEDS,
    ROT_DAMPING,
    ROT_STIFFNESS,
    SPEED,
    STIFFNESS,
    SV_POINTS,
    TURNS,
    UNBALANCE_RADIUS,
)
from .units import Range, brief, parse_quantity
from .yaml_safe import key_path, load_mapping, read_text

MU0 = 4e-7 * math.pi  # permeability of free space, N/A^2 (Section 5.1)
AXIS_RE = re.compile(r"^[xy][1-9]$")

# the physical ranges of the rig's numbers (SI) are in rotorcli/limits.py


def _quantity(dimension: str):
    return BeforeValidator(lambda v: parse_quantity(v, dimension))


def Q(dimension: str, limits: Range):  # noqa: N802 - reads like a type
    """A finite SI float of ``dimension`` within ``limits``, parsed from a number or a
    '<number> <unit>' string."""
    return Annotated[float, _quantity(dimension), AfterValidator(limits.check)]


def _whole_number(lo: int, hi: int):
    def check(v: object) -> int:
        if isinstance(v, float) and v.is_integer():  # 12.0; not NaN, inf or 12.5
            v = int(v)
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"expected a whole number; allowed: {lo} .. {hi}")
        if not lo <= v <= hi:
            raise ValueError(f"out of range; allowed: {lo} .. {hi}")
        return v

    return check


def Count(bounds: tuple[int, int]):  # noqa: N802 - reads like a type
    """A whole number (5 or 5.0, not a bool or 5.5) within ``bounds`` (inclusive)."""
    return Annotated[int, BeforeValidator(_whole_number(*bounds))]


def _name(v: object) -> str:
    if not isinstance(v, str):
        raise ValueError("expected a name (text)")
    if not 1 <= len(v) <= NAME_MAX or any(ord(c) < 32 or ord(c) == 127 for c in v):
        raise ValueError(f"not a usable name; allowed: 1 .. {NAME_MAX} characters, no control "
                         "characters")
    return v


Name = Annotated[str, BeforeValidator(_name)]

ElementLength = Q("length", ELEMENT_LENGTH)
Diameter = Q("length", DIAMETER)
Bore = Q("length", BORE)
AxialPosition = Q("length", AXIAL_POSITION)
Mass = Q("mass", MASS)
InertiaNN = Q("inertia", INERTIA)
Modulus = Q("modulus", MODULUS)
Density = Q("density", DENSITY)
Stiffness = Q("stiffness", CROSS_STIFFNESS)
StiffnessNN = Q("stiffness", STIFFNESS)
Damping = Q("damping", CROSS_DAMPING)
DampingNN = Q("damping", DAMPING)
RotStiffnessNN = Q("rot_stiffness", ROT_STIFFNESS)
RotDampingNN = Q("rot_damping", ROT_DAMPING)
Speed = Q("frequency", SPEED)
Gap = Q("length", GAP)
BiasCurrent = Q("current", BIAS_CURRENT)
CurrentLimit = Q("current", CURRENT_LIMIT)
CurrentGain = Q("current_gain", CURRENT_GAIN)
Area = Q("area", POLE_AREA)
Angle = Q("angle", ANGLE)
UnbalanceRadius = Q("length", UNBALANCE_RADIUS)


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Material(Strict):
    E: Modulus = Field(description="Young's modulus, Pa")
    density: Density = Field(description="density, kg/m^3")


class Element(Strict):
    """One or ``repeat`` identical Euler-Bernoulli beam elements (Appendix A)."""

    length: ElementLength
    od: Diameter = Field(description="outer diameter, m")
    id: Bore = Field(0.0, description="inner diameter, m; 0 for a solid section")
    material: Name | None = None
    repeat: Count(REPEAT) = 1

    @model_validator(mode="after")
    def _bore(self) -> Element:
        if self.id >= self.od:
            raise ValueError(
                f"inner diameter id = {self.id:g} m must be less than outer diameter "
                f"od = {self.od:g} m"
            )
        return self


class RayleighDamping(Strict):
    """Structural damping C = mass * M + stiffness * K of one member."""

    mass: Q("rate", RAYLEIGH_MASS) = Field(0.0, description="1/s")
    stiffness: Q("time", RAYLEIGH_STIFFNESS) = Field(0.0, description="s")


class Member(Strict):
    name: Name
    rotating: bool = False
    material: Name
    elements: list[Element] = Field(min_length=1)
    nodes: list[Name] | None = Field(None, description="node names, one more than elements")
    node_prefix: str | None = Field(None, max_length=NAME_MAX,
                                    description="names nodes PREFIX1..PREFIXn if no list")
    z0: AxialPosition = Field(0.0, description="axial position of the first node, m")
    damping: RayleighDamping = RayleighDamping()

    @property
    def n_elements(self) -> int:
        return sum(e.repeat for e in self.elements)

    def node_names(self) -> list[str]:
        if self.nodes is not None:
            return list(self.nodes)
        prefix = self.node_prefix if self.node_prefix is not None else self.name + "."
        return [f"{prefix}{i + 1}" for i in range(self.n_elements + 1)]

    @model_validator(mode="after")
    def _count(self) -> Member:
        if self.nodes is not None and len(self.nodes) != self.n_elements + 1:
            raise ValueError(
                f"nodes lists {len(self.nodes)} names but {self.n_elements} elements need "
                f"{self.n_elements + 1}"
            )
        return self


class Disc(Strict):
    """Lumped disc or mass at a node (eq. 3.15-3.16).

    Give ``mass`` and either ``Id``/``Ip`` or disc geometry (``diameter``, ``thickness``,
    optional ``bore``) from which a uniform annular disc's inertias follow.
    """

    name: Name
    node: Name
    mass: Mass
    Id: InertiaNN | None = Field(None, description="diametral inertia, kg m^2")
    Ip: InertiaNN | None = Field(None, description="polar inertia, kg m^2")
    diameter: Diameter | None = None
    thickness: Bore | None = None
    bore: Bore = 0.0

    @model_validator(mode="after")
    def _inertia(self) -> Disc:
        if self.diameter is None and (self.Id is None or self.Ip is None):
            if self.Id is None and self.Ip is None:
                return self  # a point mass
            raise ValueError("give both Id and Ip, or the disc geometry (diameter, thickness)")
        if self.diameter is not None and self.bore >= self.diameter:
            raise ValueError(f"bore {self.bore:g} m must be less than diameter {self.diameter:g} m")
        return self

    def inertias(self) -> tuple[float, float]:
        """(Id, Ip) in kg m^2: given, or those of a uniform annular disc."""
        if self.Id is not None and self.Ip is not None:
            return self.Id, self.Ip
        if self.diameter is None:
            return 0.0, 0.0
        r2 = (self.diameter / 2) ** 2 + (self.bore / 2) ** 2
        h = self.thickness or 0.0
        ip = self.mass * r2 / 2
        id_ = self.mass * (3 * r2 + h**2) / 12
        return id_, ip


class Support(Strict):
    """Support of a node to ground: lateral (eq. 3.17) and rotational stiffness and damping.

    ``k``/``c`` set kxx = kyy (cxx = cyy); ``kr``/``cr`` set both rotational terms. ``krx``
    resists rotation in the x-z plane (the slope dx/dz), ``kry`` in the y-z plane.
    """

    name: Name | None = None
    node: Name
    k: StiffnessNN | None = None
    kxx: StiffnessNN | None = None
    kyy: StiffnessNN | None = None
    kxy: Stiffness = 0.0
    kyx: Stiffness = 0.0
    c: DampingNN | None = None
    cxx: DampingNN | None = None
    cyy: DampingNN | None = None
    cxy: Damping = 0.0
    cyx: Damping = 0.0
    kr: RotStiffnessNN | None = None
    krx: RotStiffnessNN | None = None
    kry: RotStiffnessNN | None = None
    cr: RotDampingNN = 0.0

    def lateral(self) -> tuple[list[list[float]], list[list[float]]]:
        """(2x2 stiffness N/m, 2x2 damping N s/m) in (x, y)."""
        kxx = _first(self.kxx, self.k, 0.0)
        kyy = _first(self.kyy, self.k, 0.0)
        cxx = _first(self.cxx, self.c, 0.0)
        cyy = _first(self.cyy, self.c, 0.0)
        return [[kxx, self.kxy], [self.kyx, kyy]], [[cxx, self.cxy], [self.cyx, cyy]]

    def rotational(self) -> tuple[float, float]:
        """(krx, kry) in N m/rad."""
        return _first(self.krx, self.kr, 0.0), _first(self.kry, self.kr, 0.0)


def _first(*values):
    for v in values:
        if v is not None:
            return v
    return None


class Coupling(Strict):
    """Spring and damper between two nodes (eq. 3.19), lateral, isotropic unless kxx/kyy."""

    name: Name
    nodes: tuple[Name, Name]
    k: StiffnessNN = 0.0
    kxx: StiffnessNN | None = None
    kyy: StiffnessNN | None = None
    c: DampingNN = 0.0
    active: bool = True


class MagneticBearing(Strict):
    """Opposed-pole magnetic bearing acting between a rotor node and a shaft node.

    Either coil ``turns`` N, ``pole_area`` Ag and ``bias_current`` ib with the nominal ``gap``
    g0, from which Ky = -N^2 Ag mu0 ib^2 / g0^3 and Ki = N^2 Ag mu0 ib / g0^2 (eq. 5.12), or
    ``ky`` (<= 0, the open-loop negative stiffness) and ``ki`` directly at ``bias_current``.
    """

    name: Name
    rotor_node: Name
    shaft_node: Name
    axes: tuple[str, str] = Field(description="axis names of the bearing's x and y, e.g. [x1, y1]")
    gap: Gap = Field(description="nominal air gap g0, m")
    bias_current: BiasCurrent
    turns: Count(TURNS) | None = None
    pole_area: Area | None = None
    ky: Stiffness | None = None
    ki: CurrentGain | None = None
    current_limit: CurrentLimit = Field(description="amplifier limit on each coil current, A")
    clearance: Gap = Field(description="touchdown clearance, m")

    @model_validator(mode="after")
    def _law(self) -> MagneticBearing:
        physical = self.turns is not None or self.pole_area is not None
        direct = self.ky is not None or self.ki is not None
        if physical == direct:
            raise ValueError("give either (turns, pole_area) or (ky, ki), not both or neither")
        if physical and (self.turns is None or self.pole_area is None):
            raise ValueError("turns and pole_area go together")
        if direct and (self.ky is None or self.ki is None):
            raise ValueError("ky and ki go together")
        if self.ky is not None and self.ky > 0:
            raise ValueError(
                f"ky = {self.ky:g} N/m: the open-loop stiffness of eq. 5.12 is negative; "
                "give ky <= 0"
            )
        if direct and self.bias_current == 0:
            raise ValueError("ky and ki given directly need the bias_current they belong to (> 0)")
        for a in self.axes:
            if not AXIS_RE.match(a):
                raise ValueError(f"axis name {brief(a)} must look like x1, y1, x2, y2")
        if self.axes[0][0] != "x" or self.axes[1][0] != "y":
            raise ValueError(f"axes {list(self.axes)} must be [x<end>, y<end>]")
        if self.clearance >= self.gap:
            raise ValueError(
                f"touchdown clearance {self.clearance:g} m must be below the gap {self.gap:g} m"
            )
        if self.bias_current > self.current_limit:
            raise ValueError(f"bias_current {self.bias_current:g} A is above current_limit "
                             f"{self.current_limit:g} A; allowed: 0 .. current_limit")
        self._check_gains()
        return self

    def _check_gains(self) -> None:
        """Ky and Ki of eq. 5.12 at the bias current and at the current limit (the largest
        bias a test may ask for) within BEARING_STIFFNESS and CURRENT_GAIN."""
        for ib in (self.bias_current, self.current_limit):
            ky, ki = self.gains(ib)
            if not (math.isfinite(ky) and BEARING_STIFFNESS.lo <= ky):
                raise ValueError(f"Ky = {ky:g} N/m at {ib:g} A (eq. 5.12) is out of range; "
                                 f"allowed: {BEARING_STIFFNESS}")
            if ib > 0 and not (math.isfinite(ki) and CURRENT_GAIN.lo <= ki <= CURRENT_GAIN.hi):
                raise ValueError(f"Ki = {ki:g} N/A at {ib:g} A (eq. 5.12) is out of range; "
                                 f"allowed: {CURRENT_GAIN}")

    def bearing_constant(self) -> float:
        """k0 = N^2 Ag mu0, in N m^2/A^2, so that Ky = -k0 ib^2/g0^3 and Ki = k0 ib/g0^2."""
        if self.turns is not None and self.pole_area is not None:
            return self.turns**2 * self.pole_area * MU0
        assert self.ki is not None
        return self.ki * self.gap**2 / self.bias_current

    def gains(self, bias_current: float | None = None) -> tuple[float, float]:
        """(Ky N/m (<= 0), Ki N/A) at ``bias_current`` (default: the nominal one), eq. 5.12.

        With Ky and Ki given directly they scale as ib^2 and ib, as eq. 5.12 says they do.
        """
        ib0 = self.bias_current
        ib = ib0 if bias_current is None else bias_current
        if self.ky is not None and self.ki is not None:
            return self.ky * (ib / ib0) ** 2, self.ki * (ib / ib0)
        k0 = self.bearing_constant()
        return -k0 * ib**2 / self.gap**3, k0 * ib / self.gap**2


class InternalSensor(Strict):
    """Relative displacement sensor: rotor node minus shaft node, in x and y."""

    name: Name
    rotor_node: Name
    shaft_node: Name
    axes: tuple[str, str]


class ExternalSensor(Strict):
    """Absolute rotor displacement sensor at a rotor node, in x and y."""

    name: Name
    rotor_node: Name
    axes: tuple[str, str]


class Sensors(Strict):
    internal: list[InternalSensor] = []
    external: list[ExternalSensor] = []


class SpeedRange(Strict):
    min: Speed = 0.0
    max: Speed

    @model_validator(mode="after")
    def _order(self) -> SpeedRange:
        if self.min > self.max:
            raise ValueError(f"min = {self.min:g} Hz is above max = {self.max:g} Hz")
        if self.max <= 0:
            raise ValueError("max must be > 0 Hz")
        return self


class Unbalance(Strict):
    """Unbalance m e at a rotor node, at ``phase`` (degrees) from the x axis."""

    node: Name
    mass: Mass
    radius: UnbalanceRadius
    phase: Angle = 0.0

    @model_validator(mode="after")
    def _size(self) -> Unbalance:
        if self.mass * self.radius > MAX_UNBALANCE:
            raise ValueError(f"unbalance mass x radius = {self.mass * self.radius:g} kg m is "
                             f"out of range; allowed: up to {MAX_UNBALANCE:g} kg m")
        return self


class Analysis(Strict):
    """What `rotor build` computes beyond the matrices."""

    n_modes: Count(N_MODES) = 12
    campbell_speeds: Count(CAMPBELL_SPEEDS) = 51
    response_speeds: Count(RESPONSE_SPEEDS) = 400
    response_max_hz: Speed | None = None
    sv_max_hz: Speed | None = None
    sv_points: Count(SV_POINTS) = 600
    sv_speed: Speed | None = Field(
        None, description="rotor speed for the receptance singular values; default max speed"
    )
    shape_speed: Speed | None = Field(
        None, description="speed of the unbalance response-shape figure (Figures 3.9, 3.10); "
        "default the uncoupled response peak"
    )


#: the thesis rigs a config may declare itself to be (`reference:`): only such a rig's report
#: and summaries show the thesis's numbers beside its own (rotorcli/thesis.py)
REFERENCES = ("thesis_ch3", "thesis_ch6")


class Rig(Strict):
    name: Name
    description: str = Field("", max_length=10_000)
    reference: Literal["thesis_ch3", "thesis_ch6"] | None = Field(
        None, description="this rig is the thesis's (Ch. 3 case study or Ch. 6 test rig): "
        "its thesis reference values are shown and checked")
    materials: dict[str, Material] = Field(min_length=1)
    members: list[Member] = Field(min_length=1)
    discs: list[Disc] = []
    supports: list[Support] = []
    couplings: list[Coupling] = []
    magnetic_bearings: list[MagneticBearing] = []
    sensors: Sensors = Sensors()
    speed_range: SpeedRange
    unbalance: list[Unbalance] = []
    analysis: Analysis = Analysis()
    truth: dict[str, Any] | None = Field(
        None, description="effects of a virtual rig that the nominal model does not declare"
    )

    # -- lookups used after validation -------------------------------------------------
    @property
    def rotor(self) -> Member:
        return next(m for m in self.members if m.rotating)

    def node_member(self) -> dict[str, str]:
        """node name -> member name."""
        return {n: m.name for m in self.members for n in m.node_names()}

    def unbalance_set(self) -> tuple[tuple[str, float, float], ...]:
        """The declared unbalance set ((rotor node, m e kg m, phase deg), ...), in the
        config's order (empty if none)."""
        return tuple((u.node, float(u.mass) * float(u.radius), float(u.phase))
                     for u in self.unbalance)


# ---------------------------------------------------------------------------------------
def _cross_check(rig: Rig, file: str) -> None:
    """Checks that span several sections: names, node references, members, axes."""

    def fail(field: str, msg: str) -> None:
        raise InputError(msg, file=file, field=field)

    rotating = [i for i, m in enumerate(rig.members) if m.rotating]
    if len(rotating) != 1:
        fail("members", f"exactly one member must have rotating: true, found {len(rotating)}")
    if rotating[0] != 0:
        fail(f"members[{rotating[0]}]", "the rotating rotor must be the first member (eq. 3.18)")

    def unique(kind: str, names: list[str]) -> None:
        seen: set[str] = set()
        for i, n in enumerate(names):
            if n in seen:
                fail(f"{kind}[{i}].name", f"duplicate name {n!r}; names must be unique")
            seen.add(n)

    unique("members", [m.name for m in rig.members])
    for i, sp in enumerate(rig.supports):  # a support's name is optional; named ones unique
        if sp.name is not None and sp.name in [s.name for s in rig.supports[:i]]:
            fail(f"supports[{i}].name", f"duplicate name {sp.name!r}; names must be unique")
    unique("discs", [d.name for d in rig.discs])
    unique("couplings", [c.name for c in rig.couplings])
    unique("magnetic_bearings", [b.name for b in rig.magnetic_bearings])
    unique("sensors.internal", [s.name for s in rig.sensors.internal])
    unique("sensors.external", [s.name for s in rig.sensors.external])

    owner: dict[str, str] = {}
    for i, m in enumerate(rig.members):
        for j, e in enumerate(m.elements):
            if e.material is not None and e.material not in rig.materials:
                fail(
                    f"members[{i}].elements[{j}].material",
                    f"unknown material {e.material!r}; defined: {sorted(rig.materials)}",
                )
        if m.material not in rig.materials:
            fail(f"members[{i}].material",
                 f"unknown material {m.material!r}; defined: {sorted(rig.materials)}")
        if len(owner) + m.n_elements + 1 > MAX_NODES:
            fail(f"members[{i}].elements", f"the members have more than {MAX_NODES} nodes "
                 f"together; allowed: up to {MAX_NODES} (4 DOFs each)")
        for n in m.node_names():
            if n in owner:
                fail(f"members[{i}].nodes", f"duplicate node name {n!r} (also in {owner[n]!r})")
            owner[n] = m.name
    rotor = rig.members[0].name

    def node(field: str, name: str, member_kind: str | None = None) -> str:
        if name not in owner:
            fail(field, f"unknown node {name!r}; known nodes: {_listing(list(owner))}")
        if member_kind == "rotor" and owner[name] != rotor:
            fail(field, f"node {name!r} is on {owner[name]!r}, not on the rotor {rotor!r}")
        if member_kind == "shaft" and owner[name] == rotor:
            fail(field, f"node {name!r} is on the rotor; a secondary-shaft node is needed")
        return owner[name]

    for i, d in enumerate(rig.discs):
        node(f"discs[{i}].node", d.node)
    for i, s in enumerate(rig.supports):
        node(f"supports[{i}].node", s.node)
    for i, c in enumerate(rig.couplings):
        a = node(f"couplings[{i}].nodes[0]", c.nodes[0])
        b = node(f"couplings[{i}].nodes[1]", c.nodes[1])
        if a == b:
            fail(f"couplings[{i}].nodes", f"both nodes {list(c.nodes)} are on member {a!r}")
    for i, b in enumerate(rig.magnetic_bearings):
        r = node(f"magnetic_bearings[{i}].rotor_node", b.rotor_node)
        s = node(f"magnetic_bearings[{i}].shaft_node", b.shaft_node)
        if r == s:
            fail(
                f"magnetic_bearings[{i}]",
                f"rotor_node {b.rotor_node!r} and shaft_node {b.shaft_node!r} are both on "
                f"member {r!r}; a magnetic bearing acts between two different members",
            )
        node(f"magnetic_bearings[{i}].rotor_node", b.rotor_node, "rotor")
        node(f"magnetic_bearings[{i}].shaft_node", b.shaft_node, "shaft")
    for i, s in enumerate(rig.sensors.internal):
        node(f"sensors.internal[{i}].rotor_node", s.rotor_node, "rotor")
        node(f"sensors.internal[{i}].shaft_node", s.shaft_node, "shaft")
    for i, s in enumerate(rig.sensors.external):
        node(f"sensors.external[{i}].rotor_node", s.rotor_node, "rotor")
    for i, u in enumerate(rig.unbalance):
        node(f"unbalance[{i}].node", u.node, "rotor")

    axes_seen: dict[str, str] = {}
    for kind, items in (("magnetic_bearings", rig.magnetic_bearings),
                        ("sensors.internal", rig.sensors.internal),
                        ("sensors.external", rig.sensors.external)):
        per_kind: set[str] = set()
        for i, item in enumerate(items):
            for a in item.axes:
                if not AXIS_RE.match(a) or (a[0] != "x" and a[0] != "y"):
                    fail(f"{kind}[{i}].axes", f"axis name {brief(a)} must look like x1, y1, x2, y2")
                if a in per_kind:
                    fail(f"{kind}[{i}].axes", f"axis {brief(a)} is used twice in {kind}")
                per_kind.add(a)
                axes_seen.setdefault(a, kind)
            if item.axes[0][1:] != item.axes[1][1:]:
                fail(f"{kind}[{i}].axes",
                     f"axes {list(item.axes)} must name one end, e.g. [x1, y1]")
    bearing_axes = {a for b in rig.magnetic_bearings for a in b.axes}
    internal_axes = {a for s in rig.sensors.internal for a in s.axes}
    if rig.magnetic_bearings and rig.sensors.internal and bearing_axes != internal_axes:
        fail("sensors.internal",
             f"internal sensor axes {sorted(internal_axes)} do not match the magnetic bearing "
             f"axes {sorted(bearing_axes)}")


def _listing(names: list[str], most: int = 20) -> str:
    """``names`` comma-separated, the first ``most`` of them if there are more."""
    shown = ", ".join(names[:most])
    return shown + (f", ... ({len(names)} in all)" if len(names) > most else "")


def _dense_max_dof() -> int:
    """Models up to this many DOFs are solved with dense matrices (rotorcli.fe.sparse)."""
    try:
        from .fe.sparse import DENSE_MAX_DOF
    except ImportError:  # a tree without the sparse solvers: everything is dense
        return MAX_NODES * 4
    return DENSE_MAX_DOF


def build_flop(rig: Rig) -> float:
    """Floating-point operations `rotor build` needs for ``rig``, roughly (counted as in
    Golub & Van Loan): the Campbell eigenproblems in their modal basis, dense whatever the
    model's size (:func:`rotorcli.fe.modal.campbell`), and, for a model solved dense, the
    coupled and member modes, up to three unbalance responses and two singular-value sweeps
    of the receptance (:mod:`rotorcli.build`); for a larger model, the sparse path build
    takes then: Lanczos modes, damped modes in their basis and sweeps in a reduced basis
    (:mod:`rotorcli.fe.sweep`), about linear in the DOFs."""
    a = rig.analysis
    n = 4 * sum(m.n_elements + 1 for m in rig.members)
    n_basis = min(n, max(4 * a.n_modes, 40))

    def eig(size: int) -> float:  # nonsymmetric eigenvalues and vectors
        return 25.0 * size**3

    campbell = a.campbell_speeds * eig(2 * n_basis)
    if n > _dense_max_dof():
        # the sparse path (rotorcli.fe.modal._damped_projected, rotorcli.fe.sweep): per
        # member and the coupled system, Lanczos for 2 n_basis undamped modes (banded LU
        # and solves, ~100 n flop per vector and step, and full reorthogonalisation) and two
        # dense projected eigenproblems; sweeps as complex dense solves in a basis of up to
        # ~100 vectors (3 unbalance cases, 2 singular-value sweeps: inverse and SVD)
        nb2 = min(n, 2 * n_basis)
        lanczos = 3 * (2 * nb2 + 20) * (100.0 * n + 4.0 * n * nb2)
        modes = (len(rig.members) + 1) * (lanczos + eig(2 * n_basis) + eig(2 * nb2))
        r = min(n, 100)
        response = 3 * a.response_speeds * 8.0 * r**3 / 3 if rig.unbalance else 0.0
        sv = 2 * a.sv_points * 40.0 * r**3
        return campbell + modes + response + sv
    modes = 2 * eig(2 * n)
    response = 3 * a.response_speeds * 3.0 * n**3 if rig.unbalance else 0.0
    sv = 2 * a.sv_points * 10.0 * n**3  # complex inverse and SVD of the rotor rows
    return modes + campbell + response + sv


def check_work(rig: Rig, file: str) -> None:
    """Refuse an analysis too large to finish in half a minute (MAX_BUILD_FLOP) or to hold
    in memory (MAX_RESPONSE_VALUES)."""
    flop = build_flop(rig)
    if flop > MAX_BUILD_FLOP:
        raise InputError(
            f"the model ({4 * len(rig.node_member())} DOFs) and these counts need about "
            f"{flop:.1e} floating-point operations; allowed: up to {MAX_BUILD_FLOP:.0e} (half a "
            "minute): fewer nodes, n_modes, campbell_speeds, response_speeds or sv_points",
            file=file, field="analysis")
    n_dof = 4 * len(rig.node_member())
    if rig.analysis.response_speeds * n_dof > MAX_RESPONSE_VALUES:
        raise InputError(
            f"response_speeds {rig.analysis.response_speeds} x {n_dof} DOFs is more than "
            f"{MAX_RESPONSE_VALUES:.0e} response values; allowed: response_speeds up to "
            f"{MAX_RESPONSE_VALUES // n_dof}", file=file, field="analysis.response_speeds")


def validation_input_error(exc: ValidationError, file: str, schema_hint: str,
                           prefix: tuple = ()) -> InputError:
    """The first problem of a pydantic ``exc`` as one InputError naming file, YAML path
    (``prefix`` + the error's location), the value and what is allowed."""
    err = exc.errors()[0]
    loc = (*prefix, *err["loc"])
    msg = err["msg"].removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        msg = f"unknown key {brief(loc[-1])} ({schema_hint})"
    elif err["type"] == "missing":
        msg = "required field is missing"
    elif "input" in err and not isinstance(err["input"], dict | list):
        msg = f"value {brief(err['input'])}: {msg}"
    more = len(exc.errors()) - 1
    if more:
        msg += f" (and {more} more problem{'s' if more > 1 else ''})"
    return InputError(msg, file=file, field=key_path(loc))


def parse_rig(text: str, file: str = "<config>") -> Rig:
    """Validate rig YAML ``text``; ``file`` names it in error messages."""
    data = load_mapping(text, file, "rig fields")
    try:
        rig = Rig.model_validate(data)
    except ValidationError as exc:
        raise validation_input_error(exc, file, "check the spelling; see README for the "
                                     "allowed fields") from None
    _cross_check(rig, file)
    check_work(rig, file)
    return rig


def load_rig(path: str | Path) -> tuple[Rig, str]:
    """Read and validate a rig YAML file. Returns (rig, the file's text)."""
    text = read_text(path)
    return parse_rig(text, str(path)), text
