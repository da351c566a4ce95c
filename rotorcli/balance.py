"""Stage `balance`: influence-coefficient balancing from trial runs (thesis Section 6.5.2).

The synchronous (1x) response of sensor channel k is a complex phasor R_k with
x_k(t) = Re(R_k e^{j theta(t)}), theta the rotor angle (once-per-revolution reference). An
unbalance m r at angle psi in plane p is the complex U_p = m r e^{j psi} (kg m), and in the
linear range (eq. 6.24-6.28, with V_c = -j U_c for a rotating unbalance, so each channel needs
one complex coefficient per plane)

    R = R_runout + R_0 + alpha U,   alpha (channels, planes), m / (kg m).

A trial run in plane p gives column p of alpha = (R_trial - R_asis) / U_trial. The rotor's
own unbalance is U_nat = alpha^+ (R_asis - R_runout) (least squares when there are more
channels than planes) and the correction is U_c = -U_nat, 180 degrees opposite. Run-out, a
synchronous geometric offset the sensors see at any speed, is taken from a slow-roll record
and subtracted from every phasor before the influence coefficients are formed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .records import Record

ISO_GRADES = (0.4, 1.0, 2.5, 6.3, 16.0, 40.0, 100.0, 250.0, 630.0, 1600.0, 4000.0)  # mm/s
#: revolutions a run at the balancing speed must hold for its 1x estimate, and a slow roll
MIN_REVOLUTIONS = 10.0
MIN_SLOW_ROLL_REVOLUTIONS = 1.0


def rotor_angle(rec: Record) -> np.ndarray:
    """Rotor angle theta(t), rad, (N,): the integral of /speed from 0 at the first sample (the
    record starts at the once-per-revolution mark), or the record's own /angle if it has one."""
    if "angle" in rec.attrs and isinstance(rec.attrs["angle"], np.ndarray):
        return np.asarray(rec.attrs["angle"], dtype=float)
    if rec.speed is None:
        raise InputError("dataset /speed is missing: balancing needs the rotor speed for the "
                         "once-per-revolution phase", file=rec.path, field="/speed")
    w = 2 * np.pi * rec.speed
    dt = np.diff(rec.time)
    return np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * dt)])


def synchronous_phasors(rec: Record, signal: np.ndarray) -> np.ndarray:
    """Least-squares 1x phasors (channels,) complex, m: signal ~ Re(R e^{j theta}) + offset.

    ``signal`` (N, channels). A DC offset per channel is fitted alongside and dropped.
    """
    th = rotor_angle(rec)
    basis = np.column_stack([np.cos(th), np.sin(th), np.ones_like(th)])
    coef, *_ = np.linalg.lstsq(basis, signal, rcond=None)
    return coef[0] - 1j * coef[1]


def record_speed(rec: Record) -> float:
    if rec.speed is None:
        raise InputError("dataset /speed is missing: a balance run needs the rotor speed",
                         file=rec.path, field="/speed")
    return float(np.mean(rec.speed))


@dataclass
class Run:
    """One balance run reduced to its 1x phasors."""

    path: str
    speed_hz: float
    phasors: np.ndarray  # (channels,) complex, m
    trial_mass_kg: float
    trial_radius_m: float
    trial_angle_deg: float
    trial_plane: str
    revolutions: float = float("inf")  # rotor revolutions the record holds
    samples_per_rev: float = float("inf")  # sample rate / mean speed

    @property
    def trial_u(self) -> complex:
        """Trial unbalance U = m r e^{j psi}, kg m."""
        return self.trial_mass_kg * self.trial_radius_m * np.exp(1j * np.deg2rad(
            self.trial_angle_deg))


def _trial_number(rec: Record, key: str, low: float | None = None) -> float:
    v = (rec.trial or {}).get(key, 0.0)
    ok = isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)
    if not ok or not np.isfinite(float(v)) or (low is not None and float(v) < low):
        bound = "" if low is None else f" >= {low:g}"
        raise InputError(f"attribute {key!r} is {v!r}; expected a finite number{bound}",
                         file=rec.path, field=key)
    return float(v)


def trial_of(rec: Record) -> tuple[float, float, float, str]:
    """(mass kg, radius m, angle deg, plane) of a record's trial mass, checked: finite, mass
    and radius >= 0, and a trial mass > 0 needs a radius > 0 and a plane (0 for the as-is
    run)."""
    mass = _trial_number(rec, "trial_mass_kg", 0.0)
    radius = _trial_number(rec, "trial_radius_m", 0.0)
    angle = _trial_number(rec, "trial_angle_deg")
    plane = (rec.trial or {}).get("trial_plane", "")
    if not isinstance(plane, str):
        raise InputError(f"attribute 'trial_plane' is {plane!r}; expected text (a rotor node)",
                         file=rec.path, field="trial_plane")
    if mass > 0 and radius <= 0:
        raise InputError(f"attribute 'trial_radius_m' is {radius!r} with trial_mass_kg = "
                         f"{mass!r}: a trial mass needs a radius > 0 (its unbalance m r)",
                         file=rec.path, field="trial_radius_m")
    if mass > 0 and not plane:
        raise InputError("attribute 'trial_plane' is empty with a trial mass > 0: name the "
                         "rotor node of the balancing plane", file=rec.path, field="trial_plane")
    return mass, radius, angle, plane


def runs_from_records(records: list[Record], channels: str = "external") -> list[Run]:
    """1x phasors of each record at the sensors ``channels`` ('external' or 'internal')."""
    runs = []
    for rec in records:
        sig = rec.external if channels == "external" else rec.internal
        if sig is None:
            raise InputError(f"dataset /{channels} is missing", file=rec.path,
                             field=f"/{channels}")
        sig = np.asarray(sig, dtype=float)
        if sig.ndim != 2 or len(sig) != len(rec.time) or not np.all(np.isfinite(sig)):
            raise InputError(f"dataset /{channels} must be (N, axes) finite samples of /time",
                             file=rec.path, field=f"/{channels}")
        mass, radius, angle, plane = trial_of(rec)
        speed = record_speed(rec)
        if not (np.isfinite(speed) and speed >= 0):
            raise InputError(f"mean speed {speed!r} Hz; expected a finite speed >= 0",
                             file=rec.path, field="/speed")
        revs = float(rotor_angle(rec)[-1] / (2 * np.pi))
        per_rev = rec.sample_rate_hz / speed if speed > 0 else float("inf")
        runs.append(Run(rec.path, speed, synchronous_phasors(rec, sig), mass, radius, angle,
                        plane, revs, per_rev))
    return runs


def check_revolutions(run: Run, minimum: float, what: str) -> None:
    """InputError unless ``run`` holds ``minimum`` revolutions and samples each one at
    least 4 times (a 1x phasor needs whole turns of the rotor, sampled above Nyquist)."""
    if not run.revolutions >= minimum:
        raise InputError(f"{what} holds {run.revolutions:.3g} revolution(s) at "
                         f"{run.speed_hz:.3g} Hz; a 1x estimate needs at least {minimum:g} "
                         f"(record at least {minimum / max(run.speed_hz, 1e-12):.3g} s)",
                         file=run.path, field="/time")
    if not run.samples_per_rev >= 4:
        raise InputError(f"{what} samples each revolution {run.samples_per_rev:.3g} times "
                         f"({run.speed_hz:.3g} Hz); a 1x estimate needs at least 4 (a sample "
                         f"rate >= {4 * run.speed_hz:.4g} Hz)", file=run.path,
                         field="sample_rate_hz")


@dataclass
class BalanceResult:
    speed_hz: float
    planes: list[str]
    alpha: np.ndarray  # (channels, planes) complex, m / (kg m)
    runout: np.ndarray  # (channels,) complex, m (zeros if no slow-roll record)
    asis: np.ndarray  # (channels,) complex, m, run-out removed
    natural_u: np.ndarray  # (planes,) complex, kg m
    correction_u: np.ndarray  # (planes,) complex, kg m
    correction_radius_m: np.ndarray  # (planes,)
    predicted_residual: np.ndarray  # (channels,) complex, m
    notes: list[str] = field(default_factory=list)

    @property
    def correction_mass_kg(self) -> np.ndarray:
        return np.abs(self.correction_u) / self.correction_radius_m

    @property
    def correction_angle_deg(self) -> np.ndarray:
        return np.mod(np.rad2deg(np.angle(self.correction_u)), 360.0)

    @property
    def predicted_reduction(self) -> float:
        """1 - |residual| / |as-is| (2-norm over channels) of the 1x response."""
        return float(1 - np.linalg.norm(self.predicted_residual) / np.linalg.norm(self.asis))


def influence_balance(runs: list[Run], slow_roll: Run | None = None,
                      correction_radius_m: dict[str, float] | None = None,
                      speed_tol: float = 0.02) -> BalanceResult:
    """Single- or multi-plane influence-coefficient balance (eq. 6.20-6.28).

    ``runs``: one as-is run (trial mass 0) and at least one trial run per plane, all at one
    speed (within ``speed_tol`` relative). ``slow_roll``: a low-speed run whose 1x phasors
    are the run-out. ``correction_radius_m``: radius per plane at which the correction mass
    goes (default: that plane's trial radius).
    """
    asis = [r for r in runs if r.trial_mass_kg == 0]
    trials = [r for r in runs if r.trial_mass_kg > 0]
    if len(asis) != 1:
        raise InputError(f"need exactly one as-is run (trial_mass_kg = 0), got {len(asis)}",
                         file=", ".join(r.path for r in runs), field="trial_mass_kg")
    if not trials:
        raise InputError("no run with a trial mass (trial_mass_kg > 0): influence "
                         "coefficients cannot be formed", file=asis[0].path,
                         field="trial_mass_kg")
    ref = asis[0].speed_hz
    for r in runs:
        if abs(r.speed_hz - ref) > speed_tol * max(ref, 1e-9):
            raise InputError(f"run at {r.speed_hz:.3f} Hz, as-is run at {ref:.3f} Hz: balance "
                             f"runs must share one speed within {100 * speed_tol:g}%",
                             file=r.path, field="/speed")
    nch = len(asis[0].phasors)
    for r in runs:
        if len(r.phasors) != nch:
            raise InputError(f"{len(r.phasors)} sensor channels, the as-is run {nch}: balance "
                             "runs must share one set of sensors", file=r.path)
    runout = slow_roll.phasors if slow_roll is not None else np.zeros(nch, dtype=complex)
    r0 = asis[0].phasors - runout
    if not np.linalg.norm(r0) > 0:
        raise InputError("the as-is run has no 1x response (zero after the run-out): there "
                         "is nothing to balance", file=asis[0].path)
    planes = sorted({t.trial_plane for t in trials})
    alpha = np.zeros((nch, len(planes)), dtype=complex)
    for j, p in enumerate(planes):
        cols = [((t.phasors - runout) - r0) / t.trial_u for t in trials if t.trial_plane == p]
        alpha[:, j] = np.mean(cols, axis=0)
    if not np.all(np.isfinite(alpha)):
        tiny = min(abs(t.trial_u) for t in trials)
        raise InputError(f"the influence coefficients are not finite (the smallest trial "
                         f"unbalance m r is {tiny:.3g} kg m): the balance gives non-finite "
                         "values from these runs", file=", ".join(t.path for t in trials),
                         field="trial_mass_kg")
    notes = []
    if np.linalg.matrix_rank(alpha, tol=1e-9 * np.abs(alpha).max()) < len(planes):
        raise InputError("the trial runs do not separate the planes (rank-deficient influence "
                         "coefficients)", file=asis[0].path, field="trial_plane")
    cond = float(np.linalg.cond(alpha))
    if cond > 10:
        notes.append(f"influence coefficients ill-conditioned (condition number {cond:.0f}): "
                     "the planes act almost alike at this speed (e.g. a symmetric rotor "
                     "below its second mode); the split between planes is uncertain")
    u_nat, *_ = np.linalg.lstsq(alpha, r0, rcond=None)
    u_corr = -u_nat
    radii = np.array([(correction_radius_m or {}).get(
        p, next(t.trial_radius_m for t in trials if t.trial_plane == p)) for p in planes],
        dtype=float)
    if not np.all(np.isfinite(radii) & (radii > 0)):
        raise InputError(f"correction radius {radii.tolist()} m; expected finite radii > 0",
                         field="--correction-radius")
    residual = r0 + alpha @ u_corr
    if len(planes) < nch:
        notes.append(f"least squares over {nch} channels for {len(planes)} plane(s)")
    out = BalanceResult(ref, planes, alpha, runout, r0, u_nat, u_corr, radii, residual, notes)
    for name in ("alpha", "natural_u", "correction_u", "predicted_residual",
                 "correction_mass_kg"):
        if not np.all(np.isfinite(getattr(out, name))):
            raise InputError(f"the balance gives non-finite {name} from these runs (trial "
                             "masses too small or responses too large for the arithmetic)",
                             file=", ".join(r.path for r in runs))
    return out


def iso_grade(residual_u_kgm: float, rotor_mass_kg: float, max_speed_hz: float
              ) -> tuple[float, str]:
    """ISO 21940-11 balance quality: e_per * Omega in mm/s and the smallest grade G it meets.

    e = U / M (m), Omega = 2 pi n_max (rad/s); G = e Omega expressed in mm/s.
    """
    value = residual_u_kgm / rotor_mass_kg * 2 * np.pi * max_speed_hz * 1000.0
    for g in ISO_GRADES:
        if value <= g * (1 + 1e-9):
            return float(value), f"G {g:g}"
    return float(value), f"worse than G {ISO_GRADES[-1]:g}"


def best_trial_angle(runs: list[Run]) -> tuple[float, list[tuple[float, float]]]:
    """The thesis's experimental method (Figure 6.14): the trial angle whose run has the
    smallest 1x response; returns (angle deg, [(angle, |R| 2-norm m)] per trial run)."""
    trials = [(r.trial_angle_deg, float(np.linalg.norm(r.phasors))) for r in runs
              if r.trial_mass_kg > 0]
    if not trials:
        raise InputError("no trial runs", field="trial_mass_kg")
    return min(trials, key=lambda t: t[1])[0], sorted(trials)


# ---------------------------------------------------------------------------------------
# the stage: records in, artifact out

FORMAT = "rotor-balance"
VERSION = 1


def rotor_mass(model) -> float:
    """Total rotor mass, kg: the rigid x-translation's kinetic-energy mass 1^T M_xx 1."""
    r = model.rotor
    v = np.zeros(model.n_dof)
    v[r.first_dof + 4 * np.arange(len(r.nodes))] = 1.0
    return float(v @ model.M @ v)


def split_runs(records: list[Record], speed_hz: float | None, channels: str,
               slow_fraction: float = 0.3) -> tuple[list[Run], Run | None, float]:
    """(balance runs at the balance speed, slow-roll run or None, balance speed Hz).

    The balance speed is ``speed_hz`` or the highest as-is speed; an as-is run below
    ``slow_fraction`` of it is the slow roll (run-out).
    """
    if speed_hz is not None and not (np.isfinite(speed_hz) and 0 < speed_hz <= 1e5):
        raise InputError(f"{speed_hz!r} Hz; expected a finite balance speed in (0, 1e5] Hz",
                         field="--speed")
    for rec in records:
        if rec.speed is None:
            raise InputError("dataset /speed is missing: balancing needs the rotor speed",
                             file=rec.path, field="/speed")
    runs = runs_from_records(records, channels)
    asis = [r for r in runs if r.trial_mass_kg == 0]
    target = speed_hz if speed_hz is not None else max((r.speed_hz for r in asis), default=0.0)
    if target <= 0:
        raise InputError("no as-is run (trial_mass_kg = 0) with a rotor speed above 0",
                         file=", ".join(r.path for r in runs), field="trial_mass_kg")
    slow = [r for r in asis if r.speed_hz < slow_fraction * target]
    main = [r for r in runs if r.speed_hz >= slow_fraction * target]
    for r in main:
        check_revolutions(r, MIN_REVOLUTIONS, "the as-is run" if r.trial_mass_kg == 0 else
                          "the trial run")
    slow_roll = min(slow, key=lambda r: r.speed_hz) if slow else None
    if slow_roll is not None:
        check_revolutions(slow_roll, MIN_SLOW_ROLL_REVOLUTIONS, "the slow roll")
    return main, slow_roll, target


def predict_over_speed(model, result: BalanceResult, speeds_hz: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Model-predicted 1x amplitude (2-norm over external sensors, m) across ``speeds_hz`` of
    (the estimated natural unbalance, the correction masses alone).

    Where the rotor's unbalance really lies in the balancing planes the two cancel at every
    speed; unbalance elsewhere along the rotor (which one speed cannot reveal) is what is
    left, and the curves show at which speeds the correction itself excites the rotor."""
    from .fe.response import unbalance_response

    def amp(us: np.ndarray) -> np.ndarray:
        ub = [(p, float(abs(u)), float(np.rad2deg(np.angle(u))))
              for p, u in zip(result.planes, us, strict=True) if abs(u) > 0]
        if not ub:
            return np.zeros(len(speeds_hz))
        Q = unbalance_response(model, speeds_hz, ub)
        return np.linalg.norm(Q @ model.C_external.T, axis=1)

    return amp(result.natural_u), amp(result.correction_u)


def write_balance(path: str, result: BalanceResult, runs: list[Run], prov: dict,
                  extra: dict) -> None:
    from .artifacts import atomic_h5, write_array

    for k, v in extra.items():  # nothing non-finite goes into the artifact
        if isinstance(v, np.ndarray) and not np.all(np.isfinite(v)):
            raise InputError(f"the model's prediction {k} is not finite: the model cannot "
                             "predict this balance", field=k)
    with atomic_h5(path, FORMAT, VERSION, prov) as f:
        f.attrs["speed_hz"] = result.speed_hz
        write_array(f, "planes", np.array(result.planes, dtype=object), "1")
        write_array(f, "alpha", result.alpha, "m/(kg m)", note="influence coefficients")
        write_array(f, "runout", result.runout, "m")
        write_array(f, "asis", result.asis, "m", note="1x phasors, run-out removed")
        write_array(f, "natural_unbalance", result.natural_u, "kg m")
        write_array(f, "correction_unbalance", result.correction_u, "kg m")
        write_array(f, "correction_mass", result.correction_mass_kg, "kg")
        write_array(f, "correction_angle", result.correction_angle_deg, "deg")
        write_array(f, "correction_radius", result.correction_radius_m, "m")
        write_array(f, "predicted_residual", result.predicted_residual, "m")
        f.attrs["condition_number"] = float(np.linalg.cond(result.alpha))
        g = f.create_group("runs")
        write_array(g, "paths", np.array([r.path for r in runs], dtype=object), "1")
        write_array(g, "speed", np.array([r.speed_hz for r in runs]), "Hz")
        write_array(g, "trial_mass", np.array([r.trial_mass_kg for r in runs]), "kg")
        write_array(g, "trial_angle", np.array([r.trial_angle_deg for r in runs]), "deg")
        write_array(g, "phasors", np.array([r.phasors for r in runs]), "m")
        for k, v in extra.items():
            if isinstance(v, np.ndarray):
                write_array(f, k, v, "Hz" if k.endswith("speeds") else "m")
            else:
                f.attrs[k] = v
        f.attrs["notes"] = "\n".join(result.notes)
