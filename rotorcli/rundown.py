"""Stage `rundown`: spin the unbalanced rotor up, cut the drive, let it coast down (Section 7.3).

The run uses the engine of `rotor measure` (:mod:`rotorcli.sim.engine`): the nonlinear bearing
law with coil-current clipping and the amplifier limits, touchdown at the clearance, speed-
dependent gyroscopics, the rotating unbalance, sensor run-out and noise (with ``--truth``),
and the controller (if any) in discrete time at the control rate. Sequence, as in the thesis:

1. spin-up by the drive profile (:mod:`rotorcli.sim.profile`, e.g. ``ramp:2`` Hz/s) until the
   target speed or the first touchdown, whichever comes first (the thesis turned the gas off
   at touchdown, Section 7.3.2);
2. the drive is cut and the rotor coasts down against the drag to ``end_hz``.

Both are one engine run (:func:`rotorcli.sim.engine.simulate` with ``cut``): it starts on
the profile without touchdown (spin-up to the target, then coast-down); at the first contact
on the spin-up the engine undoes that control period's integration and goes on from there
on the cut profile (spin-up to the contact time, then coast-down from the speed reached).
Each simulated second is simulated once.

Default unbalance ("set the way the thesis set it: just large enough that the uncontrolled
rotor touches down near its critical speed"): the pattern is the plant's unbalance set (the
truth's actual unbalance with ``--truth``, else the model config's declared unbalance; the
middle rotor node if none), and its magnitude is scaled by one factor so that the *linear*,
uncontrolled response to it over the same spin-up profile (linear bearing law at the bias,
no touchdown, no controller) reaches ``margin`` x the touchdown clearance at its peak (the
radial displacement at the bearings), so that the uncontrolled run touches down on the rising
flank, near the critical speed. The nonlinear bearing law however detunes the resonance (the
negative stiffness grows with the orbit), which on a sweep can keep the peak just short of
the clearance; so the scale is then checked with the nonlinear uncontrolled spin-up (up to
twice the linear peak's speed) and raised by ``NONLINEAR_STEP`` (x 1.1) until that run
touches down; that check run stops at its first contact, and without a controller the run-down
itself is the check (its spin-up is that run). The same unbalance is used whatever the
controller; ``--unbalance`` overrides. The linear spin-up runs on the modes up to 8 x the top
speed at its record rate (:func:`calibration_plant`, :func:`linear_calibration`). A run-down
can take the calibration of an earlier one of the same rig, model and calibration settings
(``--calibration``, :func:`reused_calibration`; e.g. the controlled run-downs that of the
uncontrolled one, whose spin-up was the check run): then no calibration run is made.

``RundownResult.info`` counts the engine's work: ``engine_calls`` and ``simulated_s`` (the
simulated seconds of all its runs, calibration included), and ``profile_s``, the seconds of
the run-down itself (spin-up and coast-down); a benchmark's honest rate is ``profile_s`` over
the wall time of all engine calls (the linear calibration runs on fewer modes at its record
rate, :func:`linear_calibration`, so its simulated seconds cost less than the run-down's).

Units: SI, speeds in Hz, times in s, currents in A, displacements in m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .fe.assembly import Model
from .sim import profile as P
from .sim.engine import (
    Amplifier,
    Bearings,
    Controller,
    DeadBand,
    Plant,
    Sensors,
    SimResult,
    Touchdown,
    contact_pairs,
    make_plant,
    simulate,
)

FORMAT = "rotor-rundown"
VERSION = 1
ORBIT_POINTS = 32
NONLINEAR_STEP = 1.1  # default unbalance: scale step until the nonlinear spin-up touches down
NONLINEAR_TRIES = 12

@dataclass
class RundownOptions:
    """Settings of one run (SI, Hz). ``to_hz`` None: the model's speed_max_hz; ``unbalance``
    None: the calibrated default (module docstring), else [(node, m e kg m, phase deg)]."""

    to_hz: float | None = None
    end_hz: float = 0.0
    profile: str = P.DEFAULT_SPINUP
    drag: str = P.DEFAULT_DRAG
    unbalance: list[tuple[str, float, float]] | None = None
    margin: float = 1.25
    seed: int = 0
    sample_rate_hz: float = 2000.0
    control_rate_hz: float = 10_000.0
    f_max_hz: float = 3000.0
    band_hz: float = 1.0
    #: a calibration to reuse (:func:`reused_calibration`): (unbalance, facts, source path)
    reuse: tuple[list[tuple[str, float, float]], dict, str] | None = None


@dataclass
class Plan:
    """The plant and engine settings of a run (model or truth rig)."""

    plant: Plant
    bearings: Bearings
    amplifier: Amplifier
    touchdown: Touchdown
    sensors: Sensors
    pattern: list[tuple[str, float, float]]
    speed2_load: np.ndarray | None = None
    pattern_source: str = "declared"  # where ``pattern`` came from, in words
    dead_band: DeadBand | None = None  # support clearances (truth), acting beyond their gaps


@dataclass
class Bands:
    """Per speed band (B bands of ``band_hz``) of one segment ('spinup' or 'coastdown').

    speed_hz (B,) band centre; max_orbit_external_m / max_orbit_internal_m /
    max_orbit_rotor_m (B, ends) largest radial reading of the measured external and internal
    sensors and of the true rotor displacement at the external sensors; max_current_a (B,)
    largest |demand|; amp_external_m, phase_external_deg (B, e) the 1x component of the
    external readings, y = amp cos(theta + phase) with theta the rotor angle; orbit_external_m
    (B, ends, 2, ORBIT_POINTS) the last revolution of the band, x/y against rotor angle.
    """

    speed_hz: np.ndarray
    max_orbit_external_m: np.ndarray
    max_orbit_internal_m: np.ndarray
    max_orbit_rotor_m: np.ndarray
    max_current_a: np.ndarray
    amp_external_m: np.ndarray
    phase_external_deg: np.ndarray
    orbit_external_m: np.ndarray


@dataclass
class RundownResult:
    """A run's record and results (see :func:`write_rundown` for the stored layout)."""

    controller: str
    options: RundownOptions
    axes: list[str]
    external_axes: list[str]
    ends: list[str]
    unbalance: list[tuple[str, float, float]]
    unbalance_source: str
    calibration: dict
    time: np.ndarray  # (N,) s
    speed_hz: np.ndarray  # (N,)
    internal: np.ndarray  # (N, ai) m, measured
    external: np.ndarray  # (N, e) m, measured
    rotor_external: np.ndarray  # (N, e) m, true rotor displacement at the external sensors
    gap: np.ndarray  # (N, a) m, true relative displacement at the bearings
    current: np.ndarray  # (N, a) A, demanded control current
    coil_plus: np.ndarray  # (N, a) A, ib + i clipped to [0, limit]
    coil_minus: np.ndarray  # (N, a) A, ib - i clipped to [0, limit]
    contacts: dict[str, np.ndarray]
    contacts_dropped: int
    cut_time_s: float
    cut_speed_hz: float
    touchdown_time_s: float | None
    touchdown_speed_hz: float | None
    bands: dict[str, Bands]
    info: dict = field(default_factory=dict)
    summary_text: str = ""
    declared_unbalance: list[tuple[str, float, float]] = field(default_factory=list)
    stiffness: dict = field(default_factory=dict)  # :func:`static_stiffness`

    @property
    def max_speed_reached_hz(self) -> float:
        return float(np.max(self.speed_hz)) if len(self.speed_hz) else 0.0

    @property
    def max_current_a(self) -> float:
        return float(np.max(np.abs(self.current))) if self.current.size else 0.0

    @property
    def max_rotor_amplitude_m(self) -> float:
        return self._rotor_amplitude(len(self.time))

    @property
    def first_contact_index(self) -> int:
        """Index of the first sample at or after the first contact (len(time) if none)."""
        t = self.contacts["time_s"]
        return int(np.searchsorted(self.time, np.min(t))) if len(t) else len(self.time)

    @property
    def max_current_before_contact_a(self) -> float:
        """Largest |demand| before the first contact, A (the whole run if none)."""
        cur = self.current[:self.first_contact_index]
        return float(np.max(np.abs(cur))) if cur.size else 0.0

    @property
    def max_rotor_amplitude_before_contact_m(self) -> float:
        """Largest radial rotor displacement before the first contact, m (after it the orbit
        of a rotor bouncing in its clearance is chaotic)."""
        return self._rotor_amplitude(self.first_contact_index)

    def _rotor_amplitude(self, n: int) -> float:
        src = self.rotor_external if self.rotor_external.shape[1] else self.gap
        pairs = contact_pairs(self.external_axes if self.rotor_external.shape[1] else self.axes)
        if n == 0:
            return 0.0
        return max((float(np.max(np.hypot(src[:n, x], src[:n, y]))) for x, y, _ in pairs),
                   default=0.0)


def rotor_nodes(model: Model) -> list[str]:
    return [n for m in model.members if m.rotating for n in m.nodes]


def parse_unbalance(items: list[str], model: Model) -> list[tuple[str, float, float]]:
    """``NODE:KG:M:DEG`` strings -> [(node, m e kg m, phase deg)]; InputError if bad."""
    out = []
    rn = set(rotor_nodes(model))
    for s in items:
        parts = s.split(":")
        if len(parts) != 4:
            raise InputError(f"{s!r}: expected NODE:MASS_KG:RADIUS_M:PHASE_DEG",
                             field="--unbalance")
        node = parts[0]
        try:
            mass, radius, deg = (float(p) for p in parts[1:])
        except ValueError:
            raise InputError(f"{s!r}: mass, radius and phase must be numbers",
                             field="--unbalance") from None
        if node not in rn:
            raise InputError(f"{s!r}: {node!r} is not a rotor node", field="--unbalance")
        if not (mass >= 0 and radius >= 0 and math.isfinite(mass * radius * deg)):
            raise InputError(f"{s!r}: mass and radius must be finite and >= 0",
                             field="--unbalance")
        out.append((node, mass * radius, deg))
    return out


def check_options(o: RundownOptions, speed_max_hz: float) -> None:
    """InputError for bad numbers or a target speed above the rig's range."""
    for name, v, lo in (("--sample-rate", o.sample_rate_hz, 0.0),
                        ("--control-rate", o.control_rate_hz, 0.0),
                        ("--margin", o.margin, 0.0), ("--cutoff-hz", o.f_max_hz, 0.0),
                        ("--band", o.band_hz, 0.0)):
        if not (math.isfinite(v) and v > lo):
            raise InputError(f"{v!r} must be a finite number > {lo:g}", field=name)
    if o.to_hz is not None and not (math.isfinite(o.to_hz) and o.to_hz > 0):
        raise InputError(f"{o.to_hz!r} Hz must be > 0", field="--top-speed")
    to = o.to_hz if o.to_hz is not None else speed_max_hz
    if to > speed_max_hz + 1e-9:
        raise InputError(f"{to:g} Hz is above the rig's speed range (speed_max_hz "
                         f"{speed_max_hz:g} Hz)", field="--top-speed")
    if not (0 <= o.end_hz < to):
        raise InputError(f"{o.end_hz!r} Hz must be >= 0 and below the target {to:g} Hz",
                         field="--end-speed")
    ratio = o.control_rate_hz / o.sample_rate_hz
    if o.sample_rate_hz > o.control_rate_hz or abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise InputError(f"{o.sample_rate_hz:g} Hz must divide the control rate "
                         f"{o.control_rate_hz:g} Hz", field="--sample-rate")


def check_controller(ctrl, model: Model, config_sha256: str, control_rate_hz: float) -> None:
    """InputError unless ``ctrl`` (a :class:`rotorcli.synth.LoadedController`) was built for
    ``model`` (states and config hash), on its axes, at the control rate."""
    ctrl.check_model(2 * model.n_dof, config_sha256)
    if list(ctrl.axes) != list(model.axes):
        raise InputError(f"controller axes {ctrl.axes} are not the model's {list(model.axes)}",
                         file=ctrl.path)
    if model.C_internal.shape[0] != len(model.axes):
        raise InputError("the model's internal sensors are not one per bearing axis",
                         file=ctrl.path)
    dt = float(ctrl.Kd.dt or 0.0)
    if not (dt > 0 and abs(dt * control_rate_hz - 1.0) < 1e-6):
        raise InputError(f"controller sample time {dt:g} s is not the control period "
                         f"1/{control_rate_hz:g} s", field="--control-rate")


def engine_controller(ctrl) -> Controller | None:
    """The engine's discrete controller of a LoadedController (None passes through)."""
    if ctrl is None:
        return None
    K = ctrl.Kd
    return Controller(K.A, K.B, K.C, K.D)


def plan_model(model: Model, config_text: str, f_max_hz: float,
               augmentation: dict | None = None) -> Plan:
    """The model itself as the plant: nominal bearings, the model's actuator (ideal unless
    `rotor diagnose` found a lag or delay), ideal sensors (a scale error found by diagnose is
    in the model's sensor rows). ``augmentation``: the diagnosis's truth mapping; its
    engine-level effects (bearing eccentricity, run-out, aerodynamic load) are run too."""
    from .synth import model_unbalance

    pattern = model_unbalance(model, config_text)
    source = "the model config's declared unbalance"
    if not pattern:
        rn = rotor_nodes(model)
        pattern = [(rn[len(rn) // 2], 1e-4, 0.0)]
        source = "none declared: 1e-4 kg m at the middle rotor node"
    from .diagnose.augment import engine_effects

    eng = engine_effects(model, augmentation or {})  # {}: no offset, run-out or side load
    sensors = Sensors(runout_internal=eng["runout_internal"],
                      runout_external=eng["runout_external"])
    return Plan(make_plant(model, f_max_hz=f_max_hz),
                Bearings(law="nonlinear", offset_m=eng["offset_m"]),
                Amplifier(model.amplifier_bandwidth_hz, model.loop_delay_s), Touchdown(),
                sensors, pattern, eng["speed2_load"], source)


def plan_truth(vr, f_max_hz: float) -> Plan:
    """The truth rig (:func:`rotorcli.sim.truth.virtual_rig`) as the plant, as `rotor measure`."""
    plant = make_plant(vr.model, K=vr.plant_K, f_max_hz=f_max_hz)
    b = vr.bearings
    bearings = Bearings(law="nonlinear", bearing_constant=b.bearing_constant,
                        offset_m=b.offset_m, loss_damping=b.loss_damping)
    pattern = list(vr.unbalance)
    source = "the truth rig's actual unbalance"
    if not pattern:
        rn = rotor_nodes(vr.model)
        pattern = [(rn[len(rn) // 2], 1e-4, 0.0)]
        source = "none declared: 1e-4 kg m at the middle rotor node"
    return Plan(plant, bearings, vr.amplifier, vr.touchdown, vr.sensors, pattern,
                vr.speed2_load, source, vr.dead_band)


def _radial_peak(d: np.ndarray, axes: list[str]) -> float:
    return max((float(np.max(np.hypot(d[:, x], d[:, y]))) for x, y, _ in contact_pairs(axes)),
               default=0.0)


@dataclass
class EngineWork:
    """What a run-down asked of the engine: ``calls`` runs, ``simulated_s`` s simulated."""

    calls: int = 0
    simulated_s: float = 0.0

    def add(self, res: SimResult) -> SimResult:
        self.calls += 1
        self.simulated_s += float(res.info["simulated_s"])
        return res


#: the linear calibration integrates the modes up to this many times the top speed (the
#: unbalance drives the rotor at most at the top speed; the modes above respond
#: quasi-statically and carry a small part of the bearing motion)
CALIBRATION_MODES_X = 8.0


def calibration_plant(plan: Plan, to_hz: float, f_max_hz: float) -> Plant:
    """The plant of the linear calibration: ``plan``'s structure (K, C) on the modes up to
    min(``f_max_hz``, CALIBRATION_MODES_X x ``to_hz``) Hz (at least the full basis's first
    four). On the thesis rig's truth (top 150 Hz: 14 of 28 modes) the peak of the spin-up
    response moves by 1e-4 relative (679.13 against 679.20 um)."""
    base = plan.plant
    cut = min(f_max_hz, CALIBRATION_MODES_X * to_hz)
    freqs = np.sort(np.asarray(base.basis.freq_hz, dtype=float))
    cut = max(cut, float(freqs[min(3, len(freqs) - 1)]) * (1.0 + 1e-9))
    if cut >= float(freqs[-1]):
        return base
    return make_plant(base.model, K=base.K, C=base.C, f_max_hz=cut)


def linear_calibration(plan: Plan, o: RundownOptions, up: P.SpinUp, drag: P.Drag,
                       to_hz: float, work: EngineWork | None = None) -> dict:
    """The linear part of the default unbalance: the uncontrolled response to the pattern
    over the spin-up (linear bearing law at the bias, no touchdown, no controller, ideal
    sensors), its peak radial displacement at the bearings ``pattern_peak_m`` m and speed
    ``peak_speed_hz``, and ``scale`` = margin x clearance / peak.

    A truth's support clearances (``plan.dead_band``) act as in the run-down. No controller,
    no amplifier and ideal sensors: the run's control rate only sets the step, so it runs
    at its record rate (1 kHz when the control rate is a multiple of it) with the engine's
    RK4 sub-steps, on :func:`calibration_plant`'s modes. (The frequency-
    domain unbalance response is not used: the spin-up is not quasi-steady through the
    lightly damped first critical; on the thesis rig at 2 Hz/s its steady-state peak is
    827 um at 43.8 Hz against the sweep's 679 um at 44.6 Hz.)"""
    t_up = P.spinup_time(up, drag, to_hz)
    model = plan.plant.model
    rate = 1000.0 if o.control_rate_hz % 1000.0 == 0 else o.control_rate_hz
    lin = Bearings(law="linear", bearing_constant=plan.bearings.bearing_constant,
                   loss_damping=plan.bearings.loss_damping)
    plant = calibration_plant(plan, to_hz, o.f_max_hz)
    res = simulate(plant, t_up, control_rate_hz=rate, record_rate_hz=rate,
                   speed_hz=lambda t: np.minimum(P.spinup_speed(t, up, drag), to_hz),
                   unbalance=plan.pattern, bearings=lin, amplifier=Amplifier(),
                   touchdown=Touchdown(enabled=False), sensors=Sensors(), record_rows=plant.Pb,
                   dead_band=plan.dead_band)
    (work or EngineWork()).add(res)
    gap = res.rows
    peak = _radial_peak(gap, list(model.axes))
    pairs = contact_pairs(list(model.axes))
    radial = np.max([np.hypot(gap[:, x], gap[:, y]) for x, y, _ in pairs], axis=0)
    clearance = (float(np.min(plan.touchdown.clearance_m)) if plan.touchdown.clearance_m
                 is not None else float(np.min(model.clearance)))
    if not peak > 0:
        raise InputError("the unbalance pattern excites no bearing motion; give --unbalance")
    return {"pattern_peak_m": peak, "peak_speed_hz": float(res.speed_hz[np.argmax(radial)]),
            "scale": o.margin * clearance / peak, "clearance_m": clearance,
            "margin": o.margin}


def check_top_hz(calib: dict, to_hz: float) -> float:
    """Speed Hz up to which the nonlinear check spins: twice the linear peak's, at most the
    target."""
    return min(to_hz, 2.0 * calib["peak_speed_hz"])


def open_loop_touchdown(plan: Plan, o: RundownOptions, up: P.SpinUp, drag: P.Drag,
                        top_hz: float, unbalance, work: EngineWork | None = None
                        ) -> float | None:
    """Speed Hz of the first touchdown of the nonlinear uncontrolled spin-up to ``top_hz``
    (None: none); the run stops at that contact."""
    t_top = P.spinup_time(up, drag, top_hz)
    det_rate = 100.0 if o.control_rate_hz % 100.0 == 0 else o.control_rate_hz
    n_ctrl = int(round(t_top * o.control_rate_hz))
    dt = 1.0 / o.control_rate_hz

    def stop(t_c: float) -> np.ndarray:
        """The profile up to the end of the period holding the first contact at t_c s."""
        k = min(n_ctrl, math.floor(t_c * o.control_rate_hz - 1e-9) + 1)
        return np.minimum(P.spinup_speed(np.arange(k + 1) * dt, up, drag), top_hz)

    det = simulate(plan.plant, t_top, control_rate_hz=o.control_rate_hz,
                   record_rate_hz=det_rate,
                   speed_hz=lambda t: np.minimum(P.spinup_speed(t, up, drag), top_hz),
                   unbalance=unbalance, speed2_load=plan.speed2_load, bearings=plan.bearings,
                   amplifier=plan.amplifier, touchdown=plan.touchdown, sensors=plan.sensors,
                   seed=o.seed, cut=stop, dead_band=plan.dead_band)
    (work or EngineWork()).add(det)
    return float(det.contacts["speed_hz"][0]) if det.touchdown else None


def scaled(pattern, scale: float) -> list[tuple[str, float, float]]:
    return [(node, me * scale, ph) for node, me, ph in pattern]


def calibrate_unbalance(plan: Plan, o: RundownOptions, up: P.SpinUp, drag: P.Drag,
                        to_hz: float, work: EngineWork | None = None
                        ) -> tuple[list[tuple[str, float, float]], dict]:
    """The default unbalance (module docstring): the pattern scaled so that the linear
    uncontrolled spin-up response peaks at ``margin`` x the clearance, then raised until the
    nonlinear uncontrolled spin-up touches down. Returns it and the calibration facts (peak of
    the pattern's response m, speed Hz, scale factor, steps, open-loop touchdown speed)."""
    calib = linear_calibration(plan, o, up, drag, to_hz, work)
    # the nonlinear bearings detune the resonance (the negative stiffness grows with the
    # orbit), so check with the nonlinear uncontrolled spin-up up to twice the critical and
    # raise the scale by NONLINEAR_STEP until it touches down
    top = check_top_hz(calib, to_hz)
    scale, steps, td_speed = calib["scale"], 0, None
    while steps < NONLINEAR_TRIES:
        td_speed = open_loop_touchdown(plan, o, up, drag, top, scaled(plan.pattern, scale),
                                       work)
        if td_speed is not None:
            break
        scale *= NONLINEAR_STEP
        steps += 1
    return scaled(plan.pattern, scale), _calibration(calib, scale, steps, td_speed)


def _calibration(calib: dict, scale: float, steps: int, td_speed: float | None) -> dict:
    return {**calib, "scale": scale, "nonlinear_steps": steps,
            "nonlinear_step": NONLINEAR_STEP,
            "open_loop_touchdown_hz": td_speed if td_speed is not None else float("nan")}


def reused_calibration(attrs: dict, calibration: dict, unbalance: list, want: dict,
                       file: str) -> tuple[list[tuple[str, float, float]], dict, str]:
    """The calibration of an earlier run-down (its root ``attrs``, /calibration attrs and
    unbalance [(node, m e kg m, phase deg)]) for a run whose settings are ``want``, root
    attribute -> value: those the calibration depends on (spin-up profile, drag, top speed,
    margin, seed, control rate, basis cut-off, the plant's config_sha256 and model_sha256,
    the model artifact's); InputError (``file``, field
    --calibration) naming the first that differs, or if that run was not calibrated."""
    def fail(msg: str):
        raise InputError(msg, file=file, field="--calibration")

    if str(attrs.get("unbalance_source", "")) != "calibrated" or "scale" not in calibration:
        fail("that run-down's unbalance was not calibrated (given with --unbalance)")
    for key, value in want.items():
        got = attrs.get(key)
        same = (got is not None and (float(got) == float(value) if isinstance(value, float)
                                     else str(got) == str(value)))
        if not same:
            fail(f"calibrated with {key} = {got!r}, this run has {value!r}: calibrate again "
                 "(omit --calibration)")
    keep = {k: (v.item() if hasattr(v, "item") else v) for k, v in calibration.items()
            if k != "reused_from"}
    return [(str(n), float(me), float(ph)) for n, me, ph in unbalance], keep, file


def rotor_angle(speed_hz: np.ndarray, dt: float) -> np.ndarray:
    """Rotor angle rad at the control instants (n + 1,) of speeds (n + 1,) Hz, as the engine
    integrates it (trapezoidal, 0 at t = 0)."""
    om = 2 * np.pi * np.asarray(speed_hz, dtype=float)
    return np.concatenate([[0.0], np.cumsum(0.5 * (om[:-1] + om[1:]) * dt)])


def band_analysis(time: np.ndarray, speed: np.ndarray, theta: np.ndarray, external: np.ndarray,
                  internal: np.ndarray, rotor: np.ndarray, current: np.ndarray,
                  external_axes: list[str], axes: list[str], band_hz: float) -> Bands:
    """Bands of one segment (module :class:`Bands`); samples (N,) / (N, k); bands holding
    less than one revolution are left out."""
    pe = contact_pairs(external_axes)
    pi = contact_pairs(axes)
    ne, ee = external.shape[1], len(pe)
    rows: dict[str, list] = {k: [] for k in Bands.__dataclass_fields__}
    if len(speed) == 0:
        edges = np.zeros(0)
    else:
        lo = math.floor(float(speed.min()) / band_hz) * band_hz
        edges = np.arange(lo, float(speed.max()) + band_hz, band_hz)
    grid = np.linspace(0.0, 2 * np.pi, ORBIT_POINTS, endpoint=False)

    def radial(y, pairs, idx):
        return [float(np.max(np.hypot(y[idx, x], y[idx, yy]))) for x, yy, _ in pairs]

    for e in edges:
        idx = np.nonzero((speed >= e) & (speed < e + band_hz))[0]
        if len(idx) < 8 or theta[idx].max() - theta[idx].min() < 2 * np.pi:
            continue
        th = theta[idx]
        rows["speed_hz"].append(e + 0.5 * band_hz)
        rows["max_orbit_external_m"].append(radial(external, pe, idx))
        rows["max_orbit_internal_m"].append(radial(internal, pi, idx))
        rows["max_orbit_rotor_m"].append(radial(rotor, pe, idx))
        rows["max_current_a"].append(float(np.max(np.abs(current[idx]))) if current.size else 0.0)
        X = np.column_stack([np.cos(th), np.sin(th), np.ones_like(th)])
        coef = np.linalg.lstsq(X, external[idx], rcond=None)[0] if ne else np.zeros((3, 0))
        A = coef[0] - 1j * coef[1]
        rows["amp_external_m"].append(np.abs(A))
        rows["phase_external_deg"].append(np.degrees(np.angle(A)))
        last = idx[th >= th[-1] - 2 * np.pi]
        tl = theta[last] - theta[last[0]]
        orb = np.zeros((ee, 2, ORBIT_POINTS))
        for k, (x, y, _) in enumerate(pe):
            orb[k, 0] = np.interp(grid, tl, external[last, x])
            orb[k, 1] = np.interp(grid, tl, external[last, y])
        rows["orbit_external_m"].append(orb)
    b = len(rows["speed_hz"])
    shapes = {"max_orbit_external_m": (b, ee), "max_orbit_internal_m": (b, len(pi)),
              "max_orbit_rotor_m": (b, ee), "amp_external_m": (b, ne),
              "phase_external_deg": (b, ne), "orbit_external_m": (b, ee, 2, ORBIT_POINTS)}
    out = {}
    for k, v in rows.items():
        arr = np.asarray(v, dtype=float)
        out[k] = arr.reshape(shapes[k]) if k in shapes else arr.reshape(b)
    return Bands(**out)


def _speed_progress(report, stage: str, speed_at):
    """The engine's progress(done, total) periods -> report(stage, done, total, speed_hz=..)
    with ``speed_at(k)`` the rotor speed Hz at control period k."""
    return lambda done, total: report(stage, done, total, speed_hz=float(speed_at(done)))


@dataclass
class SpinCoast:
    """One spin-up and coast-down run: the engine's result ``res``, the speed Hz at the
    control instants ``speed`` (n + 1,), the cut time s and speed Hz, and the first
    touchdown's speed Hz on the spin-up (None: none)."""

    res: SimResult
    speed: np.ndarray
    cut_s: float
    cut_speed_hz: float
    touchdown_speed_hz: float | None


def gap_and_rotor_rows(plant: Plant) -> np.ndarray:
    """The modal rows (a + e, r) a run-down records: the bearing gaps Pb (a, r) m, then the
    rotor displacements at the external sensors Pe (e, r) m, per modal displacement."""
    return np.vstack([plant.Pb, plant.Pe])


def spin_and_coast(plan: Plan, o: RundownOptions, up: P.SpinUp, drag: P.Drag, to_hz: float,
                   unbalance, ctrl: Controller | None, progress=None,
                   work: EngineWork | None = None) -> SpinCoast:
    """Spin-up to ``to_hz`` and coast-down to ``end_hz`` in one engine run, cut at the first
    touchdown on the spin-up (module docstring); whole control periods after the cut."""
    rate = o.control_rate_hz
    t_up = P.spinup_time(up, drag, to_hz)

    def profile(cut_s: float) -> tuple[np.ndarray, float]:
        cut_speed = min(float(P.spinup_speed(np.array([cut_s]), up, drag)[0]), to_hz)
        coast = P.coast_time(drag, cut_speed, o.end_hz) if cut_speed > o.end_hz else 0.0
        n = int(round(math.ceil((cut_s + coast) * rate) / rate * rate))
        return np.minimum(P.run_profile(np.arange(n + 1) / rate, up, drag, cut_s), to_hz), \
            cut_speed

    sp, cut_speed = profile(t_up)
    now = {"speed": sp}

    def on_cut(t_c: float) -> np.ndarray:
        now["speed"] = profile(min(t_c, t_up))[0]
        return now["speed"]

    res = simulate(plan.plant, (len(sp) - 1) / rate, control_rate_hz=rate,
                   record_rate_hz=o.sample_rate_hz, speed_hz=sp, unbalance=unbalance,
                   speed2_load=plan.speed2_load, bearings=plan.bearings,
                   amplifier=plan.amplifier, touchdown=plan.touchdown, sensors=plan.sensors,
                   controller=ctrl, seed=o.seed, record_rows=gap_and_rotor_rows(plan.plant),
                   progress=_speed_progress(
                       progress or (lambda *a, **k: None), "spin-up and coast-down",
                       lambda k: now["speed"][min(int(k), len(now["speed"]) - 1)]),
                   cut=on_cut, cut_before_s=t_up, dead_band=plan.dead_band)
    (work or EngineWork()).add(res)
    if "cut_time_s" in res.info:
        cut = min(float(res.info["cut_time_s"]), t_up)
        td = float(res.info["cut_contact_speed_hz"])
        cut_speed = min(float(P.spinup_speed(np.array([cut]), up, drag)[0]), to_hz)
        return SpinCoast(res, res.info["speed_profile_hz"], cut, cut_speed, td)
    return SpinCoast(res, sp, t_up, cut_speed, None)


def _calibrated_open_loop(plan: Plan, o: RundownOptions, up: P.SpinUp, drag: P.Drag,
                          to_hz: float, report, work: EngineWork
                          ) -> tuple[list[tuple[str, float, float]], dict, SpinCoast]:
    """:func:`calibrate_unbalance` for the uncontrolled run-down, whose spin-up is the
    nonlinear check run itself (same plant, seed and profile up to the check's top speed): the
    scale is accepted when the run touches down by then, else raised by NONLINEAR_STEP and
    the run made again. Returns the unbalance, the calibration facts and the run."""
    calib = linear_calibration(plan, o, up, drag, to_hz, work)
    t_top = P.spinup_time(up, drag, check_top_hz(calib, to_hz))
    scale, steps = calib["scale"], 0
    while True:
        run = spin_and_coast(plan, o, up, drag, to_hz, scaled(plan.pattern, scale), None,
                             report, work)
        hit = run.touchdown_speed_hz is not None and run.cut_s <= t_top + 1e-12
        if hit or steps == NONLINEAR_TRIES:
            break
        scale *= NONLINEAR_STEP
        steps += 1
    td = run.touchdown_speed_hz if hit else None
    return scaled(plan.pattern, scale), _calibration(calib, scale, steps, td), run


def run_rundown(plan: Plan, o: RundownOptions, speed_max_hz: float, controller=None,
                controller_kind: str = "none", progress=None) -> RundownResult:
    """Spin-up to the target or the first touchdown, then coast-down (module docstring).

    ``controller``: a checked :class:`rotorcli.synth.LoadedController` or None (open loop).
    ``progress(stage, done, total, **info)``: optional callback (rotorcli/progress.py); the
    simulated run reports control periods and the rotor speed ``speed_hz``.
    """
    check_options(o, speed_max_hz)
    up = P.parse_spinup(o.profile)
    drag = P.parse_drag(o.drag)
    to_hz = o.to_hz if o.to_hz is not None else speed_max_hz
    model = plan.plant.model
    axes = list(model.axes)
    report = progress or (lambda *a, **k: None)
    work = EngineWork()
    ctrl = engine_controller(controller)

    if o.unbalance is None and o.reuse is not None:  # calibrated by an earlier run-down
        unbalance, calib = list(o.reuse[0]), {**o.reuse[1], "reused_from": o.reuse[2]}
        source = "calibrated"
    elif o.unbalance is None:
        report("unbalance calibration", 0, 1)
        if ctrl is None:  # the run-down is itself the uncontrolled check run
            unbalance, calib, run = _calibrated_open_loop(plan, o, up, drag, to_hz, report,
                                                          work)
        else:
            unbalance, calib = calibrate_unbalance(plan, o, up, drag, to_hz, work)
        source = "calibrated"
        calib["declared_source"] = plan.pattern_source
    else:
        unbalance, calib, source = list(o.unbalance), {}, "given"
    if o.unbalance is not None or ctrl is not None or o.reuse is not None:
        run = spin_and_coast(plan, o, up, drag, to_hz, unbalance, ctrl, report, work)
    res, sp, cut, cut_speed = run.res, run.speed, run.cut_s, run.cut_speed_hz
    td_speed = run.touchdown_speed_hz
    report("analysis", 0, 1)

    theta = rotor_angle(sp, 1.0 / o.control_rate_hz)
    k_rec = int(round(o.control_rate_hz / o.sample_rate_hz)) * np.arange(len(res.time))
    th = theta[k_rec]
    gap, rotor = np.split(res.rows, [plan.plant.Pb.shape[0]], axis=1)
    ib = plan.bearings.bias_a if plan.bearings.bias_a is not None else model.bias_current
    ilim = (plan.bearings.current_limit_a if plan.bearings.current_limit_a is not None
            else model.current_limit)
    ib = np.broadcast_to(np.asarray(ib, float), (len(axes),))
    plus = np.clip(ib + res.current, 0.0, ilim)
    minus = np.clip(ib - res.current, 0.0, ilim)
    ext_axes = list(model.external_axes)
    bands = {}
    for seg, mask in (("spinup", res.time <= cut), ("coastdown", res.time > cut)):
        bands[seg] = band_analysis(res.time[mask], res.speed_hz[mask], th[mask],
                                   res.external[mask], res.internal[mask], rotor[mask],
                                   res.current[mask], ext_axes, axes, o.band_hz)
    phase = np.where(res.contacts["time_s"] <= cut + 0.5 / o.control_rate_hz, "spinup",
                     "coastdown").astype(object)
    contacts = dict(res.contacts)
    contacts["phase"] = phase
    ends = [e for _, _, e in contact_pairs(axes)]
    out = RundownResult(
        controller=controller_kind, options=o, axes=axes, external_axes=ext_axes, ends=ends,
        unbalance=unbalance, unbalance_source=source, calibration=calib, time=res.time,
        speed_hz=res.speed_hz, internal=res.internal, external=res.external,
        rotor_external=rotor, gap=gap, current=res.current, coil_plus=plus, coil_minus=minus,
        contacts=contacts, contacts_dropped=res.contacts_dropped, cut_time_s=cut,
        cut_speed_hz=cut_speed, touchdown_time_s=cut if td_speed is not None else None,
        touchdown_speed_hz=td_speed, bands=bands,
        info={"modes": plan.plant.r, "substeps": res.substeps,
              "substeps_contact": res.substeps_contact, "to_hz": to_hz,
              "spinup_profile": up.spec, "drag": drag.spec,
              "engine_calls": work.calls, "simulated_s": work.simulated_s,
              "profile_s": float(res.info["simulated_s"]),
              "recorded_spinup_contacts": int(np.sum(phase == "spinup")),
              "current_limit_a": float(np.min(ilim))},
        declared_unbalance=list(plan.pattern),
        stiffness=static_stiffness(model, controller),
    )
    out.summary_text = summary_note(out)
    report("analysis", 1, 1)
    return out


def static_stiffness(model: Model, controller=None) -> dict:
    """Static stiffness per bearing axis, N/m (a,): the bearings' negative stiffness
    ``kn`` (-Ky at the bias) and what the controller adds, -Ki K(DC) with K(DC) the discrete
    controller's DC gain (diagonal, A/m; positive feedback u = K y), and their net
    (controller - kn: > 0 stiff, < 0 statically unstable). Empty lists without controller."""
    kn = np.asarray(model.kn, float)
    out = {"axes": list(model.axes), "kn_n_per_m": kn.tolist(), "controller_n_per_m": [],
           "net_n_per_m": []}
    if controller is None:
        return out
    K = controller.Kd
    n = K.A.shape[0]
    try:
        dc = (K.C @ np.linalg.solve(np.eye(n) - K.A, K.B) + K.D) if n else np.asarray(K.D)
    except np.linalg.LinAlgError:  # an integrator: infinite DC gain
        return out
    kc = -np.asarray(model.ki, float) * np.real(np.diag(dc))
    out["controller_n_per_m"] = kc.tolist()
    out["net_n_per_m"] = (kc - kn).tolist()
    return out


def _current_near(res: RundownResult, lo: float, hi: float) -> float | None:
    """Largest |demand| A while the speed was in [lo, hi] Hz (None: never there)."""
    m = (res.speed_hz >= lo) & (res.speed_hz <= hi)
    if not np.any(m):
        return None
    return float(np.max(np.abs(res.current[m]))) if res.current.size else 0.0


def _me(items) -> str:
    return ", ".join(f"{me:.3g} kg m at {n} ({ph:g} deg)" for n, me, ph in items)


def unbalance_note(res: RundownResult) -> str:
    """The declared and the used unbalance, the factor between them and why (plain text)."""
    if res.unbalance_source != "calibrated":
        return f"unbalance: {_me(res.unbalance)} (given with --unbalance)"
    c = res.calibration
    why = (f"the linear uncontrolled spin-up response to the declared set peaks at "
           f"{1e6 * c['pattern_peak_m']:.3g} um at {c['peak_speed_hz']:.1f} Hz; scaled to "
           f"{c['margin']:g} x the {1e6 * c['clearance_m']:.3g} um clearance")
    if c.get("nonlinear_steps"):
        why += (f", then x {c['nonlinear_step']:g} {c['nonlinear_steps']} time(s) until the "
                "nonlinear uncontrolled spin-up touched down")
    if c.get("reused_from"):
        why += f"; calibration reused from {c['reused_from']}"
    return (f"unbalance: declared {_me(res.declared_unbalance)} "
            f"({c.get('declared_source', 'declared')}); used x {c['scale']:.3g} = "
            f"{_me(res.unbalance)}, calibrated so that the uncontrolled rotor touches down "
            f"near its critical ({why}); --unbalance sets it instead")


def summary_note(res: RundownResult) -> str:
    """What the run did, every number from this run (plain text, one fact per line)."""
    k = res.controller
    td = res.touchdown_speed_hz
    got = (f"touchdown on spin-up at {td:.1f} Hz" if td is not None
           else f"no touchdown on spin-up (reached {res.cut_speed_hz:.1f} Hz)")
    lines = [f"{k}: {got}; max speed {res.max_speed_reached_hz:.1f} Hz; max control current "
             f"{res.max_current_a:.3g} A; max rotor amplitude "
             f"{res.max_rotor_amplitude_m * 1e6:.0f} um; contacts {len(res.contacts['time_s'])}",
             unbalance_note(res)]
    up = res.bands["spinup"]
    if len(up.speed_hz) and up.max_orbit_rotor_m.size:
        peak = np.max(up.max_orbit_rotor_m, axis=1)
        i = int(np.argmax(peak))
        sp = float(up.speed_hz[i])
        lines.append(f"largest rotor orbit on spin-up {1e6 * peak[i]:.0f} um in the "
                     f"{sp:.1f} Hz band")
        if k != "none":
            near = _current_near(res, sp - 5.0, sp + 5.0)
            if near is not None:
                lines.append(f"current near it ({sp:.0f} +/- 5 Hz): {near:.3g} A (max "
                             f"{res.max_current_a:.3g} A over the run)")
    lim = res.info.get("current_limit_a")
    if lim is not None and res.max_current_a > lim:
        lines.append(f"the current demand {res.max_current_a:.3g} A exceeds the {lim:g} A "
                     "current limit: the coil currents saturate there (clipped to [0, limit])")
    st = res.stiffness
    if st.get("net_n_per_m"):
        kc, kn, net = (np.asarray(st[x]) for x in ("controller_n_per_m", "kn_n_per_m",
                                                    "net_n_per_m"))
        j = int(np.argmin(net))
        verdict = ("the controller more than cancels the bearings' negative stiffness"
                   if net[j] > 0 else "the controller does not cancel the bearings' negative "
                   "stiffness: the bearing stays a net negative spring")
        lines.append(f"static stiffness at {st['axes'][j]}: controller {kc[j]:.3g} N/m, "
                     f"bearing {-kn[j]:.3g} N/m, net {net[j]:+.3g} N/m ({verdict})")
    down = res.contacts["phase"] == "coastdown"
    if np.any(down):
        lines.append(f"{int(np.sum(down))} contact events on the coast-down, the first at "
                     f"{float(res.contacts['speed_hz'][down][0]):.1f} Hz")
    return "\n".join(lines)


def summary(res: RundownResult) -> dict:
    """The `--json` object of `rotor rundown`."""
    return {"controller": res.controller, "touchdown_speed_hz": res.touchdown_speed_hz,
            "max_speed_reached_hz": res.max_speed_reached_hz,
            "max_current_a": res.max_current_a,
            "max_rotor_amplitude_m": res.max_rotor_amplitude_m,
            "touchdown_time_s": res.touchdown_time_s, "cut_speed_hz": res.cut_speed_hz,
            "contacts": int(len(res.contacts["time_s"])),
            "unbalance": [{"node": n, "me_kg_m": me, "phase_deg": ph}
                          for n, me, ph in res.unbalance],
            "unbalance_source": res.unbalance_source,
            "simulated_s": res.info.get("simulated_s"),
            "engine_calls": res.info.get("engine_calls"),
            "unbalance_declared": [{"node": n, "me_kg_m": me, "phase_deg": ph}
                                   for n, me, ph in res.declared_unbalance],
            "unbalance_scale": res.calibration.get("scale", 1.0),
            "unbalance_note": unbalance_note(res),
            "static_stiffness": res.stiffness, "summary": res.summary_text}


def write_rundown(path, res: RundownResult, prov: dict, extra_attrs: dict | None = None) -> None:
    """Write artifact "rotor-rundown" v1 (atomic). Layout: root attrs (controller, touchdown
    results, profile, options, summary); /series/{time s, speed_hz Hz, internal m, external m,
    rotor_external m, gap m, current A, coil_plus A, coil_minus A} (N,) or (N, k); /axes,
    /external_axes; /unbalance/{node, me, phase}; /contacts/{time_s, speed_hz, bearing,
    penetration_m, force_n, angle_deg, duration_s, phase}; /bands/{spinup,coastdown}/...
    (:class:`Bands`); /calibration attrs."""
    from .artifacts import atomic_h5, write_array

    o = res.options
    with atomic_h5(path, FORMAT, VERSION, prov) as f:
        at = f.attrs
        at["controller"] = res.controller
        at["touchdown"] = res.touchdown_speed_hz is not None
        at["touchdown_speed_hz"] = (res.touchdown_speed_hz if res.touchdown_speed_hz is not None
                                    else float("nan"))
        at["touchdown_time_s"] = (res.touchdown_time_s if res.touchdown_time_s is not None
                                  else float("nan"))
        at["cut_time_s"] = res.cut_time_s
        at["cut_speed_hz"] = res.cut_speed_hz
        at["max_speed_reached_hz"] = res.max_speed_reached_hz
        at["max_current_a"] = res.max_current_a
        at["max_rotor_amplitude_m"] = res.max_rotor_amplitude_m
        at["max_current_before_contact_a"] = res.max_current_before_contact_a
        at["max_rotor_amplitude_before_contact_m"] = res.max_rotor_amplitude_before_contact_m
        at["contacts_dropped"] = res.contacts_dropped
        at["unbalance_source"] = res.unbalance_source
        at["unbalance_note"] = unbalance_note(res)
        at["summary"] = res.summary_text
        for k in ("end_hz", "margin", "seed", "sample_rate_hz", "control_rate_hz", "f_max_hz",
                  "band_hz"):
            at[k] = getattr(o, k)
        for k, v in res.info.items():
            at[k] = v
        for k, v in (extra_attrs or {}).items():
            at[k] = v
        s = f.create_group("series")
        write_array(s, "time", res.time, "s")
        write_array(s, "speed_hz", res.speed_hz, "Hz")
        for name, arr, unit in (("internal", res.internal, "m"), ("external", res.external, "m"),
                                ("rotor_external", res.rotor_external, "m"),
                                ("gap", res.gap, "m"), ("current", res.current, "A"),
                                ("coil_plus", res.coil_plus, "A"),
                                ("coil_minus", res.coil_minus, "A")):
            write_array(s, name, arr.astype(np.float32), unit)
        write_array(f, "axes", np.array(res.axes, dtype=object), "1")
        write_array(f, "external_axes", np.array(res.external_axes, dtype=object), "1")
        u = f.create_group("unbalance")
        write_array(u, "node", np.array([x[0] for x in res.unbalance], dtype=object), "1")
        write_array(u, "me", np.array([x[1] for x in res.unbalance], float), "kg m")
        write_array(u, "phase", np.array([x[2] for x in res.unbalance], float), "deg")
        c = f.create_group("contacts")
        units = {"time_s": "s", "speed_hz": "Hz", "bearing": "1", "penetration_m": "m",
                 "force_n": "N", "angle_deg": "deg", "duration_s": "s", "phase": "1"}
        for k, unit in units.items():
            write_array(c, k, res.contacts[k], unit)
        b = f.create_group("bands")
        for seg, bd in res.bands.items():
            g = b.create_group(seg)
            for k in Bands.__dataclass_fields__:
                unit = "Hz" if k == "speed_hz" else "A" if "current" in k else \
                    "deg" if "deg" in k else "m"
                write_array(g, k, getattr(bd, k), unit)
        cg = f.create_group("calibration")
        for k, v in res.calibration.items():
            cg.attrs[k] = v
