"""Speed profiles of a spin-up followed by a coast-down (pure functions, Hz and s).

Spin-up (the drive on), chosen by a spec string:

- ``ramp:RATE``: the speed rises at RATE Hz/s (a prescribed, e.g. servo-controlled, drive);
- ``turbine:A0:FREE``: the air turbine of the thesis rig as a torque that falls linearly with
  speed, J dOmega/dt = T(Omega) - drag(Omega) with T / J = A0 (1 - Omega / FREE) (A0 Hz/s at
  standstill, FREE Hz the turbine's free-running speed).

Coast-down (the drive cut): drag only, J dOmega/dt = -J (d0 + Omega / tau), i.e. a constant
(seal/eddy-current) deceleration d0 Hz/s plus a viscous (windage) part with time constant tau
s, spec ``TAU:D0``. The default 30 s : 0.78 Hz/s brings 150 Hz to rest in 60 s, the length of
the `rotor measure` run-down. Both parts are solved in closed form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

DEFAULT_SPINUP = "ramp:2"
DEFAULT_DRAG = "30:0.78"


@dataclass(frozen=True)
class SpinUp:
    """kind 'ramp' (rate_hz_s) or 'turbine' (rate_hz_s = A0 at standstill, free_hz)."""

    kind: str
    rate_hz_s: float
    free_hz: float = math.inf

    @property
    def spec(self) -> str:
        if self.kind == "ramp":
            return f"ramp:{self.rate_hz_s:g}"
        return f"turbine:{self.rate_hz_s:g}:{self.free_hz:g}"


@dataclass(frozen=True)
class Drag:
    """Coast-down deceleration d0 + Omega / tau (Hz/s): tau_s s, d0_hz_s Hz/s."""

    tau_s: float
    d0_hz_s: float

    @property
    def spec(self) -> str:
        return f"{self.tau_s:g}:{self.d0_hz_s:g}"


def _numbers(spec: str, parts: list[str], option: str, count: int) -> list[float]:
    if len(parts) != count:
        raise InputError(f"{spec!r}: expected {count} number(s) after the kind", field=option)
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"{spec!r}: not a number", field=option) from None
    if not all(math.isfinite(v) and v > 0 for v in vals):
        raise InputError(f"{spec!r}: the numbers must be finite and > 0", field=option)
    return vals


def parse_spinup(spec: str) -> SpinUp:
    """``ramp:RATE`` or ``turbine:A0:FREE`` -> SpinUp; InputError (field --profile) if bad."""
    kind, *parts = spec.strip().split(":")
    if kind == "ramp":
        return SpinUp("ramp", *_numbers(spec, parts, "--profile", 1))
    if kind == "turbine":
        a0, free = _numbers(spec, parts, "--profile", 2)
        return SpinUp("turbine", a0, free)
    raise InputError(f"{spec!r}: expected ramp:RATE_HZ_PER_S or turbine:A0_HZ_PER_S:FREE_HZ",
                     field="--profile")


def parse_drag(spec: str) -> Drag:
    """``TAU_S:D0_HZ_PER_S`` -> Drag; InputError (field --drag) if bad."""
    return Drag(*_numbers(spec, spec.strip().split(":"), "--drag", 2))


def _turbine(up: SpinUp, drag: Drag) -> tuple[float, float]:
    """(final speed Hz, time constant s) of the turbine spin-up against the drag."""
    k = up.rate_hz_s / up.free_hz + 1.0 / drag.tau_s
    return (up.rate_hz_s - drag.d0_hz_s) / k, 1.0 / k


def spinup_time(up: SpinUp, drag: Drag, target_hz: float) -> float:
    """Time s from standstill to ``target_hz``; InputError if the drive cannot reach it."""
    if up.kind == "ramp":
        return target_hz / up.rate_hz_s
    w_inf, tau = _turbine(up, drag)
    if w_inf <= target_hz:
        raise InputError(f"the turbine {up.spec} against the drag {drag.spec} settles at "
                         f"{max(w_inf, 0.0):.1f} Hz, below the target {target_hz:g} Hz",
                         field="--profile")
    return -tau * math.log(1.0 - target_hz / w_inf)


def spinup_speed(t: np.ndarray, up: SpinUp, drag: Drag) -> np.ndarray:
    """Speed Hz (len(t),) at times t s of the drive-on spin-up from standstill (no cap)."""
    t = np.asarray(t, dtype=float)
    if up.kind == "ramp":
        return up.rate_hz_s * t
    w_inf, tau = _turbine(up, drag)
    return w_inf * (1.0 - np.exp(-t / tau))


def coast_time(drag: Drag, start_hz: float, end_hz: float) -> float:
    """Time s the drag takes to slow the rotor from ``start_hz`` to ``end_hz`` (< start)."""
    c = drag.d0_hz_s * drag.tau_s
    return drag.tau_s * math.log((start_hz + c) / (max(end_hz, 0.0) + c))


def coast_speed(t: np.ndarray, drag: Drag, start_hz: float) -> np.ndarray:
    """Speed Hz (len(t),) t s after the drive is cut at ``start_hz`` (floored at 0)."""
    c = drag.d0_hz_s * drag.tau_s
    w = (start_hz + c) * np.exp(-np.asarray(t, dtype=float) / drag.tau_s) - c
    return np.maximum(w, 0.0)


def run_profile(t: np.ndarray, up: SpinUp, drag: Drag, cut_s: float) -> np.ndarray:
    """Speed Hz (len(t),): spin-up until ``cut_s``, then coast-down from the speed reached."""
    t = np.asarray(t, dtype=float)
    w_cut = float(spinup_speed(np.array([cut_s]), up, drag)[0])
    return np.where(t <= cut_s, spinup_speed(np.minimum(t, cut_s), up, drag),
                    coast_speed(np.maximum(t - cut_s, 0.0), drag, w_cut))
