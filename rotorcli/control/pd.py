"""Per-axis PD(-I) controller of the thesis (Section 7.2.1, Table 7.1).

Each bearing axis is controlled on its own internal-sensor signal ``y`` (relative
rotor-minus-shaft displacement, m) with the force demand

    F(s) = -(kp + ki_int / s + kd N s / (s + N)) y(s)          [N]

(a derivative filtered by a first-order low-pass of corner ``N`` rad/s, MATLAB's ``pid``
form with ``Tf = 1/N``), turned into a current demand ``u = F / Ki`` (A) through the
bearing's current gain ``Ki`` (N/A, eq. 5.12) at the nominal bias. Table 7.1's values are
``kp`` = 10 N/mm = 1e4 N/m, ``kd`` = 0.012 N s/mm = 12 N s/m, ``N`` = 1650 rad/s; no integral
action (the thesis leaves it out: the set point is fixed by the rig).

State-space realisation per axis (positive-feedback convention u = K y, the sign is in K):
states [x_d (filter state), x_i (integral, only if ki_int != 0)],
``x_d' = -N x_d + y``, ``x_i' = y``, ``F = -(kp y + kd N (y - N x_d) + ki_int x_i)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

TABLE_7_1 = {"kp": 1.0e4, "kd": 12.0, "n": 1650.0}  # N/m, N s/m, rad/s (10 N/mm, 0.012 Ns/mm)


@dataclass
class PDGains:
    """Gains in SI: kp N/m, kd N s/m, n rad/s (derivative filter), ki_int N/(m s)."""

    kp: float = TABLE_7_1["kp"]
    kd: float = TABLE_7_1["kd"]
    n: float = TABLE_7_1["n"]
    ki_int: float = 0.0
    rule: str = ""  # how the gains were derived from the plant (empty: given)

    def check(self) -> None:
        opt = {"kp": "--kp", "kd": "--kd", "n": "--derivative-corner-hz",
               "ki_int": "--integral-gain"}
        for name in ("kp", "kd", "n", "ki_int"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise InputError(f"{v!r} is not finite", field=opt[name])
        if self.n <= 0:
            raise InputError(f"{self.n / (2 * np.pi)!r} Hz: the derivative filter corner "
                             "must be > 0", field="--derivative-corner-hz")


def pd_state_space(g: PDGains, ki: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                        np.ndarray]:
    """(A, B, C, D) from the a internal-sensor signals (m) to the a current demands (A);
    ``ki`` (a,) bearing current gains, N/A. Order a (or 2a with integral action)."""
    g.check()
    ki = np.asarray(ki, dtype=float)
    if np.any(ki <= 0):
        raise InputError(f"bearing current gains {ki} must be > 0 N/A to convert a force "
                         "demand into a current")
    a = len(ki)
    inv = np.diag(1.0 / ki)
    ns = 2 if g.ki_int != 0 else 1
    A1 = np.array([[-g.n]]) if ns == 1 else np.array([[-g.n, 0.0], [0.0, 0.0]])
    B1 = np.ones((ns, 1))
    C1 = np.array([[g.kd * g.n * g.n]]) if ns == 1 else np.array([[g.kd * g.n * g.n,
                                                                   -g.ki_int]])
    D1 = np.array([[-(g.kp + g.kd * g.n)]])
    eye = np.eye(a)
    return np.kron(eye, A1), np.kron(eye, B1), inv @ np.kron(eye, C1), inv @ np.kron(eye, D1)


def table_consistency(kp: float, kn: np.ndarray) -> dict:
    """Table 7.1 against the text and the bearing: does kp overcome the negative stiffness?

    Returns the net static stiffness added at the bearings ``kp - kn`` (N/m; < 0 means the
    PD leaves part of the bearings' negative stiffness uncompensated), and the P gain of the
    thesis's text ("around 10 N in response to an error of 0.1 mm" = 1e5 N/m).
    """
    kn_max = float(np.max(kn))
    return {"kp_n_per_m": float(kp), "kn_n_per_m": kn_max, "net_n_per_m": float(kp - kn_max),
            "overcomes_negative_stiffness": bool(kp > kn_max),
            "kp_from_text_n_per_m": 10.0 / 0.1e-3,
            "kp_to_cancel_negative_stiffness_n_per_m": kn_max}


def plant_pd_gains(model, sample_rate_hz: float = 1e4, zeta: float = 0.1,
                   stiffness_factor: float = 1.2, corner_factor: float = 5.0) -> PDGains:
    """PD gains from the plant (the default of ``rotor synth pd`` on any rig; the thesis rig
    passes Table 7.1's explicitly):

    - ``kp = stiffness_factor x kn``: cancels the bias's negative stiffness (-Ky, eq. 5.12)
      of the strongest bearing with a margin;
    - ``kd``: the damping of the rotor mode (:func:`rotorcli.control.verify.rotor_mode`,
      w_r, mass-normalised shape q) is what a PD on a rotor-to-shaft bearing buys, and it
      is not monotonic in kd (a stiff damper locks the shaft to the rotor and damps the
      shafts instead). The small-kd estimate kd0 = 2 zeta w_r / sum_i (Bf^T q)_i (C_int q)_i
      (modal damping kd (Bf^T q).(C_int q) for the ratio ``zeta``) is the upper end of a
      scan over kd0 x [1/30, 1] on which the closed loop (full model, speed 0, continuous)
      is solved: the kd whose rotor-dominated pole is best damped is taken;
    - the derivative filter corner ``N = corner_factor x w_r``, at most a fifth of the
      Nyquist frequency (rad/s).
    """
    from .verify import closed_loop_matrix, full_plant, rotor_mode

    rm = rotor_mode(model)
    wr = 2 * np.pi * rm.hz
    kn = float(np.max(model.kn))
    kp = stiffness_factor * max(kn, 0.0)
    coup = float(np.sum(rm.bearing * rm.sensor))
    if not coup > 0 or not wr > 0:
        raise InputError("the rotor mode is not observable and controllable through the "
                         "bearings with the same sign (non-collocated sensor past a node?): "
                         "give --kp, --kd and --derivative-corner-hz", field="--kd")
    kd0 = 2 * zeta * wr / coup
    n = min(corner_factor * wr, 0.2 * np.pi * sample_rate_hz)
    pl = full_plant(model, 0.0)
    nd = model.n_dof
    rot = model.rotor.dofs
    best = (-np.inf, kd0)
    for kd in kd0 * np.logspace(-1.5, 0, 9):
        A, B, C, D = pd_state_space(PDGains(kp, kd, n), model.ki)
        lam, V = np.linalg.eig(closed_loop_matrix(pl, A, B, C, D))
        sel = (lam.imag > 0) & (np.abs(lam) > 0.3 * wr) & (np.abs(lam) < 3 * wr)
        if not np.any(sel) or np.max(lam.real) >= 0:
            continue
        q = V[:nd][:, sel]
        mq = model.M @ q
        frac = np.abs(np.einsum("ij,ij->j", q[rot].conj(), mq[rot])) / np.abs(
            np.einsum("ij,ij->j", q.conj(), mq))
        k = int(np.argmax(frac))
        z = float(-lam[sel][k].real / abs(lam[sel][k]))
        if z > best[0]:
            best = (z, float(kd))
    zbest, kd = best
    rule = (f"from the plant: kp = {stiffness_factor:g} x kn = {stiffness_factor:g} x "
            f"{kn:.4g} N/m = {kp:.4g} N/m (cancels the bias's negative stiffness); kd = "
            f"{kd:.4g} N s/m, the best-damping value of a scan up to {kd0:.4g} N s/m "
            f"(zeta {zeta:g} estimate), rotor mode {rm.hz:.2f} Hz damped to zeta "
            f"{zbest:.3f} at speed 0; derivative corner {n / (2 * np.pi):.1f} Hz = "
            f"min({corner_factor:g} x rotor mode, Nyquist / 5)")
    return PDGains(kp, kd, n, 0.0, rule)
