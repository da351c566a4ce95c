"""The augmented model: the model under diagnosis with the effects `rotor diagnose` chose.

Two forms of the same thing, both stored in the ``rotor-diagnosis`` artifact:

- the effects as a ``truth:`` section (:mod:`rotorcli.sim.truth` schema; every library
  effect has its :meth:`~.effects.Effect.truth` fragment), ``/augmentation/truth_yaml``: the
  vocabulary of the virtual rig, so the augmented model can be simulated as a rig would be;
- the augmented :class:`~rotorcli.fe.assembly.Model` (:func:`augmented_model`), written as
  the artifact's model groups so that `rotor synth` and `rotor rundown` take the diagnosis
  artifact in place of a model: structural effects (base plate, support anisotropy: the rig
  re-assembled with the effect plus the identified changes, :func:`.effects.transplant`;
  cross-coupled stiffness in K), sensor scale errors in the sensor rows (the controller
  reads the scaled internal sensors), amplifier lag and loop delay as the model's actuator.

Effects that act only through the engine (bearing eccentricity, run-out, aerodynamic load)
are not in the linear model; :func:`engine_effects` gives them to a simulation of it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..fe.assembly import Model
from .effects import _cc_full
from .rank import Fit, build_spec
from .residual import Context


def merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """Deep merge of truth fragments: mappings merged, lists concatenated, b wins."""
    out = dict(a)
    for k, v in b.items():
        if k in out and isinstance(out[k], dict) and isinstance(v, dict):
            out[k] = merge(out[k], v)
        elif k in out and isinstance(out[k], list) and isinstance(v, list):
            out[k] = out[k] + v
        else:
            out[k] = v
    return out


def augmentation_truth(ctx: Context, fit: Fit) -> dict[str, Any]:
    """The chosen effects of ``fit`` as one ``truth:`` mapping (SI values)."""
    out: dict[str, Any] = {}
    for e, p in zip(fit.effects, fit.params, strict=True):
        out = merge(out, e.truth(ctx, p))
    return out


def augmented_model(ctx: Context, fit: Fit) -> Model:
    """The model under diagnosis with every chosen effect that a linear model can hold."""
    spec = build_spec(ctx, fit.effects, fit.params)
    model = ctx.model_for(spec.struct)
    K = model.K.copy()
    for name, params in spec.struct:
        if name == "cross_coupling":
            K = K + _cc_full(model, params)
    Ci, Ce = model.C_internal.copy(), model.C_external.copy()
    if spec.gain is not None:
        a = Ci.shape[0]
        Ci = Ci * spec.gain[:a, None]
        Ce = Ce * spec.gain[a:a + Ce.shape[0], None]
    return dataclasses.replace(model, K=K, C_internal=Ci, C_external=Ce,
                               amplifier_bandwidth_hz=spec.bandwidth_hz,
                               loop_delay_s=float(spec.delay_s))


def engine_effects(model: Model, truth: dict[str, Any]) -> dict[str, Any]:
    """Engine settings of the effects the linear model does not hold, from a ``truth``
    mapping: {'offset_m': (a,) bearing-centre offsets, 'runout_internal' (a, 2),
    'runout_external' (e, 2) (amplitude m, phase rad), 'speed2_load': (n,) N/Hz^2 or None},
    as :func:`rotorcli.sim.truth.virtual_rig` sets them."""
    from ..sim.truth import Truth, runout_rows, speed2_load

    t = Truth.model_validate(truth)
    off = np.array([float(t.bearings.eccentricity.get(ax, 0.0)) for ax in model.axes])
    return {"offset_m": off, "runout_internal": runout_rows(t.runout, list(model.axes)),
            "runout_external": runout_rows(t.runout, list(model.external_axes)),
            "speed2_load": speed2_load(model, t.aero)}
