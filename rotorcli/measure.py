"""Stage `measure`: run a test of the thesis on the virtual rig and write a test record.

The virtual rig is the rig YAML's model with the effects of its ``truth:`` section
(:mod:`rotorcli.sim.truth`), integrated in time by :mod:`rotorcli.sim.engine` with the
nonlinear bearings, touchdown and sensor effects. Tests (Sections 6.3, 6.5, 7.3.1):

- ``prbs``: PRBS current on every axis (or ``axes``), +/- amplitude (0.2 A), 0-400 Hz;
- ``impulse``: a short current burst on every axis (or ``axes``);
- ``sweep``: rotating force at 1, 5, ... Hz up to ``sweep_max_hz``, ``dwell_s`` per frequency, one
  end at a time with the other end's bearing switched off (bias 0);
- ``rundown``: speed falling linearly from ``start_speed_hz`` to ``end_speed_hz``;
- ``balance``: steady run at ``speed_hz`` with an optional trial mass, recorded after
  ``settle_s`` of running.

Defaults follow the rig, not the thesis: test current amplitudes are fractions of the rig's
bias current (:data:`DEFAULT_AMPLITUDE_FRACTION`; for a 3 A bias 0.2 / 1.0 / 0.35 A), the
sweep goes up to the rig's top speed, the balance speed is :data:`BALANCE_FRACTION` of the
rig's first rotor mode at standstill (below its critical, as influence-coefficient balancing
wants), capped at the top speed.

Open loop by default; ``controller`` (a :class:`rotorcli.synth.LoadedController` from
`rotor synth`) closes the loop in discrete time at the control rate, the recorded current then
being the test signal plus the controller's demand (A). Closed loop, the sweep keeps both
bearings on (the controller needs them). Deterministic for a given ``seed``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .config import Rig
from .errors import InputError
from .records import Record
from .sim import signals
from .sim.engine import Bearings, Controller, make_plant, simulate
from .sim.truth import Truth, virtual_rig

TESTS = ("prbs", "impulse", "sweep", "rundown", "balance")
DEFAULT_SAMPLE_RATE = {"prbs": 5000.0, "impulse": 5000.0, "sweep": 1000.0, "rundown": 2000.0,
                       "balance": 2000.0}
DEFAULT_DURATION = {"prbs": 10.0, "impulse": 2.0, "rundown": 60.0, "balance": 5.0}
DEFAULT_AMPLITUDE_FRACTION = {"prbs": 1 / 15, "impulse": 1 / 3, "sweep": 0.35 / 3}  # x bias
BALANCE_FRACTION = 0.85  # default balance speed / first rotor mode at standstill


@dataclass
class MeasureOptions:
    """Settings of one test; None = the test's default (see module docstring). SI, Hz."""

    test: str
    seed: int = 0
    duration_s: float | None = None
    bias_current_a: float | None = None
    sample_rate_hz: float | None = None
    control_rate_hz: float = 10_000.0
    amplitude_a: float | None = None
    axes: list[str] | None = None
    impulse_start_s: float = 0.1
    impulse_width_s: float = 0.005
    prbs_clock_hz: float = 400.0
    dwell_s: float = 2.0
    sweep_min_hz: float = 1.0
    sweep_max_hz: float | None = None  # None: the rig's speed_range.max
    ends: list[str] | None = None
    speed_hz: float | None = None
    start_speed_hz: float | None = None
    end_speed_hz: float = 0.0
    settle_s: float | None = None
    trial_mass_kg: float = 0.0
    trial_radius_m: float = 0.0
    trial_angle_deg: float = 0.0
    trial_plane: str | None = None
    f_max_hz: float = 3000.0
    description: str = ""
    extra: dict = field(default_factory=dict)


def _bad(option: str, msg: str) -> None:
    raise InputError(msg, field=option)


def _check(rig: Rig, o: MeasureOptions, axes: list[str]) -> None:
    if o.test not in TESTS:
        _bad("--test", f"unknown test {o.test!r}; tests: {', '.join(TESTS)}")
    for name, v, lo in (("--duration", o.duration_s, 0.0), ("--sample-rate", o.sample_rate_hz, 0.0),
                        ("--control-rate", o.control_rate_hz, 0.0), ("--dwell", o.dwell_s, 0.0),
                        ("--cutoff-hz", o.f_max_hz, 0.0)):
        if v is not None and not (np.isfinite(v) and v > lo):
            _bad(name, f"{v!r} must be a finite number > {lo:g}")
    for name, v in (("--bias-current", o.bias_current_a), ("--amplitude", o.amplitude_a),
                    ("--speed", o.speed_hz), ("--top-speed", o.start_speed_hz),
                    ("--end-speed", o.end_speed_hz), ("--trial-mass", o.trial_mass_kg),
                    ("--trial-radius", o.trial_radius_m), ("--settle", o.settle_s)):
        if v is not None and not (np.isfinite(v) and v >= 0):
            _bad(name, f"{v!r} must be a finite number >= 0")
    limit = min((b.current_limit for b in rig.magnetic_bearings), default=np.inf)
    if o.bias_current_a is not None and o.bias_current_a > limit:
        _bad("--bias-current", f"{o.bias_current_a} A is above the amplifier limit {limit} A")
    for ax in o.axes or []:
        if ax not in axes:
            _bad("--axes", f"unknown axis {ax!r}; axes: {axes}")
    ends = sorted({a[1:] for a in axes})
    for e in o.ends or []:
        if e not in ends:
            _bad("--ends", f"unknown end {e!r}; ends: {ends}")
    if o.test == "balance" and o.trial_mass_kg > 0:
        nodes = rig.node_member()
        if not o.trial_plane:
            _bad("--trial-plane", "a trial mass needs --trial-plane (a rotor node)")
        if nodes.get(o.trial_plane) != rig.rotor.name:
            _bad("--trial-plane", f"{o.trial_plane!r} is not a rotor node")
        if o.trial_radius_m <= 0:
            _bad("--trial-radius", "a trial mass needs --trial-radius > 0 (m)")
    ctrl = o.control_rate_hz
    rate = o.sample_rate_hz or DEFAULT_SAMPLE_RATE[o.test]
    ratio = ctrl / rate
    if rate > ctrl or abs(ratio - round(ratio)) > 1e-9 * ratio:
        _bad("--sample-rate", f"{rate:g} Hz must divide the control rate {ctrl:g} Hz")


def default_balance_speed(rig: Rig) -> float:
    """Hz: :data:`BALANCE_FRACTION` x the nominal model's first rotor-dominated mode at
    standstill, at most the rig's top speed (the top speed if it has no rotor mode)."""
    from .fe.assembly import assemble
    from .fe.modal import coupled_modes

    m = coupled_modes(assemble(rig), 0.0, 12)
    rotor = m.frequency_hz[(m.rotor_fraction > 0.5) & (m.frequency_hz > 1e-3)]
    top = float(rig.speed_range.max)
    return min(BALANCE_FRACTION * float(rotor[0]), top) if len(rotor) else top


def nominal_states(rig: Rig) -> int:
    """States of the rig's nominal model (4 DOFs per node, 2 states per DOF): what a
    controller designed for it was built on. The virtual rig may have more (a truth's base
    plate is a member the nominal model does not have)."""
    return 8 * sum(len(m.node_names()) for m in rig.members)


def check_controller(ctrl, model, control_rate_hz: float, rig: Rig | None = None) -> None:
    """InputError unless ``ctrl`` fits the virtual rig: axes, the nominal model's states
    (``rig``'s if given, else ``model``'s), control period. (The config hash is not
    compared: the truth YAML is not the nominal config.)"""
    if list(ctrl.axes) != list(model.axes):
        _bad("--controller", f"controller axes {ctrl.axes} are not the rig's {list(model.axes)}")
    states = nominal_states(rig) if rig is not None else 2 * model.n_dof
    if ctrl.model_states != states:
        _bad("--controller", f"controller built for a {ctrl.model_states}-state model, not "
             f"this {states}-state rig")
    dt = float(ctrl.Kd.dt or 0.0)
    if not (dt > 0 and abs(dt * control_rate_hz - 1.0) < 1e-6):
        _bad("--control-rate", f"controller sample time {dt:g} s is not the control period "
             f"1/{control_rate_hz:g} s")


def measure(rig: Rig, truth: Truth, o: MeasureOptions, controller=None) -> Record:
    """Run test ``o.test`` on the virtual rig; returns the (validated-on-write) record.

    ``controller``: None (open loop) or a LoadedController closing the loop (module doc)."""
    vr = virtual_rig(rig, truth)
    model = vr.model
    axes = list(model.axes)
    _check(rig, o, axes)
    loop = None
    if controller is not None:
        check_controller(controller, model, o.control_rate_hz, rig)
        K = controller.Kd
        loop = Controller(K.A, K.B, K.C, K.D)
    a = len(axes)
    rate = o.sample_rate_hz or DEFAULT_SAMPLE_RATE[o.test]
    ctrl = o.control_rate_hz
    nominal_bias = model.bias_current.copy()
    amp = (o.amplitude_a if o.amplitude_a is not None else
           DEFAULT_AMPLITUDE_FRACTION.get(o.test, 0.0) * float(np.max(nominal_bias, initial=0)))
    bias_axis = np.full(a, o.bias_current_a) if o.bias_current_a is not None else nominal_bias
    bias_value = float(np.max(bias_axis)) if a else 0.0
    sel = [axes.index(x) for x in o.axes] if o.axes else list(range(a))
    attrs: dict = {"virtual_rig": True, "seed": int(o.seed), "control_rate_hz": float(ctrl),
                   "test_amplitude_a": float(amp),
                   "controller": controller.kind if controller is not None else "none"}
    if controller is not None:
        attrs["controller_path"] = str(controller.path)
    settle = 0.0
    unbalance = list(vr.unbalance)
    speed: float | np.ndarray = float(o.speed_hz or 0.0)
    forcing = None
    trial = None
    bias: np.ndarray = bias_axis

    if o.test == "sweep":
        top = o.sweep_max_hz if o.sweep_max_hz is not None else float(rig.speed_range.max)
        freqs = signals.sweep_frequencies(o.sweep_min_hz, top)
        if len(freqs) == 0:
            _bad("--sweep-max", "no forcing frequency between the sweep limits")
        ends = o.ends or sorted({x[1:] for x in axes})
        duration = o.duration_s or len(freqs) * len(ends) * o.dwell_s
    else:
        duration = o.duration_s or DEFAULT_DURATION[o.test]
    if o.test == "balance":
        settle = o.settle_s if o.settle_s is not None else 5.0
        speed = float(o.speed_hz if o.speed_hz is not None else default_balance_speed(rig))
        trial = {"trial_mass_kg": float(o.trial_mass_kg), "trial_radius_m": float(o.trial_radius_m),
                 "trial_angle_deg": float(o.trial_angle_deg), "trial_plane": o.trial_plane or ""}
        if o.trial_mass_kg > 0:
            unbalance.append((o.trial_plane, o.trial_mass_kg * o.trial_radius_m,
                              o.trial_angle_deg))
        attrs["settle_s"] = settle
    total = settle + duration
    n = int(round(total * ctrl))
    t = np.arange(n) * (1.0 / ctrl)
    tr = t - settle  # time on the record's clock

    if o.test == "prbs":
        cur = np.zeros((n, a))
        cur[:, sel] = signals.prbs(tr, len(sel), amp, clock_hz=o.prbs_clock_hz, seed=o.seed)
        attrs.update(prbs_clock_hz=o.prbs_clock_hz, prbs_order=11)
    elif o.test == "impulse":
        cur = signals.impulse(tr, a, amp, start_s=o.impulse_start_s, width_s=o.impulse_width_s,
                              axes=sel)
        attrs.update(impulse_start_s=o.impulse_start_s, impulse_width_s=o.impulse_width_s)
    elif o.test == "sweep":
        cur, forcing, end_idx = signals.rotating_sweep(tr, axes, freqs, o.dwell_s, amp, ends)
        # the idle end's bearing is switched off (bias 0) while the other end is forced
        # (open loop only: closed loop the controller needs both bearings)
        bias = np.tile(bias_axis, (n, 1))
        for e_i, e in enumerate(ends if loop is None else []):
            on = end_idx == e_i
            for j, ax in enumerate(axes):
                if ax[1:] != e:
                    bias[on, j] = 0.0
        attrs.update(dwell_s=o.dwell_s, sweep_ends=",".join(ends),
                     sweep_frequencies_hz=freqs.tolist())
    elif o.test == "rundown":
        start = o.start_speed_hz if o.start_speed_hz is not None else rig.speed_range.max
        tt = np.arange(n + 1) / ctrl
        speed = signals.linear_speed(tt, start, o.end_speed_hz, duration)
        cur = np.zeros((n, a))
        attrs.update(start_speed_hz=float(start), end_speed_hz=float(o.end_speed_hz))
    else:  # balance
        cur = np.zeros((n, a))

    plant = make_plant(model, K=vr.plant_K, f_max_hz=o.f_max_hz)
    bearings = Bearings(law="nonlinear", bias_a=bias, bearing_constant=vr.bearings.bearing_constant,
                        offset_m=vr.bearings.offset_m, loss_damping=vr.bearings.loss_damping)
    res = simulate(
        plant, total, control_rate_hz=ctrl, record_rate_hz=rate, record_start_s=settle,
        speed_hz=speed, current=cur, unbalance=unbalance, speed2_load=vr.speed2_load,
        bearings=bearings, amplifier=vr.amplifier, touchdown=vr.touchdown, sensors=vr.sensors,
        controller=loop, seed=o.seed, dead_band=vr.dead_band,
    )
    attrs.update(modes=plant.r, substeps=res.substeps, substeps_contact=res.substeps_contact,
                 basis_max_hz=float(o.f_max_hz))
    external = None
    if model.external_axes and sorted(model.external_axes) == sorted(axes):
        order = [model.external_axes.index(x) for x in axes]
        external = res.external[:, order]
    if forcing is not None:
        k_rec = int(round(settle * ctrl)) + int(round(ctrl / rate)) * np.arange(len(res.time))
        forcing = forcing[k_rec]
    attrs["touchdown_events"] = int(len(res.contacts["time_s"]) + res.contacts_dropped)
    return Record(
        kind=o.test, sample_rate_hz=rate, bias_current_a=bias_value, axes=axes, time=res.time,
        current=res.current, internal=res.internal, external=external, speed=res.speed_hz,
        forcing_hz=forcing, rig=rig.name,
        description=o.description or f"virtual {o.test} test of {rig.name} (seed {o.seed})",
        trial=trial, attrs=attrs, contacts=res.contacts,
    )


def summary(rec: Record) -> dict:
    """The `--json` object of `rotor measure`."""
    c = rec.contacts or {}
    times = c.get("time_s", np.zeros(0))
    return {"kind": rec.kind, "samples": rec.n, "duration_s": rec.duration_s,
            "touchdown": bool(len(times) > 0),
            "touchdown_time_s": float(times[0]) if len(times) else None,
            "touchdown_speed_hz": (float(c["speed_hz"][0]) if len(times) and "speed_hz" in c
                                   else None)}
