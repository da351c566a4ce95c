"""Explicit unit parsing for YAML fields.

Numbers in a rig description are SI. A field may instead be a string such as ``"10 N/mm"``;
the unit is looked up in the table of the field's dimension and converted to SI here, at the
edge. Anything not in the table is refused, so a unit can never be silently misread.
"""

from __future__ import annotations

import math
import re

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
    "dimensionless": {"": 1.0},
}

#: the SI unit each dimension is stored in (frequency in Hz = rev/s, angle in degrees at the edge)
SI_UNIT = {
    "length": "m", "area": "m^2", "mass": "kg", "inertia": "kg m^2", "modulus": "Pa",
    "density": "kg/m^3", "stiffness": "N/m", "damping": "N s/m", "rot_stiffness": "N m/rad",
    "rot_damping": "N m s/rad", "frequency": "Hz", "current": "A", "current_gain": "N/A",
    "angle": "deg", "dimensionless": "1",
}

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


def parse_quantity(value: object, dimension: str) -> float:
    """Return ``value`` in SI units of ``dimension``.

    ``value`` is a number (already SI) or a string "<number> <unit>". Raises ``ValueError``
    with the allowed units when the unit is unknown for the dimension.
    """
    if isinstance(value, bool):
        raise ValueError(f"expected a number or '<number> <unit>', got {value!r}")
    if isinstance(value, int | float):
        return float(value)
    if not isinstance(value, str):
        raise ValueError(f"expected a number or '<number> <unit>', got {value!r}")
    m = _NUMBER.match(value)
    if not m:
        raise ValueError(f"cannot read {value!r} as '<number> <unit>'")
    number, unit = float(m.group(1)), m.group(2)
    if unit == "":
        return number  # a bare number written as text, e.g. YAML's 2.1e11: already SI
    table = UNITS[dimension]
    if unit not in table:
        allowed = ", ".join(repr(u) for u in table if u) or "a plain number"
        raise ValueError(f"unit {unit!r} is not a {dimension} unit; allowed: {allowed}")
    return number * table[unit]
