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
  so a DC offset that grows with bias squared.
- ``base_plate``: the supports stand on a flexible plate (Section 7.3.2): one lightly damped
  lateral mode (frequency Hz, damping ratio, mass kg) under every named support, external
  sensors measuring relative to the plate; residual peak where the model has no mode.
  Needs the rig YAML in the model artifact (``/config``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..fe.assembly import Model, assemble
from .residual import Context, Spec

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

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        raise NotImplementedError

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        return self.signature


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

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        ny = len(ctx.model.axes) + len(ctx.model.external_axes)
        g = spec.gain.copy() if spec.gain is not None else np.ones(ny)
        g[self._cols(ctx)] *= p
        spec.gain = g

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        return (f"{self.which} channels scale with the prediction (measured/model gain "
                f"{', '.join(f'{v:.3g}' for v in p)}); the other sensor set agrees")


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

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        spec.bandwidth_hz = float(p[0])

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        return (f"residual coherent with the input, phase lag growing with frequency and "
                f"falling gain: a first-order lag at {p[0]:.4g} Hz")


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

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        spec.delay_s = float(p[0])

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        return (f"residual coherent with the input, phase lag growing linearly with "
                f"frequency at constant gain: a loop delay of {p[0] * 1e6:.4g} us")


@dataclass(frozen=True)
class Eccentricity(Effect):
    """Bearing-centre offset per axis; internal x in um; static force kn(ib) e."""

    def param_names(self, ctx: Context) -> list[str]:
        return [f"eccentricity_{a}" for a in ctx.model.axes]

    def units(self, ctx: Context) -> list[str]:
        return ["m"] * len(ctx.model.axes)

    def initial(self, ctx: Context, sig: dict[str, Any]) -> list[np.ndarray]:
        return [np.zeros(len(ctx.model.axes))]

    def bounds(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        n = len(ctx.model.axes)
        return np.full(n, -300.0), np.full(n, 300.0)

    def to_phys(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, float) * 1e-6

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        e = spec.force_offset_m.copy() if spec.force_offset_m is not None else np.zeros(len(p))
        spec.force_offset_m = e + p

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        dc = np.max([np.max(np.abs(r["dc_offset_m"])) for r in sig["records"]])
        txt = f"DC offsets up to {dc * 1e6:.3g} um not coherent with the input"
        if "dc_vs_bias2_m_per_a2" in sig:
            txt += " growing with bias current squared"
        return txt + "; a static bearing force kn(ib) e (kn ~ ib^2)"


def _plate_builder(ctx: Context, model: Model, params: tuple) -> Model:
    from ..config import parse_rig
    from ..sim.truth import PLATE_NODES, BasePlate, Truth, base_plate_rig

    if ctx.rig is None:
        ctx.rig = parse_rig(ctx.rig_text)
    rig = ctx.rig
    f, zeta, mass = params
    truth = Truth(base_plate=BasePlate(mass=mass, frequency_hz=f, damping_ratio=zeta))
    m = assemble(base_plate_rig(rig, truth))
    ip = m.node_index[PLATE_NODES[0]]
    for r, ax in enumerate(m.external_axes):
        m.C_external[r, ip + (0 if ax[0] == "x" else 1)] -= 1.0
    return m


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
        ctx.builders.setdefault(self.name, _plate_builder)
        return True

    def initial(self, ctx: Context, sig: dict[str, Any]) -> list[np.ndarray]:
        peaks = sorted((p for r in sig["records"] for p in r["peaks"]
                        if not p["model_mode_near"]), key=lambda p: -p["ratio_to_floor"])
        starts = []
        for p in peaks:
            f = p["frequency_hz"]
            if all(abs(f - s) > 0.1 * s for s in starts) and 5.0 < f < 400.0:
                starts.append(f)
        starts = starts[:2] or [60.0]
        return [np.log([f, 0.02, 60.0]) for f in starts]

    def bounds(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        return np.log([3.0, 0.002, 5.0]), np.log([500.0, 0.3, 1000.0])

    def to_phys(self, x: np.ndarray) -> np.ndarray:
        return np.exp(np.asarray(x, float))

    def apply(self, ctx: Context, spec: Spec, p: np.ndarray) -> None:
        ctx.builders.setdefault(self.name, _plate_builder)
        key = tuple(float(f"{v:.6g}") for v in p)
        spec.struct = spec.struct + ((self.name, key),)

    def evidence(self, ctx: Context, sig: dict[str, Any], p: np.ndarray) -> str:
        peaks = [p_ for r in sig["records"] for p_ in r["peaks"] if not p_["model_mode_near"]]
        where = (f"residual peak at {peaks[0]['frequency_hz']:.4g} Hz where the model has no "
                 "mode" if peaks else "residual coherent with the input")
        return (f"{where}; an extra lightly damped support mode at {p[0]:.4g} Hz "
                f"(damping {p[1]:.3g}, {p[2]:.3g} kg)")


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
        BasePlatePlate("base_plate", "residual peak at a frequency with no model mode"),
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
