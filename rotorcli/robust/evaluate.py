"""One sample of a robustness run: the perturbed plant and the controller verified on it.

:class:`Problem` is what every task shares (shipped to each worker once: the model, the
factor patterns, the controller, the verification settings); :class:`Sample` is what one
task gets (its index, P factors, a bias current). :func:`evaluate` is a pure function of the
two, so a task can run on any worker, be retried or be recomputed with the same result.

The perturbed plant (eq. 6.18-6.19 of the identification, eq. 5.12 for the bias)::

    K = K_model + sum_i (theta_i - c_i) dK_i,   C = C_model + sum_i (theta_i - c_i) dC_i,
    kn = kn_model + sum_i (theta_i / c_i - 1) dkn_i,   ki likewise,
    then kn ~ ib^2, ki ~ ib at the sample's bias ib (rotorcli.reduce.bearing_gains)

with c the factors the model already sits at and dK, dC, dkn, dki the nominal contribution of
each factor (rotorcli.identify.param_system).
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass

import numpy as np

from ..fe.assembly import Model

#: per-sample scalar results: name -> (units, description)
METRICS: dict[str, tuple[str, str]] = {
    "stable": ("1", "1 if the continuous and the sampled loop are stable at every speed"),
    "verified": ("1", "1 if the controller passes the stage's verification on this plant"),
    "max_real_continuous": ("1/s", "largest closed-loop Re(lambda) over the speeds"),
    "spectral_radius_digital": ("1", "largest |z| of the sampled loop over the speeds"),
    "sensitivity_peak": ("1", "max over speeds and axes of |S_ii|"),
    "sensitivity_peak_hz": ("Hz", "frequency of that peak"),
    "sensitivity_peak_speed_hz": ("Hz", "rotor speed of that peak"),
    "zone": ("1", "ISO 14839-3 zone of the peak: 0 A, 1 B, 2 C, 3 D, 4 unstable"),
    "gain_margin_db": ("dB", "smallest upward gain margin over speeds and axes"),
    "gain_margin_lower_db": ("dB", "downward gain margin closest to 0 dB (-inf if none)"),
    "phase_margin_deg": ("deg", "smallest |phase margin| over speeds and axes"),
    "unbalance_peak_m": ("m", "closed-loop unbalance response peak at the external sensors"),
    "unbalance_peak_open_m": ("m", "open-loop unbalance response peak"),
    "peak_current_a": ("A", "largest current demand amplitude of the unbalance response"),
    "current_margin": ("1", "current limit / peak current demand (< 1: exceeded)"),
    "gamma": ("1", "H-inf norm of a controller re-synthesised for the sample (sweep over "
              "weights; NaN: the given controller)"),
    "seconds": ("s", "wall time of the evaluation on its worker"),
}
ZONES = ("A", "B", "C", "D", "unstable")


@dataclass
class Problem:
    """Shared by every task (shapes: n DOFs, a axes, P factors, s speeds).

    ``dK``/``dC`` (P, n, n) factor patterns (zero where a factor does not act); ``dkn``/``dki``
    (P, a) N/m, N/A per unit *relative* change; ``center`` (P,) the model's factors;
    ``Kc``/``Kd`` (A, B, C, D) continuous / discrete controller, ``dt`` s; ``speeds_hz`` (s,)
    verification speeds; ``unbalance`` [(rotor node, m e kg m, phase deg)]."""

    model: Model
    names: list[str]
    center: np.ndarray
    dK: np.ndarray
    dC: np.ndarray
    dkn: np.ndarray
    dki: np.ndarray
    Kc: tuple
    Kd: tuple
    dt: float
    speeds_hz: np.ndarray
    design_speed_hz: float
    unbalance: list
    max_zone: str = "C"
    n_freq: int = 700
    unb_points: int = 151
    design_names: tuple = ()  # H-inf weights a sweep scales (the sample's ``design``)
    weights_text: str = ""  # the controller's weights YAML (re-synthesis)


@dataclass(frozen=True)
class Sample:
    """One plant: ``index`` in the run, ``factor`` (P,) and ``bias_current`` A (None:
    the model's)."""

    index: int
    factor: tuple
    bias_current: float | None = None
    design: tuple = ()  # factors on the H-inf weights problem.design_names (sweep)


def sample_model(problem: Problem, sample: Sample) -> Model:
    """The perturbed model of ``sample`` (module docstring); a new Model, ``problem.model``
    untouched."""
    from ..reduce import bearing_gains

    m = problem.model
    theta = np.asarray(sample.factor, float)
    d = theta - problem.center
    K, C, kn, ki = m.K, m.C, m.kn, m.ki
    if theta.size:
        act = np.flatnonzero(d != 0.0)
        if act.size:
            K = m.K + np.tensordot(d[act], problem.dK[act], 1)
            C = m.C + np.tensordot(d[act], problem.dC[act], 1)
            rel = theta[act] / problem.center[act] - 1.0
            kn = m.kn + rel @ problem.dkn[act]
            ki = m.ki + rel @ problem.dki[act]
    bias = m.bias_current
    if sample.bias_current is not None:
        kn, ki = bearing_gains(kn, ki, m.bias_current, m.bearing_constant, m.gap,
                               sample.bias_current)
        bias = np.full_like(m.bias_current, float(sample.bias_current))
    return dataclasses.replace(m, K=K, C=C, kn=np.asarray(kn, float),
                               ki=np.asarray(ki, float), bias_current=bias)


_THREADS_SET = False


def _one_thread() -> None:
    """The thread policy in a worker process (once): one BLAS thread (rotorcli/threads.py),
    unless ROTOR_THREADS says otherwise."""
    global _THREADS_SET
    if _THREADS_SET:
        return
    from ..threads import apply, parse_threads, threads_for

    n = parse_threads(os.environ.get("ROTOR_THREADS"), "ROTOR_THREADS")
    apply(threads_for("robust", n))
    _THREADS_SET = True


def scale_weight(spec, f: float):
    """A weight spec (rotorcli/control/weights.py) multiplied by ``f``."""
    if "gain" in spec:
        return {**spec, "gain": float(spec["gain"]) * f}
    if "num" in spec:
        return {**spec, "num": [float(x) * f for x in spec["num"]]}
    if "sum" in spec:
        return {**spec, "sum": [scale_weight(w, f) for w in spec["sum"]]}
    if "inverse_of" in spec:
        return {**spec, "inverse_of": scale_weight(spec["inverse_of"], 1.0 / f)}
    raise ValueError(f"weight {spec!r}")


def redesign(problem: Problem, sample: Sample) -> tuple[Problem, float]:
    """The H-inf controller re-synthesised (rotorcli.synth.synth_hinf, its defaults, at the
    controller's design speed and rate) on the *model* with the sample's weight factors;
    returns (the problem with that controller, its gamma). The sample's plant is where it is
    then verified: designed on the model, run on the plant."""
    import yaml

    from ..control.weights import parse_weights
    from ..synth import synth_hinf

    data = yaml.safe_load(problem.weights_text)
    for name, f in zip(problem.design_names, sample.design, strict=True):
        w = name.split(".", 1)[1]
        data["weights"][w] = scale_weight(data["weights"][w], float(f))
    weights = parse_weights(yaml.safe_dump(data, sort_keys=False), "<swept weights>")
    ctrl = synth_hinf(problem.model, "", weights, np.array([problem.design_speed_hz]),
                      problem.design_speed_hz, sample_rate_hz=1.0 / problem.dt,
                      max_zone="D")
    Kc, Kd = ctrl.Kc, ctrl.Kd
    return dataclasses.replace(problem, Kc=(Kc.A, Kc.B, Kc.C, Kc.D),
                               Kd=(Kd.A, Kd.B, Kd.C, Kd.D)), float(ctrl.gamma)


def verify_sample(problem: Problem, sample: Sample):
    """:func:`rotorcli.control.verify.verify_controller` on the sample's plant."""
    from ..control.verify import verify_controller

    return verify_controller(sample_model(problem, sample), problem.Kc, problem.Kd,
                             problem.dt, problem.speeds_hz, problem.design_speed_hz,
                             max_zone=problem.max_zone, unbalance=problem.unbalance,
                             n_freq=problem.n_freq, unb_points=problem.unb_points)


def figures_of_merit(v, current_limit: float) -> dict[str, float]:
    """The per-sample scalars of :data:`METRICS` from a Verification."""
    from ..control.verify import iso_zone

    stable = bool(np.all(v.stable_continuous) and np.all(v.stable_digital))
    k = np.unravel_index(int(np.argmax(v.sens_peak)), v.sens_peak.shape)
    peak = float(v.sens_peak[k])
    zone = ZONES.index(iso_zone(peak)) if stable else ZONES.index("unstable")
    cur = float(v.unb_current.max())
    return {
        "stable": float(stable), "verified": float(v.verified),
        "max_real_continuous": float(v.max_real_continuous.max()),
        "spectral_radius_digital": float(v.spectral_radius_digital.max()),
        "sensitivity_peak": peak, "sensitivity_peak_hz": float(v.sens_peak_hz[k]),
        "sensitivity_peak_speed_hz": float(v.speeds_hz[k[0]]), "zone": float(zone),
        "gain_margin_db": float(v.gm_db.min()),
        "gain_margin_lower_db": float(v.gm_lower_db.max()),
        "phase_margin_deg": float(np.abs(v.pm_deg).min()),
        "unbalance_peak_m": float(v.unb_closed.max()),
        "unbalance_peak_open_m": float(v.unb_open.max()),
        "peak_current_a": cur,
        "current_margin": float(current_limit / cur) if cur > 0 else float("inf"),
    }


def evaluate(problem: Problem, sample: Sample) -> dict:
    """The task: verify the controller on sample ``sample``'s plant. Returns {"index",
    "metrics": {name: float}, "worker": host:pid}. Pure: the same inputs give the same
    numbers on any worker."""
    _one_thread()
    t0 = time.perf_counter()
    from ..errors import RotorError

    error = ""
    gamma = float("nan")
    try:
        if sample.design:
            problem, gamma = redesign(problem, sample)
        v = verify_sample(problem, sample)
        out = figures_of_merit(v, float(np.min(problem.model.current_limit)))
        out["gamma"] = gamma
    except (np.linalg.LinAlgError, ValueError, FloatingPointError, ZeroDivisionError,
            RotorError) as exc:
        # a plant the linear algebra cannot take: recorded as failed, not stable
        out = {k: float("nan") for k in METRICS}
        out.update(stable=0.0, verified=0.0, zone=float(ZONES.index("unstable")))
        error = f"{type(exc).__name__}: {exc}"
    out["seconds"] = time.perf_counter() - t0
    return {"index": sample.index, "metrics": out, "error": error,
            "worker": f"{os.uname().nodename}:{os.getpid()}"}


def sensitivity_curve(problem: Problem, sample: Sample, speed_hz: float,
                      n_freq: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    """(frequencies (f,) Hz, |S_ii| (f, a)) of the digital loop on the sample's plant at
    ``speed_hz``: the curve behind a sample's sensitivity peak."""
    from ..control.verify import closed_loop_responses, digital_frf, full_frf

    m = sample_model(problem, sample)
    f = np.logspace(0, np.log10(0.49 / problem.dt), n_freq)
    fr = full_frf(m, f, speed_hz)
    Ad, Bd, Cd, Dd = problem.Kd
    cl = closed_loop_responses(fr, digital_frf(Ad, Bd, Cd, Dd, problem.dt, f))
    return f, np.abs(np.einsum("fii->fi", cl["S"]))
