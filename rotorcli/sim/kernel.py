"""The compiled integrator: fixed-step RK4 on modal coordinates with a sampled controller.

State: modal displacements ``eta`` and velocities ``deta`` (r,) of
    eta'' + D(Omega) eta' + Kr eta = Pb^T F(d, d', i) + Phi^T (f_unbalance + f0 + Omega^2 f2),
with d = Pb eta the bearing-axis relative displacements (a,), D = Cr - Omega Gr (evaluated
once per control period at its mid-time) and Kr block diagonal. F holds the magnetic-bearing
force law (eq. 5.9) on the coil currents and the touchdown contact forces; springs that act
only beyond a gap (a support clearance, force -k (|u| - gap) sign(u) on u = row . eta) add
theirs. The rotor angle and speed are exact within each control period (speed linear in
time between control instants); the angle at the RK4 stage times is the period's start angle
turned by the small increment (angle-sum formulas, :func:`_cos_sin`), the amplifier lag at
those times tabulated once (:func:`_lag_table`), and the unbalances' force is two modal
vectors (:func:`unbalance_modes`).

Per control period k (length dtc): sample the sensors at t_k (run-out, calibration gain,
noise, ADC quantisation), run the discrete controller, add the test current, pass the demand
through the loop delay (whole samples) and a zero-order hold; the coil currents ib +/- i,
clipped to [0, limit], follow a first-order amplifier lag exactly (exponential within the
period); then ``nsub`` RK4 steps of dtc/nsub, or ``nsub_c`` steps when a bearing end is in
or may reach its touchdown clearance within the period (the stiff contact needs a finer step).

The block-diagonal plant and controller matrices (D on the modes' blocks, the controller's Ad
on its 1 x 1 and 2 x 2 blocks) are stored by diagonals (:func:`band_of`), so that their
products are loops over contiguous memory, which the compiler turns into SIMD instructions
(the blocks' own loops run 1 to 6 long). The loop over D's diagonals has a fixed length (one
of :data:`BAND_WIDTHS`, the band padded with zero diagonals), so that it is unrolled and each
element's sum stays in a register (:func:`_band_sub`: one pass over the modes, not one per
diagonal, with the terms in the same order); the controller's Cd x and Ad x are one pass
over its states. The compiled functions use numpy's error model (no zero-division check
and branch on every division; the divisors are non-zero by construction): the trajectory is
the same to the last bit, a contact event's recorded peak force may differ in its last bit
(the compiler may fuse a multiply-add it kept apart). The bearing and sensor projections
Pb, Pi, Pe are dense rows (on the thesis rig's 28 modes dense loops cost less than a sparse
layout's gathers of their 40 of 112 entries). The bearing-axis displacements and
velocities d = Pb eta, d' = Pb eta' are projected once per control period; at the RK4
stages they follow by linearity (Pb of a stage's state is Pb of the start plus the
increments' projections, one projection of the acceleration per stage instead of two of the
state: 10 % less time per period on the thesis rig than projecting the stages' states), and
so do those at a sub-step's end that the contact bookkeeping reads. The rotor-angle sines
and cosines are taken once per RK4 stage time and combined with the fixed phases of the
unbalances and run-outs by the angle-sum formulas.

A run can be *cut* at its first contact (:func:`run` ``stop_k``, ``on_cut``): the state is
rolled back to the start of the period's integration and the caller gives the speed profile
from there on (the drive cut at touchdown), so a spin-up and its coast-down are one run.

All arrays are float64 (int64 for indices); shapes are given at :func:`run`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# indices into the touchdown parameter vector
TD_K, TD_C, TD_MU, TD_R, TD_VEPS = range(5)
# law codes
LAW_OFF, LAW_LINEAR, LAW_NONLINEAR = 0, 1, 2
# columns of the contact-event table
EV_T, EV_SPEED, EV_BEARING, EV_PEN, EV_FORCE, EV_ANGLE, EV_DUR = range(7)
N_EV = 7
#: floating-point licences of the compiled loop: reassociation (sums vectorised in SIMD lanes)
#: and fused multiply-add; not 'nnan'/'ninf', so the divergence check still sees inf and NaN
FASTMATH = {"reassoc", "contract"}
#: control periods per call of the compiled loop (0.2 s at 10 kHz; tens of ms of CPU)
BLOCK = 2000
#: diagonal blocks up to this size are multiplied by diagonals (:func:`band_of`: the blocks'
#: own loops are too short for SIMD); larger blocks block by block (their loops vectorise)
BAND_MAX_BLOCK = 8
#: half-widths of the diagonal layout the compiled loop has a fixed-length loop for (a band
#: of half-width w is padded with zero diagonals to the next of these; the largest is
#: BAND_MAX_BLOCK - 1)
BAND_WIDTHS = (1, 3, 5, 7)
#: zeros on either side of the stage velocity and the controller state (the diagonals' reach)
BAND_PAD = BAND_WIDTHS[-1]


def run(n_ctrl, nsub, nsub_c, dtc, rec_every, rec_start,
        kdiag, KoT, CT, GT, blk,
        Pb, Pi, Pe,
        urows, ume, upsi, f0, f2,
        omega, itest,
        law, bias, bpar, ilim, wc, delay,
        td, pairs, clr, tdpar,
        has_ctrl, Ad, Bd, Cd, Dd, cblk,
        gi, ge, ni, ne, lsb, roi, roe, seed,
        eta0, deta0,
        out_cur, out_int, out_ext, out_eta, out_deta, rec_state,
        ev, ev_n, perm, block=BLOCK, progress=None, stop_k=0, on_cut=None, dead_band=None,
        rows=None, out_rows=None):
    """Integrate ``n_ctrl`` control periods; returns -1, or the period where the state diverged.

    The compiled loop (:func:`_periods`) runs ``block`` periods per call and keeps the
    state between calls (modal state, controller state, loop-delay line, coil currents,
    contact flags, rotor angle; numba's random generator is seeded once and continues), so
    the result is bit-identical to one call's, and Python gets control every ``block``
    periods: a signal (SIGINT/SIGTERM, handled only between bytecodes) stops a long run
    within milliseconds, and ``progress(done, n_ctrl)`` (optional) is called.

    Cut at the first contact: if a first contact event starts in a period k < ``stop_k``,
    the period's integration is undone (sensors, controller and records of period k stand)
    and ``on_cut(k, t_s, speed_hz)`` (t_s, speed_hz of the contact) returns the rotor speed
    rad/s at the control instants 0..n_new (n_new + 1,), equal to ``omega`` up to instant k
    and n_new <= n_ctrl; the run continues from period k on it and ends at n_new.

    Shapes: r modes, a bearing axes, ai internal and e external sensor axes, nb contact pairs,
    nu unbalances, nc controller states. kdiag (r,) diagonal of Kr; KoT (r, r) its
    off-diagonal part transposed, or (0, r) if Kr is diagonal; CT, GT (r, r) Cr^T, Gr^T
    (D = Cr - Omega Gr); blk (nblk + 1,) offsets of the modes' diagonal blocks: Kr, Cr and Gr
    couple no two modes of different blocks (entries outside the blocks are not read);
    Pb (a, r) = Bf^T Phi, Pi (ai, r) and Pe (e, r) dense (on the thesis rig's 28 modes the
    dense, contiguous loops cost less than a sparse layout's gathers of their 40 of 112
    entries);
    urows (2 nu, r) modal rows of the unbalance nodes' x then y DOFs, ume (nu,) kg m, upsi
    (nu,) rad; f0, f2 (r,) generalised static and per-(rad/s)^2 loads; omega (n_ctrl + 1,)
    rad/s at the control instants; itest (n_ctrl, a) A, bias (n_ctrl, a) A per period (or
    (1, a): the same every period); ilim
    (a,) A; bpar (a, 4) [k0 N m^2/A^2, g0 m, offset m, loss damping N s/m per A^2]; wc
    amplifier corner rad/s (<= 0: ideal); delay whole periods; pairs (nb, 2) axis indices
    (x, y), clr (nb,) m, tdpar (5,) [k N/m, c N s/m, mu, contact radius m, slip-velocity
    scale m/s]; Ad..Dd controller (nc, nc), (nc, ai), (a, nc), (a, ai), cblk (nblk + 1,)
    offsets of Ad's diagonal blocks (none outside them; [0, nc]: dense); gi (ai,), ge (e,)
    gains; ni, ne noise RMS m; lsb ADC step m; roi (ai, 2), roe (e, 2) run-out [amplitude m,
    phase rad]; out_* (n_rec, .) filled at periods rec_start + j rec_every (out_eta,
    out_deta: mode i of the kernel's order in column perm[i]); ev (cap, 7) contact events,
    ev_n (2,) [events stored, events dropped]; perm (r,) int64; dead_band: None or (rows (m, r)
    modal rows in the kernel's mode order, stiffness (m,) N/m, gap (m,) m) of springs acting
    only beyond their gaps (:class:`rotorcli.sim.engine.DeadBand`); rows (m, r) modal rows in
    the kernel's mode order and out_rows (n_rec, m): rows @ eta recorded with the outputs
    (e.g. the bearing gaps and rotor displacements, instead of the whole modal state).
    """
    r = eta0.shape[0]
    a = Pb.shape[0]
    nb = pairs.shape[0]
    eta = eta0.copy()
    deta = deta0.copy()
    xc = np.zeros(Ad.shape[0] + 2 * BAND_PAD)  # controller state at BAND_PAD.., zeros around
    buf = np.zeros((delay + 1, a))
    ip0 = np.minimum(np.maximum(bias[0, :a], 0.0), ilim[:a])
    im0 = ip0.copy()
    in_contact = np.zeros(nb, dtype=np.int64)
    cur_ev = np.full(nb, -1, dtype=np.int64)
    theta = np.zeros(1)
    # state held across a cut: demands of the paused period, resume flag, rolled-back state
    held = np.zeros((3, a))  # ipd, imd, ua
    resume = np.zeros(1, dtype=np.int64)
    snap = np.zeros((2, r))
    AdT = np.ascontiguousarray(Ad.T)
    AB = band_of(np.asarray(Ad, dtype=np.float64), cblk, BAND_MAX_BLOCK)
    BdT = np.ascontiguousarray(Bd.T)
    CdT = np.ascontiguousarray(Cd.T)
    CB = band_of(np.asarray(CT, dtype=np.float64).T, blk, BAND_MAX_BLOCK)
    GB = band_of(np.asarray(GT, dtype=np.float64).T, blk, BAND_MAX_BLOCK)
    U = unbalance_modes(urows, ume, upsi)
    PbD, PiD, PeD = (np.ascontiguousarray(x, dtype=np.float64).reshape(-1, r)
                     for x in (Pb, Pi, Pe))
    if dead_band is None:
        dead_band = (np.zeros((0, r)), np.zeros(0), np.zeros(0))
    dbr, dbk, dbg = (np.ascontiguousarray(x, dtype=np.float64) for x in dead_band)
    dbr = dbr.reshape(-1, r)
    if rows is None:
        rows, out_rows = np.zeros((0, r)), np.zeros((out_cur.shape[0], 0))
    rows = np.ascontiguousarray(rows, dtype=np.float64).reshape(-1, r)
    rci = np.ascontiguousarray(np.column_stack([roi[:, 0] * np.cos(roi[:, 1]),
                                                roi[:, 0] * np.sin(roi[:, 1])])).reshape(-1, 2)
    rce = np.ascontiguousarray(np.column_stack([roe[:, 0] * np.cos(roe[:, 1]),
                                                roe[:, 0] * np.sin(roe[:, 1])])).reshape(-1, 2)
    k = 0
    while k < n_ctrl:
        k1 = min(k + block, n_ctrl)
        status = _periods(k, k1, nsub, nsub_c, dtc, rec_every, rec_start,
                          kdiag, KoT, CT, GT, CB, GB, blk, PbD, PiD, PeD,
                          U, len(ume) > 0, f0, f2, omega, itest,
                          law, bias, bpar, ilim, wc, delay, td, pairs, clr, tdpar,
                          has_ctrl, AdT, cblk, AB, BdT, CdT, Dd, gi, ge, ni, ne, lsb, rci, rce,
                          seed,
                          out_cur, out_int, out_ext, out_eta, out_deta, rec_state, ev, ev_n,
                          perm, eta, deta, xc, buf, ip0, im0, in_contact, cur_ev, theta,
                          int(stop_k), held, resume, snap, dbr, dbk, dbg, rows, out_rows)
        if status <= -2:  # the first contact, period kc undone: the caller cuts the drive
            kc = -2 - status
            new = np.ascontiguousarray(on_cut(kc, float(ev[0, EV_T]), float(ev[0, EV_SPEED])),
                                       dtype=np.float64)
            if not (len(new) - 1 <= n_ctrl and np.array_equal(new[:kc + 1], omega[:kc + 1])):
                raise ValueError("the cut's speed profile must follow the run's up to the cut "
                                 "and not be longer")
            omega, n_ctrl, stop_k, k = new, len(new) - 1, 0, kc
            continue
        if status >= 0:
            return status
        k = k1
        if progress is not None:  # progress(periods done, periods in all)
            progress(k, n_ctrl)
    return -1


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _cos_sin(x):
    """cos x, sin x of a small angle (|x| <= 0.2 rad: Taylor series to x^10 / x^11, error
    below 1e-16 relative; else the library's), rad."""
    if abs(x) > 0.2:
        return math.cos(x), math.sin(x)
    x2 = x * x
    c = 1.0 - x2 / 2.0 * (1.0 - x2 / 12.0 * (1.0 - x2 / 30.0 * (1.0 - x2 / 56.0 * (
        1.0 - x2 / 90.0))))
    sn = x * (1.0 - x2 / 6.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0 * (1.0 - x2 / 72.0 * (
        1.0 - x2 / 110.0)))))
    return c, sn


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _lag_table(wc, dtc, ns):
    """The amplifier lag exp(-wc t) at the RK4 stage times of ``ns`` sub-steps of a period
    dtc s: (ns, 3) at the sub-step's start, middle and end; wc rad/s (<= 0: zeros)."""
    out = np.zeros((ns, 3))
    if wc > 0.0:
        h = dtc / ns
        for j in range(ns):
            for m in range(3):
                out[j, m] = math.exp(-wc * (j * h + 0.5 * m * h))
    return out


def band_of(M: np.ndarray, blk: np.ndarray, max_block: int = BAND_MAX_BLOCK) -> np.ndarray:
    """The block-diagonal part of M (n, n) as diagonals: B (2 W + 1, n), row 0 the main
    diagonal and rows 2 m - 1, 2 m the diagonals +m and -m (B[2 m - 1, i] = M[i, i + m],
    B[2 m, i] = M[i, i - m]) where rows i and i +/- m lie in the same diagonal block of the
    offsets ``blk`` (nblk + 1,), 0 elsewhere; W is the smallest of :data:`BAND_WIDTHS` not
    below the largest block size - 1 (the diagonals beyond it are zeros). The product y = M x
    over the blocks is then y[i] = sum_m B[.., i] x[i +/- m]: loops over contiguous i (SIMD),
    where the blocks' own loops run 1 to 6 long on the thesis rig's plant and controller.
    Blocks larger than ``max_block`` or BAND_MAX_BLOCK (the case study's 20-mode block):
    B (0, n), the caller multiplies block by block (the band would hold mostly zeros)."""
    n = M.shape[0]
    sizes = np.diff(np.asarray(blk, dtype=np.int64))
    w = int(sizes.max()) - 1 if sizes.size and n else 0
    if w + 1 > min(max_block, BAND_WIDTHS[-1] + 1):
        return np.zeros((0, n))
    W = min(x for x in BAND_WIDTHS if x >= w)
    B = np.zeros((2 * W + 1, n))
    for b0, b1 in zip(blk[:-1], blk[1:], strict=True):
        for i in range(b0, b1):
            for p in range(b0, b1):
                m = p - i
                B[0 if m == 0 else (2 * m - 1 if m > 0 else -2 * m), i] = M[i, p]
    return np.ascontiguousarray(B)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _band_sub(acc, B, xp, w):
    """acc (n,) -= M x, M by diagonals (:func:`band_of`, half-width w, which the caller gives
    as a literal: the loop over the diagonals is then unrolled and the loop over i kept in
    SIMD registers, one pass over acc instead of 2 w + 1), x padded: xp[BAND_PAD + i] = x[i]
    with BAND_PAD zeros either side. Per element the terms are subtracted in B's row order
    (m = 0, +1, -1, +2, ...), as a pass per diagonal would."""
    for i in range(acc.shape[0]):
        s = acc[i] - B[0, i] * xp[BAND_PAD + i]
        for m in range(1, w + 1):
            s -= B[2 * m - 1, i] * xp[BAND_PAD + i + m]
            s -= B[2 * m, i] * xp[BAND_PAD + i - m]
        acc[i] = s


def unbalance_modes(urows: np.ndarray, ume: np.ndarray, upsi: np.ndarray) -> np.ndarray:
    """The unbalances' generalised force as two modal vectors U (2, r): with the rotor angle
    theta, speed Omega rad/s and acceleration alpha rad/s^2 the force is
    (Omega^2 cos theta + alpha sin theta) U[0] + (Omega^2 sin theta - alpha cos theta) U[1]
    (the sum over the unbalances of m e (Omega^2 cos + alpha sin)(theta + psi) on x and
    m e (Omega^2 sin - alpha cos)(theta + psi) on y, by the angle-sum formulas).
    urows (2 nu, r) modal rows of the x then y DOFs, ume (nu,) kg m, upsi (nu,) rad."""
    r = urows.shape[1]
    U = np.zeros((2, r))
    for u in range(len(ume)):
        c, s = ume[u] * math.cos(upsi[u]), ume[u] * math.sin(upsi[u])
        U[0] += c * urows[2 * u] + s * urows[2 * u + 1]
        U[1] += c * urows[2 * u + 1] - s * urows[2 * u]
    return np.ascontiguousarray(U)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _periods(k0, k1, nsub, nsub_c, dtc, rec_every, rec_start,
             kdiag, KoT, CT, GT, CB, GB, blk, Pb, Pi, Pe,
             U, has_unb, f0, f2,
             omega, itest,
             law, bias, bpar, ilim, wc, delay,
             td, pairs, clr, tdpar,
             has_ctrl, AdT, cblk, AB, BdT, CdT, Dd,
             gi, ge, ni, ne, lsb, rci, rce, seed,
             out_cur, out_int, out_ext, out_eta, out_deta, rec_state,
             ev, ev_n, perm,
             eta, deta, xc, buf, ip0, im0, in_contact, cur_ev, theta_s,
             stop_k, held, resume, snap, dbr, dbk, dbg, rows, out_rows):
    """Periods ``k0 .. k1 - 1`` of :func:`run`; the state arrays (eta, deta, xc, buf, ip0,
    im0, in_contact, cur_ev, theta_s (1,), held (3, a), resume (1,)) carry over from the
    previous block and are updated in place. Pb (a, r), Pi (ai, r), Pe (e, r):
    dense, as given to :func:`run`. CB, GB (2 w + 1, r): :func:`band_of` Cr, Gr on the
    blocks ``blk`` (or (0, r): D block by block from CT, GT); AB: :func:`band_of` the
    controller's Ad on its blocks ``cblk`` (or (0, nc): AdT block by block); BdT, CdT: its
    Bd, Cd transposed; U (2, r), has_unb:
    :func:`unbalance_modes`; rci, rce (., 2) run-out amplitude x (cos, sin) of its phase;
    dbr, dbk, dbg: the dead band, rows, out_rows: the recorded projections (:func:`run`).
    xc (nc + 2 BAND_PAD,): the controller state from BAND_PAD on, zeros either side.
    Returns -1, the period where the state diverged (>= 0), or -2 - k: the first contact in
    period k < stop_k, its integration undone."""
    if k0 == 0:
        np.random.seed(seed)  # noqa: NPY002 - numba's own generator, seeded per run
    r = eta.shape[0]
    a = Pb.shape[0]
    ai = Pi.shape[0]
    ne_ = Pe.shape[0]
    nb = pairs.shape[0]
    nc = AdT.shape[0]
    band_d = CB.shape[0] > 0
    band_a = AB.shape[0] > 0
    wd = (CB.shape[0] - 1) // 2  # one of BAND_WIDTHS when band_d
    wa = (AB.shape[0] - 1) // 2
    n_rec = out_cur.shape[0]
    k_full = KoT.shape[0] > 0
    nblk = blk.shape[0] - 1
    xs = np.empty(r)
    vpad = np.zeros(r + 2 * BAND_PAD)  # the stage velocity, zeros either side (_band_sub)
    vs_ = vpad[BAND_PAD:BAND_PAD + r]
    VS = np.empty((4, r))
    AS = np.empty((4, r))
    DB = np.empty(CB.shape)  # D = Cr - Omega Gr on its diagonals (band_of)
    DM = np.empty((0 if band_d else r, r))  # or D^T by blocks: row p is column p of D
    acc = np.empty(r)
    d = np.empty(a)
    dd = np.empty(a)
    d0 = np.empty(a)  # Pb eta, Pb deta at the sub-step's start
    v0 = np.empty(a)
    DS = np.empty((4, a))  # Pb VS[st] (= dd of stage st) and Pb AS[st] of the RK4 stages
    PA = np.empty((4, a))
    Fa = np.empty(a)
    yint = np.empty(ai)
    yext = np.empty(ne_)
    u = np.empty(a)
    xn = np.zeros(nc)
    L = delay + 1
    lag1 = _lag_table(wc, dtc, nsub)
    lag2 = _lag_table(wc, dtc, max(nsub_c, 1))
    ipd = held[0]
    imd = held[1]
    ua = held[2]
    theta = theta_s[0]
    for k in range(k0, k1):
        t_k = k * dtc
        kb = k if bias.shape[0] > 1 else 0  # one row: the same every period
        ki_ = k if itest.shape[0] > 1 else 0
        om_k = omega[k]
        alpha = (omega[k + 1] - om_k) / dtc
        om_mid = om_k + 0.5 * alpha * dtc
        for o in range(DB.shape[0]):
            for i in range(r):
                DB[o, i] = CB[o, i] - om_mid * GB[o, i]
        if not band_d:
            for bl in range(nblk):
                for p in range(blk[bl], blk[bl + 1]):
                    for i in range(blk[bl], blk[bl + 1]):
                        DM[p, i] = CT[p, i] - om_mid * GT[p, i]
        cth = math.cos(theta)  # the rotor angle at t_k (sensors' run-out, unbalance)
        sth = math.sin(theta)
        if resume[0] == 1 and k == k0:
            resume[0] = 0  # sensors, controller, records and demands of period k stand
        else:
            # -- sensors at t_k
            for j in range(ai):
                s = 0.0
                for i in range(r):
                    s += Pi[j, i] * eta[i]
                s = gi[j] * (s + rci[j, 0] * cth - rci[j, 1] * sth)
                if ni > 0.0:
                    s += ni * np.random.standard_normal()  # noqa: NPY002
                if lsb > 0.0:
                    s = lsb * math.floor(s / lsb + 0.5)
                yint[j] = s
            for j in range(ne_):
                s = 0.0
                for i in range(r):
                    s += Pe[j, i] * eta[i]
                s = ge[j] * (s + rce[j, 0] * cth - rce[j, 1] * sth)
                if ne > 0.0:
                    s += ne * np.random.standard_normal()  # noqa: NPY002
                if lsb > 0.0:
                    s = lsb * math.floor(s / lsb + 0.5)
                yext[j] = s
            # -- controller and test signal
            for j in range(a):
                u[j] = itest[ki_, j]
            if has_ctrl:  # u += Cd xc + Dd y, xc <- Ad xc + Bd y (xc from BAND_PAD on)
                if band_a and wa == BAND_WIDTHS[0]:  # 1 x 1 and 2 x 2 blocks: one pass,
                    for m in range(nc):  # the Cd sums' latency under Ad's products
                        xm = xc[BAND_PAD + m]
                        for j in range(a):
                            u[j] += CdT[m, j] * xm
                        s = 0.0 + AB[0, m] * xm
                        s += AB[1, m] * xc[BAND_PAD + m + 1]
                        s += AB[2, m] * xc[BAND_PAD + m - 1]
                        xn[m] = s
                else:
                    for m in range(nc):
                        for j in range(a):
                            u[j] += CdT[m, j] * xc[BAND_PAD + m]
                    for m in range(nc):
                        xn[m] = 0.0
                    if band_a:  # Ad's diagonal blocks, by diagonals
                        for m in range(nc):
                            xn[m] += AB[0, m] * xc[BAND_PAD + m]
                        for o in range(1, wa + 1):
                            for m in range(nc):
                                xn[m] += AB[2 * o - 1, m] * xc[BAND_PAD + m + o]
                            for m in range(nc):
                                xn[m] += AB[2 * o, m] * xc[BAND_PAD + m - o]
                    else:  # block by block
                        for bl in range(cblk.shape[0] - 1):
                            for q in range(cblk[bl], cblk[bl + 1]):
                                xq = xc[BAND_PAD + q]
                                for m in range(cblk[bl], cblk[bl + 1]):
                                    xn[m] += AdT[q, m] * xq
                for j in range(a):
                    s = 0.0
                    for m in range(ai):
                        s += Dd[j, m] * yint[m]
                    u[j] += s
                for q in range(ai):
                    yq = yint[q]
                    for m in range(nc):
                        xn[m] += BdT[q, m] * yq
                for m in range(nc):
                    xc[BAND_PAD + m] = xn[m]
            if k >= rec_start and (k - rec_start) % rec_every == 0:
                jr = (k - rec_start) // rec_every
                if jr < n_rec:
                    for j in range(a):
                        out_cur[jr, j] = u[j]
                    for j in range(ai):
                        out_int[jr, j] = yint[j]
                    for j in range(ne_):
                        out_ext[jr, j] = yext[j]
                    if rec_state:
                        for i in range(r):
                            out_eta[jr, perm[i]] = eta[i]
                            out_deta[jr, perm[i]] = deta[i]
                    for q in range(rows.shape[0]):
                        s = 0.0
                        for i in range(r):
                            s += rows[q, i] * eta[i]
                        out_rows[jr, q] = s
            # -- loop delay and coil demands (zero-order hold over the period)
            for j in range(a):
                buf[k % L, j] = u[j]
            kd = (k + 1) % L  # the row holding the demand of period k - delay
            for j in range(a):
                ua[j] = buf[kd, j]
            for j in range(a):
                ipd[j] = min(max(bias[kb, j] + ua[j], 0.0), ilim[j])
                imd[j] = min(max(bias[kb, j] - ua[j], 0.0), ilim[j])
        # -- RK4 sub-steps; the four stages share one copy of the force code
        lag_on = wc > 0.0
        ns = nsub
        # bearing-axis displacements and velocities at t_k, projected afresh every period;
        # within the period the RK4 stages' follow by linearity (Pb of the stage increments)
        for j in range(a):
            sx = 0.0
            sv = 0.0
            for i in range(r):
                sx += Pb[j, i] * eta[i]
                sv += Pb[j, i] * deta[i]
            d0[j] = sx
            v0[j] = sv
        if td and nsub_c > nsub:
            for bb in range(nb):
                sx = d0[pairs[bb, 0]]
                sy = d0[pairs[bb, 1]]
                vx = v0[pairs[bb, 0]]
                vy = v0[pairs[bb, 1]]
                reach = math.sqrt(sx * sx + sy * sy) + 2.0 * math.sqrt(vx * vx + vy * vy) * dtc
                if reach > 0.98 * clr[bb]:
                    ns = nsub_c
        # roll-back point of a cut at the first contact
        watch = td and k < stop_k and ev_n[0] + ev_n[1] == 0
        if watch:
            for i in range(r):
                snap[0, i] = eta[i]
                snap[1, i] = deta[i]
        h = dtc / ns
        lagt = lag1 if ns == nsub else lag2
        lag = 0.0
        cph = 1.0
        sph = 0.0
        for sstep in range(ns):
            tau0 = sstep * h
            for st in range(4):
                if st == 0:
                    ts = tau0
                    for i in range(r):
                        xs[i] = eta[i]
                        vs_[i] = deta[i]
                    for j in range(a):
                        d[j] = d0[j]
                        dd[j] = v0[j]
                else:
                    c = h if st == 3 else 0.5 * h
                    ts = tau0 + c
                    for i in range(r):
                        xs[i] = eta[i] + c * VS[st - 1, i]
                        vs_[i] = deta[i] + c * AS[st - 1, i]
                    for j in range(a):  # Pb xs, Pb vs by linearity: Pb VS[st-1] = DS[st-1]
                        d[j] = d0[j] + c * DS[st - 1, j]
                        dd[j] = v0[j] + c * PA[st - 1, j]
                for i in range(r):
                    VS[st, i] = vs_[i]
                for j in range(a):
                    DS[st, j] = dd[j]
                fresh = st != 2  # stages 1 and 2 are at the same time
                om = om_k + alpha * ts
                for j in range(a):
                    Fa[j] = 0.0
                # magnetic bearings (eq. 5.9) or their linearisation (eq. 5.12)
                if law == LAW_NONLINEAR:
                    if fresh:
                        lag = lagt[sstep, min(st, 2)] if lag_on else 0.0
                    for j in range(a):
                        ip = ipd[j] + (ip0[j] - ipd[j]) * lag
                        im = imd[j] + (im0[j] - imd[j]) * lag
                        if ip == 0.0 and im == 0.0:
                            continue
                        g0 = bpar[j, 1]
                        x = d[j] + bpar[j, 2]
                        g1 = max(g0 - x, 0.02 * g0)
                        g2 = max(g0 + x, 0.02 * g0)
                        Fa[j] += 0.25 * bpar[j, 0] * (ip * ip / (g1 * g1) - im * im / (g2 * g2))
                        Fa[j] -= bpar[j, 3] * bias[kb, j] * bias[kb, j] * dd[j]
                elif law == LAW_LINEAR:
                    for j in range(a):
                        g0 = bpar[j, 1]
                        kn = bpar[j, 0] * bias[kb, j] * bias[kb, j] / (g0 * g0 * g0)
                        ki = bpar[j, 0] * bias[kb, j] / (g0 * g0)
                        Fa[j] += kn * (d[j] + bpar[j, 2]) + ki * ua[j]
                        Fa[j] -= bpar[j, 3] * bias[kb, j] * bias[kb, j] * dd[j]
                # touchdown: spring + damper beyond the clearance, regularised Coulomb friction
                if td:
                    for bb in range(nb):
                        jx = pairs[bb, 0]
                        jy = pairs[bb, 1]
                        dx = d[jx]
                        dy = d[jy]
                        rr = math.sqrt(dx * dx + dy * dy)
                        if rr > clr[bb]:
                            nx = dx / rr
                            ny = dy / rr
                            vn = dd[jx] * nx + dd[jy] * ny
                            fn = max(tdpar[TD_K] * (rr - clr[bb]) + tdpar[TD_C] * vn, 0.0)
                            vslip = -dd[jx] * ny + dd[jy] * nx - tdpar[TD_R] * om
                            ft = -tdpar[TD_MU] * fn * math.tanh(vslip / tdpar[TD_VEPS])
                            Fa[jx] += -fn * nx - ft * ny
                            Fa[jy] += -fn * ny + ft * nx
                # generalised force minus K eta and D eta' (D = Cr - Omega Gr at mid-period)
                om2 = om * om
                ux = 0.0
                uy = 0.0
                if has_unb:
                    if fresh:
                        cd, sd = _cos_sin(om_k * ts + 0.5 * alpha * ts * ts)
                        cph = cth * cd - sth * sd  # cos, sin of the angle at ts
                        sph = sth * cd + cth * sd
                    ux = om2 * cph + alpha * sph
                    uy = om2 * sph - alpha * cph
                for i in range(r):
                    acc[i] = f0[i] + om2 * f2[i] - kdiag[i] * xs[i] + ux * U[0, i] + uy * U[1, i]
                if k_full:
                    for bl in range(nblk):
                        b0 = blk[bl]
                        b1 = blk[bl + 1]
                        for p in range(b0, b1):
                            xp = xs[p]
                            for i in range(b0, b1):
                                acc[i] -= KoT[p, i] * xp
                if band_d:  # by diagonals, a fixed-length loop per width
                    if wd == BAND_WIDTHS[0]:
                        _band_sub(acc, DB, vpad, BAND_WIDTHS[0])
                    elif wd == BAND_WIDTHS[1]:
                        _band_sub(acc, DB, vpad, BAND_WIDTHS[1])
                    elif wd == BAND_WIDTHS[2]:
                        _band_sub(acc, DB, vpad, BAND_WIDTHS[2])
                    else:
                        _band_sub(acc, DB, vpad, BAND_WIDTHS[3])
                else:
                    for bl in range(nblk):
                        for p in range(blk[bl], blk[bl + 1]):
                            vp = vs_[p]
                            for i in range(blk[bl], blk[bl + 1]):
                                acc[i] -= DM[p, i] * vp
                for j in range(a):
                    fj = Fa[j]
                    for i in range(r):
                        acc[i] += Pb[j, i] * fj
                # dead band: a spring beyond its gap, -k (|u| - gap) sign(u), none inside
                for q in range(dbr.shape[0]):
                    uq = 0.0
                    for i in range(r):
                        uq += dbr[q, i] * xs[i]
                    if uq > dbg[q]:
                        fq = -dbk[q] * (uq - dbg[q])
                    elif uq < -dbg[q]:
                        fq = -dbk[q] * (uq + dbg[q])
                    else:
                        continue
                    for i in range(r):
                        acc[i] += dbr[q, i] * fq
                for i in range(r):
                    AS[st, i] = acc[i]
                for j in range(a):
                    s = 0.0
                    for i in range(r):
                        s += Pb[j, i] * acc[i]
                    PA[st, j] = s
            h6 = h / 6.0
            for i in range(r):
                eta[i] += h6 * (VS[0, i] + 2.0 * VS[1, i] + 2.0 * VS[2, i] + VS[3, i])
                deta[i] += h6 * (AS[0, i] + 2.0 * AS[1, i] + 2.0 * AS[2, i] + AS[3, i])
            for j in range(a):  # Pb eta, Pb deta at the sub-step's end, by the same sums
                d0[j] += h6 * (DS[0, j] + 2.0 * DS[1, j] + 2.0 * DS[2, j] + DS[3, j])
                v0[j] += h6 * (PA[0, j] + 2.0 * PA[1, j] + 2.0 * PA[2, j] + PA[3, j])
            # -- contact bookkeeping at the end of the sub-step
            if td:
                t_end = t_k + tau0 + h
                om_end = om_k + alpha * (tau0 + h)
                for b in range(nb):
                    sx = d0[pairs[b, 0]]
                    sy = d0[pairs[b, 1]]
                    vx = v0[pairs[b, 0]]
                    vy = v0[pairs[b, 1]]
                    rr = math.sqrt(sx * sx + sy * sy)
                    if rr > clr[b]:
                        pen = rr - clr[b]
                        fn = tdpar[TD_K] * pen + tdpar[TD_C] * (vx * sx + vy * sy) / rr
                        if fn < 0.0:
                            fn = 0.0
                        if in_contact[b] == 0:
                            in_contact[b] = 1
                            if ev_n[0] < ev.shape[0]:
                                q = ev_n[0]
                                ev_n[0] += 1
                                cur_ev[b] = q
                                ev[q, EV_T] = t_end
                                ev[q, EV_SPEED] = om_end / (2.0 * math.pi)
                                ev[q, EV_BEARING] = b
                                ev[q, EV_PEN] = 0.0
                                ev[q, EV_FORCE] = 0.0
                                ev[q, EV_DUR] = 0.0
                            else:
                                ev_n[1] += 1
                                cur_ev[b] = -1
                        q = cur_ev[b]
                        if q >= 0:
                            if pen > ev[q, EV_PEN]:
                                ev[q, EV_PEN] = pen
                                ev[q, EV_ANGLE] = math.atan2(sy, sx) * 180.0 / math.pi
                            if fn > ev[q, EV_FORCE]:
                                ev[q, EV_FORCE] = fn
                            ev[q, EV_DUR] = t_end - ev[q, EV_T]
                    elif in_contact[b] == 1:
                        in_contact[b] = 0
                        cur_ev[b] = -1
                if watch and ev_n[0] + ev_n[1] > 0:  # the first contact: undo the period
                    for i in range(r):
                        eta[i] = snap[0, i]
                        deta[i] = snap[1, i]
                    for b in range(nb):
                        in_contact[b] = 0
                        cur_ev[b] = -1
                    ev_n[0] = 0  # row 0 keeps the event for the caller
                    ev_n[1] = 0
                    resume[0] = 1
                    theta_s[0] = theta
                    return -2 - k
        # -- amplifier state at the end of the period
        if wc > 0.0:
            lagf = math.exp(-wc * dtc)
            for j in range(a):
                ip0[j] = ipd[j] + (ip0[j] - ipd[j]) * lagf
                im0[j] = imd[j] + (im0[j] - imd[j]) * lagf
        else:
            for j in range(a):
                ip0[j] = ipd[j]
                im0[j] = imd[j]
        theta += 0.5 * (om_k + omega[k + 1]) * dtc
        s = 0.0
        for i in range(r):
            s += eta[i] + deta[i]
        if not math.isfinite(s):
            return k
    theta_s[0] = theta
    return -1
