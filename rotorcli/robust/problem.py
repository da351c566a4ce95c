"""Assemble the shared :class:`~rotorcli.robust.evaluate.Problem` of a run from the model,
its rig description, the controller and the spread."""

from __future__ import annotations

import json

import numpy as np

from ..errors import InputError
from ..fe.assembly import Model
from .evaluate import Problem
from .spread import Spread


def factor_patterns(model: Model, config_text: str, entries: list[dict], file: str = ""
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(dK (P, n, n), dC (P, n, n), dkn (P, a), dki (P, a)) of the params-file ``entries``
    on ``model`` (:func:`rotorcli.identify.param_system`); zeros for P = 0."""
    n, a = model.n_dof, len(model.axes)
    if not entries:
        return np.zeros((0, n, n)), np.zeros((0, n, n)), np.zeros((0, a)), np.zeros((0, a))
    from ..config import parse_rig
    from ..identify import param_system, parse_params

    if not config_text:
        raise InputError("the model artifact has no /config: the factors cannot be placed",
                         file=file or None, field="/config")
    rig = parse_rig(config_text, f"{file}:/config")
    params = parse_params(json.dumps({"parameters": entries}), "--spread")
    ps = param_system(model, rig, params)
    return ps.dK, ps.dC, ps.dkn, ps.dki


def build_problem(model: Model, config_text: str, ctrl, spread: Spread,
                  speeds_hz: np.ndarray, unbalance: list, max_zone: str = "C",
                  model_file: str = "") -> Problem:
    """The Problem of a run: ``ctrl`` a :class:`rotorcli.synth.LoadedController`."""
    dK, dC, dkn, dki = factor_patterns(model, config_text, spread.entries, model_file)
    Kc, Kd = ctrl.Kc, ctrl.Kd
    return Problem(model=model, names=spread.names, center=spread.center.copy(), dK=dK, dC=dC,
                   dkn=dkn, dki=dki, Kc=(Kc.A, Kc.B, Kc.C, Kc.D),
                   Kd=(Kd.A, Kd.B, Kd.C, Kd.D), dt=float(Kd.dt),
                   speeds_hz=np.asarray(speeds_hz, float),
                   design_speed_hz=float(ctrl.attrs.get("design_speed_hz", 0.0)),
                   unbalance=list(unbalance), max_zone=max_zone)
