"""Stage `reduce`: a low-order model of the rig, valid over the speed range (Section 6.2).

Three methods, all reducing the *stable mechanical structure* or a fixed operating point and
keeping the magnetic bearings' bias-dependent part (negative stiffness ``kn``, eq. 5.12, and
current gain ``ki``) apart, so that :func:`reduced_state_space` rebuilds the reduced plant for
any rotor speed and any bias current without reducing again:

``second-order`` (default)
    Structure-preserving Galerkin projection ``q = T z`` of
    ``M q'' + (C - Omega G) q' + (K - Bf diag(kn) Bf^T) q = Bf (diag(ki) i + f)``.
    ``T`` = the undamped normal modes of the whole mechanical structure (members, supports and
    active couplings; bearings' negative stiffness off) up to the cut-off, plus the static
    (residual-flexibility) correction vectors ``K^-1 Bf`` of the bearing force inputs,
    M-orthogonalised against the modes and Rayleigh-Ritz diagonalised. Mr, Kr, Cr, Gr and
    Bfr = T^T Bf are constant, so ``A(Omega) = A0 + Omega A1`` holds exactly in reduced
    coordinates. DC gains are exact at every speed and bias: the static response
    ``(K - Bf kn Bf^T)^-1 Bf = K^-1 Bf (I - kn Bf^T K^-1 Bf)^-1`` (Woodbury) lies in
    span(T) for every ``kn``, a Galerkin projection reproduces any solution lying in its
    span, and ``G`` multiplies velocity so it cannot change a DC gain.
    Why the whole structure and not each member: with no active couplings the whole
    structure's modes *are* the members' modes (block-diagonal M and K), and with active
    couplings the whole structure's modes include the coupling springs exactly, whereas
    members' modes would need interface (attachment) vectors at every coupling node as well.
``modal`` (the thesis's method, eq. 6.1-6.17)
    Eigen-decomposition ``A V = V Lambda`` of the full state matrix (eq. 3.21) at one speed
    (``speed_hz``) and the nominal bias; eigenvalues sorted by undamped natural frequency
    ``|lambda| / 2 pi`` (not by Im, so that stiffness-damped, overdamped high modes with
    Im = 0 are not taken for 0 Hz ones); those up to the cut-off kept (and every unstable one);
    steady-state gain corrected through ``D`` (eq. 6.9-6.11); each conjugate pair written as one
    real 2x2 block ``[[a, -s], [s, a]]`` (eq. 6.13-6.15 without the thesis's doubling and
    cropping); left eigenvectors ``Vl^T = Vr^-1`` (eq. 6.16-6.17).
``balanced``
    Square-root balanced truncation of the mechanical structure (bearings off: stable) at one
    speed, with the order equal to the number of full-order eigenvalues below the cut-off, DC
    corrected through ``D``; an unstable or marginal part, if any, is split off (ordered real
    Schur form + Sylvester equation) and kept whole.

The first-order methods keep a force input and a relative-displacement output at each bearing
axis (with their ``D`` terms), so the bias change ``kn(ib) - kn_ref`` is a static feedback
closed around the reduced model; being exact at DC before closing, it stays exact after. Their
speed dependence ``A(Omega) = A_ref + (Omega - Omega_ref) L A1 T`` is a projection (exact
only at the reduction speed).

Units: SI; frequencies and speeds in Hz (Omega = 2 pi speed_hz rad/s); currents in A;
outputs in m. Outputs are ``[internal (relative) sensors; external (absolute rotor) sensors]``.

Error metric (``channel_errors``): for each input/output channel (i, j) the largest error over
the band normalised by that channel's peak in the band, or by ``TRANSFER_FLOOR`` (1e-3) x the
largest peak of all channels if that is larger (:func:`rotorcli.normalise.channel_scale`),
``e_ij = max_f |H_r,ij(f) - H_f,ij(f)| / max(max_f |H_f,ij(f)|, 1e-3 max_kl,f |H_f,kl(f)|)``:
the cross-plane channels at standstill are structurally zero (their computed size is
round-off, 1e-11 .. 1e-9 of the direct peak depending on the BLAS) and must not be divided by
it, while a genuinely wrong small channel still reads at least its error relative to the
largest peak. A pointwise relative error ``|H_r - H_f| / |H_f|`` is also reported, over the
frequencies where ``|H_f|`` is at least 1% of the channel's peak (it is infinite or
meaningless at the anti-resonances), and, with no frequency excluded, for the direct channels
(sensor on the excited axis); both only on the channels above the floor (on the others it
divides round-off by round-off). DC gain errors use the same denominators.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import h5py
import numpy as np
import scipy.linalg as sla

from .artifacts import Artifact, atomic_h5, write_array, write_text
from .errors import CheckFailed, InputError
from .fe.assembly import PHI, THETA, Model, X, Y
from .fe.modal import TWO_PI, state_matrix
from .normalise import TRANSFER_FLOOR, channel_scale, significant

FORMAT = "rotor-reduced"
VERSION = 1
METHODS = ("second-order", "modal", "balanced")

Progress = Callable[[str, int, int], None]


def _noop(stage: str, i: int, n: int) -> None:
    pass


# --------------------------------------------------------------------------------------------
# the reduced model


@dataclass
class Reduced:
    """A reduced model and the pieces to rebuild it for any speed and bias current.

    ``kind`` 'second-order': ``M, C, G, K0`` (r, r), ``Bf`` (r, a), ``Cy`` (ny, r), ``basis``
    (n, r) with ``q ~ basis @ z``; states [z, z'] (2r).
    ``kind`` 'first-order': ``A_ref`` (r, r) at ``speed_ref_hz`` and ``kn_ref``, ``A1`` (r, r)
    per rad/s, ``B`` (r, a) per N of bearing force, ``Cy`` (ny, r), ``Crel`` (a, r) relative
    displacement at the bearing axes, ``Dy`` (ny, a) m/N, ``Drel`` (a, a) m/N; ``basis``
    (2n, r), ``left`` (r, 2n) with ``left @ basis = I`` and x ~ basis @ z; ``G0``
    (ny + a, a) the full model's static gain at ``kn_ref`` (speed-independent), m/N, from
    which the D terms are recomputed at each speed so that DC gains stay exact.
    Bearing data per axis (a,): ``kn`` N/m and ``ki`` N/A at ``bias_current`` A, ``k0``
    N m^2/A^2, ``gap`` m.
    """

    method: str
    kind: str
    cutoff_hz: float
    speed_ref_hz: float
    states_full: int
    axes: list[str]
    external_axes: list[str]
    kn: np.ndarray
    ki: np.ndarray
    bias_current: np.ndarray
    k0: np.ndarray
    gap: np.ndarray
    basis: np.ndarray
    Cy: np.ndarray
    M: np.ndarray | None = None
    C: np.ndarray | None = None
    G: np.ndarray | None = None
    K0: np.ndarray | None = None
    Bf: np.ndarray | None = None
    A_ref: np.ndarray | None = None
    A1: np.ndarray | None = None
    B: np.ndarray | None = None
    Crel: np.ndarray | None = None
    Dy: np.ndarray | None = None
    Drel: np.ndarray | None = None
    kn_ref: np.ndarray | None = None
    G0: np.ndarray | None = None  # first-order: static gain [Cy; Crel] per N at kn_ref, m/N
    left: np.ndarray | None = None
    kept_hz: np.ndarray = field(default_factory=lambda: np.zeros(0))  # kept modes, Hz
    kept_labels: list[str] = field(default_factory=list)  # e.g. 'rotor x 46.9 Hz'
    kept_eigenvalues: np.ndarray | None = None  # modal: complex, rad/s (one per pair, Im >= 0)
    eig_right: np.ndarray | None = None  # modal: (2n, k) complex right eigenvectors, eq. 6.16
    eig_left: np.ndarray | None = None  # modal: (k, 2n) complex Vl^T rows, eq. 6.16
    hsv: np.ndarray | None = None  # balanced: Hankel singular values of the stable part
    n_unstable: int = 0  # first-order: states of the split-off unstable/marginal part
    notes: list[str] = field(default_factory=list)

    @property
    def states(self) -> int:
        return 2 * self.basis.shape[1] if self.kind == "second-order" else self.basis.shape[1]

    @property
    def output_labels(self) -> list[str]:
        return [f"internal_{a}" for a in self.axes] + [f"external_{a}" for a in
                                                       self.external_axes]


def _outputs(model: Model) -> np.ndarray:
    """(ny, n) output rows [internal relative; external absolute], m."""
    return np.vstack([model.C_internal, model.C_external])


def mechanical_matrices(model: Model) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(M, C, G, K) of the mechanical structure: members, supports, active couplings; no
    bearings' negative stiffness. Shapes (n, n); kg, N s/m, kg m^2, N/m."""
    return model.M, model.C + model.C_active, model.G, model.K + model.K_active


def bearing_gains(kn: np.ndarray, ki: np.ndarray, bias: np.ndarray, k0: np.ndarray,
                  gap: np.ndarray, bias_current: float | np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(kn N/m, ki N/A) per axis at ``bias_current`` A (scalar or (a,); None: nominal), eq. 5.12.

    kn = -Ky scales as ib^2 and ki as ib about the nominal values (so that gains given
    directly in the config are honoured); for an axis with nominal bias 0 they come from
    k0 ib^2 / g0^3 and k0 ib / g0^2.
    """
    if bias_current is None:
        return np.asarray(kn, float).copy(), np.asarray(ki, float).copy()
    ib = np.broadcast_to(np.asarray(bias_current, dtype=float), np.shape(kn)).copy()
    if not np.all(np.isfinite(ib)) or np.any(ib < 0):
        raise InputError(f"bias current {bias_current!r} must be finite and >= 0 A",
                         field="bias_current")
    ratio = np.divide(ib, bias, out=np.zeros_like(ib), where=bias > 0)
    kn_new = np.where(bias > 0, kn * ratio**2, k0 * ib**2 / gap**3)
    ki_new = np.where(bias > 0, ki * ratio, k0 * ib / gap**2)
    return kn_new, ki_new


def _gains(red: Reduced, bias_current: float | np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    return bearing_gains(red.kn, red.ki, red.bias_current, red.k0, red.gap, bias_current)


def _inputs(inputs: str) -> str:
    if inputs not in ("current", "force"):
        raise InputError(f"inputs {inputs!r}: expected 'current' or 'force'", field="inputs")
    return inputs


def full_state_space(model: Model, speed_hz: float = 0.0,
                     bias_current: float | np.ndarray | None = None, inputs: str = "current"
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Full-order (A (2n, 2n), B (2n, a), C (ny, 2n), D (ny, a)) at ``speed_hz``, eq. 3.21.

    Inputs: control currents per bearing axis (A, through ki) or, with ``inputs='force'``,
    bearing forces (N, +rotor/-shaft). Outputs: [internal; external] sensors, m.
    """
    _inputs(inputs)
    kn, ki = bearing_gains(model.kn, model.ki, model.bias_current, model.bearing_constant,
                           model.gap, bias_current)
    M, C, G, K = mechanical_matrices(model)
    Kb = K - model.Bf @ np.diag(kn) @ model.Bf.T
    A = state_matrix(M, C - TWO_PI * speed_hz * G, Kb)
    Bq = model.Bf * ki if inputs == "current" else model.Bf
    B = np.vstack([np.zeros_like(Bq), np.linalg.solve(M, Bq)])
    Cy = _outputs(model)
    return A, B, np.hstack([Cy, np.zeros_like(Cy)]), np.zeros((Cy.shape[0], B.shape[1]))


def full_frequency_response(model: Model, freqs_hz: np.ndarray, speed_hz: float = 0.0,
                            bias_current: float | np.ndarray | None = None,
                            inputs: str = "current", chunk: int = 128) -> np.ndarray:
    """H (f, ny, a) of the full model, m/A (or m/N), by direct solves of the second-order
    dynamic stiffness ``K - w^2 M + j w (C - Omega G)`` (eq. 3.20) at each frequency."""
    _inputs(inputs)
    kn, ki = bearing_gains(model.kn, model.ki, model.bias_current, model.bearing_constant,
                           model.gap, bias_current)
    M, C, G, K = mechanical_matrices(model)
    Kb = K - model.Bf @ np.diag(kn) @ model.Bf.T
    D = C - TWO_PI * speed_hz * G
    Bq = model.Bf * ki if inputs == "current" else model.Bf
    Cy = _outputs(model)
    w = TWO_PI * np.asarray(freqs_hz, dtype=float)
    out = np.zeros((len(w), Cy.shape[0], Bq.shape[1]), dtype=complex)
    for s in range(0, len(w), chunk):
        ww = w[s:s + chunk, None, None]
        Z = Kb[None] - ww**2 * M[None] + 1j * ww * D[None]
        X_ = np.linalg.solve(Z, np.broadcast_to(Bq, (len(ww),) + Bq.shape))
        out[s:s + chunk] = Cy @ X_
    return out


def _full_frf_modal(model: Model, freqs_hz: np.ndarray, speed_hz: float, check: int = 24,
                    tol: float = 1e-6) -> tuple[np.ndarray, float]:
    """Full-order H (f, ny, a), m/A, by eigenvectors (eq. 6.4, nothing truncated), fast.

    The state matrix is written in the energy coordinates ``[S eta; eta']`` of the mechanical
    structure's M-orthonormal undamped modes (q = P eta, S = diag(w)), where it is nearly
    normal (skew part [[0, S], [-S, 0]]), so its eigenvectors are well conditioned; then
    ``H = C V diag(1 / (j w - lambda)) V^-1 B``. Checked against direct solves
    (:func:`full_frequency_response`) at ``check`` frequencies; if they differ by more than
    ``tol`` of the largest |H| there, direct solves are used everywhere.
    Returns (H, the discrepancy found at the check points).
    """
    M, C, G, K = mechanical_matrices(model)
    w2, P = sla.eigh(K, M)
    if w2.min() <= 1e-12 * max(float(np.abs(w2).max()), 1.0):
        return full_frequency_response(model, freqs_hz, speed_hz), 0.0
    sq = np.sqrt(w2)
    n = len(sq)
    Kb = K - model.Bf @ np.diag(model.kn) @ model.Bf.T
    A = np.block([[np.zeros((n, n)), np.diag(sq)],
                  [-(P.T @ Kb @ P) / sq[None, :], -(P.T @ (C - TWO_PI * speed_hz * G) @ P)]])
    Bq = P.T @ (model.Bf * model.ki)
    Cq = _outputs(model) @ P / sq[None, :]
    lam, V = sla.eig(A)
    CV = Cq @ V[:n]
    WB = np.linalg.solve(V, np.vstack([np.zeros_like(Bq), Bq]))
    w = TWO_PI * np.asarray(freqs_hz, dtype=float)
    H = np.einsum("ik,fk,kj->fij", CV, 1.0 / (1j * w[:, None] - lam[None]), WB)
    pick = np.unique(np.linspace(0, len(w) - 1, min(check, len(w))).astype(int))
    Hd = full_frequency_response(model, np.asarray(freqs_hz)[pick], speed_hz)
    err = float(np.abs(H[pick] - Hd).max() / max(np.abs(Hd).max(), np.finfo(float).tiny))
    if not err <= tol:
        return full_frequency_response(model, freqs_hz, speed_hz), 0.0
    return H, err


def ss_frequency_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                          freqs_hz: np.ndarray, chunk: int = 256) -> np.ndarray:
    """H (f, ny, nu) = C (j w I - A)^-1 B + D of a state-space model, freqs in Hz."""
    w = TWO_PI * np.asarray(freqs_hz, dtype=float)
    r = A.shape[0]
    out = np.zeros((len(w), C.shape[0], B.shape[1]), dtype=complex)
    eye = np.eye(r)
    for s in range(0, len(w), chunk):
        ww = w[s:s + chunk, None, None]
        Z = 1j * ww * eye[None] - A[None]
        out[s:s + chunk] = C @ np.linalg.solve(Z, np.broadcast_to(B, (len(ww),) + B.shape)) + D
    return out


def reduced_state_space(red: Reduced, speed_hz: float = 0.0,
                        bias_current: float | np.ndarray | None = None, inputs: str = "current"
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A (r, r), B (r, a), C (ny, r), D (ny, a)) of the reduced plant at ``speed_hz`` Hz and
    ``bias_current`` A (None: nominal).

    Inputs: control current per bearing axis, A (``inputs='current'``, force = ki i), or bearing
    force, N (``'force'``). Outputs: [internal (relative) sensors; external sensors], m.
    Second-order: ``K = K0 - Bf diag(kn) Bf^T`` and A from eq. 3.21 with ``C - Omega G``.
    First-order: the bias change ``d = kn - kn_ref`` closed as a static feedback
    F = d y_rel + u around (A_ref + (Omega - Omega_ref) A1, B, [Cy; Crel], [Dy; Drel]).
    """
    _inputs(inputs)
    kn, ki = _gains(red, bias_current)
    scale = ki if inputs == "current" else np.ones_like(ki)
    if red.kind == "second-order":
        assert red.M is not None and red.C is not None and red.G is not None
        assert red.K0 is not None and red.Bf is not None
        K = red.K0 - red.Bf @ np.diag(kn) @ red.Bf.T
        A = state_matrix(red.M, red.C - TWO_PI * speed_hz * red.G, K)
        Bq = red.Bf * scale
        B = np.vstack([np.zeros_like(Bq), np.linalg.solve(red.M, Bq)])
        C = np.hstack([red.Cy, np.zeros_like(red.Cy)])
        return A, B, C, np.zeros((C.shape[0], B.shape[1]))
    assert red.A_ref is not None and red.A1 is not None and red.B is not None
    assert red.Crel is not None and red.Dy is not None and red.Drel is not None
    assert red.kn_ref is not None
    A = red.A_ref + TWO_PI * (speed_hz - red.speed_ref_hz) * red.A1
    Dy, Drel = red.Dy, red.Drel
    if red.G0 is not None and speed_hz != red.speed_ref_hz:
        # the static gain does not depend on speed (G multiplies velocity): keep it exact
        ny = red.Cy.shape[0]
        try:
            Dall = red.G0 - np.vstack([red.Cy, red.Crel]) @ np.linalg.solve(-A, red.B)
            Dy, Drel = Dall[:ny], Dall[ny:]
        except np.linalg.LinAlgError:
            pass
    d = np.diag(kn - red.kn_ref)
    S = np.linalg.inv(np.eye(len(kn)) - d @ Drel)
    A = A + red.B @ S @ d @ red.Crel
    B = red.B @ S
    C = red.Cy + Dy @ S @ d @ red.Crel
    D = Dy @ S
    return A, B * scale, C, D * scale


# --------------------------------------------------------------------------------------------
# methods


def _member_plane_labels(model: Model, shapes: np.ndarray, freqs_hz: np.ndarray) -> list[str]:
    """'member plane f Hz' of each real mode shape column (n, k), by kinetic energy."""
    labels = []
    idx = np.arange(model.n_dof)
    xz = (idx % 4 == X) | (idx % 4 == PHI)
    yz = (idx % 4 == Y) | (idx % 4 == THETA)
    for k in range(shapes.shape[1]):
        v = shapes[:, k]
        e = np.abs(v.conj() * (model.M @ v))
        share = [float(e[mb.dofs].sum()) for mb in model.members]
        mb = model.members[int(np.argmax(share))].name
        ex, ey = float(e[xz].sum()), float(e[yz].sum())
        plane = "x" if ex > 0.95 * (ex + ey) else "y" if ey > 0.95 * (ex + ey) else "xy"
        labels.append(f"{mb} {plane} {freqs_hz[k]:.1f} Hz")
    return labels


def _check_inputs(model: Model) -> None:
    if model.Bf.shape[1] == 0:
        raise InputError("the model has no magnetic bearing axes, so no inputs to reduce for")
    if _outputs(model).shape[0] == 0:
        raise InputError("the model has no sensors, so no outputs to reduce for")


def _check_cutoff(cutoff_hz: float, freqs_hz: np.ndarray, what: str) -> None:
    if not np.isfinite(cutoff_hz) or cutoff_hz <= 0:
        raise InputError(f"{cutoff_hz!r} Hz must be a positive number", field="--cutoff-hz")
    lo, hi = float(freqs_hz.min()), float(freqs_hz.max())
    if cutoff_hz < lo:
        raise InputError(f"{cutoff_hz:g} Hz is below the first mode of the {what} "
                         f"({lo:.4g} Hz): nothing would be kept", field="--cutoff-hz")
    if cutoff_hz >= hi:
        raise InputError(f"{cutoff_hz:g} Hz is above every mode of the {what} (highest "
                         f"{hi:.4g} Hz): nothing would be truncated", field="--cutoff-hz")


def _base(model: Model, method: str, kind: str, cutoff_hz: float, speed_hz: float,
          basis: np.ndarray, Cy: np.ndarray) -> Reduced:
    return Reduced(
        method=method, kind=kind, cutoff_hz=float(cutoff_hz), speed_ref_hz=float(speed_hz),
        states_full=2 * model.n_dof, axes=list(model.axes),
        external_axes=list(model.external_axes), kn=model.kn.copy(), ki=model.ki.copy(),
        bias_current=model.bias_current.copy(), k0=model.bearing_constant.copy(),
        gap=model.gap.copy(), basis=basis, Cy=Cy)


def reduce_second_order(model: Model, cutoff_hz: float = 1000.0,
                        gyro_correction: bool = False) -> Reduced:
    """Structure-preserving reduction on the undamped modes of the mechanical structure up to
    ``cutoff_hz`` plus the static correction vectors K^-1 Bf (see the module docstring).

    ``gyro_correction`` adds K^-1 G K^-1 Bf, the static response to the gyroscopic force of
    the static deflection (the next Krylov vectors of the speed term): it improves the small
    cross-plane (x -> y) channels that only gyroscopics excite, at the cost of 2 a more states.
    """
    _check_inputs(model)
    M, C, G, K = mechanical_matrices(model)
    w2, phi = sla.eigh(K, M)
    scale = max(float(np.abs(w2).max()), 1.0)
    if w2.min() <= 1e-12 * scale:
        raise InputError(
            "the mechanical structure without the bearings has a rigid-body or unstable mode "
            f"(lowest w^2 = {w2.min():.3g} (rad/s)^2); the second-order method needs it "
            "supported; use --method modal", field="--method")
    f = np.sqrt(w2) / TWO_PI
    _check_cutoff(cutoff_hz, f, "mechanical structure (bearings off)")
    keep = f <= cutoff_hz
    P = phi[:, keep]
    R = np.linalg.solve(K, model.Bf)
    if gyro_correction and np.any(G):
        R = np.hstack([R, np.linalg.solve(K, G @ R)])
    R = R - P @ (P.T @ (M @ R))  # residual flexibility: M-orthogonal to the kept modes
    R = R / np.sqrt(np.maximum(np.einsum("ij,ij->j", R, M @ R), np.finfo(float).tiny))
    mr = R.T @ M @ R
    s, U = np.linalg.eigh((mr + mr.T) / 2)
    good = s > 1e-10 * s.max()
    R = R @ (U[:, good] / np.sqrt(s[good]))  # M-orthonormal, rank-checked
    Rk = R.T @ K @ R
    w2r, Q = sla.eigh((Rk + Rk.T) / 2)  # Rayleigh-Ritz of the residual part
    T = np.hstack([P, R @ Q])
    red = _base(model, "second-order", "second-order", cutoff_hz, 0.0, T, _outputs(model) @ T)
    red.M = T.T @ M @ T
    red.C = T.T @ C @ T
    red.G = T.T @ G @ T
    red.K0 = T.T @ K @ T
    red.Bf = T.T @ model.Bf
    red.kept_hz = f[keep]
    red.kept_labels = _member_plane_labels(model, P, f[keep])
    red.notes.append(
        f"{int(keep.sum())} undamped modes of the mechanical structure <= {cutoff_hz:g} Hz "
        f"+ {R.shape[1]} static correction vectors"
        + (" (with gyroscopic ones)" if gyro_correction else "") + " (Ritz frequencies "
        + ", ".join(f"{np.sqrt(max(x, 0)) / TWO_PI:.0f}" for x in w2r) + " Hz)")
    return red


def _first_order_full(model: Model, speed_hz: float, kn_ref: np.ndarray):
    """A (2n, 2n), A1 = dA/dOmega, B (2n, a) per N, Call = [Cy; Bf^T] padded (ny + a, 2n),
    and the static gain G0 = Call (-A^-1) B (ny + a, a), m/N."""
    M, C, G, K = mechanical_matrices(model)
    Kb = K - model.Bf @ np.diag(kn_ref) @ model.Bf.T
    A = state_matrix(M, C - TWO_PI * speed_hz * G, Kb)
    n = M.shape[0]
    A1 = np.zeros_like(A)
    A1[n:, n:] = np.linalg.solve(M, G)
    B = np.vstack([np.zeros_like(model.Bf), np.linalg.solve(M, model.Bf)])
    rows = np.vstack([_outputs(model), model.Bf.T])
    Call = np.hstack([rows, np.zeros_like(rows)])
    try:
        G0 = rows @ np.linalg.solve(Kb, model.Bf)
    except np.linalg.LinAlgError:
        G0 = None
    return A, A1, B, Call, G0


def _set_first_order(red: Reduced, model: Model, Ar, A1r, Br, Cr, G0, kn_ref) -> None:
    """Split the reduced (Ar, Br, Cr) into the stored pieces with the D-term of eq. 6.11."""
    ny = _outputs(model).shape[0]
    if G0 is None:
        D = np.zeros((Cr.shape[0], Br.shape[1]))
        red.notes.append("full model singular at DC: no steady-state (D) correction")
    else:
        try:
            D = G0 - Cr @ np.linalg.solve(-Ar, Br)  # eq. 6.11: D^ = D - C Vh Lh^-1 Bh
        except np.linalg.LinAlgError:
            D = np.zeros((Cr.shape[0], Br.shape[1]))
            red.notes.append("reduced model singular at DC: no steady-state (D) correction")
    red.A_ref, red.A1, red.B = Ar, A1r, Br
    red.Cy, red.Crel = Cr[:ny], Cr[ny:]
    red.Dy, red.Drel = D[:ny], D[ny:]
    red.kn_ref = np.asarray(kn_ref, dtype=float).copy()
    red.G0 = G0


def _pairs(lam: np.ndarray, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the Im > 0 member of each complex pair and of the real eigenvalues."""
    scale = max(float(np.abs(lam).max()), 1.0)
    return (np.where(lam.imag > tol * scale)[0],
            np.where(np.abs(lam.imag) <= tol * scale)[0])


def reduce_modal(model: Model, cutoff_hz: float = 1000.0, speed_hz: float = 0.0,
                 bias_current: float | np.ndarray | None = None) -> Reduced:
    """The thesis's modal truncation (eq. 6.1-6.17) at ``speed_hz`` and ``bias_current``
    (None: nominal), in real block-diagonal form."""
    _check_inputs(model)
    kn_ref, _ = bearing_gains(model.kn, model.ki, model.bias_current, model.bearing_constant,
                              model.gap, bias_current)
    A, A1, B, Call, G0 = _first_order_full(model, speed_hz, kn_ref)
    lam, V = sla.eig(A)  # eq. 6.2
    W = np.linalg.inv(V)  # eq. 6.16: Vl^T = Vr^-1
    f = np.abs(lam) / TWO_PI
    _check_cutoff(cutoff_hz, f, f"state matrix at {speed_hz:g} Hz")
    cpx, real = _pairs(lam)
    unstable = lam.real > 1e-9 * max(float(np.abs(lam).max()), 1.0)
    sel = [i for i in np.concatenate([cpx, real]) if f[i] <= cutoff_hz or unstable[i]]
    sel = sorted(sel, key=lambda i: (f[i], lam[i].imag))  # eq. 6.5: ascending frequency
    cols, rows, blocks = [], [], []
    cpx_set = set(cpx.tolist())
    for i in sel:
        v, w, lm = V[:, i], W[i], lam[i]
        if i in cpx_set:
            # x = 2 Re(v p), p = (a + j b) / 2  ->  x = v_R a - v_I b, [a; b] = 2 [Re; Im](w x)
            cols += [v.real, -v.imag]
            rows += [2 * w.real, 2 * w.imag]
            blocks.append(np.array([[lm.real, -lm.imag], [lm.imag, lm.real]]))
        else:
            k = np.argmax(np.abs(v))
            ph = v[k] / abs(v[k])
            cols.append((v / ph).real)
            rows.append((w * ph).real)
            blocks.append(np.array([[lm.real]]))
    T, L = np.array(cols).T, np.array(rows)
    Ar = sla.block_diag(*blocks)
    red = _base(model, "modal", "first-order", cutoff_hz, speed_hz, T, np.zeros((0, 0)))
    _set_first_order(red, model, Ar, L @ A1 @ T, L @ B, Call @ T, G0, kn_ref)
    red.left = L
    red.kept_eigenvalues = lam[sel]
    red.kept_hz = f[sel]
    red.eig_right = V[:, sel]
    red.eig_left = W[sel]
    n = model.n_dof
    red.kept_labels = _member_plane_labels(model, V[:n, sel], f[sel])
    red.n_unstable = int(sum(2 if i in cpx_set else 1 for i in sel if unstable[i]))
    if red.n_unstable:
        red.notes.append(f"{red.n_unstable} unstable states at the reference bias, kept")
    return red


def _energy_coordinates(model: Model) -> tuple[np.ndarray, np.ndarray] | None:
    """(Tq (2n, 2n), Tq^-1) with x = [q; q'] = Tq [S eta; eta'], q = P eta over the M-orthonormal
    undamped modes P of the mechanical structure, S = diag(w): coordinates in which the state
    matrix is nearly normal and Gramians are well conditioned. None if K is not definite."""
    M, _, _, K = mechanical_matrices(model)
    w2, P = sla.eigh(K, M)
    if w2.min() <= 1e-12 * max(float(np.abs(w2).max()), 1.0):
        return None
    sq = np.sqrt(w2)
    PM = P.T @ M
    return sla.block_diag(P / sq[None, :], P), sla.block_diag(sq[:, None] * PM, PM)


def _split_stable(A: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Right/left bases (V, W, W V = I) block-diagonalising A into its stable part (first k
    columns, Re lambda < -tol) and the rest: ordered real Schur + Sylvester equation."""
    S, Z, k = sla.schur(A, output="real", sort=lambda x, y=None: (
        (x.real if y is None else x) < -tol))
    if k in (0, A.shape[0]):
        return Z, Z.T, k
    S11, S12, S22 = S[:k, :k], S[:k, k:], S[k:, k:]
    Xs = sla.solve_sylvester(S11, -S22, -S12)
    n = A.shape[0]
    Tm = np.eye(n)
    Tm[:k, k:] = Xs
    Ti = np.eye(n)
    Ti[:k, k:] = -Xs
    return Z @ Tm, Ti @ Z.T, k


def _psd_factor(P: np.ndarray) -> np.ndarray:
    s, U = np.linalg.eigh((P + P.T) / 2)
    return U * np.sqrt(np.clip(s, 0.0, None))


def balanced_truncation(A: np.ndarray, B: np.ndarray, C: np.ndarray, r: int
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Square-root balanced truncation of a stable (A, B, C) to order r: (T (n, r),
    Ti (r, n), Hankel singular values (n,)), reduced A_r = Ti A T."""
    Wc = sla.solve_continuous_lyapunov(A, -B @ B.T)
    Wo = sla.solve_continuous_lyapunov(A.T, -C.T @ C)
    Lc, Lo = _psd_factor(Wc), _psd_factor(Wo)
    U, s, Vt = np.linalg.svd(Lo.T @ Lc)
    r = min(r, int(np.sum(s > 1e-14 * s[0])))
    si = 1.0 / np.sqrt(s[:r])
    T = Lc @ Vt[:r].T * si
    Ti = (si[:, None] * U[:, :r].T) @ Lo.T
    return T, Ti, s


def reduce_balanced(model: Model, cutoff_hz: float = 1000.0, speed_hz: float = 0.0,
                    order: int | None = None) -> Reduced:
    """Balanced truncation of the mechanical structure (bearings off) at ``speed_hz``; the
    order defaults to the number of its eigenvalues up to ``cutoff_hz``."""
    _check_inputs(model)
    kn_ref = np.zeros_like(model.kn)
    A, A1, B, Call, G0 = _first_order_full(model, speed_hz, kn_ref)
    lam = np.linalg.eigvals(A)
    f = np.abs(lam) / TWO_PI
    _check_cutoff(cutoff_hz, f, f"mechanical structure at {speed_hz:g} Hz")
    r = int(np.sum(f <= cutoff_hz)) if order is None else int(order)
    if r < 1 or r >= A.shape[0]:
        raise InputError(f"order {r} must be between 1 and {A.shape[0] - 1}", field="--order")
    tol = 1e-9 * max(float(np.abs(lam).max()), 1.0)
    ec = _energy_coordinates(model)
    Te, Tei = ec if ec is not None else (np.eye(A.shape[0]), np.eye(A.shape[0]))
    V, W, k = _split_stable(Tei @ A @ Te, tol)
    V, W = Te @ V, W @ Tei
    nu = A.shape[0] - k
    red = _base(model, "balanced", "first-order", cutoff_hz, speed_hz, np.zeros((0, 0)),
                np.zeros((0, 0)))
    if nu >= r:
        raise CheckFailed(f"the system at {speed_hz:g} Hz has {nu} unstable or marginal states, "
                          f"not fewer than the order {r}: balanced truncation cannot reduce it")
    Vs, Ws = V[:, :k], W[:k]
    T, Ti, hsv = balanced_truncation(Ws @ A @ Vs, Ws @ B, Call @ Vs, r - nu)
    basis = np.hstack([Vs @ T, V[:, k:]])
    left = np.vstack([Ti @ Ws, W[k:]])
    Ar = left @ A @ basis
    _set_first_order(red, model, Ar, left @ A1 @ basis, left @ B, Call @ basis, G0, kn_ref)
    red.basis, red.left, red.hsv, red.n_unstable = basis, left, hsv, nu
    red.kept_hz = np.sort(np.abs(np.linalg.eigvals(Ar))) / TWO_PI
    if nu:
        red.notes.append(f"{nu} unstable/marginal states split off and kept whole")
    red.notes.append(f"order {basis.shape[1]}; first truncated Hankel singular value "
                     f"{hsv[r - nu] if r - nu < len(hsv) else 0:.3g} of {hsv[0]:.3g}")
    return red


def reduce(model: Model, method: str = "second-order", cutoff_hz: float = 1000.0,
           speed_hz: float = 0.0, gyro_correction: bool = False) -> Reduced:
    """Reduce ``model`` by ``method`` (one of METHODS); ``speed_hz`` for the fixed-speed ones;
    ``gyro_correction`` for second-order only (see :func:`reduce_second_order`)."""
    if method not in METHODS:
        raise InputError(f"{method!r}: expected one of {', '.join(METHODS)}", field="--method")
    if not np.isfinite(speed_hz) or speed_hz < 0:
        raise InputError(f"{speed_hz!r} Hz must be >= 0", field="--speed")
    if method == "second-order":
        return reduce_second_order(model, cutoff_hz, gyro_correction)
    if method == "modal":
        return reduce_modal(model, cutoff_hz, speed_hz)
    return reduce_balanced(model, cutoff_hz, speed_hz)


# --------------------------------------------------------------------------------------------
# validation


def channel_errors(H_full: np.ndarray, H_red: np.ndarray, direct: np.ndarray | None = None
                   ) -> dict[str, np.ndarray]:
    """Error of H_red against H_full, both (f, ny, nu), per channel (ny, nu); see module doc.

    'peak': max_f |dH| / scale, scale = max(channel peak, TRANSFER_FLOOR x the largest peak)
    (:func:`rotorcli.normalise.channel_scale`);
    'pointwise': max_f |dH| / |H_full| over the f where |H_full| >= 1% of the channel peak, on
    the channels of at least TRANSFER_FLOOR x the largest peak (others 0);
    'pointwise_direct': max_f |dH| / |H_full| with no frequency excluded, on the ``direct``
    mask (ny, nu) of channels (others 0), again only where the channel is not negligible;
    'negligible': (ny, nu) bool, the channels below TRANSFER_FLOOR x the largest peak
    (structurally zero, e.g. x -> y at standstill), whose 'peak' error is relative to the floor.
    """
    E = np.abs(H_red - H_full)
    Af = np.abs(H_full)
    peak = Af.max(axis=0)
    own = significant(peak, TRANSFER_FLOOR)
    out = {"peak": E.max(axis=0) / channel_scale(peak, TRANSFER_FLOOR), "negligible": ~own}
    mask = (Af >= 0.01 * peak[None]) & own[None]
    pw = np.where(mask, E / np.where(mask, Af, 1.0), 0.0)
    out["pointwise"] = pw.max(axis=0)
    if direct is not None:
        sel = np.asarray(direct, bool) & own
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(sel[None], E / Af, 0.0)
        out["pointwise_direct"] = np.nan_to_num(d, nan=np.inf).max(axis=0)
    return out


def dc_gain_error(H0_full: np.ndarray, H0_red: np.ndarray) -> float:
    """max over channels of |dH(0)| / scale, H0 (ny, nu), scale = max(|H_full(0)|,
    TRANSFER_FLOOR x the largest |H_full(0)|) (:func:`rotorcli.normalise.channel_scale`)."""
    scale = channel_scale(np.abs(H0_full), TRANSFER_FLOOR)
    return float((np.abs(H0_red - H0_full) / scale).max())


def step_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, t: np.ndarray,
                  u: np.ndarray) -> np.ndarray:
    """Zero-order-hold exact response y (len(t), ny) to the constant input ``u`` (nu,) from
    rest, on the uniform grid ``t`` (s)."""
    dt = float(t[1] - t[0])
    r = A.shape[0]
    aug = np.zeros((r + 1, r + 1))
    aug[:r, :r] = A * dt
    aug[:r, r] = (B @ u) * dt
    E = sla.expm(aug)
    Phi, g = E[:r, :r], E[:r, r]
    x = np.zeros(r)
    X_ = np.zeros((len(t), r))
    for k in range(1, len(t)):
        x = Phi @ x + g
        X_[k] = x
    return X_ @ C.T + (D @ u)[None, :] * (t[:, None] > 0)


@dataclass
class Validation:
    """Evidence that the reduced model matches the full one (Figures 6.3-6.5).

    Errors (s, ny, nu) per validation speed and channel, current inputs; see channel_errors.
    """

    speeds_hz: np.ndarray  # (s,)
    band_hz: float
    err_band: np.ndarray  # (s, ny, nu) peak-normalised (floored), 0..band_hz
    err_cutoff: np.ndarray  # (s, ny, nu) peak-normalised, 0..cutoff
    pw_band: np.ndarray  # (s, ny, nu) pointwise where |H| >= 1% of peak, 0..band_hz
    pw_direct_band: np.ndarray  # (s, ny, nu) pointwise, direct channels, nothing excluded
    dc_error: np.ndarray  # (s,)
    sv_freqs_hz: np.ndarray  # (f,)
    sv_full: np.ndarray  # (s, f) largest singular value, m/A
    sv_red: np.ndarray  # (s, f)
    step_t: np.ndarray  # (t,) s
    step_full: np.ndarray  # (t, 3) rotor absolute, shaft absolute, relative, m
    step_red: np.ndarray  # (t, 3)
    step_axis: str = ""
    step_force_n: float = 1.0
    step_labels: list[str] = field(default_factory=list)
    full_eigenvalues: np.ndarray | None = None  # modal: the kept full-order eigenvalues
    eig_match: float | None = None  # modal: max relative eigenvalue mismatch
    stable: bool = True
    reference_check: float = 0.0  # full FRF by eigenvectors vs direct solves, rel. to peak
    # (s, ny, nu) channels below TRANSFER_FLOOR x the largest peak over 0..band_hz
    negligible: np.ndarray | None = None


def _direct(red: Reduced) -> np.ndarray:
    labels = red.axes + red.external_axes
    return np.array([[lab == ax for ax in red.axes] for lab in labels])


def validation_speeds(speed_min_hz: float, speed_max_hz: float) -> np.ndarray:
    """Omega = min, mid-range and max speed, Hz (duplicates removed)."""
    return np.unique(np.array([speed_min_hz, 0.5 * (speed_min_hz + speed_max_hz),
                               speed_max_hz], dtype=float))


def validate(model: Model, red: Reduced, speeds_hz: np.ndarray, band_hz: float = 200.0,
             n_freq: int = 2001, n_sv: int = 400, step_points: int = 4000,
             progress: Progress = _noop) -> Validation:
    """Frequency responses, singular values, DC gains and step responses, full vs reduced.

    Frequency grids: ``n_freq`` points uniform on [0, band_hz] and on [0, cutoff]; singular
    values on ``n_sv`` log-spaced points from 1 Hz to 3 x cutoff. Step: 1 N force in the first
    bearing axis at the reduction speed, over 10 periods of the lowest kept mode.
    """
    speeds_hz = np.atleast_1d(np.asarray(speeds_hz, dtype=float))
    direct = _direct(red)
    fb = np.linspace(0.0, band_hz, n_freq)
    fc = np.linspace(0.0, red.cutoff_hz, n_freq)
    fsv = np.logspace(0.0, np.log10(3 * red.cutoff_hz), n_sv)
    s_n = len(speeds_hz)
    ny, nu = direct.shape
    err_b, err_c, pw_b, pw_d = (np.zeros((s_n, ny, nu)) for _ in range(4))
    negl = np.zeros((s_n, ny, nu), dtype=bool)
    dc = np.zeros(s_n)
    svf, svr = np.zeros((s_n, n_sv)), np.zeros((s_n, n_sv))
    ref_check = 0.0
    for i, sp in enumerate(speeds_hz):
        progress("frequency responses", i, s_n)
        ss = reduced_state_space(red, sp)
        Hf_all, chk = _full_frf_modal(model, np.concatenate([fb, fc, fsv]), sp)
        ref_check = max(ref_check, chk)
        Hr_all = ss_frequency_response(*ss, np.concatenate([fb, fc, fsv]))
        nb, nc = len(fb), len(fc)
        Hf, Hr = Hf_all[:nb], Hr_all[:nb]
        e = channel_errors(Hf, Hr, direct)
        err_b[i], pw_b[i], pw_d[i] = e["peak"], e["pointwise"], e["pointwise_direct"]
        negl[i] = e["negligible"]
        # DC: the exact static gains (direct solve), not the f = 0 sample of the grid
        H0f = full_frequency_response(model, np.zeros(1), sp)[0]
        dc[i] = dc_gain_error(H0f, ss_frequency_response(*ss, np.zeros(1))[0])
        err_c[i] = channel_errors(Hf_all[nb:nb + nc], Hr_all[nb:nb + nc])["peak"]
        svf[i] = np.linalg.svd(Hf_all[nb + nc:], compute_uv=False)[:, 0]
        svr[i] = np.linalg.svd(Hr_all[nb + nc:], compute_uv=False)[:, 0]
    progress("frequency responses", s_n, s_n)

    # step force in the first bearing axis: rotor absolute, shaft absolute, relative (Fig. 6.4)
    ax = red.axes[0]
    j_int = red.axes.index(ax)
    j_ext = red.external_axes.index(ax) if ax in red.external_axes else None
    sp = red.speed_ref_hz
    Af, Bf_, Cf, Df = full_state_space(model, sp, inputs="force")
    Ar, Br, Cr, Dr = reduced_state_space(red, sp, inputs="force")
    lam = np.linalg.eigvals(Af)
    stable = bool(lam.real.max() < 0)
    kept = red.kept_hz[red.kept_hz > 0]
    f1 = float(kept.min()) if kept.size else 1.0
    t = np.linspace(0.0, 10.0 / f1, step_points)
    u = np.zeros(Bf_.shape[1])
    u[0] = 1.0

    def three(Y: np.ndarray) -> np.ndarray:
        rel = Y[:, j_int]
        rot = Y[:, len(red.axes) + j_ext] if j_ext is not None else np.full_like(rel, np.nan)
        return np.column_stack([rot, rot - rel, rel])

    yf = three(step_response(Af, Bf_, Cf, Df, t, u))
    yr = three(step_response(Ar, Br, Cr, Dr, t, u))
    progress("step responses", 1, 1)
    val = Validation(speeds_hz, band_hz, err_b, err_c, pw_b, pw_d, dc, fsv, svf, svr, t, yf, yr,
                     step_axis=ax, step_force_n=1.0, stable=stable,
                     step_labels=["rotor absolute", "shaft absolute", "relative"],
                     reference_check=ref_check, negligible=negl)
    if red.method == "modal" and red.kept_eigenvalues is not None:
        Ared = reduced_state_space(red, red.speed_ref_hz)[0]
        val.full_eigenvalues = red.kept_eigenvalues
        val.eig_match = eigenvalue_match(np.linalg.eigvals(Ared), red.kept_eigenvalues)
    return val


def eigenvalue_match(reduced_eigs: np.ndarray, kept: np.ndarray) -> float:
    """Max over the kept eigenvalues (one per conjugate pair) of min |lam_r - lam| / |lam|."""
    d = [np.min(np.abs(reduced_eigs - lk)) / max(abs(lk), 1e-300) for lk in kept]
    return float(max(d)) if d else 0.0


# --------------------------------------------------------------------------------------------
# artifact


_ARRAYS_2ND = {"M": "kg (modal mass)", "C": "N s/m", "G": "kg m^2 (x Omega -> N s/m)",
               "K0": "N/m (bearings off)", "Bf": "1"}
_ARRAYS_1ST = {"A_ref": "1/s", "A1": "1 (per rad/s of Omega)", "B": "1/kg (per N)",
               "Crel": "m", "Dy": "m/N", "Drel": "m/N", "kn_ref": "N/m"}


def write_reduced(path: str, red: Reduced, val: Validation | None, prov: dict,
                  config_text: str = "") -> None:
    """Write the 'rotor-reduced' artifact atomically (layout: see ``load_reduced``)."""
    with atomic_h5(path, FORMAT, VERSION, prov) as f:
        write_text(f, "config", config_text)
        f.attrs["method"] = red.method
        f.attrs["kind"] = red.kind
        f.attrs["cutoff_hz"] = red.cutoff_hz
        f.attrs["speed_ref_hz"] = red.speed_ref_hz
        f.attrs["states"] = red.states
        f.attrs["states_full"] = red.states_full
        f.attrs["n_unstable"] = red.n_unstable
        f.attrs["notes"] = "\n".join(red.notes)
        g = f.create_group("reduced")
        write_array(g, "Cy", red.Cy, "m (per reduced coordinate)")
        for name, units in (_ARRAYS_2ND if red.kind == "second-order" else _ARRAYS_1ST).items():
            write_array(g, name, getattr(red, name), units)
        if red.G0 is not None:
            write_array(g, "G0", red.G0, "m/N", note="full static gain [Cy; Crel] at kn_ref")
        write_array(g, "output_labels", np.array(red.output_labels, dtype=object), "1")
        b = f.create_group("bearings")
        write_array(b, "axes", np.array(red.axes, dtype=object), "1")
        write_array(b, "external_axes", np.array(red.external_axes, dtype=object), "1")
        for name, units in (("kn", "N/m"), ("ki", "N/A"), ("bias_current", "A"),
                            ("k0", "N m^2/A^2"), ("gap", "m")):
            write_array(b, name, getattr(red, name), units)
        bs = f.create_group("basis")
        write_array(bs, "right", red.basis, "1", note="q ~ right @ z (second-order) or "
                    "x = [q; q'] ~ right @ z (first-order)")
        if red.left is not None:
            write_array(bs, "left", red.left, "1", note="z = left @ x; left @ right = I")
        write_array(bs, "kept_frequency_hz", red.kept_hz, "Hz")
        write_array(bs, "kept_labels", np.array(red.kept_labels or [""], dtype=object), "1")
        if red.kept_eigenvalues is not None:
            write_array(bs, "kept_eigenvalues", red.kept_eigenvalues, "rad/s")
            write_array(bs, "eigenvectors_right", red.eig_right, "1", note="eq. 6.16 Vr")
            write_array(bs, "eigenvectors_left", red.eig_left, "1", note="eq. 6.16 Vl^T")
        if red.hsv is not None:
            write_array(bs, "hankel_singular_values", red.hsv, "m/N")
        # speed dependence at the nominal bias, current inputs: A(Omega) = A0 + Omega A1
        sd = f.create_group("state_space")
        A0, B0, C0, D0 = reduced_state_space(red, 0.0)
        A1 = reduced_state_space(red, 1.0 / TWO_PI)[0] - A0
        sd.attrs["note"] = ("nominal bias, current inputs: A(Omega) = A0 + Omega A1, "
                            "Omega in rad/s; rebuild other biases with reduced_state_space")
        # exact unless a bias loop (kn != kn_ref) is closed through speed-dependent D terms
        sd.attrs["affine_exact"] = bool(red.kind == "second-order" or red.kn_ref is None
                                        or np.allclose(red.kn, red.kn_ref))
        for name, data, units in (("A0", A0, "1/s"), ("A1", A1, "1"), ("B", B0, "per A"),
                                  ("C", C0, "m"), ("D", D0, "m/A")):
            write_array(sd, name, data, units)
        if val is not None:
            _write_validation(f.create_group("validation"), val)


def _write_validation(v: h5py.Group, val: Validation) -> None:
    v.attrs["band_hz"] = val.band_hz
    v.attrs["stable"] = val.stable
    v.attrs["reference_check"] = val.reference_check
    v.attrs["metric"] = ("per channel max_f |H_r - H_f| / max(max_f |H_f|, "
                         f"{TRANSFER_FLOOR:g} x the largest channel peak); pointwise: "
                         "|H_r - H_f| / |H_f| where |H_f| >= 1% of the channel peak, on the "
                         f"channels above {TRANSFER_FLOOR:g} x the largest peak")
    v.attrs["floor_fraction"] = TRANSFER_FLOOR
    write_array(v, "speeds_hz", val.speeds_hz, "Hz")
    write_array(v, "max_rel_error_band", val.err_band, "1")
    write_array(v, "max_rel_error_cutoff", val.err_cutoff, "1")
    write_array(v, "max_pointwise_rel_error_band", val.pw_band, "1")
    write_array(v, "max_pointwise_rel_error_direct_band", val.pw_direct_band, "1")
    write_array(v, "dc_gain_rel_error", val.dc_error, "1")
    if val.negligible is not None:
        write_array(v, "negligible_channels", val.negligible.astype(np.int8), "1",
                    note=f"1: channel peak below {TRANSFER_FLOOR:g} x the largest over the "
                    "band (structurally zero); its error is relative to that floor")
    s = v.create_group("singular_values")
    write_array(s, "frequency_hz", val.sv_freqs_hz, "Hz")
    write_array(s, "full", val.sv_full, "m/A")
    write_array(s, "reduced", val.sv_red, "m/A")
    st = v.create_group("step")
    st.attrs["axis"] = val.step_axis
    st.attrs["force_n"] = val.step_force_n
    write_array(st, "t", val.step_t, "s")
    write_array(st, "full", val.step_full, "m")
    write_array(st, "reduced", val.step_red, "m")
    write_array(st, "labels", np.array(val.step_labels, dtype=object), "1")
    if val.eig_match is not None:
        v.attrs["eigenvalue_rel_mismatch"] = val.eig_match


def load_reduced(art: Artifact) -> Reduced:
    """Read a 'rotor-reduced' artifact back into a :class:`Reduced`."""
    f = art.f
    for grp in ("reduced", "bearings", "basis"):
        if grp not in f:
            raise InputError(f"group /{grp} is missing: not a reduced model", file=art.path)
    attrs = art.attrs()
    kind = str(attrs.get("kind", ""))
    if kind not in ("second-order", "first-order"):
        raise InputError(f"attribute 'kind' is {kind!r}", file=art.path)
    axes = [str(a) for a in art.array("bearings/axes")]
    red = Reduced(
        method=str(attrs.get("method")), kind=kind, cutoff_hz=float(attrs["cutoff_hz"]),
        speed_ref_hz=float(attrs["speed_ref_hz"]), states_full=int(attrs["states_full"]),
        axes=axes, external_axes=[str(a) for a in art.array("bearings/external_axes")],
        kn=art.array("bearings/kn", (len(axes),)), ki=art.array("bearings/ki", (len(axes),)),
        bias_current=art.array("bearings/bias_current", (len(axes),)),
        k0=art.array("bearings/k0", (len(axes),)), gap=art.array("bearings/gap", (len(axes),)),
        basis=art.array("basis/right"), Cy=art.array("reduced/Cy"),
        kept_hz=art.array("basis/kept_frequency_hz"),
        n_unstable=int(attrs.get("n_unstable", 0)),
        notes=[s for s in str(attrs.get("notes", "")).split("\n") if s])
    for name in (_ARRAYS_2ND if kind == "second-order" else _ARRAYS_1ST):
        setattr(red, name, art.array(f"reduced/{name}"))
    if "reduced/G0" in f:
        red.G0 = art.array("reduced/G0")
    if "basis/left" in f:
        red.left = art.array("basis/left")
    if "basis/kept_eigenvalues" in f:
        red.kept_eigenvalues = art.array("basis/kept_eigenvalues")
    red.kept_labels = [s for s in art.array("basis/kept_labels") if s]
    return red


def summary(red: Reduced, val: Validation | None) -> dict:
    """The `--json` object."""
    out: dict = {"states_full": red.states_full, "states_reduced": red.states,
                 "method": red.method, "cutoff_hz": red.cutoff_hz,
                 "speed_ref_hz": red.speed_ref_hz,
                 "kept_modes_hz": [round(float(x), 3) for x in red.kept_hz],
                 "kept_modes": red.kept_labels, "notes": red.notes}
    if val is not None:
        out["speeds_hz"] = [float(s) for s in val.speeds_hz]
        out["max_rel_error_0_200hz"] = [float(e.max()) for e in val.err_band]
        out["max_rel_error_0_cutoff"] = [float(e.max()) for e in val.err_cutoff]
        out["max_pointwise_rel_error_0_200hz"] = [float(e.max()) for e in val.pw_band]
        out["max_pointwise_rel_error_direct_0_200hz"] = [float(e.max())
                                                         for e in val.pw_direct_band]
        out["dc_gain_rel_error"] = float(np.nanmax(val.dc_error))
        out["floor_fraction"] = TRANSFER_FLOOR
        if val.negligible is not None:
            out["negligible_channels"] = [int(n.sum()) for n in val.negligible]
        out["band_hz"] = val.band_hz
        out["open_loop_stable"] = val.stable
        if val.eig_match is not None:
            out["eigenvalue_rel_mismatch"] = val.eig_match
    return out
