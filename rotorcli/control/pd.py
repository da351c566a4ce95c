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

    def check(self) -> None:
        for name in ("kp", "kd", "n", "ki_int"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise InputError(f"{v!r} is not finite", field=f"--{name.replace('_', '-')}")
        if self.n <= 0:
            raise InputError(f"{self.n!r} rad/s: the derivative filter corner must be > 0",
                             field="--n")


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
