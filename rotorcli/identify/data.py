"""Records prepared for fitting, the simulation of a record by the reduced test system,
and the H1 FRF estimate."""

from __future__ import annotations

import threading
from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from ..errors import InputError
from ..fe.assembly import Model
from ..normalise import RECORD_FLOOR, channel_scale
from ..records import Record, check_axes
from .model import ReducedSystem


# data
@dataclass
class RecordData:
    """One record prepared for fitting: u (N, a) A, y (N, ny) m, fs Hz."""

    name: str
    u: np.ndarray
    y: np.ndarray
    fs: float
    # (ny,) RMS of each measured channel (mean removed), m, floored at RECORD_FLOOR x the
    # largest channel's (normalise.channel_scale): the fit's per-channel weights are 1 / scale
    scale: np.ndarray
    frf: FRF | None = None
    time: np.ndarray | None = None
    edge: np.ndarray | None = None  # (N - 1,) switch time of u between samples, / h (0, 1]
    bias_a: float = 0.0  # the record's bias current, A
    # (a,) the record's bias over the model's per axis (None: the model's bias)
    bias_scale: np.ndarray | None = None


@dataclass
class FRF:
    """H1 estimate: freq_hz (F,), H (F, ny, a) m/A, weight (F, ny, a) = |H| / sigma_H,
    sigma (F, ny, a) m/A the standard error of H."""

    freq_hz: np.ndarray
    H: np.ndarray
    weight: np.ndarray
    sigma: np.ndarray
    # (F, ny, a) |H_model| / sigma of the stage's starting model (set per frequency stage)
    model_weight: np.ndarray | None = None


def prepare(records: list[tuple[str, Record]], model: Model, any_bias: bool = False
            ) -> list[RecordData]:
    """Check each record against the model (axes, external sensors) and prepare it.

    A record at another bias current than the model's is refused unless ``any_bias``; then
    it carries its ``bias_scale`` (its bias / the model's, per axis) and is simulated with
    kn ~ ib^2, ki ~ ib (eq. 5.12, :meth:`ReducedSystem.matrices`)."""
    out = []
    rates = set()
    for name, rec in records:
        try:
            check_axes(rec, model.axes)
        except InputError as exc:
            raise InputError(str(exc).split(": ", 1)[-1], file=name) from None
        if rec.external is None or sorted(model.external_axes) != sorted(rec.axes):
            raise InputError("the record has no external sensors matching the model's "
                             f"{model.external_axes}", file=name)
        ext = rec.external[:, [list(rec.axes).index(ax) for ax in model.external_axes]]
        if rec.speed is not None and np.any(rec.speed > 0):
            raise InputError("identification uses standstill records (speed 0)", file=name)
        if rec.n < 64:
            raise InputError(f"only {rec.n} samples; at least 64 are needed", file=name)
        ib = float(np.max(model.bias_current)) if len(model.bias_current) else 0.0
        other = abs(rec.bias_current_a - ib) > 0.01 * max(ib, 1e-9)
        if other and not (any_bias and ib > 0 and rec.bias_current_a > 0):
            why = ("identify from records at the model's bias" if not any_bias else
                   "records at another bias need a model with biased bearings and a "
                   "positive bias")
            raise InputError(f"bias_current_a = {rec.bias_current_a:g} A, the model's bearings "
                             f"are linearised at {ib:g} A (kn ~ ib^2, ki ~ ib): {why}",
                             file=name, field="bias_current_a")
        scale = None
        if other:
            nb = np.where(model.bias_current > 0, model.bias_current, 1.0)
            scale = np.where(model.bias_current > 0, rec.bias_current_a / nb, 1.0)
        rates.add(rec.sample_rate_hz)
        y = np.hstack([rec.internal, ext])
        u = rec.current.astype(float)
        out.append(RecordData(name, u, y, float(rec.sample_rate_hz),
                              channel_scale(np.std(y, axis=0), RECORD_FLOOR), time=rec.time,
                              edge=prbs_edges(rec, u), bias_a=float(rec.bias_current_a),
                              bias_scale=scale))
    return out


def prbs_edges(rec: Record, u: np.ndarray) -> np.ndarray | None:
    """Where, within each sample interval, a PRBS record's current really switched.

    The PRBS is held for 1/prbs_clock_hz s and switches on the control clock (the record's
    ``control_rate_hz``), which need not be a multiple of the clock at the record's rate:
    at 5 kHz a 400 Hz clock edge falls every 12.5 samples, so every other edge is half a
    sample before the recorded step. Simulating the recorded current as a ZOH at the
    record's rate moves those edges by h/2 (a delay of 0.1 ms, 16 deg at 450 Hz, on half
    the edges: a model error that doubles the nominal model's NRMSE floor). Returns, for
    each interval [t_k, t_k+1] in which u changes, the switch time (t_s - t_k) / h in
    (0, 1], else 1 (a plain ZOH); None when the record carries no PRBS clock or every edge
    is on the record's grid.
    """
    clock = float(rec.attrs.get("prbs_clock_hz", 0) or 0)
    ctrl = float(rec.attrs.get("control_rate_hz", 0) or 0)
    if rec.kind != "prbs" or clock <= 0 or ctrl <= 0 or len(u) < 2:
        return None
    fs = float(rec.sample_rate_hz)
    h = 1.0 / fs
    frac = np.ones(len(u) - 1)
    j = np.nonzero(np.any(np.diff(u, axis=0) != 0, axis=1))[0]
    t1 = (j + 1) * h  # the record's clock starts with the test signal (t = 0)
    m = np.floor(t1 * clock + 1e-9)  # the clock bit held at t_j+1
    ts = np.ceil(m / clock * ctrl - 1e-6) / ctrl  # its first control tick
    f = (ts - j * h) / h
    ok = (f > 1e-9) & (f <= 1.0 + 1e-9)
    frac[j[ok]] = np.minimum(f[ok], 1.0)
    frac = np.round(frac, 9)
    return None if np.all(frac == 1.0) else frac


def check_frf_records(data: list[RecordData], segment_s: float, axes: list[str]) -> None:
    """(issue 23) Refuse a record too short or too poor for the H1 estimate of the frequency
    stages (:func:`welch_frf`): it needs more Welch segments than input axes (their S_uu is
    singular otherwise) and a current that moves on every axis."""
    for d in data:
        n, a = d.u.shape
        L = int(min(round(segment_s * d.fs), n // 2))
        step = max(L // 2, 1)
        segments = (n - L) // step + 1 if L > 0 else 0
        if segments <= a:
            raise InputError(f"{n} samples ({n / d.fs:.3g} s) give {segments} Welch segment(s) "
                             f"of segment_s = {segment_s:g} s; the frequency stages need more "
                             f"than {a} (the input axes): record at least "
                             f"{segment_s * (1 + a / 2):.3g} s", file=d.name, field="/time")
        quiet = [axes[j] if j < len(axes) else str(j) for j in range(a)
                 if not np.std(d.u[:, j]) > 0]
        if quiet:
            raise InputError(f"the current is constant on axis {', '.join(quiet)}: the "
                             "identification needs a test current on every axis (a PRBS "
                             "record)", file=d.name, field="/current")


def check_sample_rates(data: list[RecordData], basis_max_hz: float, f_max_hz: float) -> None:
    """The records' Nyquist frequency must cover the frequency stage band."""
    for d in data:
        if f_max_hz >= d.fs / 2:
            raise InputError(f"sample rate {d.fs:g} Hz: its Nyquist frequency is below the "
                             f"fitted band's upper limit {f_max_hz:g} Hz", file=d.name)


def delayed_input(u: np.ndarray, edge: np.ndarray | None, h: float, delay_s: float
                  ) -> tuple[np.ndarray, np.ndarray | None]:
    """The held current ``u`` (N, a) (switching inside interval k at ``edge[k]`` x h, or at
    its end) delayed by ``delay_s``: (u', edge') in the same form, u'(t) = u(t - delay).
    Needs at most one switch per interval, as a PRBS or a sample-held signal has."""
    if delay_s <= 0:
        return u, edge
    n = len(u)
    f = np.ones(n - 1) if edge is None else edge
    j = np.nonzero(np.any(np.diff(u, axis=0) != 0, axis=1))[0]
    t_new = (j + f[j]) * h + delay_s  # switch times, delayed
    k = np.ceil(t_new / h - 1e-9).astype(int) - 1  # interval that now holds each switch
    ok = k < n - 1
    j, t_new, k = j[ok], t_new[ok], k[ok]
    if len(np.unique(k)) < len(k):
        raise InputError("the current switches twice within a sample interval after the "
                         "delay: cannot be simulated exactly", field="loop_delay_s")
    # u'_m = u after every switch with t_new <= t_m, else the initial value
    idx = np.searchsorted(t_new, np.arange(n) * h + 1e-12 * h, side="right")
    values = np.vstack([u[:1], u[j + 1]])
    u2 = values[idx]
    e2 = np.ones(n - 1)
    e2[k] = np.round((t_new - k * h) / h, 9)
    return u2, (None if np.all(e2 == 1.0) else e2)


def simulate(rs: ReducedSystem, theta: np.ndarray, d: RecordData,
             actuator: bool = True) -> np.ndarray:
    """Outputs (N, ny) m of the reduced test system from rest to the record's currents.

    ZOH at the record's rate h = 1/fs, mode by mode (x = V z):
    z_{k+1} = e^{lambda h} z_k + (e^{lambda h} - 1)/lambda W u_k, y_k = Re(Cv z_k); a
    complex pair is run once and doubled, real modes once. Where the current switched
    inside the interval, at t_k + delta (``d.edge``, :func:`prbs_edges`), the exact
    increment adds (e^{lambda (h - delta)} - 1)/lambda W (u_{k+1} - u_k). The model's
    actuator (``actuator``): its lag as a state per axis, its delay by moving every switch
    of the current (:func:`delayed_input`). The recursions of all the modes run in one
    compiled pass in real arithmetic (:func:`_modal_scan`: 1.7 ms for 26 modes x 8000
    samples, a third of the per-mode ``lfilter`` loop with its complex products).
    """
    lam, Cv, W = rs.eigen(theta, actuator, d.bias_scale, d.bias_a)
    h = 1.0 / d.fs
    if actuator and rs.ps.delay_s > 0:
        u2, e2 = delayed_input(d.u, d.edge, h, rs.ps.delay_s)
        d = replace(d, u=u2, edge=e2)
    e1 = np.exp(lam * h)
    small = np.abs(lam) < 1e-9
    g = np.where(small, h, (e1 - 1.0) / np.where(small, 1.0, lam))
    sel, fac = modal_selection(lam)
    G = g[sel, None] * W[sel]  # (m', a) per-sample modal input gain
    extra = np.zeros((0, 2 * len(sel)))
    if d.edge is not None:  # the exact increment of the switches inside an interval
        du = np.diff(d.u, axis=0)
        extra = np.zeros((len(d.u), 2 * len(sel)))
        for f in np.unique(d.edge[d.edge < 1.0]):
            mask = np.nonzero(d.edge == f)[0]
            g2 = (np.exp(lam[sel] * h * (1.0 - f)) - 1.0) / np.where(small[sel], 1.0, lam[sel])
            g2 = np.where(small[sel], h * (1.0 - f), g2)
            G2 = g2[:, None] * W[sel]
            extra[mask] = du[mask] @ np.hstack([G2.real.T, G2.imag.T])
    mu = e1[sel]
    z = _modal_scan(mu.real.copy(), mu.imag.copy(), np.ascontiguousarray(G.real.T),
                    np.ascontiguousarray(G.imag.T), np.ascontiguousarray(d.u, dtype=float),
                    extra)  # (N, 2 m') [Re, Im] of z
    Cs = Cv[:, sel] * fac  # (ny, m')
    return z @ np.vstack([Cs.real.T, -Cs.imag.T])


def modal_selection(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The modes :func:`simulate` runs, of the eigenvalues ``lam`` (m,) of a real system:
    (sel (m',) the upper complex and the real ones, fac (m',) 2 for a complex mode, whose
    conjugate it stands for, 1 for a real one)."""
    up = lam.imag > 1e-9 * np.maximum(np.abs(lam), 1.0)
    real = np.abs(lam.imag) <= 1e-9 * np.maximum(np.abs(lam), 1.0)
    sel = np.nonzero(up | real)[0]
    return sel, np.where(up[sel], 2.0, 1.0)


@njit(cache=True, nogil=True)
def _modal_scan(mr: np.ndarray, mi: np.ndarray, gr: np.ndarray, gi: np.ndarray,
                u: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """The modes' first-order recursions z_k[0] = 0, z_k[t] = mu_k z_k[t - 1] + v_k[t - 1]
    with the modal inputs v_k[t] = sum_a G_ka u_a[t] (+ ``extra``) (what
    ``lfilter([0, 1], [1, -mu_k], v_k)`` gives per mode, for every mode in one compiled
    pass, the modes side by side in the inner loop). ``mr``, ``mi`` (m,) real and imaginary
    parts of mu; ``gr``, ``gi`` (a, m) of G; ``u`` (N, a); ``extra`` (N, 2 m) real then
    imaginary parts added to v, or (0, 2 m) for none. Returns z (N, 2 m), real then
    imaginary parts."""
    n, na = u.shape
    m = mr.shape[0]
    has_extra = extra.shape[0] > 0
    z = np.empty((n, 2 * m))
    zr = np.zeros(m)
    zi = np.zeros(m)
    vr = np.empty(m)
    vi = np.empty(m)
    for t in range(n):
        for k in range(m):
            vr[k] = 0.0
            vi[k] = 0.0
        for j in range(na):
            uj = u[t, j]
            for k in range(m):
                vr[k] += gr[j, k] * uj
                vi[k] += gi[j, k] * uj
        if has_extra:
            for k in range(m):
                vr[k] += extra[t, k]
                vi[k] += extra[t, m + k]
        for k in range(m):
            a = zr[k]
            b = zi[k]
            z[t, k] = a
            z[t, m + k] = b
            zr[k] = mr[k] * a - mi[k] * b + vr[k]
            zi[k] = mr[k] * b + mi[k] * a + vi[k]
    return z


@dataclass(frozen=True)
class _InputSpectra:
    """The input side of :func:`welch_frf` for one current record and band: segment
    indices idx (S, L), Hann window w (L,), bins sel (L//2+1,) bool and freq_hz (F,), input
    transforms Uf (S, F, a), S_uu (F, a, a) and its inverse."""

    idx: np.ndarray
    w: np.ndarray
    sel: np.ndarray
    freq_hz: np.ndarray
    Uf: np.ndarray
    Suu: np.ndarray
    Suu_inv: np.ndarray


#: the last few records' input spectra: {key: (u, spectra)} (u held so that its id stays
#: its own); a frequency stage evaluates the FRF of every simulated output against the
#: same recorded currents
_SPECTRA_CACHE: dict[tuple, tuple[np.ndarray, _InputSpectra]] = {}
_SPECTRA_CACHE_SIZE = 8
_SPECTRA_LOCK = threading.Lock()  # the fit's finite differences run on threads


def _input_spectra(u: np.ndarray, fs: float, segment_s: float, f_lo: float, f_hi: float
                   ) -> _InputSpectra:
    """:class:`_InputSpectra` of the currents ``u`` (N, a), cached per array (never
    modified in place here: the records' currents are read-only inputs)."""
    key = (id(u), u.shape, float(fs), float(segment_s), float(f_lo), float(f_hi))
    with _SPECTRA_LOCK:
        hit = _SPECTRA_CACHE.get(key)
    if hit is not None and hit[0] is u:
        return hit[1]
    n = len(u)
    L = int(min(round(segment_s * fs), n // 2))
    step = max(L // 2, 1)
    starts = np.arange(0, n - L + 1, step)
    w = np.hanning(L)
    idx = starts[:, None] + np.arange(L)[None, :]
    Uf = np.fft.rfft((u[idx] - u[idx].mean(axis=1, keepdims=True)) * w[None, :, None], axis=1)
    f = np.fft.rfftfreq(L, 1.0 / fs)
    sel = (f >= f_lo) & (f <= f_hi)
    Uf, f = Uf[:, sel], f[sel]
    Suu = np.einsum("sfa,sfb->fab", Uf, Uf.conj()) / len(starts)
    out = _InputSpectra(idx, w, sel, f, Uf, Suu, np.linalg.inv(Suu))
    with _SPECTRA_LOCK:
        if len(_SPECTRA_CACHE) >= _SPECTRA_CACHE_SIZE:
            _SPECTRA_CACHE.pop(next(iter(_SPECTRA_CACHE)))
        _SPECTRA_CACHE[key] = (u, out)
    return out


def welch_frf(u: np.ndarray, y: np.ndarray, fs: float, segment_s: float, f_lo: float,
              f_hi: float) -> FRF:
    """MIMO H1 = S_yu S_uu^-1 (Welch: Hann, 50 % overlap) on [f_lo, f_hi] Hz, with the
    per-bin standard error sigma^2 = S_nn,o [S_uu^-1]_aa / (n_segments - a) and weight
    |H_oa| / sigma. S_nn = S_yy - H S_uu H^* is the residual of a fit of a inputs to
    n_segments averages: it has n_segments - a degrees of freedom (with n_segments in the
    denominator, 4 inputs and 7 segments, sigma came out 0.65 x too small and 2 % of the
    bins of a structurally zero x-to-y entry passed as significant). The input side
    (segments, U, S_uu^-1) is computed once per current record (:func:`_input_spectra`)."""
    sp = _input_spectra(u, fs, segment_s, f_lo, f_hi)
    S = len(sp.idx)
    H, Yf = _welch_h(sp, y)
    Syy = np.einsum("sfo,sfo->fo", Yf, Yf.conj()).real / S
    Spred = np.einsum("foa,fab,fob->fo", H, sp.Suu, H.conj()).real
    Snn = np.maximum(Syy - Spred, 1e-12 * Syy.max())
    dof = max(S - u.shape[1], 1)
    var = Snn[:, :, None] * np.real(np.einsum("faa->fa", sp.Suu_inv))[:, None, :] / dof
    sigma = np.sqrt(var)
    return FRF(sp.freq_hz, H, np.abs(H) / sigma, sigma)


def welch_h(u: np.ndarray, y: np.ndarray, fs: float, segment_s: float, f_lo: float,
            f_hi: float) -> np.ndarray:
    """The H1 estimate H (F, ny, a) m/A of :func:`welch_frf` alone (the same numbers),
    without its noise statistics: what a frequency stage's residual uses of each
    simulated record's FRF."""
    return _welch_h(_input_spectra(u, fs, segment_s, f_lo, f_hi), y)[0]


def _welch_h(sp: _InputSpectra, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H = S_yu S_uu^-1 (F, ny, a), the outputs' segment transforms Yf (S, F, ny)) of the
    outputs ``y`` (N, ny) against the input spectra ``sp``."""
    yi = y[sp.idx]
    Yf = np.fft.rfft((yi - yi.mean(axis=1, keepdims=True)) * sp.w[None, :, None],
                     axis=1)[:, sp.sel]
    Syu = np.einsum("sfo,sfb->fob", Yf, sp.Uf.conj()) / len(sp.idx)
    return Syu @ sp.Suu_inv, Yf
