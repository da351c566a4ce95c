"""Explicit unit parsing for YAML fields.

Numbers in a rig description are SI. A field may instead be a string such as ``"10 N/mm"``;
the unit is looked up in the table of the field's dimension and converted to SI here, at the
edge. Anything not in the table is refused, so a unit can never be silently misread.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

#: dimension -> {unit spelling: factor to SI}
UNITS: dict[str, dict[str, float]] = {
    "length": {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "um": 1e-6},
    "area": {"m^2": 1.0, "m2": 1.0, "mm^2": 1e-6, "mm2": 1e-6, "cm^2": 1e-4, "cm2": 1e-4},
    "mass": {"kg": 1.0, "g": 1e-3},
    "inertia": {"kg m^2": 1.0, "kg*m^2": 1.0, "kg m2": 1.0, "kg mm^2": 1e-6, "kg*mm^2": 1e-6},
    "modulus": {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "GPa": 1e9, "N/m^2": 1.0, "N/mm^2": 1e6},
    "density": {"kg/m^3": 1.0, "kg/m3": 1.0, "g/cm^3": 1e3, "g/cm3": 1e3},
    "stiffness": {"N/m": 1.0, "N/mm": 1e3, "N/um": 1e6, "kN/m": 1e3, "MN/m": 1e6, "kN/mm": 1e6},
    "damping": {"N s/m": 1.0, "Ns/m": 1.0, "N*s/m": 1.0, "N s/mm": 1e3, "Ns/mm": 1e3},
    "rot_stiffness": {"N m/rad": 1.0, "Nm/rad": 1.0, "N*m/rad": 1.0, "kN m/rad": 1e3},
    "rot_damping": {"N m s/rad": 1.0, "Nms/rad": 1.0},
    "frequency": {"Hz": 1.0, "rpm": 1.0 / 60.0, "rad/s": 1.0 / (2.0 * math.pi), "kHz": 1e3},
    "current": {"A": 1.0, "mA": 1e-3},
    "current_gain": {"N/A": 1.0},
    "angle": {"deg": 1.0, "rad": 180.0 / math.pi},
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6},
    "rate": {"1/s": 1.0},
    "velocity": {"m/s": 1.0, "mm/s": 1e-3},
    "force_per_speed2": {"N/Hz^2": 1.0},
    "dimensionless": {"": 1.0},
}

#: the SI unit each dimension is stored in (frequency in Hz = rev/s, angle in degrees at the edge)
SI_UNIT = {
    "length": "m", "area": "m^2", "mass": "kg", "inertia": "kg m^2", "modulus": "Pa",
    "density": "kg/m^3", "stiffness": "N/m", "damping": "N s/m", "rot_stiffness": "N m/rad",
    "rot_damping": "N m s/rad", "frequency": "Hz", "current": "A", "current_gain": "N/A",
    "angle": "deg", "time": "s", "rate": "1/s", "velocity": "m/s",
    "force_per_speed2": "N/Hz^2", "dimensionless": "",
}

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


def brief(value: object, limit: int = 60) -> str:
    """``repr(value)`` for a message: at most ``limit`` characters, and no 4000-digit integer."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 200:
        return f"<an integer of {len(format(abs(value), 'x'))} hex digits>"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def parse_quantity(value: object, dimension: str) -> float:
    """Return ``value`` in SI units of ``dimension``, a finite float.

    ``value`` is a number (already SI) or a string "<number> <unit>". Raises ``ValueError``
    with the allowed units when the unit is unknown for the dimension, and for a number that
    is not finite (``.nan``, ``.inf``, ``1e400``) or too large for a float (``10**400``).
    """
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise ValueError(f"expected a number or '<number> <unit>', got {brief(value)}")
    if isinstance(value, str):
        number, unit = _number_and_unit(value)
    else:
        number, unit = _to_float(value), ""
    factor = 1.0 if unit == "" else _factor(unit, dimension)
    si = number * factor
    if not math.isfinite(si):
        raise ValueError("not a finite number; give a finite value")
    return si


def _to_float(value: int | float) -> float:
    try:
        return float(value)
    except OverflowError:
        raise ValueError("too large for a number") from None


def _number_and_unit(text: str) -> tuple[float, str]:
    """(number, unit) of "<number> <unit>"; a bare number as text (YAML's 2.1e11) has unit ''."""
    m = _NUMBER.match(text)
    if not m:
        raise ValueError("cannot be read as '<number> <unit>'")
    return float(m.group(1)), m.group(2)


def _factor(unit: str, dimension: str) -> float:
    table = UNITS[dimension]
    if unit not in table:
        allowed = ", ".join(repr(u) for u in table if u) or "a plain number"
        raise ValueError(f"unit {brief(unit)} is not a {dimension} unit; allowed: {allowed}")
    return table[unit]


@dataclass(frozen=True)
class Range:
    """The physical range [lo, hi] of a field, SI units of ``dimension``: ``check`` refuses
    anything outside it and says what is allowed."""

    lo: float
    hi: float
    dimension: str = "dimensionless"

    def __str__(self) -> str:
        unit = SI_UNIT[self.dimension]
        return f"{self.lo:g} .. {self.hi:g}" + (f" {unit}" if unit else "")

    def contains(self, v: float) -> bool:
        """Whether ``v`` is finite and within the range."""
        return math.isfinite(v) and self.lo <= v <= self.hi

    def check(self, v: float) -> float:
        if self.contains(v):
            return v
        if not math.isfinite(v):
            problem = "must be a finite number"
        elif self.lo > 0 >= v:
            problem = "must be > 0"
        elif self.lo == 0 > v:
            problem = "must be >= 0"
        else:
            problem = "out of range"
        raise ValueError(f"{problem}; allowed: {self}")


def parse_option(text: object, dimension: str) -> float:
    """A command-line option's value in SI units of ``dimension``, through the same table as
    the YAML (:func:`parse_quantity`): ``"3000 rpm"``, ``"10 N/mm"``, or a bare number, which
    is already SI (``SI_UNIT[dimension]``). ValueError naming the allowed units."""
    return parse_quantity(text.strip() if isinstance(text, str) else text, dimension)


def unit_hint(dimension: str) -> str:
    """"Hz, or e.g. '3000 rpm'"-style help text: the SI unit and the other spellings."""
    others = [u for u in UNITS[dimension] if u and u != SI_UNIT[dimension]]
    si = SI_UNIT[dimension] or "a plain number"
    return si + (f" (or with a unit: {', '.join(others)})" if others else "")
