"""The parameters file of `rotor identify`: which physical quantities may move, and how.

Every parameter is a dimensionless factor theta on named quantities of the rig (value =
theta * nominal), so the test system is linear in the factors, eq. 6.18-6.19::

    K(theta) = K0 + sum_i (theta_i - 1) dK_i,   C(theta) = C0 + sum_i (theta_i - 1) dC_i

with dK_i, dC_i the nominal contribution of the quantity (support stiffness, member Rayleigh
damping) and the bearings' kn, ki per axis scaled the same way. Schema (YAML)::

    stage_width: 0.2          # each stage: +-20 % about the previous values (Section 6.3)
    widen_factor: 2.0         # a parameter that ended on a stage bound and may widen gets x2
    max_extra_stages: 2       # time stages repeated while widenable parameters hit bounds
    basis_max_hz: 2500        # modal basis of the reduced test system, Hz
    freeze_unidentifiable: true     # after the frequency stages, fix at nominal (1) the
    unidentifiable_stderr: 0.1      # factors these records cannot determine: relative
    unidentifiable_correlation: 0.99  # standard error above 0.1, or |r| > 0.99 with another
    small_signal: true        # report the small-signal (tangent) factors: the fitted ones
                              # less the first-order bearing-nonlinearity shift
    bearings_per_bias: false  # kn, ki factors free per record bias (NAME@<ib>A), not the
                              # joint eq. 5.12 law
    frequency: {f_min_hz: 5, f_max_hz: 450, segment_s: 0.5}
    stages:                   # in order; 'kinds' limits the free parameters (default: all)
      - {domain: frequency, kinds: [bearing_kn, support_lateral, support_rotational]}
      - {domain: time}
    parameters:
      - {name: kn_x1, kind: bearing_kn, axes: [x1]}
      - {name: ki_1, kind: bearing_ki, axes: [x1, y1]}
      - {name: rotor_damping, kind: member_damping, member: rotor}
      - {name: rb1_x, kind: support_lateral, supports: [rolling_bearing_1], planes: [x]}
      - {name: clamp1_kr_x, kind: support_rotational, supports: [clamp_1a, clamp_1b],
         planes: [x], bounds: [0.3, 3.0], widen: false}
      - {name: ext_x1, kind: sensor_scale, sensor: external, axes: [x1]}  # sensor gain

``bounds`` are the absolute limits of the factor (default [0.5, 2.0]) and must contain 1.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..config import Count, Q, Rig, validation_input_error
from ..errors import InputError
from ..units import Range
from ..yaml_safe import load_mapping, read_text

KINDS = ("bearing_kn", "bearing_ki", "member_damping", "support_lateral", "support_rotational",
         "sensor_scale")
Kind = Literal["bearing_kn", "bearing_ki", "member_damping", "support_lateral",
               "support_rotational", "sensor_scale"]


# -- ranges of the parameters file's numbers -----------------------------------------------
FACTOR_BOUND = Range(1e-3, 1e3)                    # a factor's absolute bounds
STAGE_WIDTH = Range(1e-3, 1.0)
WIDEN_FACTOR = Range(1.0, 10.0)
EXTRA_STAGES = (0, 10)
BASIS_MAX_HZ = Range(1.0, 1e5, "frequency")
MAX_NFEV = (1, 1000)                               # model evaluations per stage (default 60)
STDERR = Range(1e-6, 1e3)
CORRELATION = Range(1e-3, 1.0)
FIT_FREQUENCY = Range(1e-3, 1e5, "frequency")
SEGMENT = Range(1e-3, 100.0, "time")
PHASE_WEIGHT = Range(0.0, 1e3)
MAX_STAGES = 20
MAX_PARAMETERS = 500

Bound = Q("dimensionless", FACTOR_BOUND)
FitFrequency = Q("frequency", FIT_FREQUENCY)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Parameter(_Strict):
    """One identified factor; ``planes`` (x: x-z plane, y: y-z plane) default to both."""

    name: str = Field(pattern=r"^[A-Za-z_][A-Za-z0-9_.-]*$")
    kind: Kind
    axes: list[str] = []
    member: str | None = None
    supports: list[str] = []
    planes: list[Literal["x", "y"]] = ["x", "y"]
    sensor: Literal["internal", "external"] = "external"  # sensor_scale: which sensor set
    bounds: tuple[Bound, Bound] = (0.5, 2.0)
    widen: bool = True
    description: str = ""

    @model_validator(mode="after")
    def _targets(self) -> Parameter:
        lo, hi = self.bounds
        if not (0 < lo <= 1.0 <= hi):
            raise ValueError(f"bounds [{lo:g}, {hi:g}] must satisfy 0 < low <= 1 <= high: a "
                             "factor's bounds must include the nominal value 1")
        if self.kind in ("bearing_kn", "bearing_ki", "sensor_scale") and not self.axes:
            raise ValueError(f"kind {self.kind} needs 'axes' (e.g. [x1])")
        if self.kind == "member_damping" and not self.member:
            raise ValueError("kind member_damping needs 'member'")
        if self.kind.startswith("support_") and not self.supports:
            raise ValueError(f"kind {self.kind} needs 'supports' (names of rig supports)")
        if not self.planes:
            raise ValueError("planes must name x, y or both")
        return self


class Stage(_Strict):
    domain: Literal["frequency", "time"]
    kinds: list[Kind] | None = None


class FrequencyOptions(_Strict):
    f_min_hz: FitFrequency = 5.0
    f_max_hz: FitFrequency = 450.0
    segment_s: Q("time", SEGMENT) = 0.5
    phase_weight: Q("dimensionless", PHASE_WEIGHT) = 0.3

    @model_validator(mode="after")
    def _band(self) -> FrequencyOptions:
        if self.f_min_hz >= self.f_max_hz:
            raise ValueError(f"f_min_hz = {self.f_min_hz:g} Hz must be below f_max_hz = "
                             f"{self.f_max_hz:g} Hz")
        return self


class ParamsFile(_Strict):
    stage_width: Q("dimensionless", STAGE_WIDTH) = 0.2
    widen_factor: Q("dimensionless", WIDEN_FACTOR) = 2.0
    max_extra_stages: Count(EXTRA_STAGES) = 2
    basis_max_hz: Q("frequency", BASIS_MAX_HZ) = 2500.0
    max_nfev: Count(MAX_NFEV) = 60
    freeze_unidentifiable: bool = False
    unidentifiable_stderr: Q("dimensionless", STDERR) = 0.1
    unidentifiable_correlation: Q("dimensionless", CORRELATION) = 0.99
    small_signal: bool = True
    # kn, ki factors free per record bias (a copy NAME@<ib>A per other bias) instead of
    # the joint eq. 5.12 law kn ~ ib^2, ki ~ ib (docs/params.md)
    bearings_per_bias: bool = False
    frequency: FrequencyOptions = FrequencyOptions()
    stages: list[Stage] = Field(default_factory=lambda: [Stage(domain="frequency"),
                                                         Stage(domain="time")], min_length=1,
                                max_length=MAX_STAGES)
    parameters: list[Parameter] = Field(min_length=1, max_length=MAX_PARAMETERS)

    @model_validator(mode="after")
    def _unique(self) -> ParamsFile:
        seen: set[str] = set()
        for p in self.parameters:
            if p.name in seen:
                raise ValueError(f"duplicate parameter name {p.name!r}")
            seen.add(p.name)
        if self.stages[-1].domain != "time":
            raise ValueError("the last stage must fit the time records (domain: time)")
        return self


def parse_params(text: str, file: str = "<params>") -> ParamsFile:
    """Validate the parameters YAML ``text`` (schema only; see :func:`check_against`)."""
    data = load_mapping(text, file, "identification settings")
    try:
        return ParamsFile.model_validate(data)
    except ValidationError as exc:
        raise validation_input_error(exc, file, "see docs/params.md") from None


def load_params(path: str | Path) -> tuple[ParamsFile, str]:
    text = read_text(path)
    return parse_params(text, str(path)), text


def check_against(params: ParamsFile, rig: Rig, axes: list[str], file: str = "<params>") -> None:
    """Check the names in ``params`` exist in ``rig`` and no quantity is claimed twice."""
    supports = {s.name: s for s in rig.supports if s.name}
    members = {m.name: m for m in rig.members}
    claimed: dict[tuple, str] = {}
    for i, p in enumerate(params.parameters):
        where = f"parameters[{i}]"

        def fail(field: str, msg: str, where: str = where) -> None:
            raise InputError(msg, file=file, field=f"{where}.{field}")

        keys: list[tuple] = []
        if p.kind == "sensor_scale":
            for ax in p.axes:
                if ax not in axes:
                    fail("axes", f"unknown sensor axis {ax!r}; axes: {axes}")
                keys.append((p.kind, p.sensor, ax))
        elif p.kind in ("bearing_kn", "bearing_ki"):
            for ax in p.axes:
                if ax not in axes:
                    fail("axes", f"unknown bearing axis {ax!r}; axes: {axes}")
                keys.append((p.kind, ax))
        elif p.kind == "member_damping":
            m = members.get(p.member or "")
            if m is None:
                fail("member", f"unknown member {p.member!r}; members: {list(members)}")
            assert m is not None
            if m.damping.mass == 0 and m.damping.stiffness == 0:
                fail("member", f"member {p.member!r} has no damping to scale (nominal 0)")
            keys += [(p.kind, p.member, pl) for pl in p.planes]
        else:
            for s in p.supports:
                if s not in supports:
                    fail("supports", f"unknown support {s!r}; named supports: "
                         f"{list(supports)}")
                keys += [(p.kind, s, pl) for pl in p.planes]
        for k in keys:
            if k in claimed:
                fail("name", f"{p.name!r} and {claimed[k]!r} both scale {k}")
            claimed[k] = p.name
