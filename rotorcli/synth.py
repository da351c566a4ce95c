"""Stage `synth`: feedback controllers for the internal-stator magnetic bearings (Section 7.2).

Kinds: ``pd`` (Table 7.1, :mod:`rotorcli.control.pd`) and ``hinf`` ("controller 2", Figure
7.6, Table 7.3, eq. 7.12-7.13, :mod:`rotorcli.control.hinf`). Every controller maps the
a = 4 internal-sensor signals (relative displacement, m) to the a current demands (A),
``u = K(s) y`` (the sign is inside K), and is verified on the *full-order* model
(:func:`rotorcli.control.verify.verify_controller`). A controller that fails verification is
still written, with attribute ``verified`` = False and the reasons; :func:`load_controller`
refuses it unless ``force``.

Artifact "rotor-controller" v1 layout: root attrs ``kind``, ``verified``, ``reasons``,
``gamma``, ``order``, ``order_before_freqsep``, ``dt``, ``discretisation``,
``design_speed_hz``, ``model_states``, ``model_config_sha256``, ``model_sha256``, ``notes``,
``iso14839_zone``; ``/controller/continuous/{A,B,C,D}``, ``/controller/discrete/{A,B,C,D}``,
``/controller/{axes, current_limit, ki}``; ``/weights`` (YAML text, hinf) or ``/gains``
(pd); ``/verification/...``.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .artifacts import Artifact, atomic_h5, sha256_file, write_array, write_text
from .control import hinf as H
from .control.pd import PDGains, pd_state_space, table_consistency
from .control.verify import (
    Kinds,
    LoopCurves,
    PlantData,
    Verification,
    loop_curves,
    matrices_key,
    reduced_plant,
    verify_controller,
)
from .control.weights import Weights
from .errors import CheckFailed, InputError
from .fe.assembly import Model
from .fe.modal import TWO_PI

FORMAT = "rotor-controller"
VERSION = 1
KINDS = ("pd", "hinf", "mixsyn")


@dataclass
class Controller:
    """A synthesised controller with its evidence (see the module docstring for units)."""

    kind: str
    axes: list[str]
    Kc: H.SS  # continuous, y [m] -> u [A]
    Kd: H.SS  # discrete (Kd.dt)
    discretisation: str
    current_limit: np.ndarray  # (a,) A
    ki: np.ndarray  # (a,) N/A
    model_states: int
    model_config_sha256: str
    model_sha256: str
    design_speed_hz: float = 0.0
    gamma: float = float("nan")  # achieved closed-loop H-inf norm of the design
    gamma_optimal: float = float("nan")  # bisection's best achieved norm
    gamma_post: float = float("nan")  # norm with the post-processed controller, design plant
    order_before: int = 0  # before the fast-mode removal
    weights_text: str = ""
    gains: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    verification: Verification | None = None
    verified: bool = True
    reasons: list[str] = field(default_factory=list)
    loops: LoopCurves | None = None  # S, KS, L per axis at the design speed and range ends
    sigma: dict = field(default_factory=dict)  # hinf: weighted-channel singular values
    sigma_freqs_hz: np.ndarray | None = None
    gap_m: float = float("nan")  # nominal bearing air gap (smallest), m

    @property
    def order(self) -> int:
        return self.Kc.n

    @property
    def dt(self) -> float:
        return float(self.Kd.dt or 0.0)


def verification_speeds(smin: float, smax: float, step: float = 25.0) -> np.ndarray:
    """min, min + step, ..., max (Hz; max always included)."""
    if smax <= smin:
        return np.array([float(smin)])
    s = np.arange(smin, smax, step, dtype=float)
    return np.unique(np.concatenate([s, [smax]]))


def _check_rate(sample_rate_hz: float) -> float:
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise InputError(f"{sample_rate_hz!r} Hz must be > 0", field="--sample-rate")
    return 1.0 / sample_rate_hz


def config_unbalance(config_text: str) -> list[tuple[str, float, float]]:
    """The rig config's unbalance set [(node, m e kg m, phase deg)] (empty if none/unparsable)."""
    return list(_config_unbalance(config_text))


def model_unbalance(model: Model, config_text: str) -> list[tuple[str, float, float]]:
    """The rig's declared unbalance set [(node, m e kg m, phase deg)]: the one the model
    carries (:attr:`Model.unbalance`, stored in its artifact since it was built), else the
    config text's (:func:`config_unbalance`: an older artifact). The same values either
    way; the stored set spares a stage the import and validation of the whole rig schema
    (about 0.1 s, pydantic's)."""
    if model.unbalance is not None:
        return list(model.unbalance)
    return config_unbalance(config_text)


@functools.lru_cache(maxsize=8)
def _config_unbalance(config_text: str) -> tuple[tuple[str, float, float], ...]:
    """:func:`config_unbalance`, remembered per text (a stage asks for it several times and
    each parse validates the whole rig config)."""
    from .config import parse_rig

    if not config_text:
        return ()
    try:
        rig = parse_rig(config_text)
    except Exception:  # noqa: BLE001 - the model's own text; fall back on the default
        return ()
    return rig.unbalance_set()


def _unbalance(unbalance_node: str | None, model: Model, config_text: str
               ) -> list[tuple[str, float, float]]:
    """The stage's unbalance set: 1e-4 kg m at ``unbalance_node`` if given, else the rig's
    (:func:`model_unbalance`; empty: verify_controller's default)."""
    return ([(unbalance_node, 1e-4, 0.0)] if unbalance_node
            else model_unbalance(model, config_text))


def _verify(ctrl: Controller, model: Model, speeds_hz: np.ndarray, max_zone: str,
            unbalance_node: str | None, progress, config_text: str = "",
            data: PlantData | None = None) -> Verification:
    """:func:`verify_controller` of ``ctrl`` at ``speeds_hz`` with the stage's unbalance
    (``data``: the model's :class:`PlantData` to reuse)."""
    return verify_controller(model, (ctrl.Kc.A, ctrl.Kc.B, ctrl.Kc.C, ctrl.Kc.D),
                             (ctrl.Kd.A, ctrl.Kd.B, ctrl.Kd.C, ctrl.Kd.D), ctrl.dt, speeds_hz,
                             ctrl.design_speed_hz, max_zone=max_zone,
                             unbalance=_unbalance(unbalance_node, model, config_text),
                             progress=progress, data=data)


def _finish(ctrl: Controller, model: Model, speeds_hz: np.ndarray, max_zone: str,
            unbalance_node: str | None, progress, config_text: str = "",
            data: PlantData | None = None, aside: bool = True) -> Controller:
    """Verify ``ctrl`` at ``speeds_hz``, then its loop curves, notes and reasons.
    ``aside``: start :func:`_aside` first (False: the caller already has, on ``data``)."""
    data = PlantData(model) if data is None else data
    if aside:
        _aside(ctrl, model, speeds_hz, data)
    try:
        v = _verify(ctrl, model, speeds_hz, max_zone, unbalance_node, progress, config_text,
                    data)
    except BaseException:
        data.drop_aside()
        raise
    ctrl.verification = v
    gap = np.asarray(getattr(model, "gap", np.nan), float)
    ctrl.gap_m = float(np.min(gap)) if gap.size else float("nan")
    ctrl.loops = _loops(ctrl, model, speeds_hz, data)
    imax = float(v.unb_current.max())
    lim = float(np.min(ctrl.current_limit))
    ctrl.notes.append(f"unbalance ({v.unbalance}): peak current demand {imax:.3g} A against "
                      f"the {lim:g} A limit" + (" (EXCEEDED: the linear prediction does not "
                                                 "hold there)" if imax > lim else ""))
    ctrl.reasons = list(v.reasons)
    ctrl.verified = not ctrl.reasons
    fo, fc = v.modes_open_hz, v.modes_closed_hz
    ctrl.notes.append(
        f"design speed {v.design_speed_hz:g} Hz: lowest open-loop modes "
        + ", ".join(f"{f:.2f}" for f in fo[:4]) + " Hz; closed loop (continuous controller) "
        + ", ".join(f"{f:.2f} Hz (zeta {z:.3f})" for f, z in
                    zip(fc, v.modes_closed_zeta, strict=True) if z < 0.5))
    return ctrl


def _loops(ctrl: Controller, model: Model, speeds_hz: np.ndarray, data: PlantData
           ) -> LoopCurves:
    """:func:`loop_curves` of ``ctrl`` at the design speed and the ends of ``speeds_hz``
    (remembered in ``data`` per controller)."""
    return _loops_of(ctrl.Kd, ctrl.dt, ctrl.design_speed_hz, model, speeds_hz, data)


def _loops_of(Kd: H.SS, dt: float, design_speed_hz: float, model: Model,
              speeds_hz: np.ndarray, data: PlantData) -> LoopCurves:
    """:func:`_loops` of the discrete controller ``Kd`` (period ``dt`` s) designed at
    ``design_speed_hz`` Hz."""
    sp = np.unique([float(design_speed_hz), float(np.min(speeds_hz)),
                    float(np.max(speeds_hz))])
    K = (Kd.A, Kd.B, Kd.C, Kd.D)
    key = ("loops", sp.tobytes(), float(dt)) + matrices_key(K)
    return data.memo(key, lambda: loop_curves(model, K, dt, sp, data=data))


#: the kinds of :class:`PlantData` entries the verification's aside work makes
#: (:func:`_aside_calls`): the sampled loop's poles, the rotor-mode continuation, the loop
#: curves
ASIDE_KINDS = ("digital", "rotor_mode_path", "loops")


def _child_kinds(speeds_hz: np.ndarray) -> Kinds:
    """The entries the synthesis child computes after its design (:func:`_synth_hinf_once`):
    the sampled loop's poles at every speed of ``speeds_hz`` (Hz) but the first, the
    rotor-mode continuation and the norm on the design plant. This process computes the
    rest: while the design runs, beside its warm-up, the plant's discretisation at the
    first speed and the loop curves' open-loop poles; after it, the singular values, the
    verification (with the sampled loop at the first speed, before it takes the child's
    entries) and the loop curves. Measured on the thesis rig, the two shares after the
    design then end within about 0.02 s of each other (docs/performance.md)."""
    return tuple(("digital", float(s)) for s in np.asarray(speeds_hz, float)[1:]) + (
        "rotor_mode_path", "gamma_post")


def _sigma_freqs(sample_rate_hz: float) -> np.ndarray:
    """(500,) Hz: the frequencies of the weighted-channel singular values, 0.1 Hz to
    Nyquist."""
    return np.logspace(-1, np.log10(0.5 * sample_rate_hz), 500)


def _sigma_parts(aug: H.Augmented, Kc: H.SS, weights: Weights, freqs_hz: np.ndarray,
                 data: PlantData) -> dict:
    """:func:`rotorcli.control.hinf.channel_sigma_parts` of ``Kc`` on ``aug`` (remembered
    in ``data`` per plant and controller, so the synthesis child can compute it)."""
    P = aug.P
    key = (("sigma", np.asarray(freqs_hz, float).tobytes())
           + matrices_key((P.A, P.B, P.C, P.D)) + matrices_key((Kc.A, Kc.B, Kc.C, Kc.D)))
    return data.memo(key, lambda: H.channel_sigma_parts(aug, Kc, weights, freqs_hz))


def _gamma_post(aug: H.Augmented, Kc: H.SS, data: PlantData) -> float:
    """The closed-loop H-inf norm of ``Kc`` on the design plant ``aug``
    (:func:`rotorcli.control.hinf.hinf_norm`; remembered in ``data`` per plant and
    controller, so the synthesis child can compute it)."""
    P = aug.P
    key = (("gamma_post",) + matrices_key((P.A, P.B, P.C, P.D))
           + matrices_key((Kc.A, Kc.B, Kc.C, Kc.D)))
    return data.memo(key, lambda: H.hinf_norm(H.lft(aug, Kc)))


def _aside_calls(model: Model, Kc: H.SS, Kd: H.SS, dt: float, design_speed_hz: float,
                 speeds_hz: np.ndarray, loops: bool = True) -> list:
    """The calls (each ``fn(data)``) of the verification's aside work for the continuous
    controller ``Kc`` and its discrete form ``Kd`` (period ``dt`` s): the sampled loop's
    poles at ``speeds_hz``, the rotor-mode continuation (:func:`rotor_mode_path`; its end
    point, from the closed-loop spectrum the verification computes anyway, is taken by
    :func:`rotor_mode_shift`) and, if ``loops``, the loop curves (:func:`_loops_of`)."""
    K = (Kd.A, Kd.B, Kd.C, Kd.D)
    sp0 = float(design_speed_hz)
    calls = [lambda d, sp=float(sp): d.digital_poles(sp, dt, K) for sp in speeds_hz]
    calls.append(lambda d: rotor_mode_path(model, Kc, sp0, d))
    if loops:
        calls.append(lambda d: _loops_of(Kd, dt, sp0, model, speeds_hz, d))
    return calls


def _aside(ctrl: Controller, model: Model, speeds_hz: np.ndarray, data: PlantData) -> None:
    """Start the sampled loop's poles at ``speeds_hz``, the rotor-mode continuation
    (:func:`rotor_mode_path` at the design speed) and the loop curves (:func:`_loops`) of
    ``ctrl`` in a child process (:meth:`PlantData.aside`): the work that the rest of the
    verification (its frequency grids need the continuous loop's poles, computed here)
    does not wait for."""
    data.aside(_aside_calls(model, ctrl.Kc, ctrl.Kd, ctrl.dt, ctrl.design_speed_hz,
                            speeds_hz), ASIDE_KINDS)


def _reference(config_text: str) -> str:
    """The rig's ``reference:`` (e.g. thesis_ch6), '' if none or unparsable."""
    from .config import parse_rig

    try:
        return str(getattr(parse_rig(config_text), "reference", "") or "")
    except Exception:  # noqa: BLE001 - the model's own text
        return ""


def _model_ids(model_path: str | Path | None, config_text: str) -> tuple[str, str]:
    from .artifacts import sha256_bytes

    return (sha256_bytes(config_text.encode()),
            sha256_file(model_path) if model_path is not None else "")


def synth_pd(model: Model, config_text: str, gains: PDGains, speeds_hz: np.ndarray,
             sample_rate_hz: float = 1e4, discretisation: str = "tustin",
             max_zone: str = "B", model_path: str | Path | None = None,
             unbalance_node: str | None = None, progress=None) -> Controller:
    """Per-axis PD (Table 7.1) controller, verified on the full model."""
    dt = _check_rate(sample_rate_hz)
    A, B, C, D = pd_state_space(gains, model.ki)
    Kc = H.SS(A, B, C, D)
    Kd = H.discretise(Kc, dt, discretisation)
    cfg, msha = _model_ids(model_path, config_text)
    ctrl = Controller("pd", list(model.axes), Kc, Kd, discretisation,
                      model.current_limit.copy(), model.ki.copy(), 2 * model.n_dof, cfg, msha,
                      order_before=Kc.n,
                      gains={"kp_n_per_m": gains.kp, "kd_n_s_per_m": gains.kd,
                             "n_rad_per_s": gains.n, "ki_int_n_per_m_s": gains.ki_int})
    cons = table_consistency(gains.kp, model.kn)
    ctrl.info["pd_consistency"] = cons
    if not cons["overcomes_negative_stiffness"]:
        ctrl.notes.append(
            f"kp = {gains.kp:.4g} N/m is below the bearings' negative stiffness "
            f"kn = {cons['kn_n_per_m']:.4g} N/m (-Ky at the nominal bias): the PD leaves a "
            f"net static stiffness of {cons['net_n_per_m']:.4g} N/m at each bearing, i.e. it "
            "only partly cancels the bias's softening; cancelling it needs kp > "
            f"{cons['kn_n_per_m']:.4g} N/m")
    if gains.rule:
        ctrl.notes.append(f"PD gains {gains.rule}")
    ctrl.gains["derivative_corner_hz"] = gains.n / TWO_PI
    ctrl.gains["integral_gain_per_s"] = gains.ki_int / gains.kp if gains.kp else 0.0
    ctrl.gains["source"] = "plant" if gains.rule else "given"
    if gains.kp == 1e4 and _reference(config_text) == "thesis_ch6":
        ctrl.notes.append(
            "Table 7.1 gives P = 10 N/mm (1e4 N/m) but the text of Section 7.2.1 chose P for "
            "'around 10 N in response to an error of 0.1 mm' = 100 N/mm (1e5 N/m): the two "
            "are inconsistent by a factor 10; the table's value is used")
    data = PlantData(model)
    ctrl = _finish(ctrl, model, speeds_hz, max_zone, unbalance_node, progress,
                   config_text, data)
    ctrl.info["rotor_mode"] = rotor_mode_shift(model, Kc, ctrl.design_speed_hz, data)
    rm = ctrl.info["rotor_mode"]
    ctrl.notes.append(f"rotor mode {rm['open_hz']:.2f} Hz open loop -> {rm['closed_hz']:.2f} Hz "
                      f"(zeta {rm['open_zeta']:.4f} -> {rm['closed_zeta']:.4f}) with the PD")
    return ctrl


def rotor_mode_shift(model: Model, Kc: H.SS, speed_hz: float = 0.0,
                     data: PlantData | None = None) -> dict:
    """The rotor's first mode open loop and with controller ``Kc`` (continuous): the
    closed-loop pole nearest the open-loop rotor mode, by continuation of the loop gain from
    0 to 1 (so that the pole is followed, not merely the nearest one taken): at each of the
    gains 0.05, 0.10, ..., 0.95 the eigenvalue nearest the previous one
    (:func:`nearest_eigenvalue`), at gain 1 the nearest of the whole spectrum. ``data``:
    the model's :class:`PlantData` to reuse (the result is remembered there, per
    controller)."""
    data = PlantData(model) if data is None else data
    key = ("rotor_mode", float(speed_hz)) + matrices_key((Kc.A, Kc.B, Kc.C, Kc.D))
    return data.memo(key, lambda: _rotor_mode_shift(model, Kc, speed_hz, data))


def _rotor_mode_shift(model: Model, Kc: H.SS, speed_hz: float, data: PlantData) -> dict:
    """:func:`rotor_mode_shift`, computed: the path (:func:`rotor_mode_path`), then the end
    point from the full spectrum (the eigenvalue nearest the path's last point)."""
    open_pole, cur = rotor_mode_path(model, Kc, speed_hz, data)
    g1 = ROTOR_MODE_GAINS[-1]
    ev = data.closed_poles(speed_hz, (Kc.A, g1 * Kc.B, Kc.C, g1 * Kc.D))
    cur = ev[np.argmin(np.abs(ev - cur))]
    return {"open_hz": float(abs(open_pole) / TWO_PI),
            "open_zeta": float(-open_pole.real / abs(open_pole)),
            "closed_hz": float(abs(cur) / TWO_PI), "closed_zeta": float(-cur.real / abs(cur)),
            "closed_pole_rad_s": [float(cur.real), float(cur.imag)]}


#: the controller gains along which :func:`rotor_mode_path` follows the rotor mode (0.05 to
#: 1); its end point at gain 1 is taken from the full closed-loop spectrum
ROTOR_MODE_GAINS = np.linspace(0.05, 1.0, 20)


def rotor_mode_path(model: Model, Kc: H.SS, speed_hz: float = 0.0,
                    data: PlantData | None = None) -> tuple[complex, complex]:
    """(the open-loop rotor pole, the continuation's pole at gain 0.95), rad/s, of
    :func:`rotor_mode_shift` (remembered in ``data`` per controller)."""
    data = PlantData(model) if data is None else data
    key = ("rotor_mode_path", float(speed_hz)) + matrices_key((Kc.A, Kc.B, Kc.C, Kc.D))
    return data.memo(key, lambda: _rotor_mode_path(model, Kc, speed_hz, data))


def _rotor_mode_path(model: Model, Kc: H.SS, speed_hz: float, data: PlantData
                     ) -> tuple[complex, complex]:
    """:func:`rotor_mode_path`, computed."""
    from .control.verify import closed_loop_matrix

    pl = data.plant(speed_hz)
    lam, V = data.eig(speed_hz)
    # the open-loop rotor mode: the lowest mode with most of its kinetic energy in the rotor
    n = model.n_dof
    rot = model.rotor.dofs
    k0 = None
    for k in np.argsort(np.abs(lam)):
        if lam[k].imag <= 0:
            continue
        q = V[:n, k]
        mq = model.M @ q
        frac = abs(np.vdot(q[rot], mq[rot])) / max(abs(np.vdot(q, mq)), 1e-300)
        if frac > 0.5:
            k0 = int(k)
            break
    if k0 is None:
        k0 = int(np.argmin(np.where(lam.imag > 0, np.abs(lam), np.inf)))
    cur = lam[k0]
    open_pole = cur
    gains = ROTOR_MODE_GAINS
    x = None  # the last step's eigenvector: the next step's start
    for g in gains[:-1]:  # the path: the eigenvalue nearest the last, by shift-invert
        Acl = closed_loop_matrix(pl, Kc.A, g * Kc.B, Kc.C, g * Kc.D)
        cur, x = nearest_eigenpair(Acl, cur, x)
    return open_pole, cur


def nearest_eigenvalue(A: np.ndarray, sigma: complex, rtol: float = 1e-12,
                       max_iter: int = 40) -> complex:
    """The eigenvalue of ``A`` (n, n) nearest ``sigma``: inverse iteration with the fixed
    shift ``sigma`` (one complex LU, O(n^2) per iteration) from a fixed pseudo-random start,
    i.e. the dominant eigenvalue of (A - sigma I)^-1, which is the nearest one by definition;
    converged when the estimate sigma + y^H x / y^H y changes by less than ``rtol`` of itself.
    When it does not converge in ``max_iter`` iterations (two eigenvalues nearly as near),
    a two-vector subspace iteration with the same factorisation (:func:`_nearest_of_two`);
    falls back on the full spectrum (``eigvals``, nearest) when that does not converge
    either, or sigma is an eigenvalue."""
    return nearest_eigenpair(A, sigma, None, rtol, max_iter)[0]


def nearest_eigenpair(A: np.ndarray, sigma: complex, x0: np.ndarray | None = None,
                      rtol: float = 1e-12, max_iter: int = 40
                      ) -> tuple[complex, np.ndarray | None]:
    """:func:`nearest_eigenvalue` started from ``x0`` (n,) complex if given (e.g. the
    eigenvector of a nearby matrix, as along a continuation: fewer iterations to the same
    eigenvalue, since the dominant one of (A - sigma I)^-1 does not depend on the start
    unless the start lacks it), else from the fixed pseudo-random vector. Returns
    (eigenvalue, its unit eigenvector estimate; None from the full-spectrum fallback)."""
    import scipy.linalg as sla

    n = A.shape[0]
    try:
        lu = sla.lu_factor(A - sigma * np.eye(n), check_finite=False)
    except (ValueError, np.linalg.LinAlgError):
        lu = None
    if lu is not None and np.all(np.abs(np.diag(lu[0])) > 0):
        if x0 is None:
            rng = np.random.default_rng(0)
            x = rng.standard_normal(n) + 1j * rng.standard_normal(n)
        else:
            x = np.array(x0, dtype=complex)
        x /= np.linalg.norm(x)
        mu = None
        for _ in range(max_iter):
            y = sla.lu_solve(lu, x, check_finite=False)
            ny = np.linalg.norm(y)
            if not np.isfinite(ny) or ny == 0:
                break
            new = sigma + np.vdot(y, x) / ny**2
            x = y / ny
            if mu is not None and abs(new - mu) <= rtol * abs(new):
                return complex(new), x
            mu = new
        pair = _nearest_of_two(lu, sigma, x, rtol, max_iter)
        if pair is not None:
            return pair
    ev = np.linalg.eigvals(A)
    return complex(ev[np.argmin(np.abs(ev - sigma))]), None


def _nearest_of_two(lu, sigma: complex, x: np.ndarray, rtol: float = 1e-12,
                    max_iter: int = 40) -> tuple[complex, np.ndarray] | None:
    """:func:`nearest_eigenpair`'s second try, where the single-vector iteration does not
    converge (two eigenvalues nearly as near ``sigma``, e.g. the x and y modes of a nearly
    axisymmetric rotor): inverse subspace iteration on span{x, a fixed pseudo-random
    vector} with the same factorisation ``lu`` of A - sigma I, the eigenvalue estimates
    sigma + 1/theta from the Ritz values theta of (A - sigma I)^-1 on that subspace (the
    two nearest eigenvalues are then separated by the subspace, and each converges as
    fast as the third is far). Returns (the nearest, its unit eigenvector estimate) once
    it changes by less than ``rtol`` of itself, else None (then the full spectrum)."""
    import scipy.linalg as sla

    rng = np.random.default_rng(1)
    r = rng.standard_normal(len(x)) + 1j * rng.standard_normal(len(x))
    Q = np.linalg.qr(np.column_stack([x, r]))[0]
    mu = None
    for _ in range(max_iter):
        Y = sla.lu_solve(lu, Q, check_finite=False)
        if not np.all(np.isfinite(Y)):
            return None
        theta, W = np.linalg.eig(Q.conj().T @ Y)
        j = int(np.argmax(np.abs(theta)))
        if theta[j] == 0:
            return None
        new = sigma + 1.0 / theta[j]
        if mu is not None and abs(new - mu) <= rtol * abs(new):
            v = Q @ W[:, j]
            return complex(new), v / np.linalg.norm(v)
        mu = new
        Q = np.linalg.qr(Y)[0]
    return None


#: derived weights (no --weights): the rotor target is relaxed by this factor per retry,
#: at most this many times, while the design fails verification
RELAX_FACTOR, RELAX_MAX = 2.0, 10


def retry_errors() -> tuple[type[BaseException], ...]:
    """The errors a relaxed retry of :func:`synth_hinf` may end in and that leave the first
    design's result: an ill-posed or unsynthesisable weight set (InputError from the
    well-posedness checks or the weight derivation; CheckFailed: no admissible gamma, the
    time limit, the synthesis process died), a singular or non-convergent decomposition
    (numpy/scipy LinAlgError: freqsep's Schur/Sylvester, the solves) and SLICOT's own errors
    (slycot.exceptions.SlycotError, the base of its arithmetic and parameter errors).
    Anything else is a bug and propagates."""
    from slycot.exceptions import SlycotError

    return (InputError, CheckFailed, np.linalg.LinAlgError, SlycotError)


def synth_hinf(model: Model, config_text: str, weights: Weights, speeds_hz: np.ndarray,
               design_speed_hz: float = 0.0, cutoff_hz: float = 1000.0,
               sample_rate_hz: float = 1e4, discretisation: str = "tustin",
               gamma_backoff: float = 0.1, gamma_rtol: float = 1e-2,
               timeout_s: float = 120.0, max_zone: str = "B",
               model_path: str | Path | None = None, unbalance_node: str | None = None,
               progress=None) -> Controller:
    """:func:`_synth_hinf_once`; with weights derived from the plant
    (:func:`rotorcli.control.weights.plant_weights`) whose design fails verification, the
    derivation's rotor-displacement target (its only demand the bearing may be unable to
    meet: the rotor's own supports set the static compliance it is scaled on) is relaxed
    by :data:`RELAX_FACTOR` and the design repeated, screened at the design speed and the
    speed range's ends, up to :data:`RELAX_MAX` times; the first relaxed design that passes
    is verified at every speed and returned. Each retry's synthesis is started (in its
    child process) while the previous retry is screened, and one started but not needed is
    stopped; the retries share one :class:`PlantData`. A given weights file is used as it
    is."""
    args = (design_speed_hz, cutoff_hz, sample_rate_hz, discretisation, gamma_backoff,
            gamma_rtol, timeout_s, max_zone, model_path, unbalance_node)
    design = (design_speed_hz, cutoff_hz, sample_rate_hz, discretisation, gamma_backoff,
              gamma_rtol, timeout_s, model_path)
    data = PlantData(model)  # shared by the first design and every retry
    ctrl = _synth_hinf_once(model, config_text, weights, speeds_hz, *args, progress=progress,
                            data=data)
    from .control.weights import DERIVED_SOURCE, plant_weights

    derived = weights.extra.get("derived_from_plant")
    if (ctrl.verified or weights.source != DERIVED_SOURCE or not isinstance(derived, dict)
            or not derived.get("rules")):
        return ctrl

    rules = dict(derived["rules"])
    key = "rotor_target_dc_per_static"
    first = rules[key]
    screen = np.unique([float(design_speed_hz), float(np.min(speeds_hz)),
                        float(np.max(speeds_hz))])
    unb = model_unbalance(model, config_text)
    expected = retry_errors()

    def relaxed(k: int) -> dict:
        return dict(rules, **{key: first * RELAX_FACTOR**k})

    def start(k: int) -> _PendingDesign | None:
        """Retry ``k`` started (its synthesis runs while retry k - 1 is screened)."""
        if k > RELAX_MAX:
            return None
        return _start_design(model, config_text,
                             lambda: plant_weights(model, unb, sample_rate_hz, relaxed(k)),
                             design)

    pending = start(1)
    try:
        for k in range(1, RELAX_MAX + 1):
            cur, pending = pending, None
            try:
                w, c, aug = cur.result()
            except expected:  # a failed retry leaves the first design's result
                pending = start(k + 1)
                continue
            pending = start(k + 1)
            try:
                # screened out at the first unstable loop (a reason verification would
                # give), else verified at the screen speeds; a failed one needs no curves
                # or sigma
                if _unstable_at(c, model, screen, data):
                    continue
                if _verify(c, model, screen, max_zone, unbalance_node, None, config_text,
                           data).reasons:
                    continue
                # the same (deterministic) design verified at every speed: not synthesised
                # again
                c = _complete_hinf(c, aug, w, model, config_text, speeds_hz, sample_rate_hz,
                                   max_zone, unbalance_node, progress, data)
            except expected:
                continue
            if c.verified:
                rules[key] = relaxed(k)[key]
                c.notes.insert(0, (
                    f"weights derived from the plant: the first design (rotor target "
                    f"{first:g} x the static compliance) failed verification "
                    f"({ctrl.reasons[0] if ctrl.reasons else '?'}); the rotor target was "
                    f"relaxed {RELAX_FACTOR**k:g}x to {rules[key]:g} x the static "
                    "compliance (rotorcli.synth.synth_hinf)"))
                c.info["weights_relaxed"] = {"rule": key, "first": first, "used": rules[key],
                                             "factor": RELAX_FACTOR**k}
                return c
    finally:
        if pending is not None:  # a retry started ahead and not needed
            pending.cancel()
    ctrl.notes.append(f"weights derived from the plant: relaxing the rotor target up to "
                      f"{RELAX_FACTOR**RELAX_MAX:g}x did not give a design that passes "
                      "verification; give --weights FILE")
    return ctrl


def _unstable_at(ctrl: Controller, model: Model, speeds_hz: np.ndarray,
                 data: PlantData | None = None) -> bool:
    """Whether the loop is unstable at one of ``speeds_hz``, continuous or sampled: the
    stability test of :func:`verify_controller` (the same matrices and eigenvalues, so
    True exactly when its verification would give an instability reason), without its
    frequency responses, margins and unbalance sweep. ``data``: the model's
    :class:`PlantData` to reuse."""
    data = PlantData(model) if data is None else data
    Kc, Kd = ctrl.Kc, ctrl.Kd
    for sp in speeds_hz:
        lam, zd = data.loop_poles(sp, ctrl.dt, (Kc.A, Kc.B, Kc.C, Kc.D),
                                  (Kd.A, Kd.B, Kd.C, Kd.D))
        if lam.real.max() >= 0 or np.abs(zd).max() >= 1:
            return True
    return False


def _synth_hinf_once(model: Model, config_text: str, weights: Weights, speeds_hz: np.ndarray,
                     design_speed_hz: float = 0.0, cutoff_hz: float = 1000.0,
                     sample_rate_hz: float = 1e4, discretisation: str = "tustin",
                     gamma_backoff: float = 0.1, gamma_rtol: float = 1e-2,
                     timeout_s: float = 120.0, max_zone: str = "B",
                     model_path: str | Path | None = None, unbalance_node: str | None = None,
                     progress=None, data: PlantData | None = None) -> Controller:
    """H-inf controller 2 designed on the second-order reduced model at ``design_speed_hz``,
    post-processed (freqsep, eq. 7.13 high-pass), discretised (:func:`_design_hinf`),
    verified on the full model (:func:`_complete_hinf`). While the synthesis runs in its
    child process, the controller-independent parts of the verification are computed here
    (:meth:`PlantData.warm`; ``data``: the model's PlantData, made if None), but for those
    of the sampled loop, the loop curves and the rotor-mode shift. Where it can fork, the
    synthesis child sends the design as soon as it is done, post-processes it itself (the
    same matrices) and goes on with its share of the rest (:func:`_child_kinds`: the
    sampled loop's poles with the plant's discretisations but at the first speed, the
    rotor-mode continuation, the norm on the design plant), which ``data`` adopts
    (:meth:`PlantData.adopt`) while this process computes the singular values, the
    verification and the loop curves: one child for both, no second fork, the two
    processes' shares after the design about equal. Elsewhere everything is computed
    here."""
    import multiprocessing as mp

    from .control.verify import aside_entries

    data = PlantData(model) if data is None else data
    forked = "fork" in mp.get_all_start_methods()
    dt = _check_rate(sample_rate_hz)
    sp = np.asarray(speeds_hz, float)

    kinds = _child_kinds(sp)

    def warm() -> None:
        data.warm(sp, dt, design_speed_hz, _unbalance(unbalance_node, model, config_text),
                  loops=not forked, zoh=not forked)
        if forked:  # this process's share of the rest (_child_kinds)
            data.warm_loops(sp, design_speed_hz, eig=False)  # the loop curves' poles
            data.zoh(sp[0], dt)  # the sampled loop at the first speed

    def then(des: H.Design, aug: H.Augmented) -> dict:  # in the synthesis child, on its
        Kp, Kd, _ = _postprocess(des.K, weights, dt, discretisation)  # forked copy of data
        calls = _aside_calls(model, Kp, Kd, dt, design_speed_hz, sp[1:], loops=False)
        calls.append(lambda d: _gamma_post(aug, Kp, d))
        return aside_entries(data, calls, keep=kinds)

    ctrl, aug = _design_hinf(model, config_text, weights, design_speed_hz, cutoff_hz,
                             sample_rate_hz, discretisation, gamma_backoff, gamma_rtol,
                             timeout_s, model_path, progress, while_waiting=warm,
                             then=then if forked else None,
                             adopt=lambda job: data.adopt(job, kinds))
    return _complete_hinf(ctrl, aug, weights, model, config_text, speeds_hz, sample_rate_hz,
                          max_zone, unbalance_node, progress, data, aside=not forked)


def _design_hinf(model: Model, config_text: str, weights: Weights,
                 design_speed_hz: float = 0.0, cutoff_hz: float = 1000.0,
                 sample_rate_hz: float = 1e4, discretisation: str = "tustin",
                 gamma_backoff: float = 0.1, gamma_rtol: float = 1e-2,
                 timeout_s: float = 120.0, model_path: str | Path | None = None,
                 progress=None, while_waiting=None, then=None, adopt=None
                 ) -> tuple[Controller, H.Augmented]:
    """The H-inf design of :func:`_synth_hinf_once`, not yet verified: (controller, the
    augmented design plant, SI): :func:`_prepare_hinf`, the synthesis in its child process
    (:func:`rotorcli.control.hinf.start_design`), :func:`_post_hinf`.

    ``gamma_backoff``: the controller is computed at gamma = (1 + backoff) x the best gamma
    the bisection achieved (a near-optimal H-inf controller is fragile: on this model the one
    within 1 % of the optimum has no downward gain margin at the 111 Hz shaft modes, so eq.
    7.13's gain of 0.7 destabilises it). ``while_waiting``: run while the synthesis child
    works; ``then``: run in the synthesis child on the design and the augmented plant
    once the design is done and sent (a forked child only); the child's job, whose next
    result is ``then``'s, is then given to ``adopt`` (which must end it in the end, e.g.
    :meth:`PlantData.adopt`); if the post-processing here fails, the job is stopped.
    """
    prep = _prepare_hinf(model, weights, design_speed_hz, cutoff_hz, sample_rate_hz,
                         gamma_backoff, gamma_rtol, progress)
    job = H.start_design(prep.scaled, prep.aug, gamma_backoff, rtol=gamma_rtol,
                         timeout_s=timeout_s,
                         then=None if then is None else lambda des: then(des, prep.aug))
    des = job.wait(while_waiting)
    if then is not None and adopt is not None:
        adopt(job)
    elif then is not None:
        job.cancel()
    try:
        return _post_hinf(model, config_text, weights, prep, des, design_speed_hz,
                          cutoff_hz, sample_rate_hz, discretisation, gamma_backoff,
                          model_path, progress)
    except BaseException:
        job.cancel()
        raise


@dataclass
class _Prepared:
    """The design plant of one H-inf design (:func:`_prepare_hinf`)."""

    red_states: int
    aug: H.Augmented
    scaled: H.Augmented
    well_posedness: dict


def _prepare_hinf(model: Model, weights: Weights, design_speed_hz: float, cutoff_hz: float,
                  sample_rate_hz: float, gamma_backoff: float, gamma_rtol: float,
                  progress=None) -> _Prepared:
    """The options checked, the second-order reduced model at ``design_speed_hz``, the
    augmented plant (Figure 7.6), its well-posedness and its scaled form for sb10fd."""
    from .reduce import reduce

    _check_rate(sample_rate_hz)
    if not (math.isfinite(gamma_backoff) and gamma_backoff >= 0):
        raise InputError(f"{gamma_backoff!r} must be >= 0", field="--gamma-backoff")
    if not (math.isfinite(gamma_rtol) and 0 < gamma_rtol < 1):
        raise InputError(f"{gamma_rtol!r} must be in (0, 1)", field="--gamma-rtol")
    if not (math.isfinite(design_speed_hz) and design_speed_hz >= 0):
        raise InputError(f"{design_speed_hz!r} Hz must be >= 0", field="--design-speed")
    if progress:
        progress("reduce", 0, 1)
    red = reduce(model, "second-order", cutoff_hz)
    if progress:
        progress("reduce", 1, 1)
    pl = reduced_plant(red, model, design_speed_hz)
    aug = H.augmented_plant(pl, weights, list(model.axes), list(model.external_axes))
    wp = H.check_well_posed(aug)
    scaled, _ = H.scale_plant(aug)
    if progress:
        progress("synthesis", 0, 1)
    return _Prepared(red.states, aug, scaled, wp)


def _post_hinf(model: Model, config_text: str, weights: Weights, prep: _Prepared,
               des: H.Design, design_speed_hz: float, cutoff_hz: float,
               sample_rate_hz: float, discretisation: str, gamma_backoff: float,
               model_path: str | Path | None, progress=None) -> tuple[Controller, H.Augmented]:
    """The synthesised design ``des`` post-processed as the thesis (freqsep, eq. 7.13
    high-pass), discretised: (controller, augmented plant). Its norm on the design plant
    (``gamma_post`` and its note) is :func:`_complete_hinf`'s, computed beside the
    verification's child."""
    dt = _check_rate(sample_rate_hz)
    aug = prep.aug
    bis, K, gamma, gamma_opt = des.bisection, des.K, des.gamma, des.gamma_opt
    notes = [f"design model: second-order reduction to {prep.red_states} states (cut-off "
             f"{cutoff_hz:g} Hz) at {design_speed_hz:g} Hz; augmented plant {aug.P.n} states",
             f"gamma bisection over sb10fd: best achieved closed-loop H-inf norm "
             f"{gamma_opt:.5g} (sb10fd asked {bis.gamma_requested:.5g}; largest gamma failing "
             f"{bis.lower:.5g}; {len(bis.history)} sb10fd calls"
             + (f", {len(bis.skipped)} gammas below the lower bound {bis.floor:.5g} not tried"
                if bis.skipped else "") + f", {bis.seconds:.2f} s)"]
    if gamma_backoff > 0:
        if des.backed_off:
            notes.append(f"controller computed at gamma = {des.target:.5g} "
                         f"({100 * gamma_backoff:g}% above the best); achieved norm "
                         f"{gamma:.5g}")
        else:
            notes.append(f"back-off to gamma {des.target:.5g} failed (achieved "
                         f"{des.backoff_norm:.5g}); the near-optimal controller is kept")
    if progress:
        progress("synthesis", 1, 1)
    order_before = K.n
    Kp, Kd, fs = _postprocess(K, weights, dt, discretisation)
    if fs is not None:
        notes.append(f"freqsep at {weights.freqsep_rad_s:g} rad/s: removed {fs['removed']} "
                     "states (|pole| " + (", ".join(f"{x:.3g}" for x in sorted(
                         set(np.round(np.abs(fs['fast_poles_rad_s']), -1)))) or "-")
                     + " rad/s), steady-state gain kept"
                     + (f"; {fs['fast_unstable']} removed poles were unstable"
                        if fs["fast_unstable"] else ""))
    if weights.highpass is not None:
        notes.append(f"multiplied by the high-pass {weights.highpass.describe()} (eq. 7.13)")
    cfg, msha = _model_ids(model_path, config_text)
    ctrl = Controller("hinf", list(model.axes), Kp, Kd, discretisation,
                      model.current_limit.copy(), model.ki.copy(), 2 * model.n_dof, cfg, msha,
                      design_speed_hz=float(design_speed_hz), gamma=gamma,
                      gamma_optimal=gamma_opt, order_before=order_before,
                      weights_text=weights.text, notes=notes)
    ctrl.info["well_posedness"] = prep.well_posedness
    ctrl.info["bisection"] = [[float(g), float(n)] for g, n in bis.history]
    ctrl.info["bisection_floor"] = float(bis.floor)
    ctrl.info["bisection_skipped"] = [float(g) for g in bis.skipped]
    return ctrl, aug


def _postprocess(K: H.SS, weights: Weights, dt: float, discretisation: str
                 ) -> tuple[H.SS, H.SS, dict | None]:
    """The thesis's post-processing of the synthesised controller ``K`` (y [m] -> u [A]):
    the fast dynamics removed (:func:`rotorcli.control.hinf.freqsep` at the weights'
    ``freqsep_rad_s``, if any), the eq. 7.13 high-pass (if any), then discretised at ``dt``
    s. Returns (continuous, discrete, freqsep's info or None); deterministic, so the
    synthesis child and this process get the same matrices bit for bit."""
    Kp, fs = K, None
    if weights.freqsep_rad_s is not None:
        Kp, _, fs = H.freqsep(K, weights.freqsep_rad_s)
    if weights.highpass is not None:
        Kp = H.series_siso(Kp, weights.highpass)
    return Kp, H.discretise(Kp, dt, discretisation), fs


class _PendingDesign:
    """One H-inf design started ahead (:func:`_start_design`): its plant prepared and its
    synthesis running in a child process while this process does other work. Any error of
    the preparation is kept and raised by :meth:`result`, so a design started ahead and
    never needed changes nothing."""

    def __init__(self, model: Model, config_text: str, weights_fn, design: tuple) -> None:
        self.model, self.config_text, self.design = model, config_text, design
        self.weights = self.prep = self.job = self.error = None
        (design_speed_hz, cutoff_hz, sample_rate_hz, _, gamma_backoff, gamma_rtol,
         timeout_s, _) = design
        try:
            self.weights = weights_fn()
            self.prep = _prepare_hinf(model, self.weights, design_speed_hz, cutoff_hz,
                                      sample_rate_hz, gamma_backoff, gamma_rtol)
            self.job = H.start_design(self.prep.scaled, self.prep.aug, gamma_backoff,
                                      rtol=gamma_rtol, timeout_s=timeout_s)
        except Exception as exc:  # noqa: BLE001 - raised when (if) the design is used
            self.error = exc  # (an interrupt, a BaseException, is not deferred)

    def result(self) -> tuple[Weights, Controller, H.Augmented]:
        """(weights, controller, augmented plant) as :func:`_design_hinf` gives them, or
        its error."""
        if self.error is not None:
            raise self.error
        des = self.job.wait()
        (design_speed_hz, cutoff_hz, sample_rate_hz, discretisation, gamma_backoff, _, _,
         model_path) = self.design
        c, aug = _post_hinf(self.model, self.config_text, self.weights, self.prep, des,
                            design_speed_hz, cutoff_hz, sample_rate_hz, discretisation,
                            gamma_backoff, model_path)
        return self.weights, c, aug

    def cancel(self) -> None:
        if self.job is not None:
            self.job.cancel()


def _start_design(model: Model, config_text: str, weights_fn, design: tuple
                  ) -> _PendingDesign:
    """:class:`_PendingDesign` of the weights ``weights_fn()`` with the options ``design``
    (design speed, cut-off, sample rate, discretisation, back-off, rtol, timeout, model
    path)."""
    return _PendingDesign(model, config_text, weights_fn, design)


def _complete_hinf(ctrl: Controller, aug: H.Augmented, weights: Weights, model: Model,
                   config_text: str, speeds_hz: np.ndarray, sample_rate_hz: float,
                   max_zone: str, unbalance_node: str | None, progress,
                   data: PlantData | None = None, aside: bool = True) -> Controller:
    """A designed H-inf controller's norm on the design plant (``gamma_post``,
    :func:`_gamma_post`, the last of the design notes), weighted-channel singular values
    (design plant, :func:`_sigma_parts`), verification at ``speeds_hz`` (:func:`_finish`)
    and rotor-mode shift (``data``: the model's :class:`PlantData` to reuse). The
    verification's child (:func:`_aside`) is started first, so that it runs beside the
    norm and the singular values too (``aside`` False: that work already runs, e.g. in the
    synthesis child, adopted by ``data``, with the norm; the singular values are computed
    here first, the norm taken after the verification; the loop curves come after the
    verification in either case, so that the modal responses are checked against direct
    solves on the verification's grids, :func:`rotorcli.control.verify.full_frf`)."""
    data = PlantData(model) if data is None else data
    at = len(ctrl.notes)  # the norm's note: the last of the design notes
    f_sig = _sigma_freqs(sample_rate_hz)
    if aside:  # the norm and the singular values here while the child works
        _aside(ctrl, model, speeds_hz, data)
        try:
            _gamma_post(aug, ctrl.Kc, data)
            _sigma_parts(aug, ctrl.Kc, weights, f_sig, data)
        except BaseException:
            data.drop_aside()
            raise
    else:  # the synthesis child computes the norm: the singular values here first
        _sigma_parts(aug, ctrl.Kc, weights, f_sig, data)
    ctrl = _finish(ctrl, model, speeds_hz, max_zone, unbalance_node, progress, config_text,
                   data, aside=False)
    ctrl.gamma_post = _gamma_post(aug, ctrl.Kc, data)  # (remembered, or the child's)
    ctrl.notes.insert(at, f"H-inf norm with the post-processed controller on the design "
                          f"plant: {ctrl.gamma_post:.5g}")
    ctrl.sigma = H.sigma_bounds(_sigma_parts(aug, ctrl.Kc, weights, f_sig, data),
                                ctrl.gamma_post)
    ctrl.sigma_freqs_hz = f_sig
    ctrl.info["rotor_mode"] = rotor_mode_shift(model, ctrl.Kc, ctrl.design_speed_hz, data)
    return ctrl


def synth_mixsyn(model: Model, config_text: str, weights_spec: dict | None,
                 speeds_hz: np.ndarray, design_speed_hz: float = 0.0, cutoff_hz: float = 1000.0,
                 sample_rate_hz: float = 1e4, discretisation: str = "tustin",
                 observer_factor: float = 5.0, timeout_s: float = 120.0, max_zone: str = "B",
                 model_path: str | Path | None = None, unbalance_node: str | None = None,
                 progress=None) -> Controller:
    """H-inf "controller 1" (Section 7.2.3): mixed sensitivity on the absolute displacement
    with a Luenberger observer from the relative sensors (:mod:`rotorcli.control.mixsyn`).

    ``observer_factor``: observer poles have real parts below -factor x |lambda| of the
    plant's slowest mode ("five to ten times faster", eq. 7.7).
    """
    import yaml

    from .control import mixsyn as MX
    from .reduce import reduce

    dt = _check_rate(sample_rate_hz)
    if not (math.isfinite(observer_factor) and observer_factor > 0):
        raise InputError(f"{observer_factor!r} must be > 0", field="--observer-factor")
    red = reduce(model, "second-order", cutoff_hz)
    pl = reduced_plant(red, model, design_speed_hz)
    w = MX.parse_mixsyn_weights(weights_spec)
    aug = MX.augmented_mixsyn(pl, w)
    wp = H.check_well_posed(aug)
    if progress:
        progress("synthesis", 0, 1)
    data = PlantData(model)
    bis = H.synthesise(aug, timeout_s=timeout_s, while_waiting=lambda: data.warm(
        speeds_hz, dt, design_speed_hz, _unbalance(unbalance_node, model, config_text)))
    if progress:
        progress("synthesis", 1, 1)
    K = bis.K
    gamma = H.hinf_norm(H.lft(aug, K))
    lam = np.linalg.eigvals(pl.A)
    alpha = observer_factor * float(np.min(np.abs(lam)))
    T = MX.observer_gain(pl, alpha)
    obs_re = float(np.max(np.linalg.eigvals(pl.A - T @ pl.Crel).real))
    Kc = MX.combine(MX.observer_system(pl, T), K, len(model.axes))
    notes = [f"design model: second-order reduction to {red.states} states at "
             f"{design_speed_hz:g} Hz; mixed-sensitivity plant {aug.P.n} states",
             f"mixed sensitivity gamma (achieved) {gamma:.4g}; controller {K.n} states",
             f"observer: poles Re < -{alpha:.4g} 1/s ({observer_factor:g} x the slowest plant "
             f"mode); achieved max Re {obs_re:.4g} 1/s; algebraic loop eliminated (eq. 7.11)",
             f"combined controller (observer + mixed sensitivity): {Kc.n} states"]
    Kd = H.discretise(Kc, dt, discretisation)
    cfg, msha = _model_ids(model_path, config_text)
    text = yaml.safe_dump({"kind": "mixsyn", "weights": weights_spec or MX.DEFAULT_WEIGHTS},
                          sort_keys=False)
    ctrl = Controller("mixsyn", list(model.axes), Kc, Kd, discretisation,
                      model.current_limit.copy(), model.ki.copy(), 2 * model.n_dof, cfg, msha,
                      design_speed_hz=float(design_speed_hz), gamma=gamma, gamma_optimal=gamma,
                      order_before=Kc.n, weights_text=text, notes=notes)
    ctrl.info["well_posedness"] = wp
    ctrl.info["observer"] = {"alpha": alpha, "max_real": obs_re}
    ctrl = _finish(ctrl, model, speeds_hz, max_zone, unbalance_node, progress, config_text,
                   data)
    ctrl.info["rotor_mode"] = rotor_mode_shift(model, Kc, design_speed_hz, data)
    return ctrl


# --------------------------------------------------------------------------------------------
# artifact


def _ss_group(g, K: H.SS) -> None:
    for name, data, units in (("A", K.A, "1/s" if not K.dt else "1"),
                              ("B", K.B, "per m"), ("C", K.C, "A"), ("D", K.D, "A/m")):
        write_array(g, name, data, units)
    if K.dt:
        g.attrs["dt"] = K.dt


def write_controller(path: str | Path, ctrl: Controller, prov: dict) -> None:
    """Write the 'rotor-controller' artifact atomically (layout: module docstring)."""
    v = ctrl.verification
    with atomic_h5(path, FORMAT, VERSION, prov) as f:
        f.attrs["kind"] = ctrl.kind
        f.attrs["verified"] = bool(ctrl.verified)
        f.attrs["reasons"] = "\n".join(ctrl.reasons)
        f.attrs["gamma"] = ctrl.gamma
        f.attrs["gamma_optimal"] = ctrl.gamma_optimal
        f.attrs["gamma_post"] = ctrl.gamma_post
        f.attrs["order"] = ctrl.order
        f.attrs["order_before_freqsep"] = ctrl.order_before
        f.attrs["dt"] = ctrl.dt
        f.attrs["sample_rate_hz"] = 1.0 / ctrl.dt
        f.attrs["discretisation"] = ctrl.discretisation
        f.attrs["delay_samples"] = 1
        f.attrs["design_speed_hz"] = ctrl.design_speed_hz
        if math.isfinite(ctrl.gap_m) and ctrl.gap_m > 0:
            f.attrs["bearing_gap_m"] = ctrl.gap_m
        f.attrs["model_states"] = ctrl.model_states
        f.attrs["model_config_sha256"] = ctrl.model_config_sha256
        f.attrs["model_sha256"] = ctrl.model_sha256
        f.attrs["notes"] = "\n".join(ctrl.notes)
        f.attrs["info"] = json.dumps(ctrl.info, default=_jsonable)
        f.attrs["convention"] = ("u [A] = K(s) y [m], positive feedback (the sign is in K); "
                                 "y = internal relative displacements, u = current demands")
        if v is not None:
            f.attrs["iso14839_zone"] = v.zone
        c = f.create_group("controller")
        write_array(c, "axes", np.array(ctrl.axes, dtype=object), "1")
        write_array(c, "current_limit", ctrl.current_limit, "A")
        write_array(c, "ki", ctrl.ki, "N/A")
        _ss_group(c.create_group("continuous"), ctrl.Kc)
        _ss_group(c.create_group("discrete"), ctrl.Kd)
        if ctrl.weights_text:
            write_text(f, "weights", ctrl.weights_text)
        if ctrl.gains:
            g = f.create_group("gains")
            for k, val in ctrl.gains.items():
                g.attrs[k] = val
        if v is not None:
            _write_verification(f.create_group("verification"), v)
        if ctrl.loops is not None:
            _write_loops(f.require_group("verification").create_group("loops"), ctrl.loops)
        if ctrl.sigma:
            g = f.create_group("design_sigma")
            g.attrs["note"] = ("largest singular value of each unweighted closed-loop channel "
                               "of Figure 7.6 (design plant, continuous post-processed "
                               "controller) and its bound gamma_post / (|W_z| |W_w|)")
            g.attrs["gamma"] = ctrl.gamma_post
            write_array(g, "frequency_hz", ctrl.sigma_freqs_hz, "Hz")
            for k, (sv, bound, label) in ctrl.sigma.items():
                write_array(g, f"{k}_sigma", sv, "per unit", label=label)
                write_array(g, f"{k}_bound", bound, "per unit", label=label)


def _write_loops(g, lc: LoopCurves) -> None:
    g.attrs["note"] = ("digital loop (one sample delay, ZOH) on the full model, direct "
                       "channels per axis; S = S_ii, T = 1 - S_ii, KS = (K S)_ii current per "
                       "displacement disturbance at the sensor, L = negative-feedback return "
                       "ratio of each loop broken at its sensor, the others closed")
    write_array(g, "speeds_hz", lc.speeds_hz, "Hz")
    write_array(g, "frequency_hz", lc.freqs_hz, "Hz")
    write_array(g, "S", lc.S, "1")
    write_array(g, "KS", lc.KS, "A/m")
    write_array(g, "L", lc.L, "1")


def _jsonable(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return [_jsonable(x) for x in o.tolist()] if o.dtype.kind != "c" else \
            [[float(x.real), float(x.imag)] for x in o.ravel()]
    if isinstance(o, complex):
        return [o.real, o.imag]
    raise TypeError(type(o))


def _write_verification(g, v: Verification) -> None:
    g.attrs["design_speed_hz"] = v.design_speed_hz
    g.attrs["max_zone"] = v.max_zone
    g.attrs["iso14839_zone"] = v.zone
    g.attrs["unbalance"] = v.unbalance
    g.attrs["zone_limits"] = "ISO 14839-3 on max |S|: A < 3 (9.5 dB), B < 4 (12 dB), " \
                             "C < 5 (14 dB), D above"
    g.attrs["margins_note"] = ("digital loop (discrete controller, one sample delay, "
                               "zero-order hold) on the full model; loop broken at each "
                               "internal sensor in turn, the others closed")
    for name, data, units in (
            ("speeds_hz", v.speeds_hz, "Hz"),
            ("max_real_continuous", v.max_real_continuous, "1/s"),
            ("spectral_radius_digital", v.spectral_radius_digital, "1"),
            ("stable_continuous", v.stable_continuous.astype(np.int8), "1"),
            ("stable_digital", v.stable_digital.astype(np.int8), "1"),
            ("gain_margin_db", v.gm_db, "dB"), ("gain_margin_lower_db", v.gm_lower_db, "dB"),
            ("phase_margin_deg", v.pm_deg, "deg"), ("sensitivity_peak", v.sens_peak, "1"),
            ("sensitivity_peak_hz", v.sens_peak_hz, "Hz"),
            ("modes_open_hz", v.modes_open_hz, "Hz"), ("modes_open_zeta", v.modes_open_zeta, "1"),
            ("modes_closed_hz", v.modes_closed_hz, "Hz"),
            ("modes_closed_zeta", v.modes_closed_zeta, "1")):
        write_array(g, name, data, units)
    r = g.create_group("response")
    r.attrs["note"] = ("design speed; direct channels (axis i -> sensor i); digital loop. "
                       "abs_d: rotor force at the bearing -> absolute (Figure 7.7); rel_u/abs_u: "
                       "current excitation added to the demand -> internal/external "
                       "(Figures 7.20, 7.27)")
    for name, data, units in (("frequency_hz", v.freqs_hz, "Hz"),
                              ("open_abs_d", v.open_abs_d, "m/N"),
                              ("closed_abs_d", v.closed_abs_d, "m/N"),
                              ("open_rel_u", v.open_rel_u, "m/A"),
                              ("closed_rel_u", v.closed_rel_u, "m/A"),
                              ("open_abs_u", v.open_abs_u, "m/A"),
                              ("closed_abs_u", v.closed_abs_u, "m/A")):
        write_array(r, name, data, units)
    u = g.create_group("unbalance")
    u.attrs["note"] = (f"synchronous forward unbalance {v.unbalance}; absolute amplitude "
                       "at the external sensors")
    write_array(u, "speed_hz", v.unb_speeds_hz, "Hz")
    write_array(u, "open", v.unb_open, "m")
    write_array(u, "closed", v.unb_closed, "m")
    write_array(u, "current", v.unb_current, "A", note="current demand amplitude, closed loop")


@dataclass
class LoadedController:
    """What later stages need from a controller artifact."""

    path: str
    kind: str
    axes: list[str]
    Kc: H.SS
    Kd: H.SS
    current_limit: np.ndarray
    model_states: int
    model_config_sha256: str
    verified: bool
    reasons: list[str]
    gamma: float
    attrs: dict

    def check_model(self, model_states: int, model_config_sha256: str) -> None:
        """InputError unless the controller was built for this model."""
        if model_states != self.model_states or (
                self.model_config_sha256 and model_config_sha256
                and model_config_sha256 != self.model_config_sha256):
            raise InputError(
                f"controller built for a {self.model_states}-state model with config "
                f"{self.model_config_sha256[:12]}, not this {model_states}-state model with "
                f"config {model_config_sha256[:12]}", file=self.path)


def load_controller(path: str | Path, force: bool = False) -> LoadedController:
    """Read a 'rotor-controller' artifact; InputError if it failed verification unless
    ``force``."""
    with Artifact(path, FORMAT) as art:
        at = art.attrs()
        kind = str(at.get("kind", ""))
        if kind not in KINDS:
            raise InputError(f"attribute 'kind' is {kind!r}; expected one of {KINDS}",
                             file=str(path))
        axes = [str(x) for x in art.array("controller/axes", kind="text")]
        a = len(axes)
        if not a or len(set(axes)) != a:
            raise InputError(f"dataset /controller/axes is {axes}; expected distinct axis "
                             "names", file=str(path), field="/controller/axes")

        def ss(grp: str, dt: float | None) -> H.SS:
            # issue 23: real matrices of consistent shapes, refused naming the dataset
            A = art.array(f"controller/{grp}/A", kind="real")
            n = A.shape[0] if A.ndim == 2 else 0
            if A.size or A.ndim == 2:
                A = art.array(f"controller/{grp}/A", (n, n), kind="real")
            A = A.reshape(n, n)
            B = art.array(f"controller/{grp}/B", kind="real")
            C = art.array(f"controller/{grp}/C", kind="real")
            if n:
                B = art.array(f"controller/{grp}/B", (n, a), kind="real")
                C = art.array(f"controller/{grp}/C", (a, n), kind="real")
            return H.SS(A, B.reshape(n, a), C.reshape(a, n),
                        art.array(f"controller/{grp}/D", (a, a), kind="real"), dt)

        Kc = ss("continuous", None)
        Kd = ss("discrete", float(at.get("dt", 0.0)))
        verified = bool(at.get("verified", False))
        reasons = [s for s in str(at.get("reasons", "")).split("\n") if s]
        out = LoadedController(
            str(path), kind, axes, Kc, Kd, art.array("controller/current_limit", (a,),
                                                     kind="real"),
            int(at.get("model_states", 0)), str(at.get("model_config_sha256", "")), verified,
            reasons, float(at.get("gamma", float("nan"))), at)
    if not verified and not force:
        raise InputError("the controller failed verification (" + "; ".join(reasons[:3])
                         + "); pass force=True (or --force) to use it anyway", file=str(path))
    return out


def summary(ctrl: Controller) -> dict:
    """The `--json` object."""
    v = ctrl.verification
    out: dict = {"kind": ctrl.kind, "order": ctrl.order,
                 "order_before_freqsep": ctrl.order_before,
                 "gamma": None if math.isnan(ctrl.gamma) else ctrl.gamma,
                 "verified": ctrl.verified, "reasons": ctrl.reasons,
                 "sample_rate_hz": 1.0 / ctrl.dt, "notes": ctrl.notes}
    if ctrl.kind == "hinf":
        out["gamma_optimal"] = ctrl.gamma_optimal
        out["gamma_post"] = ctrl.gamma_post
    if ctrl.gains:
        out["gains"] = ctrl.gains
    for k in ("pd_consistency", "rotor_mode"):
        if k in ctrl.info:
            out[k] = ctrl.info[k]
    if v is not None:
        out["stable_all_speeds"] = bool(np.all(v.stable_continuous) and
                                        np.all(v.stable_digital))
        out["stable_continuous"] = {f"{s:g}": bool(b) for s, b in
                                    zip(v.speeds_hz, v.stable_continuous, strict=True)}
        out["stable_digital"] = {f"{s:g}": bool(b) for s, b in
                                 zip(v.speeds_hz, v.stable_digital, strict=True)}
        out["sensitivity_peak"] = {ax: float(p) for ax, p in
                                   zip(ctrl.axes, v.sens_peak_axis, strict=True)}
        kpk = np.argmax(v.sens_peak, axis=0)
        out["sensitivity_peak_hz"] = {ax: float(v.sens_peak_hz[k, j]) for j, (ax, k) in
                                      enumerate(zip(ctrl.axes, kpk, strict=True))}
        out["iso14839_zone"] = v.zone
        out["gain_margin_db"] = {ax: float(x) for ax, x in
                                 zip(ctrl.axes, v.gm_db.min(axis=0), strict=True)}
        out["phase_margin_deg"] = {ax: float(x) for ax, x in
                                   zip(ctrl.axes, np.min(np.abs(v.pm_deg), axis=0),
                                       strict=True)}
        out["unbalance_peak_m"] = {"open": float(v.unb_open.max()),
                                   "closed": float(v.unb_closed.max())}
        out["unbalance_reduction"] = float(v.unb_closed.max() / v.unb_open.max())
        out["unbalance_peak_current_a"] = float(v.unb_current.max())
        out["current_limit_a"] = float(np.min(ctrl.current_limit))
    return out

