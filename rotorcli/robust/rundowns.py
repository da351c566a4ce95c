"""Nonlinear run-downs on a subset of a robustness run's samples (``--rundowns M``): the
first M samples (already random draws) each run through `rotor rundown`'s engine
(:func:`rotorcli.rundown.run_rundown` on :func:`rotorcli.rundown.plan_model` of the sample's
plant: nonlinear bearing law, current clipping, touchdown at the clearance) with the
controller; the touchdown probability is the share that touched down, with its 95 % Wilson
interval.

The unbalance is the same for every sample: the model config's declared set (or 1e-4 kg m at
the middle rotor node), not `rotor rundown`'s per-plant calibration, so the samples differ
only in the plant.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np

from .evaluate import Problem, Sample, _one_thread, sample_model

RUNDOWN_METRICS: dict[str, tuple[str, str]] = {
    "touched_down": ("1", "1 if the spin-up touched down"),
    "touchdown_speed_hz": ("Hz", "speed of the first contact (NaN: none)"),
    "max_speed_reached_hz": ("Hz", "top speed reached"),
    "max_current_before_contact_a": ("A", "largest current demand before the first contact"),
    "max_rotor_amplitude_before_contact_m": ("m", "largest radial rotor displacement before "
                                             "the first contact"),
    "seconds": ("s", "wall time of the run-down on its worker"),
}


@dataclass
class RundownSettings:
    """What every run-down task shares besides the Problem: the rundown options
    (rotorcli.rundown.RundownOptions), the top speed, the config text and the controller
    (rotorcli.synth.LoadedController)."""

    options: object
    speed_max_hz: float
    config_text: str
    controller: object


def rundown_settings(problem: Problem, config_text: str, ctrl, speed_max_hz: float,
                     profile: str | None = None, seed: int = 0) -> RundownSettings:
    """Settings with the fixed unbalance (module docstring) at the controller's rate."""
    from ..rundown import RundownOptions, check_controller, rotor_nodes
    from ..sim import profile as P
    from ..synth import model_unbalance

    m = problem.model
    unb = model_unbalance(m, config_text)
    if not unb:
        rn = rotor_nodes(m)
        unb = [(rn[len(rn) // 2], 1e-4, 0.0)]
    rate = 1.0 / float(ctrl.Kd.dt)
    sample_rate = next(r for r in (2000.0, 1000.0, 500.0, 250.0, 100.0, rate)
                       if (rate / r) == int(rate / r))
    o = RundownOptions(profile=profile or P.DEFAULT_SPINUP, unbalance=unb, seed=int(seed),
                       control_rate_hz=rate, sample_rate_hz=sample_rate)
    from ..artifacts import sha256_bytes

    check_controller(ctrl, m, sha256_bytes(config_text.encode()) if config_text else "", rate)
    return RundownSettings(o, float(speed_max_hz), config_text, ctrl)


def rundown_sample(problem: Problem, settings: RundownSettings, sample: Sample) -> dict:
    """The run-down task: {"index", "metrics": {RUNDOWN_METRICS}, "error", "worker"}."""
    from ..rundown import plan_model, run_rundown

    _one_thread()
    t0 = time.perf_counter()
    m = sample_model(problem, sample)
    o = settings.options
    plan = plan_model(m, settings.config_text, o.f_max_hz)
    res = run_rundown(plan, o, settings.speed_max_hz, settings.controller,
                      settings.controller.kind, progress=_quiet)
    td = res.touchdown_speed_hz
    out = {"touched_down": float(td is not None),
           "touchdown_speed_hz": float(td) if td is not None else float("nan"),
           "max_speed_reached_hz": res.max_speed_reached_hz,
           "max_current_before_contact_a": res.max_current_before_contact_a,
           "max_rotor_amplitude_before_contact_m": res.max_rotor_amplitude_before_contact_m,
           "seconds": time.perf_counter() - t0}
    return {"index": sample.index, "metrics": out, "error": "",
            "worker": f"{os.uname().nodename}:{os.getpid()}"}


def _quiet(*args, **kwargs) -> None:
    """No progress from inside a task (rotorcli.rundown's callback takes keywords)."""


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k / n."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def rundown_summary(rows: list[dict]) -> dict:
    """Touchdown count, probability and its interval; touchdown speeds."""
    n = len(rows)
    td = np.array([r["metrics"]["touched_down"] for r in rows], float)
    k = int(np.sum(td > 0.5))
    lo, hi = wilson(k, n)
    sp = [r["metrics"]["touchdown_speed_hz"] for r in rows if r["metrics"]["touched_down"]]
    return {"n": n, "touchdowns": k, "probability_touchdown": k / n if n else float("nan"),
            "probability_touchdown_95": [lo, hi],
            "touchdown_speeds_hz": [float(x) for x in sp]}
