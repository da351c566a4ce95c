"""The analytic Jacobian of the time-domain output error (issue 21): the derivatives of a
record's simulated outputs (:func:`.data.simulate`) with respect to the factors, on the
modal form of the reduced test system, in place of one simulation per finite-difference
column.

The reduced system is affine in the factors (:meth:`.model.ReducedSystem.matrices`), so
the state matrix A (m, m) and input matrix Bin (m, a) have exact derivatives dA_p, dBin_p
(only their rows of q'' are touched) and the output rows dCout_p (``sensor_scale``). With
A V = V diag(lambda) (distinct eigenvalues) and Ad_p = V^-1 dA_p V (m, m), first-order
perturbation gives::

    dlambda_k = Ad_p[k, k],   dV = V E_p,  E_p[k, l] = Ad_p[k, l] / (lambda_l - lambda_k),
    dW = -E_p W + V^-1 dBin_p,   dCv = dCout_p V + Cv E_p          (E_p[k, k] = 0)

and the exact derivative of the discrete modal recursion that :func:`.data.simulate` runs,
z_k[t + 1] = mu_k z_k[t] + G_k u[t] (+ the switch increments G2_k du[t]), mu = e^{lambda h},
G = g(lambda) W, g = (e^{lambda h} - 1) / lambda, is itself a modal recursion with the same
poles::

    s_k[t + 1] = mu_k s_k[t] + dmu_k z_k[t] + dG_k u[t] (+ dG2_k du[t]),
    dmu = h mu dlambda,  dG = g dW + g'(lambda) dlambda W,
    dy = Re sum_k fac_k (Cv_k s_k + dCv_k z_k)

(:func:`_sensitivity_scan`: one compiled pass per factor, no eigen-decomposition of its
own). Where two eigenvalues coincide (relative gap below :data:`DEGENERATE_GAP`: the x
and y modes of a round shaft) their eigenvectors have no derivative, and their coupling by
a factor enters as the Frechet derivative of e^{A h} has it there, h mu Ad_p[k, l]
(:func:`modal_derivatives`).

Cost (issue 21, measured on the thesis rig, 26 modes, 8000 samples, 23 factors): a
Jacobian in 0.11 s of CPU against 0.21 s for forward differences when timed alone, but no
gain within `rotor identify`'s time stages (the same CPU time over the run, min of two runs
each: each difference column is itself one modal scan, and the sensitivity scan and its
output product cost about as much as a scan plus its eigen-decomposition). The stages
therefore keep scipy's differences; this is the exact Jacobian, checked against central
differences (tests/test_identify_jacobian.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .data import ModalRun, RecordData, modal_run
from .model import ReducedSystem

#: relative eigenvalue gap |lambda_l - lambda_k| / max |lambda| below which two modes count
#: as one eigenvalue (the error of either formula there is about 1e-7 relative)
DEGENERATE_GAP = 1e-7
#: |lambda tau| below which g' comes from its series (the closed form cancels)
SERIES_BELOW = 1e-3


def zoh_gain_derivative(lam: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """(g (m,) s, dg/dlambda (m,) s^2) of g(lambda) = (e^{lambda tau} - 1) / lambda, the
    zero-order-hold gain over ``tau`` s (g = tau at lambda = 0), for eigenvalues ``lam``
    (m,) rad/s."""
    x = lam * tau
    zero = np.abs(lam) < 1e-9  # as :func:`.data.modal_run`
    lz = np.where(zero, 1.0, lam)
    e = np.exp(x)
    g = np.where(zero, tau, (e - 1.0) / lz)
    dg = np.where(np.abs(x) < SERIES_BELOW, tau**2 * (0.5 + x / 3.0 + x * x / 8.0),
                  (tau * e - g) / lz)
    return g, dg


def state_derivatives(rs: ReducedSystem, theta: np.ndarray, idx: np.ndarray,
                      actuator: bool = True, bias_scale: np.ndarray | None = None,
                      bias_a: float | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Derivatives of :meth:`ReducedSystem.state_space` in the factors ``idx`` (q,):
    (dA_mid (q, r, m), the rows of q'' of dA_p (the only ones that depend on theta);
    dB_mid (q, r, a), those of dBin_p; dgain (q, ny), the output rows' gains)."""
    ps = rs.ps
    P = len(theta)
    on = ps.active(np.full(P, 2.0), bias_a)[idx]  # 1 where the factor acts at this bias
    bs = np.ones(rs.Bf.shape[1]) if bias_scale is None else bias_scale
    dkn = ps.dkn[idx] * bs**2  # (q, a)
    dki = ps.dki[idx] * bs
    dK = rs.dK[idx] - np.einsum("ia,pa,ja->pij", rs.Bf, dkn, rs.Bf)
    dC = rs.dC[idx]
    dB = rs.Bf[None, :, :] * dki[:, None, :]  # (q, r, a)
    dK, dC, dB = (x * on[:, None, None] for x in (dK, dC, dB))
    bw = ps.bandwidth_hz if actuator else None
    if bw:
        dA_mid = np.concatenate([-dK, -dC, dB], axis=2)
        dB_mid = np.zeros_like(dB)
    else:
        dA_mid = np.concatenate([-dK, -dC], axis=2)
        dB_mid = dB
    ny = rs.Cy.shape[0]
    if rs.outputs and ps.dsy is not None:
        dgain = ps.dsy[idx]
    else:
        dgain = np.zeros((len(idx), ny))
    return dA_mid, dB_mid, dgain


def modal_derivatives(rs: ReducedSystem, run: ModalRun, dA_mid: np.ndarray,
                      dB_mid: np.ndarray, dgain: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First-order perturbation of the eigen-decomposition of ``run`` (module docstring):
    (D (q, m, m), dW (q, m, a), dCv (q, ny, m)). D is Ad_p on the clusters of equal
    eigenvalues (relative gap below :data:`DEGENERATE_GAP`) and 0 elsewhere: its diagonal
    is dlambda; within a cluster (a repeated eigenvalue: the x and y modes of a round
    shaft) the modes' own basis is arbitrary and the coupling Ad_p[k, l] enters as the
    Frechet derivative of f(lambda) does, f'(lambda) Ad_p[k, l], not through dV."""
    r = rs.r
    lam, V, W, Cv = run.lam, run.V, run.W, run.Cv
    q, _, m = dA_mid.shape
    Vinv = np.linalg.inv(V)
    Vi_mid = Vinv[:, r:2 * r]  # (m, r)
    X = (dA_mid.reshape(q * r, m) @ V).reshape(q, r, m)  # one GEMM for all factors
    Ad = (Vi_mid @ X.transpose(1, 0, 2).reshape(r, q * m)).reshape(m, q, m).transpose(1, 0, 2)
    gap = lam[None, :] - lam[:, None]  # [k, l] = lambda_l - lambda_k
    scale = max(float(np.max(np.abs(lam))), 1e-300)
    cluster = np.abs(gap) <= DEGENERATE_GAP * scale  # includes the diagonal
    inv_gap = np.where(cluster, 0.0, 1.0) / np.where(cluster, 1.0, gap)
    E = Ad * inv_gap[None]  # (q, m, m)
    D = Ad * cluster[None]
    dW = -(E @ W) + (Vi_mid @ dB_mid)  # (q, m, a)
    Cv0 = rs.Cy @ V[:r]  # the output rows without their gains
    dCv = Cv @ E + dgain[:, :, None] * Cv0[None]
    return D, dW, dCv


def output_jacobian(rs: ReducedSystem, theta: np.ndarray, run: ModalRun, idx: np.ndarray,
                    actuator: bool = True) -> np.ndarray:
    """d(simulated outputs)/d(theta_p) (q, N, ny) m of the record of ``run``
    (:func:`.data.modal_run` of ``rs`` at ``theta`` (P,), with ``actuator``) for the factors
    ``idx`` (q,) (module docstring)."""
    d = run.d
    dA_mid, dB_mid, dgain = state_derivatives(rs, theta, idx, actuator, d.bias_scale,
                                              d.bias_a)
    D, dW, dCv = modal_derivatives(rs, run, dA_mid, dB_mid, dgain)
    sel, fac, mu, h = run.sel, run.fac, run.mu, run.h
    lam_s = run.lam[sel]
    W_s = run.W[sel]
    dW_s = dW[:, sel]
    Ds = D[:, sel][:, :, sel]  # (q, m', m') the in-cluster couplings, dlambda on the diagonal
    pk, pl = np.nonzero(np.any(Ds != 0, axis=0) & ~np.eye(len(sel), dtype=bool))
    DW = Ds @ W_s  # (q, m', a)
    g, dg = zoh_gain_derivative(lam_s, h)
    dmu = h * mu[None, :] * np.einsum("pkk->pk", Ds)  # (q, m')
    cmu = h * mu[pk][None, :] * Ds[:, pk, pl]  # (q, pairs): the in-cluster couplings
    dG = g[None, :, None] * dW_s + dg[None, :, None] * DW
    dCs = dCv[:, :, sel] * fac  # (q, ny, m')
    Cs = run.Cv[:, sel] * fac
    Cmat = np.vstack([Cs.real.T, -Cs.imag.T])  # (2 m', ny)
    dCmat = np.concatenate([dCs.real.transpose(0, 2, 1), -dCs.imag.transpose(0, 2, 1)],
                           axis=1)  # (q, 2 m', ny)
    ny = Cmat.shape[1]
    q = len(idx)
    # the output rows' part dCv z of every factor in one product: (N, q ny)
    zd = run.z @ dCmat.transpose(1, 0, 2).reshape(2 * len(sel), q * ny)
    edges = _edge_terms(d, lam_s, dW_s, DW, h)
    u = np.ascontiguousarray(d.u, dtype=float)
    z = run.z
    none = np.zeros((0, 2 * len(sel)))
    out = np.empty((q, len(u), ny))
    for p in range(q):
        s = _sensitivity_scan(mu.real.copy(), mu.imag.copy(), dmu[p].real.copy(),
                              dmu[p].imag.copy(), pk, pl, cmu[p].real.copy(),
                              cmu[p].imag.copy(), np.ascontiguousarray(dG[p].real.T),
                              np.ascontiguousarray(dG[p].imag.T), u, z,
                              edges(p) if edges is not None else none)
        np.add(s @ Cmat, zd[:, p * ny:(p + 1) * ny], out=out[p])
    return out


def _edge_terms(d, lam_s: np.ndarray, dW_s: np.ndarray, DW: np.ndarray, h: float):
    """For a record whose current switches inside sample intervals (``d.edge``), a function
    p -> the extra modal input (N, 2 m') [Re, Im] of factor p's sensitivity recursion:
    dG2 du on the switching intervals, dG2 = g2 dW + g2' D W (g2 the hold gain over the
    rest h (1 - f) of the interval, ``dW_s`` (q, m', a), ``DW`` = D W (q, m', a)); None for
    a plain ZOH record."""
    if d.edge is None:
        return None
    du = np.diff(d.u, axis=0)
    parts = []
    for f in np.unique(d.edge[d.edge < 1.0]):
        mask = np.nonzero(d.edge == f)[0]
        g2, dg2 = zoh_gain_derivative(lam_s, h * (1.0 - f))
        parts.append((mask, g2, dg2))
    N, m = len(d.u), len(lam_s)

    def extra(p: int) -> np.ndarray:
        out = np.zeros((N, 2 * m))
        for mask, g2, dg2 in parts:
            dG2 = g2[:, None] * dW_s[p] + dg2[:, None] * DW[p]  # (m', a)
            out[mask] = du[mask] @ np.hstack([dG2.real.T, dG2.imag.T])
        return out

    return extra


@njit(cache=True, nogil=True)
def _sensitivity_scan(mr: np.ndarray, mi: np.ndarray, dr: np.ndarray, di: np.ndarray,
                      pk: np.ndarray, pl: np.ndarray, cr: np.ndarray, ci: np.ndarray,
                      gr: np.ndarray, gi: np.ndarray, u: np.ndarray, z: np.ndarray,
                      extra: np.ndarray) -> np.ndarray:
    """The sensitivity recursions s_k[0] = 0, s_k[t] = mu_k s_k[t - 1] + dmu_k z_k[t - 1]
    + sum_l c_kl z_l[t - 1] + sum_a dG_ka u_a[t - 1] (+ ``extra``), all modes in one pass
    (as :func:`.data._modal_scan`). ``mr``, ``mi`` (m,) mu; ``dr``, ``di`` (m,) dmu; the
    in-cluster couplings c as pairs: rows ``pk``, columns ``pl``, values ``cr`` + i ``ci``
    (n_pairs,); ``gr``, ``gi`` (a, m) dG; ``u`` (N, a); ``z`` (N, 2 m) the modal states
    [Re, Im]; ``extra`` (N, 2 m) or (0, 2 m). Returns s (N, 2 m), real then imaginary."""
    n, na = u.shape
    m = mr.shape[0]
    npair = pk.shape[0]
    has_extra = extra.shape[0] > 0
    s = np.empty((n, 2 * m))
    sr = np.zeros(m)
    si = np.zeros(m)
    vr = np.empty(m)
    vi = np.empty(m)
    for t in range(n):
        for k in range(m):
            zr = z[t, k]
            zi = z[t, m + k]
            vr[k] = dr[k] * zr - di[k] * zi
            vi[k] = dr[k] * zi + di[k] * zr
        for i in range(npair):
            k = pk[i]
            zr = z[t, pl[i]]
            zi = z[t, m + pl[i]]
            vr[k] += cr[i] * zr - ci[i] * zi
            vi[k] += cr[i] * zi + ci[i] * zr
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
            a = sr[k]
            b = si[k]
            s[t, k] = a
            s[t, m + k] = b
            sr[k] = mr[k] * a - mi[k] * b + vr[k]
            si[k] = mr[k] * b + mi[k] * a + vi[k]
    return s


def time_residual_jacobian(rs: ReducedSystem, theta: np.ndarray, data: list[RecordData],
                           idx: np.ndarray, mapper=map) -> np.ndarray:
    """The Jacobian (sum_k N_k ny, q) of the time-domain residual of the fit
    (:func:`.fit._residual_time`: per record the offset-free output error over each
    channel's scale, / sqrt(N_k), records stacked) at factors ``theta`` (P,) in the factors
    ``idx`` (q,), from :func:`output_jacobian`. ``mapper``: a map over the records (e.g. a
    thread pool's; the compiled scans release the GIL)."""

    def one(d: RecordData) -> np.ndarray:
        dy = output_jacobian(rs, theta, modal_run(rs, theta, d), idx)
        dy -= dy.mean(axis=1, keepdims=True)  # the residual's offset is removed
        dy *= 1.0 / (d.scale * np.sqrt(len(d.y)))
        return dy.reshape(len(idx), -1)

    # (q, m) stacked, returned as its transpose (Fortran order, as scipy's own differences)
    return np.concatenate(list(mapper(one, data)), axis=1).T
