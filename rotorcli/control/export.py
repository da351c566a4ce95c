"""Export of a verified controller for a real-time target (`rotor export`).

The exported object is always the *discrete* controller at its sample time ``dt``:

    x[k+1] = A x[k] + B y[k]        y: internal-sensor relative displacements, m
    u[k]   = C x[k] + D y[k]        u: bearing current demands, A (u = +K y, see
                                     :mod:`rotorcli.control.interop`)

applied with one sample of computation delay as in the verification (u[k] is output at
sample k + 1). Formats:

``json``  matrices (row-major nested lists), names, units, sign convention, limits, provenance.
``mat``   the same as MATLAB variables (``scipy.io.savemat``): ``A B C D Ts`` plus
          ``InputName OutputName`` ... so that ``ss(A, B, C, D, Ts)`` rebuilds it
          (MATLAB/Simulink, dSPACE).
``c``     a dependency-free C99 header and source: ``<name>_init/_step`` (double) and
          ``<name>_init_f/_step_f`` (float), coefficients as literals.
``sos``   second-order sections per nonzero channel (i <- j), ``[b0 b1 b2 1 a1 a2]`` rows
          and a gain, for filter-based targets (PD and low-order controllers).

Order reduction (:func:`reduce_controller`): balanced truncation of the continuous
controller (python-control ``balred``, unstable part kept), discretised as the original;
the caller re-verifies it on the full model.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.signal as sig

from ..errors import InputError
from .hinf import SS, discretise
from .interop import CONVENTION, input_names, output_names

FORMATS = ("json", "mat", "c", "sos")
SOS_MAX_ORDER = 16  # per channel; above it the sections lose too much precision


@dataclass
class Exported:
    """What an export writes: the discrete controller and what a target needs to run it."""

    A: np.ndarray  # (n, n) 1
    B: np.ndarray  # (n, a) per m
    C: np.ndarray  # (a, n) A
    D: np.ndarray  # (a, a) A/m
    dt: float  # s
    axes: list[str]
    current_limit: np.ndarray  # (a,) A
    kind: str
    discretisation: str
    provenance: dict = field(default_factory=dict)
    verification: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.A.shape[0]

    def metadata(self) -> dict:
        a = self.axes
        return {
            "format": "rotor-controller-export", "format_version": 1, "kind": self.kind,
            "equations": "x[k+1] = A x[k] + B y[k]; u[k] = C x[k] + D y[k]",
            "sample_time_s": self.dt, "sample_rate_hz": 1.0 / self.dt,
            "discretisation": self.discretisation, "delay_samples": 1,
            "delay_note": "verified with u[k] applied at sample k+1 (one sample of "
                          "computation delay), zero-order hold",
            "states": self.n, "inputs": input_names(a), "outputs": output_names(a),
            "input_units": "m", "output_units": "A",
            "input_description": "relative rotor-minus-shaft displacement at the internal "
                                 "sensor of each bearing axis",
            "output_description": "current demand of each bearing axis",
            "sign_convention": CONVENTION,
            "current_limit_a": [float(x) for x in self.current_limit],
            "provenance": self.provenance, "verification": self.verification}

    def simulate(self, y: np.ndarray, dtype=np.float64) -> np.ndarray:
        """Response u (k, a) to the input sequence ``y`` (k, a) from x = 0, computed in
        ``dtype`` (the reference of the C and SOS round trips)."""
        A, B, C, D = (np.asarray(m, dtype) for m in (self.A, self.B, self.C, self.D))
        x = np.zeros(self.n, dtype)
        y = np.asarray(y, dtype)
        out = np.zeros((len(y), self.D.shape[0]), dtype)
        for k in range(len(y)):
            out[k] = C @ x + D @ y[k]
            x = A @ x + B @ y[k]
        return out


def from_loaded(ctrl, Kd: SS | None = None, verification: dict | None = None) -> Exported:
    """:class:`Exported` of a :class:`rotorcli.synth.LoadedController` (or its reduced
    discrete controller ``Kd``)."""
    K = ctrl.Kd if Kd is None else Kd
    at = ctrl.attrs
    prov = {k: _plain(at[k]) for k in ("created_utc", "tool_version", "git_commit", "command",
                                       "model_sha256", "model_config_sha256", "inputs")
            if k in at}
    prov["controller_file"] = ctrl.path
    if "inputs" in prov and isinstance(prov["inputs"], str):
        try:
            prov["inputs"] = json.loads(prov["inputs"])
        except ValueError:
            pass
    v = {"verified": bool(ctrl.verified), "iso14839_zone": _plain(at.get("iso14839_zone", ""))}
    v.update(verification or {})
    return Exported(np.asarray(K.A, float), np.asarray(K.B, float), np.asarray(K.C, float),
                    np.asarray(K.D, float), float(K.dt), list(ctrl.axes),
                    np.asarray(ctrl.current_limit, float), ctrl.kind,
                    str(at.get("discretisation", "tustin")), prov, v)


def _plain(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v


# --------------------------------------------------------------------------------------------
# order reduction


def reduce_controller(Kc: SS, order: int, dt: float, method: str = "tustin"
                      ) -> tuple[SS, SS, dict]:
    """Balanced truncation of the continuous controller ``Kc`` to ``order`` states
    (python-control ``balred``, 'truncate'; the unstable part, if any, is kept whole),
    then discretised like the original. Returns (continuous, discrete, info with the
    Hankel singular values kept/dropped)."""
    if order < 0:
        raise InputError(f"{order}: the order must be >= 0", field="--order")
    if order >= Kc.n:
        raise InputError(f"{order}: the controller has only {Kc.n} states; ask for fewer",
                         field="--order")
    n_unstable = int(np.sum(np.linalg.eigvals(Kc.A).real >= 0)) if Kc.n else 0
    if order < n_unstable:
        raise InputError(f"{order}: the controller has {n_unstable} unstable poles, which "
                         "balanced truncation keeps; ask for at least that many states",
                         field="--order")
    info: dict = {"order_from": int(Kc.n), "order_to": int(order),
                  "unstable_kept": n_unstable}
    if order == 0:
        Kr = SS(np.zeros((0, 0)), np.zeros((0, Kc.B.shape[1])), np.zeros((Kc.C.shape[0], 0)),
                np.asarray(Kc.dcgain()).reshape(Kc.D.shape))
    else:
        Kr = SS.of(control.balred(control.ss(Kc.A, Kc.B, Kc.C, Kc.D), order, "truncate"))
    try:
        stable = control.ss(Kc.A, Kc.B, Kc.C, Kc.D) if n_unstable == 0 else None
        if stable is not None:
            hsv = np.real(np.asarray(control.hsvd(stable)))
            info["hankel_sv"] = hsv.tolist()
            info["hankel_sv_dropped_max"] = float(hsv[order]) if order < len(hsv) else 0.0
            info["error_bound_hinf"] = float(2 * hsv[order:].sum())
    except Exception:  # noqa: BLE001 - the bound is information only
        pass
    return Kr, discretise(Kr, dt, method), info


# --------------------------------------------------------------------------------------------
# json / mat


def to_json(e: Exported) -> str:
    d = e.metadata()
    d.update({"A": e.A.tolist(), "B": e.B.tolist(), "C": e.C.tolist(), "D": e.D.tolist()})
    return json.dumps(d, indent=1)


def mat_dict(e: Exported) -> dict:
    """MATLAB variables: ``ss(A, B, C, D, Ts, 'InputName', InputName, 'OutputName',
    OutputName)`` rebuilds the controller."""
    md = e.metadata()
    return {"A": e.A, "B": e.B, "C": e.C, "D": e.D, "Ts": e.dt,
            "InputName": np.array(md["inputs"], dtype=object),
            "OutputName": np.array(md["outputs"], dtype=object),
            "InputUnit": "m", "OutputUnit": "A", "current_limit": e.current_limit,
            "sign_convention": CONVENTION, "equations": md["equations"],
            "delay_samples": 1.0, "kind": e.kind, "discretisation": e.discretisation,
            "metadata_json": json.dumps({k: v for k, v in md.items()}, default=str)}


def write_mat(path, e: Exported) -> None:
    import scipy.io

    scipy.io.savemat(path, mat_dict(e), format="5", do_compression=True, oned_as="column")


# --------------------------------------------------------------------------------------------
# C99


def _c_ident(name: str) -> str:
    import re

    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,40}", name):
        raise InputError(f"{name!r}: a C identifier is required (letters, digits, _)",
                         field="--name")
    return name


def _c_array(name: str, M: np.ndarray, ctype: str, suffix: str) -> str:
    vals = [f"{float(v):.17g}" for v in np.asarray(M, float).ravel()]
    vals = [v + ("" if any(c in v for c in ".en") else ".0") + suffix for v in vals]
    body = ",\n    ".join(", ".join(vals[i:i + 4]) for i in range(0, len(vals), 4)) or "0"
    size = max(M.size, 1)
    return f"static const {ctype} {name}[{size}] = {{\n    {body}\n}};\n"


def to_c(e: Exported, name: str = "rotor_ctrl") -> tuple[str, str]:
    """(header, source) of a dependency-free C99 implementation (double and float).

    The state update is written in increment form, x[k+1] = x[k] + ((A - I) x[k] + B y[k])
    with the coefficients of A - I stored: poles near z = 1 (slow dynamics at a high sample
    rate) then keep their precision in float.

    API: ``<name>_state`` (struct with the state vector), ``<name>_init(&s)`` (x = 0),
    ``<name>_step(&s, y, u)`` one sample: reads y[NY] (m), writes u[NU] (A), updates x;
    ``_f`` variants in float. The caller applies u at the next sample (one sample delay,
    as verified) and clamps it to ``<NAME>_CURRENT_LIMIT`` if it wishes."""
    name = _c_ident(name)
    N = name.upper()
    n, a = e.n, len(e.axes)
    md = e.metadata()
    prov = json.dumps(md["provenance"], default=str).replace("*/", "* /")
    lim = ", ".join(f"{x:.17g}" for x in e.current_limit)
    header = f"""/* {name}.h: discrete {e.kind} controller exported by rotor (rotorcli).
 *   x[k+1] = A x[k] + B y[k];  u[k] = C x[k] + D y[k]
 *   y (inputs, m): {', '.join(md['inputs'])}
 *   u (outputs, A): {', '.join(md['outputs'])}
 *   sign: {CONVENTION}
 *   sample time {e.dt:.17g} s ({1 / e.dt:g} Hz), {e.discretisation}; verified with one
 *   sample of computation delay (apply u[k] at sample k+1), zero-order hold.
 *   current limits (A): {lim}
 *   provenance: {prov}
 * C99, no dependencies. */
#ifndef {N}_H
#define {N}_H

#define {N}_NX {n}
#define {N}_NY {a}
#define {N}_NU {a}
#define {N}_DT {e.dt:.17g}

typedef struct {{ double x[{max(n, 1)}]; }} {name}_state;
typedef struct {{ float x[{max(n, 1)}]; }} {name}_state_f;

extern const double {N}_CURRENT_LIMIT[{a}];

void {name}_init({name}_state *s);
void {name}_step({name}_state *s, const double y[{a}], double u[{a}]);
void {name}_init_f({name}_state_f *s);
void {name}_step_f({name}_state_f *s, const float y[{a}], float u[{a}]);

#endif
"""
    parts = [f'/* {name}.c: see {name}.h */\n#include "{name}.h"\n\n',
             f"const double {N}_CURRENT_LIMIT[{a}] = {{{lim}}};\n\n"]
    for ctype, suf, tag in (("double", "", "d"), ("float", "f", "f")):
        for M, mname in ((e.A - np.eye(n), "AI"), (e.B, "B"), (e.C, "C"), (e.D, "D")):
            parts.append(_c_array(f"{mname}_{tag}", M, ctype, suf))
        parts.append("\n")
    for ctype, suf, tag, fs in (("double", "", "d", ""), ("float", "f", "f", "_f")):
        st = f"{name}_state{fs}"
        parts.append(f"""void {name}_init{fs}({st} *s)
{{
    int i;
    for (i = 0; i < {max(n, 1)}; ++i) s->x[i] = 0.0{suf};
}}

void {name}_step{fs}({st} *s, const {ctype} y[{a}], {ctype} u[{a}])
{{
    {ctype} xn[{max(n, 1)}];
    int i, j;
    for (i = 0; i < {a}; ++i) {{
        {ctype} acc = 0.0{suf};
        for (j = 0; j < {n}; ++j) acc += C_{tag}[i * {max(n, 1)} + j] * s->x[j];
        for (j = 0; j < {a}; ++j) acc += D_{tag}[i * {a} + j] * y[j];
        u[i] = acc;
    }}
    for (i = 0; i < {n}; ++i) {{
        {ctype} acc = 0.0{suf};
        for (j = 0; j < {n}; ++j) acc += AI_{tag}[i * {n} + j] * s->x[j];
        for (j = 0; j < {a}; ++j) acc += B_{tag}[i * {a} + j] * y[j];
        xn[i] = s->x[i] + acc;
    }}
    for (i = 0; i < {n}; ++i) s->x[i] = xn[i];
    (void)xn;
}}

""")
    return header, "".join(parts)


# --------------------------------------------------------------------------------------------
# second-order sections


@dataclass
class SOSChannel:
    output: int  # index of u
    input: int  # index of y
    sos: np.ndarray  # (L, 6) scipy layout [b0 b1 b2 a0=1 a1 a2]
    order: int


def to_sos(e: Exported, tol: float = 1e-9) -> list[SOSChannel]:
    """Second-order sections of every channel u_i <- y_j that is not identically zero
    (minimal realisation per channel, python-control ``minreal``, then zeros/poles/gain ->
    ``scipy.signal.zpk2sos``). Checked: every section's poles inside the unit circle (if the
    controller's are), and the sections' response to a test input equals the state-space
    one to ``tol`` relative. InputError if a channel needs more than ``SOS_MAX_ORDER``
    states (use --order first) or the check fails."""
    a = len(e.axes)
    out = []
    Kd = control.ss(e.A, e.B, e.C, e.D, e.dt)
    stable_K = e.n == 0 or np.abs(np.linalg.eigvals(e.A)).max() < 1
    rng = np.random.default_rng(0)
    yt = rng.standard_normal((400, a))
    ref = e.simulate(yt)
    scale = max(np.abs(ref).max(), 1e-300)
    for i in range(a):
        for j in range(a):
            sub = Kd[i, j]
            if sub.nstates:
                sub = control.minreal(sub, tol=None, verbose=False)
            if sub.nstates == 0 and abs(float(sub.D[0, 0])) == 0:
                continue
            if sub.nstates == 0:
                h = np.asarray(sub.D, float).ravel()[0]
                sos = np.array([[h, 0, 0, 1, 0, 0]], float)
            else:
                if sub.nstates > SOS_MAX_ORDER:
                    raise InputError(
                        f"channel u_{e.axes[i]} <- y_{e.axes[j]} has {sub.nstates} states "
                        f"after minimal realisation, more than the {SOS_MAX_ORDER} that "
                        "second-order sections keep accurate; reduce the controller first "
                        "(--order N)", field="--format")
                z, p, k = _zpk(sub)
                sos = sig.zpk2sos(z, p, k, pairing="nearest" if len(z) == len(p) else None)
                if stable_K and np.any(np.abs(p) >= 1):
                    raise InputError(f"channel u_{e.axes[i]} <- y_{e.axes[j]}: a section "
                                     "pole is outside the unit circle", field="--format")
            out.append(SOSChannel(i, j, sos, int(sub.nstates)))
    got = sos_simulate(out, yt, a)
    err = float(np.abs(got - ref).max() / scale)
    if err > tol:
        raise InputError(f"the second-order sections reproduce the controller's response "
                         f"only to {err:.2e} (relative), worse than {tol:g}; reduce the "
                         "controller (--order N) or use --format c", field="--format")
    return out


def _zpk(sub: control.StateSpace) -> tuple[np.ndarray, np.ndarray, float]:
    """Zeros, poles and gain of a SISO state space: poles = eig(A), zeros = invariant
    zeros (python-control ``zeros``, SLICOT), gain matched at a point of the unit circle
    (more accurate than the roots of the transfer function's polynomials)."""
    p = np.linalg.eigvals(sub.A)
    z = np.asarray(control.zeros(sub), complex)
    z = z[np.isfinite(z)]
    z0 = np.exp(0.7j)
    h = complex(np.asarray(sub(z0)).ravel()[0])
    k = h * np.prod(z0 - p) / np.prod(z0 - z)
    return z, p, float(k.real)


def sos_poles(ch: SOSChannel) -> np.ndarray:
    return np.concatenate([np.roots(s[3:]) for s in ch.sos]) if len(ch.sos) else np.zeros(0)


def sos_simulate(channels: list[SOSChannel], y: np.ndarray, a: int) -> np.ndarray:
    """u (k, a) = sum over channels of sosfilt(ch.sos, y[:, ch.input])."""
    u = np.zeros((len(y), a))
    for ch in channels:
        u[:, ch.output] += sig.sosfilt(ch.sos, y[:, ch.input])
    return u


def sos_json(e: Exported, channels: list[SOSChannel]) -> str:
    md = e.metadata()
    md["format"] = "rotor-controller-sos"
    md["sections_layout"] = ("per channel u_i += H_ij(z) y_j, H_ij = prod over rows of "
                             "(b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2); row = "
                             "[b0, b1, b2, 1, a1, a2] (scipy.signal sosfilt layout, Direct "
                             "Form II transposed)")
    md["channels"] = [{"output": md["outputs"][c.output], "input": md["inputs"][c.input],
                       "order": c.order, "sos": c.sos.tolist(),
                       "max_pole_modulus": float(np.abs(sos_poles(c)).max())
                       if c.order else 0.0} for c in channels]
    return json.dumps(md, indent=1)
