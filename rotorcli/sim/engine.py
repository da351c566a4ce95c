"""Time-domain engine: the continuous plant, sampled sensors and a discrete controller slot.

Equation (assembly conventions, :mod:`rotorcli.fe.assembly`):

    M q'' + (C - Omega G) q' + K q = Bf F + f_unbalance + f0 + Omega^2 f2

integrated on the modal basis of the structure (:mod:`.basis`), with F (a,) the bearing-axis
forces on the rotor (the shaft gets -F through ``Bf``): the magnetic-bearing law of eq. 5.9 on
the coil currents ib +/- i and the touchdown contact; optional springs acting only beyond a gap
(:class:`DeadBand`, a support clearance) add their forces. See :mod:`.kernel` for the step.

Use: ``plant = make_plant(model)``, then ``simulate(plant, duration_s, ...)`` with settings
dataclasses :class:`Bearings`, :class:`Amplifier`, :class:`Touchdown`, :class:`Sensors` and
an optional :class:`Controller`. Units SI; speeds in Hz at the interface.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..fe.assembly import Model
from .basis import ModalBasis, modal_basis

TWO_PI = 2.0 * np.pi
LAWS = {"off": 0, "linear": 1, "nonlinear": 2}


@dataclass
class Bearings:
    """Magnetic-bearing settings; ``None`` takes the model's nominal value.

    law: 'nonlinear' (eq. 5.9 with clipping and current limit), 'linear' (F = kn d + ki i of
    eq. 5.12 at the given bias, no clipping, no amplifier lag) or 'off'.
    bias_a: scalar, (a,) or (n, a) per control period, A (0 switches an axis's coils off,
    e.g. the idle end of a sweep); bearing_constant (a,) k0
    N m^2/A^2; offset_m (a,) m: bearing-centre eccentricity, the law sees d + offset (a static
    force kn offset growing as ib^2); current_limit_a (a,) A per coil; loss_damping (a,)
    N s/m per A^2: eddy-current/hysteresis damping c ib^2 on the relative velocity (the damping
    that grows with bias in Figure 6.12).
    """

    law: str = "nonlinear"
    bias_a: np.ndarray | float | None = None
    bearing_constant: np.ndarray | None = None
    offset_m: np.ndarray | None = None
    current_limit_a: np.ndarray | None = None
    loss_damping: np.ndarray | None = None


@dataclass
class Amplifier:
    """First-order amplifier lag (None: ideal) and loop delay in seconds (whole periods)."""

    bandwidth_hz: float | None = None
    delay_s: float = 0.0


@dataclass
class Touchdown:
    """Contact at the clearance of each bearing (radial, x-y pair of one end).

    stiffness N/m and damping N s/m of the contact, Coulomb ``friction`` coefficient with the
    rotor surface at ``radius`` m sliding on the shaft (slip regularised by tanh(v /
    ``slip_velocity``)); ``clearance_m`` per end (None: the model's).
    """

    enabled: bool = True
    stiffness: float = 1.0e8
    damping: float = 1000.0
    friction: float = 0.1
    radius: float = 0.04
    slip_velocity: float = 0.01
    clearance_m: np.ndarray | None = None


@dataclass
class Sensors:
    """Sensor imperfections. Gains (calibration errors) multiply the true reading plus run-out.

    internal_gain (ai,), external_gain (e,); noise RMS m; adc_lsb_m quantisation step (0: none);
    run-out per sensor axis: amplitude m and phase rad of r cos(theta + phase) (the rotor
    angle theta); give y axes a phase 90 degrees behind x for a circular run-out.
    """

    internal_gain: np.ndarray | None = None
    external_gain: np.ndarray | None = None
    internal_noise_m: float = 0.0
    external_noise_m: float = 0.0
    adc_lsb_m: float = 0.0
    runout_internal: np.ndarray | None = None  # (ai, 2) [amplitude m, phase rad]
    runout_external: np.ndarray | None = None  # (e, 2)


@dataclass
class Controller:
    """Discrete state space at the control rate from internal-sensor samples (ai,) m to
    current demands (a,) A: x[k+1] = Ad x + Bd y, u = Cd x + Dd y."""

    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    Dd: np.ndarray

    def check(self, ai: int, a: int) -> None:
        nc = self.Ad.shape[0]
        shapes = {"Ad": (nc, nc), "Bd": (nc, ai), "Cd": (a, nc), "Dd": (a, ai)}
        for name, shp in shapes.items():
            if np.shape(getattr(self, name)) != shp:
                raise ValueError(f"controller {name} has shape {np.shape(getattr(self, name))}, "
                                 f"expected {shp}")


@dataclass
class DeadBand:
    """Springs that act only beyond a gap (a support clearance: Truth ``support_clearance``).

    Entry j acts on the physical displacement u_j = rows[j] @ q (a support node's DOF, or its
    motion relative to the base plate it stands on), force -stiffness_j (|u_j| - gap_j)
    sign(u_j) along rows[j] beyond the gap and zero inside it. rows (m, n) 1, stiffness (m,)
    N/m, gap (m,) m. The plant's K must not hold these springs (their inside-the-gap state).
    """

    rows: np.ndarray
    stiffness: np.ndarray
    gap: np.ndarray

    def engaged_K(self) -> np.ndarray:
        """(n, n) N/m: the springs engaged (the stiffness they add beyond their gaps)."""
        R = np.asarray(self.rows, dtype=float)
        return R.T @ (np.asarray(self.stiffness, dtype=float)[:, None] * R)


@dataclass
class Plant:
    """A model ready to integrate: structural matrices, modal basis and projected rows.

    K, C (n, n) structure used (members, supports, active couplings, any truth changes);
    Pb (a, r) = Bf^T Phi; Pi (ai, r) = C_internal Phi; Pe (e, r) = C_external Phi.
    """

    model: Model
    K: np.ndarray
    C: np.ndarray
    basis: ModalBasis
    Pb: np.ndarray
    Pi: np.ndarray
    Pe: np.ndarray

    @property
    def r(self) -> int:
        return self.basis.r

    def modal(self, q: np.ndarray) -> np.ndarray:
        """Modal coordinates Phi^T M q of physical DOFs q (n,) or (n, k)."""
        return self.basis.phi.T @ (self.model.M @ q)


def make_plant(model: Model, *, K: np.ndarray | None = None, C: np.ndarray | None = None,
               f_max_hz: float | None = 3000.0, n_modes: int | None = None,
               couplings: str = "active") -> Plant:
    """Plant of ``model``: modes of the structure up to ``f_max_hz`` (None: all modes).

    K, C override the structure's stiffness and damping (n, n); by default model.K, model.C
    plus the couplings named by ``couplings`` ('active', 'all', 'none').
    """
    if K is None:
        K = model.K.copy()
        if couplings in ("active", "all"):
            K = K + model.K_active
        if couplings == "all":
            K = K + model.K_inactive
    if C is None:
        C = model.C.copy()
        if couplings in ("active", "all"):
            C = C + model.C_active
        if couplings == "all":
            C = C + model.C_inactive
    basis = modal_basis(model.M, K, C, model.G, f_max_hz=f_max_hz, n_modes=n_modes)
    phi = basis.phi
    return Plant(model, K, C, basis, model.Bf.T @ phi, model.C_internal @ phi,
                 model.C_external @ phi)


@dataclass
class SimResult:
    """Sampled outputs at the record rate (N samples from ``record_start_s``).

    time (N,) s from the record start; current (N, a) A demanded control current (test signal
    + controller, before delay and clipping); internal (N, ai) m; external (N, e) m; speed_hz
    (N,); contacts: dict of (k,) arrays time_s, speed_hz, bearing (end index), penetration_m
    (peak), force_n (peak normal), angle_deg (direction at the peak), duration_s; eta, deta
    (N, r) modal state if requested; rows (N, m): ``record_rows`` @ eta if requested.
    """

    time: np.ndarray
    current: np.ndarray
    internal: np.ndarray
    external: np.ndarray
    speed_hz: np.ndarray
    contacts: dict[str, np.ndarray]
    contacts_dropped: int
    control_rate_hz: float
    substeps: int
    step_s: float
    substeps_contact: int = 0
    eta: np.ndarray | None = None
    deta: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    rows: np.ndarray | None = None

    @property
    def touchdown(self) -> bool:
        return len(self.contacts["time_s"]) > 0

    @property
    def touchdown_time_s(self) -> float | None:
        return float(self.contacts["time_s"][0]) if self.touchdown else None


def modal_controller(Ad: np.ndarray, Bd: np.ndarray, Cd: np.ndarray, max_cond: float = 1e6
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The discrete controller (nc, nc), (nc, ai), (a, nc) in real modal coordinates z = V^-1 x
    (V the real eigenvector basis): Ad becomes block diagonal with 1 x 1 and 2 x 2 blocks, so
    the kernel's state update costs O(nc) instead of O(nc^2); inputs and outputs are the same
    to round-off (relative cond(V) x 1e-16). Kept as it is (one dense block) when the
    eigenvectors are ill-conditioned (cond > ``max_cond``), defective or nc < 3. Returns Ad,
    Bd, Cd (C-contiguous) and the block offsets (nblk + 1,) int64."""
    import scipy.linalg as sl

    nc = Ad.shape[0]
    dense = (np.ascontiguousarray(Ad), np.ascontiguousarray(Bd), np.ascontiguousarray(Cd),
             np.array([0, nc], dtype=np.int64))
    if nc < 3 or not np.all(np.isfinite(Ad)):
        return dense
    try:
        w, V = sl.eig(Ad)
        wr, Vr = sl.cdf2rdf(w, V)
    except (ValueError, np.linalg.LinAlgError):
        return dense
    if not np.linalg.cond(Vr) < max_cond:
        return dense
    if np.linalg.norm(Ad @ Vr - Vr @ wr) > 1e-12 * np.linalg.norm(Ad) * np.linalg.norm(Vr):
        return dense
    order, blk = mode_blocks(wr, wr, wr)  # cdf2rdf keeps each 2 x 2 block contiguous
    if np.any(order != np.arange(nc)):
        return dense
    Ti = np.linalg.inv(Vr)
    return (np.ascontiguousarray(wr), np.ascontiguousarray(Ti @ Bd),
            np.ascontiguousarray(Cd @ Vr), blk)


#: entries of a modal matrix below this fraction of its largest are projection round-off
ROUNDOFF = 1e-10


def drop_roundoff(A: np.ndarray, rel: float = ROUNDOFF) -> np.ndarray:
    """A copy of the modal matrix A (r, r) with the entries |A_ij| <= ``rel`` max|A| set to 0:
    the round-off of Phi^T X Phi between modes that X does not couple (on the thesis rig's
    truth, 1e-13 .. 1e-12 of the largest entry against 1e-8 and more for real couplings), so
    that :func:`mode_blocks` finds the blocks the structure has. Changes the products by at
    most ``rel`` of the largest entry per term."""
    A = np.array(A, dtype=float)
    m = float(np.max(np.abs(A))) if A.size else 0.0
    A[np.abs(A) <= rel * m] = 0.0
    return A


def mode_blocks(Kr: np.ndarray, Cr: np.ndarray, Gr: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """A reordering of the r modes into groups that Kr, Cr and Gr (r, r) do not couple (the
    connected components of their union pattern): perm (r,) the new order, blk (nblk + 1,)
    int64 offsets of the groups in it (e.g. the x-y pairs of an axisymmetric rotor's modes)."""
    from scipy.sparse.csgraph import connected_components

    pattern = (np.asarray(Kr) != 0) | (np.asarray(Cr) != 0) | (np.asarray(Gr) != 0)
    n, label = connected_components(pattern | pattern.T, directed=False)
    perm = np.argsort(label, kind="stable")
    sizes = np.bincount(label, minlength=n)
    return perm, np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)


def _dense_plant(Kr: np.ndarray, Cr: np.ndarray, Gr: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The kernel's layout of the modal matrices (r, r): kdiag (r,) the diagonal of Kr, KoT
    its off-diagonal part transposed ((0, r) when Kr is diagonal, the usual case), Cr^T and
    Gr^T (C-contiguous: row p of a transpose is column p, the kernel's contiguous axpy)."""
    kdiag = np.ascontiguousarray(np.diag(Kr), dtype=float)
    off = np.asarray(Kr, dtype=float) - np.diag(kdiag)
    KoT = np.ascontiguousarray(off.T) if np.any(off) else np.zeros((0, Kr.shape[0]))
    return (kdiag, KoT, np.ascontiguousarray(np.asarray(Cr, dtype=float).T),
            np.ascontiguousarray(np.asarray(Gr, dtype=float).T))


def contact_pairs(axes: list[str]) -> list[tuple[int, int, str]]:
    """(x index, y index, end name) of each bearing end that has both axes, e.g. x1/y1."""
    out = []
    for j, ax in enumerate(axes):
        if ax.startswith("x") and ("y" + ax[1:]) in axes:
            out.append((j, axes.index("y" + ax[1:]), ax[1:]))
    return out


def step_frequency(plant: Plant, touchdown: Touchdown | None, max_speed_hz: float,
                   extra_K: np.ndarray | None = None) -> float:
    """Largest |eigenvalue| rad/s of the modal plant at the top speed, contact springs engaged;
    ``extra_K`` (r, r): a modal stiffness added (e.g. the dead-band springs engaged)."""
    b = plant.basis
    K = b.Kr.copy()
    if extra_K is not None:
        K = K + extra_K
    D = b.Cr - TWO_PI * max_speed_hz * b.Gr
    if touchdown is not None and touchdown.enabled and plant.Pb.shape[0]:
        K = K + touchdown.stiffness * plant.Pb.T @ plant.Pb
        D = D + touchdown.damping * plant.Pb.T @ plant.Pb
    r = b.r
    A = np.block([[np.zeros((r, r)), np.eye(r)], [-K, -D]])
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def _profile(value, t: np.ndarray, name: str) -> np.ndarray:
    if callable(value):
        out = np.asarray(value(t), dtype=float)
    elif np.ndim(value) == 0:
        out = np.full(len(t), float(value))
    else:
        out = np.asarray(value, dtype=float)
    if out.shape[0] != len(t):
        raise ValueError(f"{name} has {out.shape[0]} samples, expected {len(t)}")
    return out


def simulate(
    plant: Plant,
    duration_s: float,
    *,
    control_rate_hz: float = 10_000.0,
    record_rate_hz: float | None = None,
    record_start_s: float = 0.0,
    speed_hz: float | np.ndarray | Callable[[np.ndarray], np.ndarray] = 0.0,
    current: np.ndarray | Callable[[np.ndarray], np.ndarray] | None = None,
    unbalance: list[tuple[str, float, float]] = (),
    static_load: np.ndarray | None = None,
    speed2_load: np.ndarray | None = None,
    bearings: Bearings | None = None,
    amplifier: Amplifier | None = None,
    touchdown: Touchdown | None = None,
    sensors: Sensors | None = None,
    controller: Controller | None = None,
    seed: int = 0,
    q0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    record_state: bool = False,
    max_wh: float = 1.8,
    progress: Callable[[int, int], None] | None = None,
    cut: Callable[[float], np.ndarray] | None = None,
    cut_before_s: float | None = None,
    dead_band: DeadBand | None = None,
    record_rows: np.ndarray | None = None,
) -> SimResult:
    """Integrate ``duration_s`` seconds and sample the outputs.

    speed_hz: constant, array (n + 1,) at the control instants k/control_rate_hz (k = 0..n,
    n = round(duration * rate)) or a function of time (s) -> Hz. current: test-signal demand
    (n, a) A at the control instants, or a function t (n,) -> (n, a); added to the controller
    output. unbalance: (node, m e kg m, phase deg) rotating with the rotor (force m e Omega^2 at
    angle theta + phase, plus the tangential term of the angular acceleration). static_load,
    speed2_load (n_dof,): N and N/Hz^2 (force = speed2_load * speed_hz^2). record_rate_hz must
    divide the control rate (default equal). The RK4 step is control period / substeps with
    substeps = ceil(w_max * period / max_wh), w_max the largest eigenvalue magnitude (rad/s) of
    the modal plant at the top speed; in periods where a bearing end is in or near contact,
    w_max is that with the contact springs engaged (``substeps_contact``). q0, v0 (n_dof,) initial
    physical state, projected on the basis. progress(periods done, periods in all): called
    every kernel block (optional).

    cut: the drive cut at the first touchdown, in the same run. If the first contact event
    starts at t_c <= ``cut_before_s`` (default: the whole run), the period holding it is
    integrated again on ``cut(t_c)``, the speed Hz at the control instants 0..n_new (n_new +
    1,) that must equal ``speed_hz`` up to that period and not be longer; the run then follows
    it and ends at n_new (the records are that long). ``info`` then holds ``cut_time_s`` and
    ``cut_contact_speed_hz`` (the speed at the contact, on the profile before the cut).
    SimResult.speed_hz and ``info['speed_profile_hz']`` (n + 1,) are the profile run.

    dead_band: springs acting only beyond a gap (:class:`DeadBand`; ``plant`` built without
    them), forces evaluated in every RK4 stage like the touchdown contact; the step is set
    with them engaged.

    record_rows: (m, r) modal rows (the basis's mode order, e.g. ``plant.Pb``): their
    products with the modal displacements are recorded (SimResult.rows (N, m)), 8 bytes per
    row and sample where ``record_state`` stores 16 per mode (a run-down's spin-up and
    coast-down: 17 MB for the gaps and rotor displacements against 121 MB of modal state,
    whose first touch of fresh memory costs the run time too).
    """
    from . import kernel

    model = plant.model
    bearings = bearings or Bearings()
    amplifier = amplifier or Amplifier()
    touchdown = touchdown if touchdown is not None else Touchdown()
    sensors = sensors or Sensors()
    a = plant.Pb.shape[0]
    ai = plant.Pi.shape[0]
    ne = plant.Pe.shape[0]
    r = plant.r
    n = int(round(duration_s * control_rate_hz))
    if n < 1:
        raise ValueError("duration shorter than one control period")
    dtc = 1.0 / control_rate_hz
    t_ctrl = np.arange(n + 1) * dtc
    rec_rate = record_rate_hz or control_rate_hz
    rec_every = int(round(control_rate_hz / rec_rate))
    if rec_every < 1 or abs(rec_every * rec_rate - control_rate_hz) > 1e-6 * control_rate_hz:
        raise ValueError(f"record rate {rec_rate} Hz must divide the control rate "
                         f"{control_rate_hz} Hz")
    rec_start = int(round(record_start_s * control_rate_hz))
    if rec_start >= n:
        raise ValueError("record_start_s is not before the end of the run")
    n_rec = (n - rec_start + rec_every - 1) // rec_every

    speed = _profile(speed_hz, t_ctrl, "speed_hz")
    omega = np.ascontiguousarray(TWO_PI * speed)
    if current is None:
        itest = np.zeros((1, a))  # the kernel reads one row as every period's
    elif callable(current):
        itest = np.asarray(current(t_ctrl[:n]), dtype=float).reshape(n, a)
    else:
        itest = np.asarray(current, dtype=float)
        if itest.shape != (n, a):
            raise ValueError(f"current has shape {itest.shape}, expected {(n, a)}")
    itest = np.ascontiguousarray(itest)

    b = plant.basis
    # modes reordered so that Kr, Cr and Gr are block diagonal (the kernel skips the zeros);
    # the projections' round-off couplings are not couplings
    mats = [drop_roundoff(x) for x in (b.Kr, b.Cr, b.Gr)]
    perm, blk = mode_blocks(*mats)
    kdiag, KoT, CT, GT = _dense_plant(*(x[np.ix_(perm, perm)] for x in mats))
    Pb, Pi, Pe = (np.ascontiguousarray(P[:, perm], dtype=float)  # dense rows, kernel order
                  for P in (plant.Pb, plant.Pi, plant.Pe))
    phi = b.phi[:, perm]
    nu = len(unbalance)
    urows = np.zeros((2 * nu, r))
    ume = np.zeros(nu)
    upsi = np.zeros(nu)
    for k, (node, me, ph) in enumerate(unbalance):
        i = model.node_index[node]
        urows[2 * k], urows[2 * k + 1] = phi[i], phi[i + 1]
        ume[k], upsi[k] = me, math.radians(ph)
    f0 = phi.T @ static_load if static_load is not None else np.zeros(r)
    f2 = phi.T @ speed2_load / TWO_PI**2 if speed2_load is not None else np.zeros(r)

    law = LAWS[bearings.law]

    def axis_array(v, default):
        if v is None:
            return np.asarray(default, dtype=float).copy()
        return np.broadcast_to(np.asarray(v, dtype=float), (a,)).copy()

    if bearings.bias_a is not None and np.ndim(bearings.bias_a) == 2:
        bias = np.ascontiguousarray(np.asarray(bearings.bias_a, dtype=float))
        if bias.shape != (n, a):
            raise ValueError(f"bias_a has shape {bias.shape}, expected {(n, a)}")
    else:
        bias = axis_array(bearings.bias_a, model.bias_current).reshape(1, a)  # every period
    k0 = axis_array(bearings.bearing_constant, model.bearing_constant)
    off = axis_array(bearings.offset_m, np.zeros(a))
    ilim = axis_array(bearings.current_limit_a, model.current_limit)
    closs = axis_array(bearings.loss_damping, np.zeros(a))
    bpar = (np.ascontiguousarray(np.column_stack([k0, model.gap, off, closs])) if a
            else np.zeros((0, 4)))
    wc = TWO_PI * amplifier.bandwidth_hz if amplifier.bandwidth_hz else 0.0
    delay = int(round(amplifier.delay_s * control_rate_hz))

    pairs_l = contact_pairs(model.axes)
    pairs = np.array([(x, y) for x, y, _ in pairs_l], dtype=np.int64).reshape(-1, 2)
    clr = (np.asarray(touchdown.clearance_m, dtype=float) if touchdown.clearance_m is not None
           else np.array([model.clearance[x] for x, _, _ in pairs_l]))
    tdpar = np.array([touchdown.stiffness, touchdown.damping, touchdown.friction,
                      touchdown.radius, touchdown.slip_velocity], dtype=float)
    td = bool(touchdown.enabled and len(pairs_l))
    if td and not (touchdown.slip_velocity > 0 and np.all(clr > 0)):
        # the kernel divides by both (numpy's error model: no check of its own)
        raise ValueError(f"Touchdown: slip_velocity {touchdown.slip_velocity!r} m/s and "
                         f"clearances {clr.tolist()} m must be > 0")

    if controller is not None:
        controller.check(ai, a)
        Ad, Bd, Cd, cblk = modal_controller(*(np.asarray(x, dtype=float) for x in
                                              (controller.Ad, controller.Bd, controller.Cd)))
        Dd = np.ascontiguousarray(np.asarray(controller.Dd, dtype=float))
    else:
        Ad, Bd, Cd, Dd = np.zeros((0, 0)), np.zeros((0, ai)), np.zeros((a, 0)), np.zeros((a, ai))
        cblk = np.zeros(1, dtype=np.int64)

    gi = axis_array(sensors.internal_gain, np.ones(ai)) if ai == a else (
        np.ones(ai) if sensors.internal_gain is None else np.asarray(sensors.internal_gain, float))
    ge = np.ones(ne) if sensors.external_gain is None else np.asarray(sensors.external_gain, float)
    roi = (np.zeros((ai, 2)) if sensors.runout_internal is None
           else np.asarray(sensors.runout_internal, dtype=float).reshape(ai, 2))
    roe = (np.zeros((ne, 2)) if sensors.runout_external is None
           else np.asarray(sensors.runout_external, dtype=float).reshape(ne, 2))

    eta0 = plant.modal(q0)[perm] if q0 is not None else np.zeros(r)
    deta0 = plant.modal(v0)[perm] if v0 is not None else np.zeros(r)

    if dead_band is not None and len(dead_band.stiffness):
        dbr = np.ascontiguousarray(np.asarray(dead_band.rows, dtype=float) @ phi)  # (m, r)
        dbk = np.ascontiguousarray(np.asarray(dead_band.stiffness, dtype=float))
        dbg = np.ascontiguousarray(np.asarray(dead_band.gap, dtype=float))
        rb = np.asarray(dead_band.rows, dtype=float) @ b.phi  # the basis's mode order
        k_db = rb.T @ (dbk[:, None] * rb)
    else:
        dbr, dbk, dbg, k_db = np.zeros((0, r)), np.zeros(0), np.zeros(0), None

    top = float(np.max(np.abs(speed)))
    w_max = step_frequency(plant, None, top, k_db)
    nsub = max(1, int(math.ceil(w_max * dtc / max_wh)))
    w_c = step_frequency(plant, touchdown, top, k_db) if td else w_max
    nsub_c = max(nsub, int(math.ceil(w_c * dtc / max_wh)))

    out_cur = np.zeros((n_rec, a))
    out_int = np.zeros((n_rec, ai))
    out_ext = np.zeros((n_rec, ne))
    out_eta = np.zeros((n_rec if record_state else 0, r))
    out_deta = np.zeros(out_eta.shape)  # np.zeros: pages touched only when written
    prow = (np.zeros((0, r)) if record_rows is None
            else np.ascontiguousarray(np.asarray(record_rows, dtype=float).reshape(-1, r)[:, perm]))
    out_rows = np.zeros((n_rec, prow.shape[0]))
    ev = np.zeros((100_000, kernel.N_EV))
    ev_n = np.zeros(2, dtype=np.int64)

    cut_at: dict = {}

    def on_cut(kc: int, t_c: float, speed_c: float) -> np.ndarray:
        sp = np.asarray(cut(t_c), dtype=float)
        cut_at.update(cut_time_s=t_c - record_start_s, cut_contact_speed_hz=speed_c,
                      speed=sp)
        return TWO_PI * sp

    stop_k = 0
    if cut is not None:
        stop_k = n if cut_before_s is None else min(n, int(math.ceil(
            cut_before_s * control_rate_hz - 1e-9)))
    status = kernel.run(
        n, nsub, nsub_c, dtc, rec_every, rec_start,
        kdiag, KoT, CT, GT, blk,
        Pb, Pi, Pe,
        np.ascontiguousarray(urows), ume, upsi, np.ascontiguousarray(f0),
        np.ascontiguousarray(f2),
        omega, itest,
        law, bias, bpar, ilim, wc, delay,
        td, pairs, clr, tdpar,
        controller is not None, Ad, Bd, Cd, Dd, cblk,
        gi, ge, float(sensors.internal_noise_m), float(sensors.external_noise_m),
        float(sensors.adc_lsb_m), roi, roe, int(seed),
        np.ascontiguousarray(eta0, dtype=float), np.ascontiguousarray(deta0, dtype=float),
        out_cur, out_int, out_ext, out_eta, out_deta, bool(record_state),
        ev, ev_n, perm.astype(np.int64), progress=progress, stop_k=stop_k,
        on_cut=on_cut if cut is not None else None, dead_band=(dbr, dbk, dbg),
        rows=prow, out_rows=out_rows,
    )
    if status >= 0:
        from ..errors import CheckFailed

        raise CheckFailed(f"the simulation diverged at t = {status * dtc:.4f} s "
                          f"(state not finite); an unstable loop or too large a step")
    info = {}
    if cut_at:
        speed = cut_at.pop("speed")
        n = len(speed) - 1
        n_rec = (n - rec_start + rec_every - 1) // rec_every
        out_cur, out_int, out_ext = out_cur[:n_rec], out_int[:n_rec], out_ext[:n_rec]
        out_eta, out_deta, out_rows = out_eta[:n_rec], out_deta[:n_rec], out_rows[:n_rec]
        info.update(cut_at)
    k_rec = rec_start + rec_every * np.arange(n_rec)
    m = int(ev_n[0])
    names = [p[2] for p in pairs_l]
    contacts = {
        "time_s": ev[:m, kernel.EV_T] - record_start_s,
        "speed_hz": ev[:m, kernel.EV_SPEED],
        "bearing": np.array([names[int(i)] for i in ev[:m, kernel.EV_BEARING]], dtype=object),
        "penetration_m": ev[:m, kernel.EV_PEN],
        "force_n": ev[:m, kernel.EV_FORCE],
        "angle_deg": ev[:m, kernel.EV_ANGLE],
        "duration_s": ev[:m, kernel.EV_DUR],
    }
    return SimResult(
        time=(k_rec - rec_start) * dtc, current=out_cur, internal=out_int, external=out_ext,
        speed_hz=speed[k_rec], contacts=contacts, contacts_dropped=int(ev_n[1]),
        control_rate_hz=control_rate_hz, substeps=nsub, step_s=dtc / nsub,
        substeps_contact=nsub_c,
        eta=out_eta if record_state else None, deta=out_deta if record_state else None,
        info={"w_max_rad_s": w_max, "modes": r, "simulated_s": n * dtc,
              "speed_profile_hz": speed, **info},
        rows=out_rows if record_rows is not None else None,
    )
