"""H-infinity "controller 1" (Section 7.2.3): mixed sensitivity on the absolute rotor
displacement, with a Luenberger observer that estimates it from the relative measurements.

1. Mixed sensitivity (Figure 7.5, Table 7.2): the augmented plant of W1 (on the sensitivity,
   i.e. the error v = -y_abs), W2 (on the control current) and W3 (on the complementary
   sensitivity) around G: current -> absolute rotor displacement, as if it were measured.
   Solved with the same gamma bisection over slycot sb10fd as controller 2, after the same
   well-posedness checks (so ``mixsyn(G, W1, None, W3)`` with a strictly proper G, which can
   hang inside slycot, is refused at once).
2. Observer (eq. 7.4-7.7): x_hat' = A x_hat + B u + T (y_rel - C1 x_hat); the gain T is the
   dual-LQR (Kalman) gain of the plant shifted by alpha, so every observer pole has a real
   part below -alpha, alpha a multiple (default 5, "five to ten times faster") of the
   dominant plant mode's |lambda|.
3. The algebraic loop of the observer correction input (eq. 7.8-7.11) is eliminated in
   closed form (:func:`eliminate_algebraic_loop`).
4. Observer and controller combine into one controller from the relative displacements (m)
   to the current demands (A), u = K(s) y with the sign inside K, like every controller here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..errors import InputError
from .hinf import SS, Augmented
from .verify import Plant
from .weights import TF, diag_ss, parse_weight

Y_SCALE = 1e3  # the design works with the absolute displacement in mm

#: default weights (SISO, per axis); the thesis gives only their roles (Table 7.2), so these
#: are this tool's choice: W1 weights the sensitivity of the absolute displacement (mm) with
#: a band-pass of peak 2 at the rotor mode (43 Hz, zeta 0.3), W2 the current (1/A), W3 (none
#: by default) the complementary sensitivity.
DEFAULT_WEIGHTS = {
    # 2 * (2 zeta w0 s) / (s^2 + 2 zeta w0 s + w0^2), w0 = 2 pi 43 rad/s, zeta = 0.3
    "W1": {"num": [324.2, 0.0], "den": [1.0, 162.1, 72997.0]},
    "W2": {"gain": 0.002},
    "W3": None,
}


@dataclass
class MixsynWeights:
    W1: TF
    W2: TF | None
    W3: TF | None


def parse_mixsyn_weights(spec: dict | None) -> MixsynWeights:
    """W1 required; W2/W3 may be None (checked for well-posedness later)."""
    spec = dict(DEFAULT_WEIGHTS if spec is None else spec)
    unknown = set(spec) - {"W1", "W2", "W3"}
    if unknown:
        raise InputError(f"unknown mixed-sensitivity weights {sorted(unknown)}; expected W1, "
                         "W2, W3", field="weights")
    if spec.get("W1") is None:
        raise InputError("W1 (the sensitivity weight) is required", field="weights.W1")
    return MixsynWeights(parse_weight(spec["W1"], "weights.W1"),
                         parse_weight(spec["W2"], "weights.W2") if spec.get("W2") else None,
                         parse_weight(spec["W3"], "weights.W3") if spec.get("W3") else None)


def augmented_mixsyn(plant: Plant, w: MixsynWeights) -> Augmented:
    """P of Figure 7.5 with G = plant current -> absolute displacement (mm).

    Inputs [w (a), u (a)]; outputs [z1 = W1 (w - G u), z2 = W2 u, z3 = W3 G u, v = w - G u].
    """
    A, Bu, Cg = plant.A, plant.Bu, Y_SCALE * plant.Cabs
    a, n = Bu.shape[1], A.shape[0]
    e = Cg.shape[0]
    if e != a:
        raise InputError(f"mixed sensitivity needs one absolute output per axis ({a}), "
                         f"the model has {e} external sensors", field="sensors.external")
    parts = [("W1", diag_ss(w.W1, a))]
    parts += [("W2", diag_ss(w.W2, a))] if w.W2 is not None else []
    parts += [("W3", diag_ss(w.W3, a))] if w.W3 is not None else []
    sizes = [n] + [p[0].shape[0] for _, p in parts]
    off = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    N = int(off[-1])
    nz = a * len(parts)
    AA = np.zeros((N, N))
    BB = np.zeros((N, 2 * a))
    CC = np.zeros((nz + a, N))
    DD = np.zeros((nz + a, 2 * a))
    g = slice(0, n)
    AA[g, g] = A
    BB[g, a:] = Bu
    wsl, usl = slice(0, a), slice(a, 2 * a)
    for k, (name, (Aw, Bw, Cw, Dw)) in enumerate(parts):
        s = slice(off[k + 1], off[k + 2])
        z = slice(k * a, (k + 1) * a)
        AA[s, s] = Aw
        CC[z, s] = Cw
        if name == "W1":  # on v = w - G u
            BB[s, wsl] = Bw
            AA[s, g] = -Bw @ Cg
            CC[z, g] = -Dw @ Cg
            DD[z, wsl] = Dw
        elif name == "W2":  # on u
            BB[s, usl] = Bw
            DD[z, usl] = Dw
        else:  # W3 on G u
            AA[s, g] = Bw @ Cg
            CC[z, g] = Dw @ Cg
    CC[nz:, g] = -Cg
    DD[nz:, wsl] = np.eye(a)
    labels_z = [f"{name}_{i}" for name, _ in parts for i in range(a)]
    return Augmented(SS(AA, BB, CC, DD), a, nz, a, a, [f"w_{i}" for i in range(a)], labels_z)


def observer_gain(pl: Plant, alpha: float) -> np.ndarray:
    """T (n, a): Kalman/dual-LQR gain of the plant shifted by ``alpha`` (1/s), so that every
    eigenvalue of A - T C1 has a real part below -alpha (eq. 7.7)."""
    A, C = pl.A, pl.Crel * Y_SCALE  # work in mm for conditioning
    n = A.shape[0]
    As = A + alpha * np.eye(n)
    Q = np.eye(n)
    R = np.eye(C.shape[0]) * 1e-6
    P = sla.solve_continuous_are(As.T, C.T, Q, R)
    return (P @ C.T @ np.linalg.inv(R)) * Y_SCALE


def eliminate_algebraic_loop(A, B1, B2, C1, C2, D11, D12, D21, D22):
    """Eq. 7.8-7.11: with u2 = y1m - y1 and y1 = C1 x + D11 u1 + D12 u2, solve for u2 =
    (I + D12)^-1 (y1m - C1 x - D11 u1) and return the system with inputs [u1, y1m]:
    (Abar, B1bar, B2bar, C1bar, C2bar, D11bar, D12bar, D21bar, D22bar)."""
    S = np.linalg.inv(np.eye(D12.shape[0]) + D12)
    Ab = A - B2 @ S @ C1
    B1b = B1 - B2 @ S @ D11
    B2b = B2 @ S
    C1b = C1 - D12 @ S @ C1
    C2b = C2 - D22 @ S @ C1  # the thesis prints C1bar twice; the second is C2bar
    D11b = D11 - D12 @ S @ D11
    D12b = D12 @ S
    D21b = D21 - D22 @ S @ D11
    D22b = D22 @ S
    return Ab, B1b, B2b, C1b, C2b, D11b, D12b, D21b, D22b


def observer_system(pl: Plant, T: np.ndarray) -> SS:
    """The observer with its loop eliminated: inputs [u (A), y_rel (m)], output y_abs_hat (m)."""
    a, e = pl.Bu.shape[1], pl.Cabs.shape[0]
    # eq. 7.8: inputs u1 = u, u2 = correction; outputs y1 = C1 x (relative), y2 = C2 x
    Ab, B1b, B2b, _, C2b, _, _, D21b, D22b = eliminate_algebraic_loop(
        pl.A, pl.Bu, T, pl.Crel, pl.Cabs, np.zeros((a, a)), np.zeros((a, a)),
        np.zeros((e, a)), np.zeros((e, a)))
    return SS(Ab, np.hstack([B1b, B2b]), C2b, np.hstack([D21b, D22b]))


def combine(obs: SS, K: SS, a: int) -> SS:
    """Controller y_rel (m) -> u (A): observer estimate y_abs_hat, u = K(-y_abs_hat).

    ``obs``: inputs [u, y_rel] -> y_abs_hat (D = 0 for a strictly proper plant); ``K``: v
    (mm) -> u (A) with v = -y_abs (mm).
    """
    Ao, Bo, Co = obs.A, obs.B, obs.C
    if np.any(obs.D):
        raise ValueError("observer with a direct feedthrough is not supported")
    Bu_o, By_o = Bo[:, :a], Bo[:, a:]
    Kv_B = K.B * Y_SCALE  # v in m
    Kv_D = K.D * Y_SCALE
    # u = Ck xk - Kv_D Co xo ; xo' = Ao xo + Bu_o u + By_o y ; xk' = Ak xk - Kv_B Co xo
    A = np.block([[Ao - Bu_o @ Kv_D @ Co, Bu_o @ K.C], [-Kv_B @ Co, K.A]])
    B = np.vstack([By_o, np.zeros((K.A.shape[0], a))])
    C = np.hstack([-Kv_D @ Co, K.C])
    return SS(A, B, C, np.zeros((a, a)))
