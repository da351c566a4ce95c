"""python-control objects of this package's controllers and plants, and the sign convention.

Sign convention (stated here once, used everywhere)
---------------------------------------------------
Every controller maps the internal-sensor signals ``y`` (relative rotor-minus-shaft
displacement, m) to the current demands ``u`` (A) as

    u = +K y        (positive feedback: the restoring minus sign is inside K)

python-control's ``feedback(G, K)`` defaults to *negative* feedback (u = -K y); close a loop
of this package with ``feedback(G, K, sign=FEEDBACK_SIGN)`` (:func:`closed_loop` does). A PD
with proportional gain kp therefore has ``K(0) = -kp / Ki`` (A/m), negative. The return
ratio of one axis in the usual negative-feedback form is ``L = -G_ii K_ii`` (with the other
loops closed: ``L_i = 1 / S_ii - 1``, :func:`rotorcli.control.verify.closed_loop_responses`).

Signal names: controller inputs ``y_<axis>`` (m), outputs ``u_<axis>`` (A); the plant has
inputs ``u_<axis>`` and outputs ``y_<axis>``, so ``feedback`` and ``interconnect`` connect
them by name. Discrete controllers carry ``dt`` (s); continuous ones ``dt = 0``.
"""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np

from .ss import FEEDBACK_SIGN  # u = +K y; python-control's feedback() default is -1

CONVENTION = ("u [A] = +K y [m] (positive feedback; the sign is inside K); y = internal "
              "relative rotor-minus-shaft displacements, u = bearing current demands; "
              "python-control: feedback(G, K, sign=+1)")


def input_names(axes: list[str]) -> list[str]:
    """Controller input (sensor) names ``y_<axis>``, m."""
    return [f"y_{a}" for a in axes]


def output_names(axes: list[str]) -> list[str]:
    """Controller output (current demand) names ``u_<axis>``, A."""
    return [f"u_{a}" for a in axes]


def controller_ss(ctrl, discrete: bool = True) -> control.StateSpace:
    """The controller as a ``control.StateSpace`` with named signals.

    ``ctrl``: a :class:`rotorcli.synth.Controller`, a :class:`rotorcli.synth.LoadedController`
    or the path of a controller artifact (loaded with ``force=True``: the caller judges the
    verification flag). ``discrete``: the implemented controller at its sample time
    (``dt`` set), else the continuous design. Inputs ``y_<axis>`` (m), outputs ``u_<axis>``
    (A), u = +K y (:data:`FEEDBACK_SIGN`).
    """
    if isinstance(ctrl, str | Path):
        from ..synth import load_controller

        ctrl = load_controller(ctrl, force=True)
    K = ctrl.Kd if discrete else ctrl.Kc
    dt = float(K.dt or 0.0) if discrete else 0
    return control.ss(K.A, K.B, K.C, K.D, dt, inputs=input_names(ctrl.axes),
                      outputs=output_names(ctrl.axes), name=f"K_{ctrl.kind}")


def plant_ss(model, speed_hz: float = 0.0, reduced=None,
             disturbance: bool = False) -> control.StateSpace:
    """The plant seen by the controllers as a ``control.StateSpace`` (continuous).

    Full model (:func:`rotorcli.control.verify.full_plant`) or, with ``reduced`` (a
    second-order :class:`rotorcli.reduce.Reduced`), the reduced one. Inputs ``u_<axis>``
    (current demand, A) [+ ``d_<axis>``, rotor force at the bearing, N, if ``disturbance``];
    outputs ``y_<axis>`` (relative displacement at the internal sensors, m) [+ ``z_<axis>``,
    absolute rotor displacement at the external sensors, m, if ``disturbance``].
    """
    from .verify import full_plant, reduced_plant

    pl = full_plant(model, speed_hz) if reduced is None else reduced_plant(reduced, model,
                                                                            speed_hz)
    axes = list(model.axes)
    if not disturbance:
        return control.ss(pl.A, pl.Bu, pl.Crel, np.zeros((len(axes), len(axes))),
                          inputs=output_names(axes), outputs=input_names(axes), name="G")
    ext = list(model.external_axes)
    B = np.hstack([pl.Bu, pl.Bd])
    C = np.vstack([pl.Crel, pl.Cabs])
    return control.ss(pl.A, B, C, np.zeros((C.shape[0], B.shape[1])),
                      inputs=output_names(axes) + [f"d_{a}" for a in axes],
                      outputs=input_names(axes) + [f"z_{a}" for a in ext], name="G")


def closed_loop(G: control.StateSpace, K: control.StateSpace) -> control.StateSpace:
    """The loop u = +K y closed around G (u -> y): ``feedback(G, K, sign=FEEDBACK_SIGN)``,
    input = a current added to u, output = y. States [x_G; x_K] (the order of
    :func:`rotorcli.control.verify.closed_loop_matrix`)."""
    return control.feedback(G, K, sign=FEEDBACK_SIGN)


def sensitivity(G: control.StateSpace, K: control.StateSpace) -> control.StateSpace:
    """Output sensitivity S = (I - G K)^-1 (u = +K y) of a continuous loop."""
    a = G.noutputs
    eye = control.ss([], [], [], np.eye(a))
    return control.feedback(eye, G * K, sign=FEEDBACK_SIGN)


def sampled_loop(G: control.StateSpace, Kd: control.StateSpace,
                 delay: int = 1) -> control.StateSpace:
    """The implemented loop: G sampled with a zero-order hold at ``Kd.dt``
    (``control.c2d``), ``delay`` samples of computation delay, u = +Kd y."""
    dt = float(Kd.dt)
    Gd = control.c2d(G, dt, "zoh")
    a = Kd.noutputs
    Kz = Kd
    for _ in range(delay):
        Kz = control.ss(np.zeros((a, a)), np.eye(a), np.eye(a), np.zeros((a, a)), dt) * Kz
    return control.feedback(Gd, Kz, sign=FEEDBACK_SIGN)
