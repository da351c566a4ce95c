"""The package's state-space object and the few LTI operations the synthesis path needs,
in numpy/scipy only (issue 21: python-control costs over a second to import, most of it
scipy.signal and matplotlib, which `rotor synth` never uses).

Each operation reproduces the arithmetic of the python-control 0.10 / scipy routine named
in its docstring, step for step (the same factorisations, products and their order), so
that a result is the same to rounding; :mod:`rotorcli.control.interop` converts to
python-control objects where python-control is the tool (feedback, interconnect, balred),
and tests/test_control_interop.py checks both against python-control.

Sign convention: u = +K y (:data:`FEEDBACK_SIGN`, stated in :mod:`rotorcli.control.interop`).
"""

from __future__ import annotations

import numpy as np

FEEDBACK_SIGN = +1  # u = +K y; python-control's feedback() default is -1


def _labels(given, prefix: str, k: int) -> list[str]:
    """``given`` (None, a list of k names) or python-control's default ``prefix[i]``."""
    if given is None:
        return [f"{prefix}[{i}]" for i in range(k)]
    names = [str(x) for x in given]
    if len(names) != k:
        raise ValueError(f"{len(names)} signal names for {k} signals")
    return names


class SS:
    """``x' = A x + B u, y = C x + D u`` (continuous, ``dt`` = 0) or ``x_{k+1} = A x_k + B
    u_k`` (discrete, sample time ``dt`` s). A (n, n), B (n, m), C (p, n), D (p, m), float.

    ``SS(A, B, C, D, dt=None, inputs=None, outputs=None)``: ``dt`` None or 0 is continuous
    time; ``inputs``/``outputs``: signal names (default ``u[i]``/``y[i]``, as
    python-control). Plain attributes, so it pickles (the synthesis runs in a child
    process). :meth:`to_control` gives the python-control object.
    """

    def __init__(self, A, B, C, D, dt: float | None = None, inputs=None, outputs=None,
                 **_ignored) -> None:
        A, B, C, D = (np.asarray(x, dtype=float) for x in (A, B, C, D))
        D = D.reshape(D.shape if D.ndim == 2 else (1, 1) if D.size == 1 else (0, 0))
        n = A.shape[0] if A.ndim == 2 else 0
        self.A = A.reshape(n, n)
        self.B = B.reshape(n, D.shape[1])
        self.C = C.reshape(D.shape[0], n)
        self.D = D
        self.dt = 0 if dt is None else dt
        self.input_labels = _labels(inputs, "u", D.shape[1])
        self.output_labels = _labels(outputs, "y", D.shape[0])

    @classmethod
    def of(cls, sys) -> SS:
        """The SS of any state space with A, B, C, D, dt (and signal names, if it has any:
        a python-control StateSpace)."""
        return cls(sys.A, sys.B, sys.C, sys.D, sys.dt,
                   inputs=getattr(sys, "input_labels", None),
                   outputs=getattr(sys, "output_labels", None))

    @property
    def n(self) -> int:
        return self.A.shape[0]

    nstates = n

    @property
    def ninputs(self) -> int:
        return self.D.shape[1]

    @property
    def noutputs(self) -> int:
        return self.D.shape[0]

    def isctime(self) -> bool:
        return not self.dt

    def isdtime(self) -> bool:
        return bool(self.dt)

    def poles(self) -> np.ndarray:
        """Eigenvalues of A (n,) complex (python-control ``poles``: numpy ``eigvals``)."""
        return np.linalg.eigvals(self.A).astype(complex) if self.n else np.array([])

    def __call__(self, x) -> np.ndarray:
        """Transfer matrix at the complex point ``x`` (s, or z if discrete): (p, m); at an
        array of points (k,): (p, m, k), python-control's layout. By a solve per point."""
        pts = np.atleast_1d(np.asarray(x, dtype=complex))
        out = np.empty((self.noutputs, self.ninputs, len(pts)), dtype=complex)
        for k, s in enumerate(pts):
            if self.n:
                out[:, :, k] = self.C @ np.linalg.solve(s * np.eye(self.n) - self.A,
                                                        self.B) + self.D
            else:
                out[:, :, k] = self.D
        return out[:, :, 0] if np.ndim(x) == 0 else out

    def dcgain(self) -> np.ndarray:
        """Zero-frequency gain (p, m): K(0) continuous, K(1) discrete; real when it is."""
        g = self(0.0 if self.isctime() else 1.0)
        return g.real if np.all(np.isreal(g)) else g

    def to_control(self, **names):
        """The python-control ``StateSpace`` (imports python-control: not for the synthesis
        path). ``names``: python-control's keywords (inputs, outputs, name)."""
        import control

        kw = {"inputs": self.input_labels, "outputs": self.output_labels} | names
        return control.ss(self.A, self.B, self.C, self.D, self.dt, **kw)

    def __repr__(self) -> str:
        kind = f"dt={self.dt:g}" if self.dt else "continuous"
        return f"SS(n={self.n}, inputs={self.ninputs}, outputs={self.noutputs}, {kind})"


def lft(P: SS, K: SS, nu: int, ny: int) -> SS:
    """Lower linear fractional transformation F_l(P, K) = P11 + P12 K (I - P22 K)^-1 P21,
    K fed by P's last ``ny`` outputs into its last ``nu`` inputs, states [x_P; x_K].
    python-control 0.10's ``StateSpace.lft`` step for step: [y; u] solved from
    F = [[I, -D22], [-DK11, I]] with one ``numpy.linalg.solve``, then the same blocks.
    ValueError if F is singular (not well posed)."""
    nP, nK = P.n, K.n
    mP, pP = P.ninputs, P.noutputs
    B1, B2 = P.B[:, :mP - nu], P.B[:, mP - nu:]
    C1, C2 = P.C[:pP - ny], P.C[pP - ny:]
    D11, D12 = P.D[:pP - ny, :mP - nu], P.D[:pP - ny, mP - nu:]
    D21, D22 = P.D[pP - ny:, :mP - nu], P.D[pP - ny:, mP - nu:]
    Bb1, Bb2 = K.B[:, :ny], K.B[:, ny:]
    Cb1, Cb2 = K.C[:nu], K.C[nu:]
    Db11, Db12 = K.D[:nu, :ny], K.D[:nu, ny:]
    Db21, Db22 = K.D[nu:, :ny], K.D[nu:, ny:]
    F = np.block([[np.eye(ny), -D22], [-Db11, np.eye(nu)]])
    if np.linalg.matrix_rank(F) != ny + nu:
        raise ValueError("LFT not well-posed to working precision.")
    TH = np.linalg.solve(F, np.block(
        [[C2, np.zeros((ny, nK)), D21, np.zeros((ny, K.ninputs - ny))],
         [np.zeros((nu, nP)), Cb1, np.zeros((nu, mP - nu)), Db12]]))
    T11, T12 = TH[:ny, :nP], TH[:ny, nP:nP + nK]
    T21, T22 = TH[ny:, :nP], TH[ny:, nP:nP + nK]
    H11, H12 = TH[:ny, nP + nK:nP + nK + mP - nu], TH[:ny, nP + nK + mP - nu:]
    H21, H22 = TH[ny:, nP + nK:nP + nK + mP - nu], TH[ny:, nP + nK + mP - nu:]
    A = np.block([[P.A + B2 @ T21, B2 @ T22], [Bb1 @ T11, K.A + Bb1 @ T12]])
    B = np.block([[B1 + B2 @ H21, B2 @ H22], [Bb1 @ H11, Bb2 + Bb1 @ H12]])
    C = np.block([[C1 + D12 @ T21, D12 @ T22], [Db21 @ T11, Cb2 + Db21 @ T12]])
    D = np.block([[D11 + D12 @ H21, D12 @ H22], [Db21 @ H11, Db22 + Db21 @ H12]])
    return SS(A, B, C, D, P.dt or K.dt or None)


def feedback_matrix(A1: np.ndarray, B1: np.ndarray, C1: np.ndarray, D1: np.ndarray,
                    A2: np.ndarray, B2: np.ndarray, C2: np.ndarray, D2: np.ndarray,
                    sign: int = FEEDBACK_SIGN) -> np.ndarray:
    """State matrix of the loop ``u = sign K y`` around G = (A1, B1, C1, D1) (u -> y) with
    K = (A2, B2, C2, D2), states [x_G; x_K]: python-control 0.10's
    ``feedback(G, K, sign).A`` step for step (F = I - sign D2 D1 solved once for
    [D2, C2]). ValueError if F is singular."""
    m = B1.shape[1]
    F = np.eye(m) - sign * D2 @ D1
    if np.linalg.matrix_rank(F) != m:
        raise ValueError("I - sign * D2 * D1 is singular to working precision.")
    E = np.linalg.solve(F, np.concatenate((D2, C2), axis=1))
    E_D2, E_C2 = E[:, :C1.shape[0]], E[:, C1.shape[0]:]
    T1 = np.eye(C1.shape[0]) + sign * D1 @ E_D2
    return np.concatenate((
        np.concatenate((A1 + sign * B1 @ E_D2 @ C1, sign * B1 @ E_C2), axis=1),
        np.concatenate((B2 @ T1 @ C1, A2 + sign * B2 @ D1 @ E_C2), axis=1)), axis=0)


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad (n, n), Bd (n, m)): the exact zero-order-hold discretisation at ``dt`` s of
    x' = A x + B u, from expm of [[A, B], [0, 0]] dt (scipy's ``cont2discrete``)."""
    import scipy.linalg as sla

    n, m = B.shape
    em = np.vstack((np.hstack((A, B)), np.zeros((m, n + m))))
    ms = sla.expm(dt * em)[:n]
    return ms[:, :n], ms[:, n:]


def c2d(K: SS, dt: float, method: str = "tustin") -> SS:
    """Discretisation at ``dt`` s, python-control's ``c2d`` (scipy.signal.cont2discrete)
    step for step: ``tustin`` (bilinear, alpha 1/2: I - A dt/2 solved for I + A dt/2, B dt
    and, transposed, C^T; D + C Bd / 2) or ``zoh`` (expm of [[A, B], [0, 0]] dt). Signal
    names kept."""
    import scipy.linalg as sla

    a, b, c, d = K.A, K.B, K.C, K.D
    n, m = b.shape
    if method == "tustin":
        alpha = 0.5
        ima = np.eye(n) - alpha * dt * a
        ad = sla.solve(ima, np.eye(n) + (1.0 - alpha) * dt * a)
        bd = sla.solve(ima, dt * b)
        cd = sla.solve(ima.transpose(), c.transpose()).transpose()
        dd = d + alpha * np.dot(c, bd)
    elif method == "zoh":
        (ad, bd), cd, dd = zoh(a, b, dt), c, d
    else:
        raise ValueError(f"{method!r}: expected tustin or zoh")
    return SS(ad, bd, cd, dd, dt, inputs=K.input_labels, outputs=K.output_labels)
