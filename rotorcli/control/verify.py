"""The plant seen by the controllers: state space and frequency responses of the rig.

Inputs: control currents ``u`` (A) at the bearing axes (force ``ki u`` on rotor and, opposite,
on shaft), a disturbance force ``d`` (N) on the *rotor only* at each bearing axis' rotor node
(the unbalance disturbance d1 of Figure 7.6), and, for the full model, unbalance forces at
any rotor node. Outputs: relative rotor-minus-shaft displacement at the internal sensors
(``rel``, m, the only measurement) and absolute rotor displacement at the external sensors
(``abs``, m, not measured). Shapes: N states, a bearing axes, e external axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..fe.assembly import Model
from ..fe.modal import TWO_PI
from ..reduce import (
    Reduced,
    bearing_gains,
    full_state_space,
    mechanical_matrices,
    reduced_state_space,
)


@dataclass
class Plant:
    """``x' = A x + Bu u + Bd d``; ``rel = Crel x``; ``abs = Cabs x`` (all D = 0)."""

    A: np.ndarray  # (N, N) 1/s
    Bu: np.ndarray  # (N, a) per A
    Bd: np.ndarray  # (N, a) per N, rotor-only force at the bearing rotor nodes
    Crel: np.ndarray  # (a, N) m
    Cabs: np.ndarray  # (e, N) m

    @property
    def n(self) -> int:
        return self.A.shape[0]


def rotor_force_matrix(model: Model) -> np.ndarray:
    """(n, a) rotor-only force distribution at the bearing axes: the +1 (rotor) rows of Bf."""
    return np.where(model.Bf > 0, model.Bf, 0.0)


def actuator_ss(model: Model) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """State space (A, B, C, D) per axis set of the model's current actuator, demand ->
    coil current: first-order lag at ``amplifier_bandwidth_hz`` in series with a first-order
    Pade approximant of ``loop_delay_s`` (exact phase at low frequency, unit gain); None if
    the actuator is ideal."""
    a = len(model.axes)
    blocks = []
    if model.amplifier_bandwidth_hz:
        wc = TWO_PI * model.amplifier_bandwidth_hz
        blocks.append((np.array([[-wc]]), np.array([[wc]]), np.array([[1.0]]), np.zeros((1, 1))))
    if model.loop_delay_s > 0:
        p = 2.0 / model.loop_delay_s  # (1 - s tau/2) / (1 + s tau/2) = -1 + 2 p / (s + p)
        blocks.append((np.array([[-p]]), np.array([[p]]), np.array([[2.0]]), np.array([[-1.0]])))
    if not blocks:
        return None
    A, B, C, D = blocks[0]
    for A2, B2, C2, D2 in blocks[1:]:  # series: first block's output drives the second
        A = np.block([[A, np.zeros((A.shape[0], A2.shape[0]))], [B2 @ C, A2]])
        B = np.vstack([B, B2 @ D])
        C = np.hstack([D2 @ C, C2])
        D = D2 @ D
    eye = np.eye(a)
    return np.kron(eye, A), np.kron(eye, B), np.kron(eye, C), np.kron(eye, D)


def actuator_frf(model: Model, freqs_hz: np.ndarray) -> np.ndarray:
    """(f,) exact actuator response demand -> current: lag x e^{-j w tau} (1 if ideal)."""
    s = 1j * TWO_PI * np.asarray(freqs_hz, float)
    g = np.exp(-s * model.loop_delay_s)
    if model.amplifier_bandwidth_hz:
        g = g / (1.0 + s / (TWO_PI * model.amplifier_bandwidth_hz))
    return g


def full_plant(model: Model, speed_hz: float = 0.0) -> Plant:
    """The full-order plant (2 n_dof states, plus the actuator's if it is not ideal) at
    ``speed_hz`` and the nominal bias; the input is the current demand."""
    A, B, C, _ = full_state_space(model, speed_hz, inputs="current")
    n = model.n_dof
    Bd = np.vstack([np.zeros((n, len(model.axes))),
                    np.linalg.solve(model.M, rotor_force_matrix(model))])
    a = len(model.axes)
    act = actuator_ss(model)
    if act is not None:
        Aa, Ba, Ca, Da = act
        N, m = A.shape[0], Aa.shape[0]
        A = np.block([[A, B @ Ca], [np.zeros((m, N)), Aa]])
        B = np.vstack([B @ Da, Ba])
        Bd = np.vstack([Bd, np.zeros((m, a))])
        C = np.hstack([C, np.zeros((C.shape[0], m))])
    return Plant(A, B, Bd, C[:a], C[a:])


def reduced_plant(red: Reduced, model: Model, speed_hz: float = 0.0) -> Plant:
    """The reduced (second-order kind) plant at ``speed_hz``; ``Bd`` by projection onto
    ``red.basis`` (generalised force T^T f)."""
    if red.kind != "second-order" or red.M is None:
        raise ValueError("reduced_plant needs a second-order reduced model")
    A, B, C, _ = reduced_state_space(red, speed_hz, inputs="current")
    Fr = red.basis.T @ rotor_force_matrix(model)
    Bd = np.vstack([np.zeros_like(Fr), np.linalg.solve(red.M, Fr)])
    a = len(red.axes)
    return Plant(A, B, Bd, C[:a], C[a:])


@dataclass
class FRF:
    """Full-model frequency responses at ``freqs_hz`` (f,), complex, m per A or m per N.

    ``rel_u`` (f, a, a), ``abs_u`` (f, e, a), ``rel_d`` (f, a, a), ``abs_d`` (f, e, a), and,
    if an unbalance input was asked for, ``rel_w`` (f, a, k), ``abs_w`` (f, e, k).
    """

    freqs_hz: np.ndarray
    rel_u: np.ndarray
    abs_u: np.ndarray
    rel_d: np.ndarray
    abs_d: np.ndarray
    rel_w: np.ndarray | None = None
    abs_w: np.ndarray | None = None


def _frf_inputs(model: Model, extra_forces: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(Bq (n, 2a [+ k]) complex force patterns [ki Bf, rotor force, extra], Cy (ny, n))."""
    _, ki = bearing_gains(model.kn, model.ki, model.bias_current, model.bearing_constant,
                          model.gap, None)
    cols = [model.Bf * ki, rotor_force_matrix(model)]
    if extra_forces is not None:
        cols.append(extra_forces)
    return np.hstack(cols).astype(complex), np.vstack([model.C_internal, model.C_external])


def _dynamic_parts(model: Model, speed_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, Kb, Dm) (n, n): mass, stiffness with the bearings' negative stiffness, damping
    minus the gyroscopic term at ``speed_hz``."""
    kn, _ = bearing_gains(model.kn, model.ki, model.bias_current, model.bearing_constant,
                          model.gap, None)
    M, C, G, K = mechanical_matrices(model)
    return M, K - model.Bf @ np.diag(kn) @ model.Bf.T, C - TWO_PI * speed_hz * G


def _frf_direct(M: np.ndarray, Kb: np.ndarray, Dm: np.ndarray, Bq: np.ndarray, Cy: np.ndarray,
                freqs_hz: np.ndarray, chunk: int = 128) -> np.ndarray:
    """(f, ny, m) Cy (Kb - w^2 M + j w Dm)^-1 Bq by direct solves (eq. 3.20)."""
    w = TWO_PI * np.asarray(freqs_hz, dtype=float)
    out = np.zeros((len(w), Cy.shape[0], Bq.shape[1]), dtype=complex)
    for s in range(0, len(w), chunk):
        ww = w[s:s + chunk, None, None]
        Z = Kb[None] - ww**2 * M[None] + 1j * ww * Dm[None]
        out[s:s + chunk] = Cy @ np.linalg.solve(Z, np.broadcast_to(Bq, (len(ww),) + Bq.shape))
    return out


def energy_basis(model: Model) -> tuple[np.ndarray, np.ndarray] | None:
    """(sq (n,) rad/s, P (n, n)): the mechanical structure's undamped modes (K P = M P sq^2,
    P^T M P = I), speed-independent; None if K is not positive definite (a free body)."""
    import scipy.linalg as sla

    M, _, _, K = mechanical_matrices(model)
    w2, P = sla.eigh(K, M)
    if w2.min() <= 1e-12 * max(float(np.abs(w2).max()), 1.0):
        return None
    return np.sqrt(w2), P


@dataclass
class ModalFRF:
    """The full model's responses at one speed in modal form (:func:`full_modal`):
    ``H(jw) = sum_k X_k / (j w - lam_k)``, ``lam`` (2n,) the mechanical poles (rad/s),
    ``X`` (2n, ny, m) their residues for the inputs of :func:`_frf_inputs` (no actuator).
    ``checked``: None until compared with direct solves, then whether it agreed."""

    speed_hz: float
    lam: np.ndarray
    X: np.ndarray
    checked: bool | None = None

    def __call__(self, freqs_hz: np.ndarray) -> np.ndarray:
        """(f, ny, m) at ``freqs_hz`` (f,) Hz."""
        w = TWO_PI * np.asarray(freqs_hz, dtype=float)
        R = 1.0 / (1j * w[:, None] - self.lam[None])  # (f, 2n)
        nl, ny, m = self.X.shape
        return (R @ self.X.reshape(nl, ny * m)).reshape(len(w), ny, m)


def _modal(M: np.ndarray, Kb: np.ndarray, Dm: np.ndarray, Bq: np.ndarray, Cy: np.ndarray,
           basis: tuple[np.ndarray, np.ndarray], speed_hz: float = 0.0) -> ModalFRF:
    """:func:`_frf_direct` by eigenvectors: the first-order form in the energy coordinates
    ``[S eta; eta']`` (q = P eta, S = diag(sq)) is nearly normal, so its eigenvectors are
    well conditioned; then ``H = C V diag(1 / (j w - lambda)) V^-1 B`` (nothing truncated).
    One O(n^3) decomposition per speed, O(n) per frequency and channel."""
    import scipy.linalg as sla

    sq, P = basis
    n = len(sq)
    A = np.block([[np.zeros((n, n)), np.diag(sq)],
                  [-(P.T @ Kb @ P) / sq[None, :], -(P.T @ Dm @ P)]])
    lam, V = sla.eig(A)
    CV = (Cy @ P / sq[None, :]) @ V[:n]
    WB = np.linalg.solve(V, np.vstack([np.zeros_like(P.T @ Bq), P.T @ Bq]))
    return ModalFRF(float(speed_hz), lam, CV.T[:, :, None] * WB[:, None, :])


def full_modal(model: Model, speed_hz: float = 0.0,
               basis: tuple[np.ndarray, np.ndarray] | None = None) -> ModalFRF | None:
    """The full model's :class:`ModalFRF` at ``speed_hz`` (inputs: current demand, rotor
    force), to evaluate at several frequency sets (:func:`full_frf` ``modal=``) and whose
    ``lam`` are the open-loop poles of :func:`full_plant` with an ideal actuator (a real
    actuator only adds real poles); None if the structure has no :func:`energy_basis`."""
    basis = energy_basis(model) if basis is None else basis
    if basis is None:
        return None
    M, Kb, Dm = _dynamic_parts(model, speed_hz)
    Bq, Cy = _frf_inputs(model, None)
    return _modal(M, Kb, Dm, Bq, Cy, basis, speed_hz)


def full_frf(model: Model, freqs_hz: np.ndarray, speed_hz: float = 0.0,
             extra_forces: np.ndarray | None = None, chunk: int = 128,
             method: str = "auto", basis: tuple[np.ndarray, np.ndarray] | None = None,
             check: int = 8, tol: float = 1e-6, modal: ModalFRF | None = None) -> FRF:
    """Responses of the dynamic stiffness ``K - w^2 M + j w (C - Omega G)`` (eq. 3.20); the
    current inputs go through the model's actuator (:func:`actuator_frf`).

    ``extra_forces`` (n, k) complex: further force patterns (e.g. a rotating unbalance).
    ``method``: ``direct`` (a solve per frequency), ``modal`` (:func:`_modal`, exact to
    rounding) or ``auto``: modal when more than ``check`` frequencies are asked, checked
    against direct solves at ``check`` of them, direct everywhere if they differ by more
    than ``tol`` of the largest |H| there. ``basis``: :func:`energy_basis` (reused across
    speeds; computed if None). ``modal``: :func:`full_modal` of this model at ``speed_hz``
    (reused across frequency sets; only without ``extra_forces``), checked once.
    """
    if method not in ("auto", "modal", "direct"):
        raise ValueError(f"method {method!r}")
    if modal is not None and (extra_forces is not None or modal.speed_hz != speed_hz):
        raise ValueError("modal= is for the same speed and no extra forces")
    M, Kb, Dm = _dynamic_parts(model, speed_hz)
    Bq, Cy = _frf_inputs(model, extra_forces)
    a = len(model.axes)
    freqs_hz = np.asarray(freqs_hz, float)
    out = None
    if method == "modal" or (method == "auto" and len(freqs_hz) > check):
        if modal is None:
            basis = energy_basis(model) if basis is None else basis
            modal = _modal(M, Kb, Dm, Bq, Cy, basis, speed_hz) if basis is not None else None
        if modal is not None and modal.checked is not False:
            out = modal(freqs_hz)
            if method == "auto" and modal.checked is None:
                pick = np.unique(np.linspace(0, len(freqs_hz) - 1, check).astype(int))
                Hd = _frf_direct(M, Kb, Dm, Bq, Cy, freqs_hz[pick], chunk)
                scale = max(float(np.abs(Hd).max()), np.finfo(float).tiny)
                modal.checked = bool(float(np.abs(out[pick] - Hd).max()) <= tol * scale)
                if not modal.checked:
                    out = None
    if out is None:
        out = _frf_direct(M, Kb, Dm, Bq, Cy, freqs_hz, chunk)
    out[:, :, :a] *= actuator_frf(model, freqs_hz)[:, None, None]  # demand -> current
    r = FRF(freqs_hz, out[:, :a, :a], out[:, a:, :a], out[:, :a, a:2 * a],
            out[:, a:, a:2 * a])
    if extra_forces is not None:
        r.rel_w, r.abs_w = out[:, :a, 2 * a:], out[:, a:, 2 * a:]
    return r


def synchronous_frf(model: Model, speeds_hz: np.ndarray, extra_forces: np.ndarray,
                    chunk: int = 16) -> FRF:
    """:class:`FRF` at frequency = speed for each of ``speeds_hz`` (k,) (the synchronous
    response: each point its own speed's gyroscopic matrix), by batched direct solves.
    ``chunk``: speeds per batch; small, so that the batch's (chunk, n, n) complex temporaries
    reuse the heap instead of being mapped fresh (and page-faulted) each time (at 128 speeds
    and n = 100 a first call cost 6x the solves themselves; the results do not depend on it)."""
    speeds_hz = np.asarray(speeds_hz, float)
    M, C, G, K = mechanical_matrices(model)
    _, Kb, _ = _dynamic_parts(model, 0.0)
    Bq, Cy = _frf_inputs(model, extra_forces)
    a = len(model.axes)
    w = TWO_PI * speeds_hz
    out = np.zeros((len(w), Cy.shape[0], Bq.shape[1]), dtype=complex)
    for s in range(0, len(w), chunk):
        ww = w[s:s + chunk, None, None]
        Z = Kb[None] - ww**2 * M[None] + 1j * ww * (C[None] - ww * G[None])
        out[s:s + chunk] = Cy @ np.linalg.solve(Z, np.broadcast_to(Bq, (len(ww),) + Bq.shape))
    out[:, :, :a] *= actuator_frf(model, speeds_hz)[:, None, None]
    return FRF(speeds_hz, out[:, :a, :a], out[:, a:, :a], out[:, :a, a:2 * a],
               out[:, a:, a:2 * a], out[:, :a, 2 * a:], out[:, a:, 2 * a:])


def ss_frf(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, s: np.ndarray
           ) -> np.ndarray:
    """H (f, p, m) = C (s I - A)^-1 B + D at the complex points ``s`` (f,)."""
    s = np.asarray(s, dtype=complex)
    if A.shape[0] == 0:
        return np.broadcast_to(D.astype(complex), (len(s),) + D.shape).copy()
    form = _frf_form(A, B, C)
    if form[0] == "eig":
        _, CV, lam, WB = form
        return np.einsum("ik,fk,kj->fij", CV, 1.0 / (s[:, None] - lam[None]), WB) + D
    return _schur_frf(*form[1:], D, s)


#: the last few :func:`_frf_form` decompositions, by the bytes of (A, B, C): the same system
#: is evaluated on several point sets (the closed loop's norm sweep and its singular values,
#: a discrete controller at every speed's grid), each time by the same decomposition
_FRF_FORMS: dict = {}
_FRF_FORMS_MAX = 6


def _frf_form(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple:
    """The decomposition :func:`ss_frf` evaluates (A, B, C) by (remembered for the last
    :data:`_FRF_FORMS_MAX` systems; the same arithmetic, so the same values bit for bit):
    ("eig", C V, lam, V^-1 B) when the eigenvectors V are well conditioned (cond < 1e8),
    else ("schur", T, Z^H B, C Z) of :func:`_schur_form`."""
    key = matrices_key((A, B, C))
    form = _FRF_FORMS.get(key)
    if form is None:
        lam, V = np.linalg.eig(A)
        if np.linalg.cond(V) < 1e8:
            form = ("eig", C @ V, lam, np.linalg.solve(V, B))
        else:
            form = ("schur",) + _schur_form(A, B, C)
        while len(_FRF_FORMS) >= _FRF_FORMS_MAX:
            _FRF_FORMS.pop(next(iter(_FRF_FORMS)))
        _FRF_FORMS[key] = form
    return form


def _schur_form(A: np.ndarray, B: np.ndarray, C: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T (n, n), Bt = Z^H B (n, m), CZ = C Z (p, n)) of the balanced A's complex Schur form
    A_b = Z T Z^H (:func:`_ss_frf_schur`)."""
    import scipy.linalg as sla

    # balanced first (an exact diagonal similarity, powers of 2): the unitary Schur
    # transformations would otherwise mix rows of very different scale (stiffness and
    # velocity blocks 1e10 apart), and lose what a pivoted solve per point keeps
    Ab, (sc, _) = sla.matrix_balance(np.asarray(A, float), permute=False, separate=True)
    B = np.asarray(B) / sc[:, None]
    C = np.asarray(C) * sc[None, :]
    T, Z = sla.schur(Ab, output="complex")
    return T, Z.conj().T @ B, C @ Z


def _ss_frf_schur(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, s: np.ndarray,
                  block: int = 16) -> np.ndarray:
    """:func:`ss_frf` when the eigenvectors are ill-conditioned: complex Schur form
    A = Z T Z^H once, then one back-substitution of (s I - T) Y = Z^H B for all the points
    at once (backward stable like a solve per point; O(n^2) per point instead of O(n^3)),
    by blocks of ``block`` rows: the coupling to the rows already solved is one matrix
    product per block (BLAS 3), the rows within a block are substituted one by one."""
    return _schur_frf(*_schur_form(A, B, C), D, np.asarray(s, dtype=complex), block)


def _schur_frf(T: np.ndarray, Bt: np.ndarray, CZ: np.ndarray, D: np.ndarray, s: np.ndarray,
               block: int = 16) -> np.ndarray:
    """:func:`_ss_frf_schur` from :func:`_schur_form`'s (T, Bt, CZ) at the points ``s``."""
    n, m = Bt.shape
    f = len(s)
    d = s[None, :] - np.diag(T)[:, None]  # (n, f)
    Y = np.zeros((n, f * m), complex)  # row i: y_i at every point, (f, m) flattened
    for i1 in range(n, 0, -block):
        i0 = max(i1 - block, 0)
        R = np.tile(Bt[i0:i1], f)  # rows i0..i1-1 of the right-hand side, every point
        if i1 < n:
            R += T[i0:i1, i1:] @ Y[i1:]
        for i in range(i1 - 1, i0 - 1, -1):
            acc = R[i - i0] + T[i, i + 1:i1] @ Y[i + 1:i1] if i + 1 < i1 else R[i - i0]
            Y[i] = (acc.reshape(f, m) / d[i][:, None]).ravel()
    H = CZ @ Y  # (p, f m)
    return H.reshape(-1, f, m).transpose(1, 0, 2) + D


# --------------------------------------------------------------------------------------------
# verification of a controller on the full-order model

# ISO 14839-3 zone limits on the sensitivity peak (A < 3 = 9.5 dB, B < 4 = 12 dB, C < 5 = 14 dB)
ISO_ZONES = (("A", 3.0), ("B", 4.0), ("C", 5.0))


def iso_zone(peak: float) -> str:
    """ISO 14839-3 zone of a sensitivity peak (magnitude, not dB)."""
    for zone, lim in ISO_ZONES:
        if peak < lim:
            return zone
    return "D"


def closed_loop_matrix(pl: Plant, Ak: np.ndarray, Bk: np.ndarray, Ck: np.ndarray,
                       Dk: np.ndarray) -> np.ndarray:
    """State matrix of plant + continuous controller ``u = K y``, states [x; xk]:
    python-control's ``feedback(G, K, sign=+1)`` (:func:`rotorcli.control.ss.feedback_matrix`,
    the same arithmetic without importing python-control; the sign convention:
    :mod:`rotorcli.control.interop`), i.e. [[A + Bu Dk Crel, Bu Ck], [Bk Crel, Ak]]."""
    from .ss import FEEDBACK_SIGN, feedback_matrix

    a = pl.Bu.shape[1]
    nk = np.asarray(Ak).shape[0] if np.ndim(Ak) == 2 else 0
    f = np.asarray
    return feedback_matrix(f(pl.A, float), f(pl.Bu, float), f(pl.Crel, float), np.zeros((a, a)),
                           np.reshape(f(Ak, float), (nk, nk)), np.reshape(f(Bk, float), (nk, a)),
                           np.reshape(f(Ck, float), (a, nk)), np.reshape(f(Dk, float), (a, a)),
                           sign=FEEDBACK_SIGN)


def plant_zoh(pl: Plant, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ap (N, N), Bp (N, a)): the plant's exact zero-order-hold discretisation at ``dt`` s,
    expm([[A, Bu], [0, 0]] dt) (:func:`rotorcli.control.ss.zoh`)."""
    from .ss import zoh

    return zoh(np.asarray(pl.A, float), np.asarray(pl.Bu, float), dt)


def digital_loop_matrix(pl: Plant, dt: float, Ad: np.ndarray, Bd: np.ndarray, Cd: np.ndarray,
                        Dd: np.ndarray, zoh: tuple[np.ndarray, np.ndarray] | None = None
                        ) -> np.ndarray:
    """Sampled loop: plant discretised exactly with a zero-order hold at ``dt``; controller
    ``v_k = Kd(y_k)``; one sample of computation delay ``u_{k+1} = v_k``.
    States [x; xk; u] (N + nk + a). ``zoh``: :func:`plant_zoh` of ``pl`` at ``dt`` if
    already computed."""
    N, a = pl.n, pl.Bu.shape[1]
    Ap, Bp = plant_zoh(pl, dt) if zoh is None else zoh
    nk = Ad.shape[0]
    return np.block([
        [Ap, np.zeros((N, nk)), Bp],
        [Bd @ pl.Crel, Ad, np.zeros((nk, a))],
        [Dd @ pl.Crel, Cd, np.zeros((a, a))]])


def loop_poles(pl: Plant, dt: float, Kc: tuple, Kd: tuple,
               zoh: tuple[np.ndarray, np.ndarray] | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """The loop's poles at one speed: the continuous closed loop with ``Kc`` = (A, B, C, D)
    (1/s, (n,)) and the sampled loop with ``Kd`` = (A, B, C, D) at period ``dt`` s (z,
    (n,)). The loop is stable when every Re lambda < 0 and every |z| < 1. ``zoh``:
    :func:`plant_zoh` of ``pl`` at ``dt`` if already computed."""
    lam = np.linalg.eigvals(closed_loop_matrix(pl, *Kc))
    zd = np.linalg.eigvals(digital_loop_matrix(pl, dt, *Kd, zoh=zoh))
    return lam, zd


def matrices_key(matrices) -> tuple:
    """A cache key for a set of arrays (a controller's A, B, C, D; a system's A, B, C):
    each one's shape, dtype and bytes."""
    return tuple((x.shape, x.dtype.str, x.tobytes()) for x in map(np.asarray, matrices))


#: kinds of :class:`PlantData` entries (:func:`of_kinds`): a kind's name, or a (kind, speed Hz)
#: pair for that kind's entries at one speed
Kinds = tuple[str | tuple[str, float], ...]


class PlantData:
    """The controller-independent parts of the verification of controllers on ``model``,
    each computed once (on first use, or ahead by :meth:`warm`, e.g. while the H-inf
    synthesis runs in its child process) and reused by every controller verified on the
    same model (the relaxation retries of `rotor synth hinf`, the loop curves, the rotor
    mode shift). Each entry is exactly what the function named returns for the same
    arguments, so the results are the same bit for bit (one difference: a modal FRF shared
    this way is checked against direct solves by :func:`full_frf` once, on the first
    frequency grid it serves, not again on each later one). ``model`` must not change while
    this is in use.

    Entries: :meth:`plant` (:func:`full_plant`), :meth:`zoh` (:func:`plant_zoh`),
    :meth:`basis` (:func:`energy_basis`), :meth:`modal` (:func:`full_modal`),
    :meth:`poles` (``eigvals`` of the plant's A), :meth:`eig` (``eig``, with vectors),
    :meth:`synchronous` (:func:`synchronous_frf`); and, per controller, :meth:`closed_poles`
    (the continuous loop's eigenvalues, asked for by the stability test, the closed-loop
    modes and the rotor-mode shift at the design speed), :meth:`digital_poles` (the sampled
    loop's), :meth:`loop_poles` (both) and a caller's own (:meth:`memo`). :meth:`aside`
    computes some of them in a child process while this one does other work (the modal
    FRFs' one check against direct solves then happens on the child's first grid for the
    entries it makes, and on this process's for the others)."""

    def __init__(self, model: Model) -> None:
        self.model = model
        self._cache: dict = {}
        self._aside = None  # (LimitedJob, kinds) of :meth:`aside`

    def _get(self, key: tuple, fn):
        if key not in self._cache:
            pending = self._aside
            if pending is not None and of_kinds(key, pending[1]):
                self._collect()
        if key not in self._cache:
            self._cache[key] = fn()
        return self._cache[key]

    def plant(self, speed_hz: float) -> Plant:
        sp = float(speed_hz)
        return self._get(("plant", sp), lambda: full_plant(self.model, sp))

    def zoh(self, speed_hz: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
        sp = float(speed_hz)
        return self._get(("zoh", sp, float(dt)), lambda: plant_zoh(self.plant(sp), dt))

    def basis(self) -> tuple[np.ndarray, np.ndarray] | None:
        return self._get(("basis",), lambda: energy_basis(self.model))

    def modal(self, speed_hz: float) -> ModalFRF | None:
        sp = float(speed_hz)
        return self._get(("modal", sp), lambda: full_modal(self.model, sp, self.basis()))

    def poles(self, speed_hz: float) -> np.ndarray:
        sp = float(speed_hz)
        return self._get(("poles", sp), lambda: np.linalg.eigvals(self.plant(sp).A))

    def eig(self, speed_hz: float) -> tuple[np.ndarray, np.ndarray]:
        sp = float(speed_hz)
        return self._get(("eig", sp), lambda: np.linalg.eig(self.plant(sp).A))

    def closed_poles(self, speed_hz: float, Kc: tuple) -> np.ndarray:
        """``eigvals`` of :func:`closed_loop_matrix` with ``Kc`` = (A, B, C, D) at
        ``speed_hz`` (remembered per controller, by the bytes of its matrices)."""
        sp = float(speed_hz)
        Kc = tuple(np.asarray(x, float) for x in Kc)
        key = ("closed", sp) + matrices_key(Kc)
        return self._get(key, lambda: np.linalg.eigvals(closed_loop_matrix(self.plant(sp),
                                                                            *Kc)))

    def digital_poles(self, speed_hz: float, dt: float, Kd: tuple) -> np.ndarray:
        """``eigvals`` of :func:`digital_loop_matrix` with ``Kd`` = (A, B, C, D) at
        ``speed_hz`` and period ``dt`` s (remembered per controller, by its matrices)."""
        sp = float(speed_hz)
        Kd = tuple(np.asarray(x, float) for x in Kd)
        key = ("digital", sp, float(dt)) + matrices_key(Kd)
        return self._get(key, lambda: np.linalg.eigvals(digital_loop_matrix(
            self.plant(sp), dt, *Kd, zoh=self.zoh(sp, dt))))

    def loop_poles(self, speed_hz: float, dt: float, Kc: tuple, Kd: tuple
                   ) -> tuple[np.ndarray, np.ndarray]:
        """:func:`loop_poles` at ``speed_hz`` from this data (the same matrices)."""
        zd = self.digital_poles(speed_hz, dt, Kd)
        return self.closed_poles(speed_hz, Kc), zd

    def memo(self, key: tuple, fn):
        """``fn()`` remembered under ``key`` (a tuple whose first item names the kind of
        entry, e.g. a caller's per-controller result; :meth:`aside` can compute it)."""
        return self._get(key, fn)

    def aside(self, calls: list, kinds: Kinds, timeout_s: float = 120.0) -> None:
        """Compute the entries that the callables ``calls`` (each ``fn(data)`` calling
        methods of this data) make, in a forked child process
        (:class:`rotorcli.control.hinf.LimitedJob`), while this process does other work on
        the other core; an entry of one of the ``kinds`` (its key's first item) asked for
        later first takes the child's results (a kind: its key's first item, or a (kind,
        speed) pair: the entries of that kind at that speed, :func:`of_kinds`). They are the
        same computations, so the same values bit for bit. Where the platform cannot fork,
        or the child fails, is stopped or runs out of time, nothing is taken from it: the
        entries are computed here when asked for (a child's error is met again then)."""
        import multiprocessing as mp

        self.drop_aside()
        if "fork" not in mp.get_all_start_methods():
            return
        from .hinf import LimitedJob

        self._aside = (LimitedJob(aside_entries, (self, list(calls)), timeout_s),
                       tuple(kinds))

    def adopt(self, job, kinds: Kinds) -> None:
        """Take the running ``job`` (a :class:`rotorcli.control.hinf.LimitedJob` whose next
        result is a dict of entries of this model, :func:`aside_entries`, e.g. the
        synthesis child's once it has sent its design) as this data's :meth:`aside` child
        for the entries of ``kinds``."""
        self.drop_aside()
        self._aside = (job, tuple(kinds))

    def drop_aside(self) -> None:
        """Stop the :meth:`aside` child, if any, without taking its results."""
        pending, self._aside = self._aside, None
        if pending is not None:
            pending[0].cancel()

    def _collect(self) -> None:
        """Take the :meth:`aside` child's entries (waiting for it), if there is one."""
        pending, self._aside = self._aside, None
        if pending is None:
            return
        try:
            new = pending[0].wait()
        except Exception:  # noqa: BLE001 - computed here instead when asked for
            return
        if new:  # None: the child's work raised (computed here instead)
            self.take(new)

    def take(self, entries: dict) -> None:
        """Entries of this model computed in another process (:func:`aside_entries`: the
        same functions on the same data, so the same values), kept where this data has
        none yet."""
        for key, value in entries.items():
            self._cache.setdefault(key, value)

    def warm_loops(self, speeds_hz: np.ndarray, design_speed_hz: float = 0.0,
                   eig: bool = True) -> None:
        """The controller-independent entries of :func:`loop_curves` at the design speed
        and the ends of ``speeds_hz`` (the open-loop poles) and, if ``eig``, of the
        rotor-mode shift at the design speed (the plant's eigenvectors)."""
        if eig:
            self.eig(design_speed_hz)
        for sp in np.unique([float(design_speed_hz), float(np.min(speeds_hz)),
                             float(np.max(speeds_hz))]):
            self.poles(sp)

    def synchronous(self, speeds_hz: np.ndarray, extra_forces: np.ndarray) -> FRF:
        sp = np.asarray(speeds_hz, float)
        Fu = np.asarray(extra_forces)
        key = ("sync", sp.tobytes(), Fu.tobytes(), Fu.shape, Fu.dtype.str)
        return self._get(key, lambda: synchronous_frf(self.model, sp, Fu))

    def warm(self, speeds_hz: np.ndarray, dt: float, design_speed_hz: float = 0.0,
             unbalance: list[tuple[str, float, float]] | None = None,
             unb_points: int = 151, loops: bool = True, zoh: bool = True) -> None:
        """Compute ahead what :func:`verify_controller` (at ``speeds_hz``, sample time
        ``dt``), :func:`loop_curves` (at the design speed and the range's ends) and the
        rotor-mode shift will ask for, and import the modules the margins need.
        ``loops``: the last two's entries too (:meth:`warm_loops`; False: the caller has
        them computed elsewhere, e.g. in the synthesis child, and gives them to
        :meth:`take`); ``zoh``: the plant's discretisation at every speed (:meth:`zoh`) too
        (False: likewise computed elsewhere)."""
        import scipy.interpolate  # noqa: F401 - frd_margins: splprep/splev
        import scipy.optimize  # noqa: F401 - frd_margins: brentq/minimize_scalar

        speeds_hz = np.asarray(speeds_hz, float)
        for sp in speeds_hz if zoh else ():
            self.zoh(sp, dt)
        for sp in speeds_hz:
            self.modal(sp)
        self.modal(design_speed_hz)
        if loops:
            self.warm_loops(speeds_hz, design_speed_hz)
        Fu, _ = unbalance_pattern(self.model, unbalance)
        us = unbalance_speeds(speeds_hz, unb_points)
        fr = self.synchronous(us, Fu)
        # the open loop's peaks are refined whatever the controller (unbalance_sweep, me = 1)
        ex = peak_refinement(us, unbalance_amplitude(fr.abs_w, us, 1.0).max(axis=1))
        if len(ex):
            self.synchronous(ex, Fu)


def aside_entries(data: PlantData, calls: list, keep: Kinds | None = None
                  ) -> dict:
    """The entries that ``calls`` (each ``fn(data)``) add to ``data`` (run in a child
    process: :meth:`PlantData.aside`'s, or the synthesis child's; the parent
    gives them to :meth:`PlantData.take`); ``keep``: only those of these kinds (their
    key's first item; None: all), so that less is pickled back."""
    before = set(data._cache)
    for fn in calls:
        fn(data)
    return {k: v for k, v in data._cache.items()
            if k not in before and (keep is None or of_kinds(k, keep))}


def of_kinds(key: tuple, kinds: Kinds) -> bool:
    """Whether the :class:`PlantData` entry ``key`` is of one of ``kinds``: a kind (the
    key's first item, e.g. "digital") or a (kind, speed Hz) pair (e.g. ("digital", 25.0):
    that kind's entries at that speed, the key's second item)."""
    return key[0] in kinds or (len(key) > 1 and key[:2] in kinds)


def unbalance_pattern(model: Model, unbalance: list[tuple[str, float, float]] | None
                      ) -> tuple[np.ndarray, str]:
    """(Fu (n, 1) complex force pattern, description) of the rotating unbalance
    [(rotor node, m e kg m, phase deg), ...]; default 1e-4 kg m at the rotor's middle node.
    InputError for a node that is not on the rotor."""
    if not unbalance:
        unbalance = [(model.rotor.nodes[len(model.rotor.nodes) // 2], 1e-4, 0.0)]
    Fu = np.zeros((model.n_dof, 1), complex)
    for node, me, ph in unbalance:
        if node not in model.rotor.nodes:
            raise InputError(f"{node!r} is not a rotor node ({', '.join(model.rotor.nodes)})",
                             field="unbalance")
        c = me * np.exp(1j * np.radians(ph))
        Fu[model.dof(node, "x"), 0] += c
        Fu[model.dof(node, "y"), 0] += -1j * c
    return Fu, ", ".join(f"{me:g} kg m at {node} ({ph:g} deg)" for node, me, ph in unbalance)


def unbalance_speeds(speeds_hz: np.ndarray, unb_points: int = 151) -> np.ndarray:
    """The unbalance sweep's base speeds (Hz) over the verification range (from >= 1 Hz)."""
    smin, smax = float(np.min(speeds_hz)), float(np.max(speeds_hz))
    return np.linspace(max(smin, 1.0), max(smax, 1.0), unb_points)


def digital_frf(Ad: np.ndarray, Bd: np.ndarray, Cd: np.ndarray, Dd: np.ndarray, dt: float,
                freqs_hz: np.ndarray, delay: int = 1) -> np.ndarray:
    """Frequency response (f, a, a) of the implemented controller as seen by the continuous
    plant: ``Kd(e^{jwT}) e^{-jwT delay} (1 - e^{-jwT}) / (jwT)`` (zero-order hold), valid
    below the Nyquist frequency (aliasing neglected)."""
    w = TWO_PI * np.asarray(freqs_hz, float)
    z = np.exp(1j * w * dt)
    H = ss_frf(Ad, Bd, Cd, Dd, z)
    zoh = np.where(w > 0, (1 - np.exp(-1j * w * dt)) / (1j * w * dt + (w == 0)), 1.0)
    return H * (z ** (-delay) * zoh)[:, None, None]


def frd_margins(L: np.ndarray, omega: np.ndarray, stab: bool = True
                ) -> tuple[np.ndarray, ...]:
    """python-control 0.10's ``stability_margins(frd(L, omega), returnall=True)`` for a SISO
    response ``L`` (f,) at increasing ``omega`` (f,) rad/s, the same computation step for step:
    the same interpolating parametric spline (``splprep`` of Re, Im on omega, weights
    1 / (|L| + 0.001), s = 0), the same sign-change brackets, ``brentq`` roots and
    ``minimize_scalar`` searches (so the same results and the same exceptions), but with the
    spline evaluated once per sample grid instead of once per sample.
    Returns (GM, PM, SM, w_180, wc, wstab) as arrays.

    ``stab=False`` skips the stability-margin search (SM and wstab are returned empty): it
    cannot change GM, PM or their frequencies, and it cannot raise either (from a
    two-point bracket, scipy's ``minimize_scalar`` turns a failed bracket into
    ``success=False``; ``bracket``'s other error needs 1000 downhill expansions of a
    function that grows like |w|^3 outside the data)."""
    import scipy.optimize as so
    from scipy.interpolate import splev, splprep

    frd = np.asarray(L, dtype=complex).ravel()
    w = np.array(omega, dtype=float, ndmin=1)
    if w.size < 2:
        raise ValueError("can't smooth with only 1 frequency")
    if frd.shape != w.shape:
        raise TypeError("response and frequency vector sizes differ")
    degree = 3 if w.size > 3 else w.size - 1
    tck, _ = splprep(u=w, x=[frd.real, frd.imag], w=1.0 / (np.abs(frd) + 0.001), s=0.0,
                     k=degree)

    def ev(x: np.ndarray) -> np.ndarray:  # the spline on a grid (f,)
        if not len(x):
            return np.zeros(0, complex)
        re, im = splev(np.asarray(x, float), tck, der=0)
        return np.asarray(re) + 1.0j * np.asarray(im)

    def ev1(x: float) -> complex:  # at one point, as FRD.eval does it
        raw = splev(np.array(x, ndmin=1)[0], tck, der=0)
        out = np.empty(1, complex)
        out[0] = raw[0] + 1.0j * raw[1]
        return out[0]

    def _mod(x):
        return np.abs(ev1(x)) - 1

    def _arg(x):
        return np.angle(-ev1(x))

    def _dstab(x):
        return np.abs(ev1(x) + 1.0)

    Lw = ev(w)
    widx = np.where(np.diff(np.sign(np.angle(-Lw))))[0]
    widx = widx[np.real(Lw[widx]) <= 0]
    w_180 = np.array([so.brentq(_arg, w[i], w[i + 1]) for i in widx])
    w180_resp = ev(w_180)
    widx = np.where(np.diff(np.sign(np.abs(Lw) - 1)))[0]
    wc = np.array([so.brentq(_mod, w[i], w[i + 1]) for i in widx])
    wc_resp = ev(wc)
    widx, = np.where(np.diff(np.sign(np.diff(np.abs(Lw + 1.0)))) > 0) if stab else (
        np.zeros(0, int),)
    wstab = np.array([so.minimize_scalar(_dstab, bracket=(w[i], w[i + 1])).x for i in widx])
    wstab = wstab[(wstab >= w[0]) * (wstab <= w[-1])]
    ws_resp = ev(wstab)
    with np.errstate(all="ignore"):
        GM = 1.0 / np.abs(w180_resp)
    PM = np.remainder(np.angle(wc_resp, deg=True), 360.0) - 180.0
    SM = np.abs(ws_resp + 1.0)
    return GM, PM, SM, w_180, wc, wstab


def loop_margins(L: np.ndarray, freqs_hz: np.ndarray) -> dict:
    """Gain and phase margins of one SISO negative-feedback return ratio L (f,) sampled at
    ``freqs_hz``: python-control's ``stability_margins`` on the FRD data (crossings found
    on its smoothed interpolation of the samples, ``returnall=True``; computed by
    :func:`frd_margins`, the same algorithm with the spline evaluated per grid).

    ``gm_db``: smallest gain increase to instability (-20 log10 |L| at a -180 deg crossing
    with |L| < 1; inf if none); ``gm_lower_db``: the smallest gain decrease (crossings with
    |L| > 1; -inf if none); ``pm_deg``: smallest phase margin at |L| = 1 (inf if none),
    ``phase(L) mod 360 - 180``; ``gm_freq_hz``/``pm_freq_hz``: where.
    """
    import warnings

    L = np.asarray(L, complex)
    f = np.asarray(freqs_hz, float)
    gm, gml, pm = np.inf, -np.inf, np.inf
    f_gm = f_pm = float("nan")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            g, p, _, wpc, wgc, _ = frd_margins(L, TWO_PI * f, stab=False)
    except (RuntimeError, ValueError):  # its root bracketing fails on some sharp peaks
        return _margins_interp(L, f)
    for gk, wk in zip(np.atleast_1d(g), np.atleast_1d(wpc), strict=True):
        if not (np.isfinite(gk) and gk > 0):
            continue
        gdb = 20 * np.log10(gk)
        if 0 < gdb < gm:
            gm, f_gm = float(gdb), float(wk / TWO_PI)
        elif gdb <= 0 and gdb > gml:
            gml = float(gdb)
    for pk, wk in zip(np.atleast_1d(p), np.atleast_1d(wgc), strict=True):
        if np.isfinite(pk) and abs(pk) < abs(pm):
            pm, f_pm = float(pk), float(wk / TWO_PI)
    return {"gm_db": float(gm), "gm_lower_db": float(gml), "pm_deg": float(pm),
            "gm_freq_hz": f_gm, "pm_freq_hz": f_pm}


def _margins_interp(L: np.ndarray, freqs_hz: np.ndarray) -> dict:
    """:func:`loop_margins` by linear interpolation between samples (the fallback when
    python-control's smoothed-FRD root finding fails)."""
    gm, gml, pm = np.inf, -np.inf, np.inf
    f_gm = f_pm = float("nan")
    im, re, mag = L.imag, L.real, np.abs(L)
    for k in range(len(L) - 1):
        if im[k] == 0 or im[k] * im[k + 1] < 0:
            t = 0.0 if im[k] == 0 else im[k] / (im[k] - im[k + 1])
            r = re[k] + t * (re[k + 1] - re[k])
            if r < 0:
                g = -20 * np.log10(abs(r))
                if 0 < g < gm:
                    gm, f_gm = g, freqs_hz[k] + t * (freqs_hz[k + 1] - freqs_hz[k])
                elif g <= 0 and g > gml:
                    gml = g
        if (mag[k] - 1) * (mag[k + 1] - 1) < 0:
            t = (1 - mag[k]) / (mag[k + 1] - mag[k])
            Li = L[k] + t * (L[k + 1] - L[k])
            p = (np.degrees(np.angle(Li)) + 360.0) % 360.0 - 180.0
            if abs(p) < abs(pm):
                pm, f_pm = p, freqs_hz[k] + t * (freqs_hz[k + 1] - freqs_hz[k])
    return {"gm_db": float(gm), "gm_lower_db": float(gml), "pm_deg": float(pm),
            "gm_freq_hz": float(f_gm), "pm_freq_hz": float(f_pm)}


def loop_sensitivity(G: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(S (f, a, a), L (f, a)) of :func:`closed_loop_responses` from the plant's response
    ``G`` = rel_u (f, a, a) and the controller's ``K`` (f, a, a) alone (the margins and
    |S| peaks need no other channel)."""
    S = np.linalg.inv(np.eye(G.shape[1]) - G @ K)
    return S, 1.0 / np.einsum("fii->fi", S) - 1.0


def closed_loop_responses(fr: FRF, K: np.ndarray) -> dict:
    """Closed-loop frequency responses from the full-model FRF ``fr`` and the controller
    response ``K`` (f, a, a) (u = K y_rel):

    ``S`` (f, a, a) output sensitivity (I - G K)^-1; ``L`` (f, a) the return ratio of each
    loop broken at its sensor with the others closed, L_i = 1 / S_ii - 1 (so that
    S_ii = 1 / (1 + L_i), negative-feedback convention); ``rel_u``/``abs_u`` response to a
    current excitation added to the controller output (m/A); ``abs_d`` rotor-force to
    absolute-displacement (m/N); and, if present, ``abs_w`` for the extra force patterns.
    """
    a = fr.rel_u.shape[1]
    eye = np.eye(a)
    S, L = loop_sensitivity(fr.rel_u, K)
    Sin = np.linalg.inv(eye - K @ fr.rel_u)
    out = {"S": S, "L": L,
           "rel_u": fr.rel_u @ Sin, "abs_u": fr.abs_u @ Sin}
    u_d = K @ S @ fr.rel_d
    out["abs_d"] = fr.abs_d + fr.abs_u @ u_d
    out["rel_d"] = S @ fr.rel_d
    if fr.rel_w is not None:
        u_w = K @ S @ fr.rel_w
        out["abs_w"] = fr.abs_w + fr.abs_u @ u_w
        out["rel_w"] = S @ fr.rel_w
    return out


@dataclass
class Verification:
    """Evidence for one controller on the full-order model (shapes: s speeds, a axes,
    e external axes, f frequencies, k unbalance speeds)."""

    speeds_hz: np.ndarray  # (s,)
    max_real_continuous: np.ndarray  # (s,) largest closed-loop Re(lambda), 1/s
    spectral_radius_digital: np.ndarray  # (s,) of the sampled loop with one sample delay
    gm_db: np.ndarray  # (s, a)
    gm_lower_db: np.ndarray  # (s, a)
    pm_deg: np.ndarray  # (s, a)
    sens_peak: np.ndarray  # (s, a) max_f |S_ii|
    sens_peak_hz: np.ndarray  # (s, a)
    design_speed_hz: float
    modes_open_hz: np.ndarray  # lowest open-loop modes at the design speed (Hz, damping)
    modes_open_zeta: np.ndarray
    modes_closed_hz: np.ndarray  # lowest closed-loop (continuous controller) modes
    modes_closed_zeta: np.ndarray
    freqs_hz: np.ndarray  # (f,) response curves at the design speed
    open_abs_d: np.ndarray  # (f, e) |rotor force d1 at axis i -> absolute at external i|, m/N
    closed_abs_d: np.ndarray
    open_rel_u: np.ndarray  # (f, a) |current excitation i -> internal i|, m/A
    closed_rel_u: np.ndarray
    open_abs_u: np.ndarray  # (f, e) |current excitation i -> external i|, m/A
    closed_abs_u: np.ndarray
    unb_speeds_hz: np.ndarray  # (k,)
    unb_open: np.ndarray  # (k, e) amplitude, m
    unb_closed: np.ndarray  # (k, e)
    unb_current: np.ndarray  # (k, a) current demand amplitude, A
    unbalance: str  # description of the unbalance set
    max_zone: str
    reasons: list[str]

    @property
    def stable_continuous(self) -> np.ndarray:
        return self.max_real_continuous < 0

    @property
    def stable_digital(self) -> np.ndarray:
        return self.spectral_radius_digital < 1

    @property
    def verified(self) -> bool:
        return not self.reasons

    @property
    def sens_peak_axis(self) -> np.ndarray:
        """(a,) worst sensitivity peak over the speeds."""
        return self.sens_peak.max(axis=0)

    @property
    def zone(self) -> str:
        return iso_zone(float(self.sens_peak.max()))


def _modes(lam: np.ndarray, count: int = 16, fmin_hz: float = 1.0) -> tuple[np.ndarray,
                                                                            np.ndarray]:
    lam = lam[lam.imag > 0]
    f = np.abs(lam) / TWO_PI
    keep = f >= fmin_hz
    lam, f = lam[keep], f[keep]
    order = np.argsort(f)[:count]
    return f[order], -lam[order].real / np.abs(lam[order])


def _at_speeds(speeds_hz: np.ndarray, idx: np.ndarray) -> str:
    """'every verification speed (0-200 Hz, 9 speeds)' or '0, 25 Hz (2 of 9 speeds)'."""
    n = len(speeds_hz)
    if len(idx) == n and n > 1:
        return (f"every verification speed ({float(speeds_hz.min()):g}-"
                f"{float(speeds_hz.max()):g} Hz, {n} speeds)")
    return (", ".join(f"{float(speeds_hz[k]):g}" for k in idx) + " Hz"
            + (f" ({len(idx)} of {n} verification speeds)" if n > 1 else ""))


def verify_controller(model: Model, Kc: tuple, Kd: tuple, dt: float, speeds_hz: np.ndarray,
                      design_speed_hz: float = 0.0, max_zone: str = "C",
                      unbalance: list[tuple[str, float, float]] | None = None,
                      n_freq: int = 700, unb_points: int = 151,
                      progress=None, min_authority: float = 0.05,
                      data: PlantData | None = None) -> Verification:
    """Check controller ``Kc`` = (A, B, C, D) (continuous, u [A] = K y_rel [m]) and its
    discrete form ``Kd`` (sample time ``dt`` s) on the full model at every speed in
    ``speeds_hz``: closed-loop stability (continuous; sampled with a zero-order hold and one
    sample of delay), per-axis gain/phase margins and sensitivity peaks of the implemented
    (digital) loop, ISO 14839-3 zone; at the design speed the responses of Figures 7.7/7.20;
    the synchronous response to the rotating unbalance ``unbalance`` = [(rotor node, m e
    kg m, phase deg), ...] (default 1e-4 kg m at the rotor's middle node) over the speed
    range, open loop against closed loop.

    ``min_authority``: the verification fails when the controller has no authority, i.e.
    |S - 1| < min_authority at every frequency, speed and axis (the loop changes nothing)
    and the closed-loop unbalance peak is above (1 - min_authority) x the open-loop one;
    0 disables the check. ``data``: a :class:`PlantData` of ``model`` to reuse (one is made
    if None)."""
    data = PlantData(model) if data is None else data
    Ak, Bk, Ck, Dk = (np.asarray(x, float) for x in Kc)
    Ad, Bd, Cd, Dd = (np.asarray(x, float) for x in Kd)
    speeds_hz = np.asarray(speeds_hz, float)
    a, e = len(model.axes), len(model.external_axes)
    fnyq = 0.5 / dt
    reasons: list[str] = []
    s_n = len(speeds_hz)
    maxre, rho = np.zeros(s_n), np.zeros(s_n)
    gm, gml, pm = (np.zeros((s_n, a)) for _ in range(3))
    peak, peak_f = np.zeros((s_n, a)), np.zeros((s_n, a))
    base = np.logspace(0, np.log10(0.98 * fnyq), n_freq)
    s_dev = 0.0  # max |S_ii - 1| over speeds, axes, frequencies
    z_all: list[complex] = []  # the sampled loop's largest pole per speed
    basis = data.basis()  # speed-independent: one decomposition for every speed
    for i, sp in enumerate(speeds_hz):
        if progress:
            progress("verify", i, s_n)
        pl = data.plant(sp)
        lam = data.closed_poles(sp, (Ak, Bk, Ck, Dk))
        maxre[i] = lam.real.max()
        mod = data.modal(sp)  # its poles are the open-loop ones
        lam_ol = mod.lam if mod is not None else np.linalg.eigvals(pl.A)
        extra = np.abs(np.concatenate([lam.imag, lam_ol.imag])) / TWO_PI
        f = np.unique(np.concatenate([base, extra[(extra > 1) & (extra < 0.98 * fnyq)]]))
        fr = full_frf(model, f, float(sp), basis=basis, modal=mod)
        K = digital_frf(Ad, Bd, Cd, Dd, dt, f)
        S, L = loop_sensitivity(fr.rel_u, K)
        Sc = np.einsum("fii->fi", S)
        s_dev = max(s_dev, float(np.abs(Sc - 1).max()))
        Sd = np.abs(Sc)
        for j in range(a):
            mg = loop_margins(L[:, j], f)
            gm[i, j], gml[i, j], pm[i, j] = mg["gm_db"], mg["gm_lower_db"], mg["pm_deg"]
            k = int(np.argmax(Sd[:, j]))
            peak[i, j], peak_f[i, j] = Sd[k, j], f[k]
    zones = "ABCD"
    if max_zone not in zones:
        raise ValueError(f"max_zone {max_zone!r}")
    # design speed: modes and response curves
    pl = data.plant(design_speed_hz)
    mod = data.modal(design_speed_hz)
    fo, zo = _modes(mod.lam if mod is not None else np.linalg.eigvals(pl.A))
    fc, zc = _modes(data.closed_poles(design_speed_hz, (Ak, Bk, Ck, Dk)))
    f = np.unique(np.concatenate([np.linspace(1.0, 200.0, 800), fo[fo < 200], fc[fc < 200]]))
    fr = full_frf(model, f, float(design_speed_hz), basis=basis, modal=mod)
    cl = closed_loop_responses(fr, digital_frf(Ad, Bd, Cd, Dd, dt, f))
    diag = np.arange(min(a, e))
    # unbalance over speed
    Fu, unb_desc = unbalance_pattern(model, unbalance)
    us, uo, uc, ucur = unbalance_sweep(model, Fu, 1.0, Ad, Bd, Cd, Dd, dt,
                                       unbalance_speeds(speeds_hz, unb_points), data=data)
    # the sampled loop last: perhaps computed aside (PlantData.aside), meanwhile the rest
    for i, sp in enumerate(speeds_hz):
        zd = data.digital_poles(sp, dt, (Ad, Bd, Cd, Dd))
        rho[i] = np.abs(zd).max()
        z_all.append(complex(zd[np.argmax(np.abs(zd))]))
    # one reason per failure kind, naming the speeds where it holds (not one per speed)
    bad_c = np.nonzero(maxre >= 0)[0]
    if len(bad_c):
        lo, hi = float(maxre[bad_c].min()), float(maxre[bad_c].max())
        reasons.append(f"continuous closed loop unstable at {_at_speeds(speeds_hz, bad_c)}: "
                       f"max Re lambda = {lo:.4g}" + (f" to {hi:.4g}" if hi > lo * (1 + 1e-3)
                                                      else "") + " 1/s")
    bad_d = np.nonzero(rho >= 1)[0]
    if len(bad_d):
        i = int(bad_d[np.argmax(rho[bad_d])])
        z_worst = z_all[i]
        fz = abs(np.angle(z_worst)) / (TWO_PI * dt)
        why = ("at the Nyquist frequency: a sample-to-sample alternation the controller's "
               "own gain at high frequency drives" if fz > 0.9 * fnyq else
               "the continuous loop is stable there, so the sampling (zero-order hold) "
               "and the one sample of delay, a phase lag of "
               f"{360 * fz * 1.5 * dt:.0f} deg at that frequency, cause it"
               if maxre[i] < 0 else "the continuous loop is unstable too")
        reasons.append(f"sampled loop (ZOH, dt = {dt:g} s, one sample delay) unstable at "
                       f"{_at_speeds(speeds_hz, bad_d)}: largest spectral radius "
                       f"{rho[i]:.6f} (at {speeds_hz[i]:g} Hz), pole z = "
                       f"{abs(z_worst):.6f} at {np.degrees(np.angle(z_worst)):.2f} deg, a "
                       f"{fz:.1f} Hz mode growing at {np.log(abs(z_worst)) / dt:.4g} 1/s "
                       f"(Nyquist {fnyq:g} Hz); {why}")
    for j, ax in enumerate(model.axes):
        z = iso_zone(float(peak[:, j].max()))
        if zones.index(z) > zones.index(max_zone):
            reasons.append(f"axis {ax}: sensitivity peak {peak[:, j].max():.3g} "
                           f"({20 * np.log10(peak[:, j].max()):.1f} dB) is ISO 14839-3 zone "
                           f"{z}, worse than the accepted zone {max_zone}")
    if progress:
        progress("verify", s_n, s_n)
    uo_pk, uc_pk = float(uo.max()), float(uc.max())
    if min_authority > 0 and s_dev < min_authority and uc_pk > (1 - min_authority) * uo_pk:
        reasons.append(
            f"the controller has no authority on this plant: |S - 1| <= {s_dev:.3g} at every "
            f"frequency, speed and axis (|S| essentially 1) and the unbalance response peak "
            f"is {1e6 * uc_pk:.4g} um closed loop against {1e6 * uo_pk:.4g} um open loop "
            f"(ratio {uc_pk / uo_pk:.3f}); its weights or gains do not fit this plant")
    return Verification(
        speeds_hz=speeds_hz, max_real_continuous=maxre, spectral_radius_digital=rho,
        gm_db=gm, gm_lower_db=gml, pm_deg=pm, sens_peak=peak, sens_peak_hz=peak_f,
        design_speed_hz=float(design_speed_hz), modes_open_hz=fo, modes_open_zeta=zo,
        modes_closed_hz=fc, modes_closed_zeta=zc, freqs_hz=f,
        open_abs_d=np.abs(fr.abs_d[:, diag, diag]), closed_abs_d=np.abs(cl["abs_d"][:, diag,
                                                                                    diag]),
        open_rel_u=np.abs(np.einsum("fii->fi", fr.rel_u)),
        closed_rel_u=np.abs(np.einsum("fii->fi", cl["rel_u"])),
        open_abs_u=np.abs(fr.abs_u[:, diag, diag]),
        closed_abs_u=np.abs(cl["abs_u"][:, diag, diag]),
        unb_speeds_hz=us, unb_open=uo, unb_closed=uc, unb_current=ucur, unbalance=unb_desc,
        max_zone=max_zone, reasons=reasons)


def unbalance_sweep(model: Model, Fu: np.ndarray, me: float, Ad: np.ndarray, Bd: np.ndarray,
                    Cd: np.ndarray, Dd: np.ndarray, dt: float, speeds_hz: np.ndarray,
                    refine: int = 24, data: PlantData | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Synchronous response amplitude (m) at the external sensors to the unbalance force
    pattern ``Fu`` (n, 1) (per kg m per (rad/s)^2) x ``me`` Omega^2, open and closed loop
    (digital controller), on ``speeds_hz`` refined around every local maximum (the peaks
    are sharp: ~1 % damping). Returns (speeds (k,), open (k, e), closed (k, e), current
    demand amplitude (k, a) A). ``data``: a :class:`PlantData` of ``model`` whose
    synchronous responses at ``speeds_hz`` and at the open loop's refinement speeds are
    reused (:meth:`PlantData.warm` computes them ahead; the closed loop's are computed
    here). Every response is pointwise in the speed, so computing the two refinements
    apart gives the same values as computing them together."""

    def at(sp: np.ndarray, cached: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(open (k, e), closed (k, e), current (k, a)) at the speeds ``sp`` (k,);
        ``cached``: the synchronous responses from ``data``."""
        if not len(sp):
            return (np.zeros((0, len(model.external_axes))),) * 2 + (
                np.zeros((0, len(model.axes))),)
        fr1 = data.synchronous(sp, Fu) if cached else synchronous_frf(model, sp, Fu)
        K1 = digital_frf(Ad, Bd, Cd, Dd, dt, sp)
        c1 = closed_loop_responses(fr1, K1)
        return (unbalance_amplitude(fr1.abs_w, sp, me), unbalance_amplitude(c1["abs_w"], sp, me),
                unbalance_amplitude(K1 @ c1["rel_w"], sp, me))

    sp = np.asarray(speeds_hz, float)
    cached = data is not None
    res = at(sp, cached=cached)
    ex0, ex1 = (peak_refinement(sp, res[curve].max(axis=1), refine) for curve in (0, 1))
    ex = np.concatenate([ex0, ex1])
    res2 = tuple(np.concatenate([x, y]) for x, y in zip(at(ex0, cached=cached), at(ex1),
                                                         strict=True))
    sp = np.concatenate([sp, ex])
    order = np.argsort(sp)
    return (sp[order],) + tuple(np.concatenate([x, y])[order] for x, y in zip(res, res2,
                                                                              strict=True))


def unbalance_amplitude(abs_w: np.ndarray, speeds_hz: np.ndarray, me: float) -> np.ndarray:
    """(k, c) amplitude of the synchronous response ``abs_w`` (k, c, >= 1) (per kg m per
    (rad/s)^2, first pattern; c channels: displacements in m, or current demands in A) to
    the unbalance ``me`` kg m at ``speeds_hz`` (k,)."""
    return (me * (TWO_PI * speeds_hz) ** 2)[:, None] * np.abs(abs_w[:, :, 0])


def peak_refinement(speeds_hz: np.ndarray, y: np.ndarray, refine: int = 24) -> np.ndarray:
    """The speeds :func:`unbalance_sweep` adds to ``speeds_hz`` (k,) around every local
    maximum of ``y`` (k,): ``refine`` interior points between its two neighbours, Hz."""
    extra: list[float] = []
    for k in range(1, len(speeds_hz) - 1):
        if y[k] >= y[k - 1] and y[k] >= y[k + 1]:
            extra.extend(np.linspace(speeds_hz[k - 1], speeds_hz[k + 1], refine + 2)[1:-1])
    return np.asarray(extra, float)


@dataclass
class LoopCurves:
    """Per-axis loop frequency responses of the implemented (digital) loop on the full model
    (shapes: s speeds, f frequencies, a axes), u = +K y:

    ``S`` (s, f, a) complex, S_ii of the output sensitivity (I - G K)^-1; T_ii = 1 - S_ii;
    ``KS`` (s, f, a) complex, (K S)_ii, current demand per unit displacement disturbance at
    the sensor (A/m); ``L`` (s, f, a) complex, the negative-feedback return ratio of each
    loop broken at its sensor with the others closed (S_ii = 1 / (1 + L_i))."""

    speeds_hz: np.ndarray
    freqs_hz: np.ndarray
    S: np.ndarray
    KS: np.ndarray
    L: np.ndarray


def loop_curves(model: Model, Kd: tuple, dt: float, speeds_hz, n_freq: int = 600,
                refine: int = 4, data: PlantData | None = None) -> LoopCurves:
    """:class:`LoopCurves` at each speed of ``speeds_hz`` on one frequency grid (log-spaced
    from 1 Hz to 0.98 x Nyquist plus the open-loop mode frequencies of every speed, refined
    to +-4 % (densest at the mode) around those below 0.06 x Nyquist), then ``refine``
    times bisected where the return ratio jumps by more than 5 % (of 1 + |L|) between
    samples, so that the Nyquist and Bode curves resolve the lightly damped modes.
    ``data``: a :class:`PlantData` of ``model`` to reuse."""
    data = PlantData(model) if data is None else data
    Ad, Bd, Cd, Dd = (np.asarray(x, float) for x in Kd)
    speeds_hz = np.asarray(speeds_hz, float)
    fny = 0.5 / dt
    extra = []
    for sp in speeds_hz:
        extra.append(np.abs(data.poles(sp).imag) / TWO_PI)
    ex = np.concatenate(extra) if extra else np.zeros(0)
    ex = np.unique(np.round(ex[(ex > 1) & (ex < 0.98 * fny)], 3))
    low = ex[ex < 0.06 * fny]  # the lightly damped modes: refined for Bode/Nyquist curves
    dense = (low[:, None] * (1 + 0.04 * np.linspace(-1, 1, 25)[None] ** 3)).ravel()
    f = np.unique(np.concatenate([np.logspace(0, np.log10(0.98 * fny), n_freq), ex,
                                  dense[(dense > 1) & (dense < 0.98 * fny)]]))
    modal = [data.modal(sp) for sp in speeds_hz]  # one per speed

    def curves(fq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        K = digital_frf(Ad, Bd, Cd, Dd, dt, fq)
        S, KS, L = (np.zeros((len(speeds_hz), len(fq), len(model.axes)), complex)
                    for _ in range(3))
        for i, sp in enumerate(speeds_hz):
            Si, L[i] = loop_sensitivity(full_frf(model, fq, float(sp), modal=modal[i]).rel_u,
                                        K)
            S[i] = np.einsum("fii->fi", Si)
            KS[i] = np.einsum("fii->fi", K @ Si)
        return S, KS, L

    S, KS, L = curves(f)
    for _ in range(refine):  # bisect the intervals where the Nyquist curve jumps
        jump = np.abs(np.diff(L, axis=1)) / (1 + np.abs(L[:, 1:]))
        bad = np.nonzero(jump.max(axis=(0, 2)) > 0.05)[0][:400]
        if not len(bad):
            break
        fn = 0.5 * (f[bad] + f[bad + 1])
        S2, KS2, L2 = curves(fn)
        f = np.concatenate([f, fn])
        order = np.argsort(f)
        f = f[order]
        S, KS, L = (np.concatenate([x, y], axis=1)[:, order]
                    for x, y in ((S, S2), (KS, KS2), (L, L2)))
    return LoopCurves(speeds_hz, f, S, KS, L)


@dataclass
class RotorMode:
    """The rotor's first flexible/rigid mode of the coupled, biased, open-loop model (no
    damping, no gyroscopics): frequency ``hz``, mass-normalised shape ``q`` (n,) (q^T M q
    = 1), relative displacement at the bearings ``bearing`` (a,) = Bf^T q and at the
    internal sensors ``sensor`` (a,) = C_internal q, m per sqrt(kg)."""

    hz: float
    q: np.ndarray
    bearing: np.ndarray
    sensor: np.ndarray


def rotor_mode(model: Model) -> RotorMode:
    """:class:`RotorMode`: the lowest mode of (K - Bf kn Bf^T, M) with most of its kinetic
    energy in the rotor (falls back on the lowest mode)."""
    import scipy.linalg as sla

    from ..reduce import mechanical_matrices

    M, _, _, K = mechanical_matrices(model)
    Kb = K - model.Bf @ np.diag(model.kn) @ model.Bf.T
    w2, V = sla.eigh(Kb, M)
    rot = model.rotor.dofs
    pick = 0
    for k in range(len(w2)):
        q = V[:, k]
        mq = M @ q
        if abs(q[rot] @ mq[rot]) > 0.5 * abs(q @ mq):
            pick = k
            break
    q = V[:, pick] / np.sqrt(V[:, pick] @ M @ V[:, pick])
    return RotorMode(float(np.sqrt(max(w2[pick], 0.0)) / TWO_PI), q, model.Bf.T @ q,
                     model.C_internal @ q)
