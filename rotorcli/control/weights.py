"""Weighting functions of the H-infinity design (thesis Figure 7.6, Table 7.3, eq. 7.12-7.13).

A weights file (YAML, default :data:`DEFAULT_WEIGHTS` = ``weights_default.yaml`` inside this
package) holds SISO transfer functions in s (rad/s); each one is applied identically to every
bearing axis, i.e. as ``W(s) I_a``. The grammar of one weight:

``{gain: k}`` | ``{num: [...], den: [...]}`` (polynomial coefficients, highest power first) |
``{sum: [w, ...]}`` | ``{inverse_of: w}``.

Keys: ``weights.{unbalance, noise, sensor, rotor, actuator}`` (controller 2),
``post.freqsep_rad_s`` (float or null), ``post.highpass`` (a weight or null).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import InputError

HINF_WEIGHTS = ("unbalance", "noise", "sensor", "rotor", "actuator")
_PKG_FILE = "weights_default.yaml"


@dataclass(frozen=True)
class TF:
    """A SISO rational transfer function num(s)/den(s), coefficients highest power first."""

    num: np.ndarray
    den: np.ndarray

    @property
    def proper(self) -> bool:
        return len(np.trim_zeros(self.num, "f")) <= len(self.den)

    @property
    def biproper(self) -> bool:
        return len(np.trim_zeros(self.num, "f")) == len(self.den)

    def poles(self) -> np.ndarray:
        return np.roots(self.den)

    def zeros(self) -> np.ndarray:
        n = np.trim_zeros(self.num, "f")
        return np.roots(n) if len(n) > 1 else np.zeros(0)

    def __call__(self, s: complex | np.ndarray) -> complex | np.ndarray:
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def __add__(self, other: TF) -> TF:
        num = np.polyadd(np.polymul(self.num, other.den), np.polymul(other.num, self.den))
        return _normalise(num, np.polymul(self.den, other.den))

    def inverse(self) -> TF:
        return _normalise(self.num, self.den, swap=True)

    def ss(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Controllable-canonical realisation (A (n, n), B (n, 1), C (1, n), D (1, 1))."""
        den = self.den / self.den[0]
        num = self.num / self.den[0]
        n = len(den) - 1
        num = np.concatenate([np.zeros(n + 1 - len(num)), num])
        d = float(num[0])
        rest = num[1:] - d * den[1:]
        A = np.zeros((n, n))
        if n:
            A[0, :] = -den[1:]
            A[1:, :-1] = np.eye(n - 1)
        B = np.zeros((n, 1))
        if n:
            B[0, 0] = 1.0
        C = rest.reshape(1, n)
        return A, B, C, np.array([[d]])

    def describe(self) -> str:
        return f"({_poly(self.num)}) / ({_poly(self.den)})"


def _poly(c: np.ndarray) -> str:
    n = len(c) - 1
    terms = [f"{v:.4g}" + ("" if n - i == 0 else " s" if n - i == 1 else f" s^{n - i}")
             for i, v in enumerate(c) if v != 0]
    return " + ".join(terms) or "0"


def _normalise(num: Any, den: Any, swap: bool = False) -> TF:
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
    if swap:
        num, den = den, num
    if len(den) == 0:
        raise ValueError("denominator is zero")
    if len(num) == 0:
        num = np.zeros(1)
    lead = den[0]
    return TF(num / lead, den / lead)


def parse_weight(spec: Any, where: str) -> TF:
    """One weight from its YAML mapping (grammar: module docstring)."""
    if isinstance(spec, int | float) and not isinstance(spec, bool):
        spec = {"gain": spec}
    if not isinstance(spec, dict) or len(spec) == 0:
        raise InputError(f"{spec!r}: expected a mapping with gain, num/den, sum or inverse_of",
                         field=where)
    keys = set(spec) - {"units", "note"}
    try:
        if keys == {"gain"}:
            k = float(spec["gain"])
            tf = TF(np.array([k]), np.array([1.0]))
        elif keys == {"num", "den"}:
            tf = _normalise(spec["num"], spec["den"])
        elif keys == {"sum"}:
            parts = [parse_weight(p, f"{where}.sum[{i}]") for i, p in enumerate(spec["sum"])]
            if not parts:
                raise ValueError("empty sum")
            tf = parts[0]
            for p in parts[1:]:
                tf = tf + p
        elif keys == {"inverse_of"}:
            inner = parse_weight(spec["inverse_of"], f"{where}.inverse_of")
            if not inner.biproper:
                raise ValueError("the inverse of a non-biproper weight is improper")
            if np.any(inner.zeros().real >= 0):
                raise ValueError(f"the inverted weight has zeros {inner.zeros()} in the closed "
                                 "right half-plane, so its inverse is unstable")
            tf = inner.inverse()
        else:
            raise ValueError(f"keys {sorted(keys)}: expected gain | num+den | sum | inverse_of")
    except InputError:
        raise
    except (TypeError, ValueError) as exc:
        raise InputError(str(exc), field=where) from None
    if not (np.all(np.isfinite(tf.num)) and np.all(np.isfinite(tf.den))):
        raise InputError("non-finite coefficient", field=where)
    if not tf.proper:
        raise InputError(f"{tf.describe()} is improper (more zeros than poles)", field=where)
    if np.any(tf.poles().real >= 0):
        raise InputError(f"{tf.describe()} has poles {tf.poles()} in the closed right "
                         "half-plane; weights must be stable", field=where)
    return tf


@dataclass
class Weights:
    """The parsed weights file: ``tfs[name]`` per weight, plus the post-processing."""

    text: str
    source: str
    tfs: dict[str, TF]
    freqsep_rad_s: float | None
    highpass: TF | None
    extra: dict[str, Any] = field(default_factory=dict)

    def table(self) -> list[tuple[str, str]]:
        out = [(k, v.describe()) for k, v in self.tfs.items()]
        if self.highpass is not None:
            out.append(("highpass", self.highpass.describe()))
        if self.freqsep_rad_s is not None:
            out.append(("freqsep_rad_s", f"{self.freqsep_rad_s:g}"))
        return out


def default_weights_text() -> str:
    """The packaged default weights file's text (importlib.resources; file path fallback)."""
    try:
        return resources.files("rotorcli.control").joinpath(_PKG_FILE).read_text()
    except (FileNotFoundError, ModuleNotFoundError, OSError):
        return (Path(__file__).resolve().parent / _PKG_FILE).read_text()


def load_weights(path: str | Path | None = None) -> Weights:
    """Parse a weights file (None: the packaged default). Raises InputError on bad input."""
    if path is None:
        text, source = default_weights_text(), f"rotorcli/control/{_PKG_FILE}"
    else:
        p = Path(path)
        if not p.is_file():
            raise InputError("file does not exist", file=str(p))
        try:  # issue 23: a binary or unreadable file is bad input, not a traceback
            text, source = p.read_text(encoding="utf-8"), str(p)
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"cannot read the file as UTF-8 text ({exc})", file=str(p)) from None
    return parse_weights(text, source)


def parse_weights(text: str, source: str = "<weights>") -> Weights:
    from ..yaml_safe import safe_load

    try:  # the one loader of every user YAML: duplicate keys, aliases, depth, size
        data = safe_load(text, source)
    except yaml.YAMLError as exc:
        raise InputError(f"not valid YAML ({exc})", file=source) from None
    if not isinstance(data, dict) or not isinstance(data.get("weights"), dict):
        raise InputError("expected a mapping with a 'weights' mapping", file=source)
    w = data["weights"]
    unknown = set(w) - set(HINF_WEIGHTS)
    if unknown:
        raise InputError(f"unknown weights {sorted(unknown)}; expected {list(HINF_WEIGHTS)}",
                         file=source, field="weights")
    missing = [k for k in HINF_WEIGHTS if k not in w]
    if missing:
        raise InputError(f"missing weights {missing}", file=source, field="weights")
    tfs = {k: _in_file(w[k], f"weights.{k}", source) for k in HINF_WEIGHTS}
    post = data.get("post") or {}
    if not isinstance(post, dict):
        raise InputError("expected a mapping", file=source, field="post")
    fs = post.get("freqsep_rad_s", None)
    if fs is not None:
        try:
            fs = float(fs)
        except (TypeError, ValueError):
            raise InputError(f"{fs!r} is not a number", file=source,
                             field="post.freqsep_rad_s") from None
        if not (math.isfinite(fs) and fs > 0):
            raise InputError(f"{fs!r} must be > 0 rad/s", file=source,
                             field="post.freqsep_rad_s")
    hp = post.get("highpass", None)
    hp_tf = _in_file(hp, "post.highpass", source) if hp is not None else None
    return Weights(text=text, source=source, tfs=tfs, freqsep_rad_s=fs, highpass=hp_tf,
                   extra={k: v for k, v in data.items() if k not in ("weights", "post")})


def _in_file(spec: Any, where: str, source: str) -> TF:
    try:
        return parse_weight(spec, where)
    except InputError as exc:
        raise InputError(str(exc), file=source) from None


def diag_ss(tf: TF, a: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Realisation of ``tf(s) I_a`` (a inputs, a outputs)."""
    A, B, C, D = tf.ss()
    eye = np.eye(a)
    return np.kron(eye, A), np.kron(eye, B), np.kron(eye, C), np.kron(eye, D)


#: :attr:`Weights.source` of the weights :func:`plant_weights` returns
DERIVED_SOURCE = "weights derived from the plant"

#: the plant-relative design rules of :func:`plant_weights` (dimensionless)
PLANT_RULES = {
    "unbalance_corner_per_rotor_mode": 0.37,  # W_UNBAL saturates above this x w_r
    "unbalance_response_per_clearance": 0.325,  # design force: open-loop peak -> this x c
    "unbalance_force_per_bearing_capacity": 0.25,  # ... but at most this x ki i_max
    "noise_per_clearance": 1.0 / 40.0,  # sensor noise + run-out level, x clearance
    "sensor_motion_per_clearance": 0.675,  # permitted relative motion, x clearance
    "rotor_target_dc_per_static": 1.2,  # eq. 7.12-type target at DC, x open-loop compliance
    "rotor_target_corner_per_rotor_mode": 0.22,  # target rolls off from here ...
    "rotor_target_reduction": 15.0,  # ... by this factor
    "actuator_hf_gain_x_current_limit": 600.0,  # W_ACT at high frequency = this / i_max
    "actuator_zero_per_rotor_mode": 0.026,
    "actuator_pole_per_rotor_mode": 25.6,
    "freqsep_per_sample_rate": 0.16,  # freqsep |pole| limit, x 2 pi fs
    "highpass_zero_per_rotor_mode": 0.18,
    "highpass_pole_per_rotor_mode": 0.29,
    "highpass_gain": 0.7,
}


def plant_weights(model, unbalance: list | None = None, sample_rate_hz: float = 1e4,
                  rules: dict | None = None) -> Weights:
    """H-infinity weights (controller 2's structure, Figure 7.6) derived from the plant:
    every corner frequency is placed relative to the plant's rotor mode w_r
    (:func:`rotorcli.control.verify.rotor_mode`) or its sample rate, every level from the
    plant's touchdown clearance c, current limit i_max and its own open-loop compliance
    (rotor force -> absolute rotor displacement, axis 1: g_s static, g_p at the rotor mode).
    With r = :data:`PLANT_RULES`:

    W_UNBAL = m e s^2 / (s / w_u + 1)^2, w_u = r * w_r, m e the design unbalance whose
    saturated force m e w_u^2 drives the uncontrolled rotor mode to r * c (g_p m e w_u^2 =
    r c); the rig's own unbalance (``unbalance``) is recorded beside it, not used: the
    weight is a design disturbance, and a larger one asks for an aggressive controller;
    W_NOISE = n / (s / w_s + 1) + n, n = r * c, w_s = 2 pi fs;
    W_SENS = 1 / (r * c);
    W_ROTOR = 1 / target, target = g_t (1 + s / (R w_x)) / (1 + s / w_x), g_t = r * g_s,
    w_x = r * w_r, R the demanded reduction;
    W_ACT = (r / i_max) (s + w_1) / (s + w_2), w_1, w_2 = r * w_r;
    post: freqsep at r * 2 pi fs, high-pass k (s + w_3) / (s + w_4), w_3, w_4 = r * w_r.

    The ratios are those of the thesis's Table 7.3 design to its own rig, so the thesis
    rig's weights file (configs/thesis_rig_weights.yaml) is this rule's instance there;
    the YAML text of the derived weights is stored with the controller."""
    from .verify import full_frf, rotor_mode

    r = dict(PLANT_RULES, **(rules or {}))
    wr = 2 * math.pi * rotor_mode(model).hz
    c = float(np.min(model.clearance)) if np.size(model.clearance) else 0.0
    imax = float(np.min(model.current_limit)) if np.size(model.current_limit) else 0.0
    ki = float(np.min(np.abs(model.ki))) if np.size(model.ki) else 0.0
    rig_me = float(sum(abs(u[1]) for u in unbalance)) if unbalance else None
    bad = [what for what, v in (
        ("rotor mode", wr), ("touchdown clearance", c), ("current limit", imax),
        ("current gain ki", ki)) if not (math.isfinite(v) and v > 0)]
    if wr > 0 and math.isfinite(wr):
        fr = full_frf(model, np.array([0.0, wr / (2 * math.pi)]), 0.0)
        gs, gp = (float(np.abs(fr.abs_d[i, 0, 0])) for i in (0, 1))
        bad += [what for what, v in (("static compliance", gs), ("rotor-mode compliance", gp))
                if not (math.isfinite(v) and v > 0)]
    else:
        gs = gp = 0.0
    if bad:
        why = (" (a rotor mode at 0 Hz: the bias's negative stiffness is not held by the "
               "rotor's own supports, so no open-loop rotor mode exists to place the "
               "corners at)" if "rotor mode" in bad else "")
        raise InputError(
            f"cannot derive H-infinity weights from this plant: {', '.join(bad)} zero or "
            f"undefined{why} (rotor mode {wr / (2 * math.pi):g} Hz, clearance {c:g} m, "
            f"current limit {imax:g} A, ki {ki:g} N/A, static compliance {gs:g} m/N, "
            f"rotor-mode compliance {gp:g} m/N): give --weights FILE",
            field="--weights")
    wu = r["unbalance_corner_per_rotor_mode"] * wr
    # the design force: the one driving the rotor mode to r * c open loop, but at most a
    # fraction of the bearing's force capacity ki i_max (a larger disturbance cannot be
    # rejected within the current limit: the problem then has no robust solution)
    f_cap = r["unbalance_force_per_bearing_capacity"] * ki * imax
    me = min(r["unbalance_response_per_clearance"] * c / gp, f_cap) / wu**2
    n = r["noise_per_clearance"] * c
    ws = 2 * math.pi * sample_rate_hz
    wx = r["rotor_target_corner_per_rotor_mode"] * wr
    gt = r["rotor_target_dc_per_static"] * gs
    R = r["rotor_target_reduction"]
    ka = r["actuator_hf_gain_x_current_limit"] / imax
    w1, w2 = r["actuator_zero_per_rotor_mode"] * wr, r["actuator_pole_per_rotor_mode"] * wr
    w3, w4 = r["highpass_zero_per_rotor_mode"] * wr, r["highpass_pole_per_rotor_mode"] * wr
    k = r["highpass_gain"]
    g = float
    spec = {
        "kind": "hinf",
        "derived_from_plant": {
            "rotor_mode_hz": g(wr / (2 * math.pi)), "clearance_m": c, "current_limit_a": imax,
            "design_unbalance_kg_m": me, "rig_unbalance_kg_m": rig_me,
            "static_compliance_m_per_n": gs, "rotor_mode_compliance_m_per_n": gp,
            "sample_rate_hz": g(sample_rate_hz), "rules": r},
        "weights": {
            "unbalance": {"num": [me, 0.0, 0.0], "den": [g(1 / wu**2), g(2 / wu), 1.0]},
            "noise": {"sum": [{"num": [g(n * ws)], "den": [1.0, g(ws)]}, {"gain": n}]},
            "sensor": {"gain": g(1 / (r["sensor_motion_per_clearance"] * c))},
            "rotor": {"inverse_of": {"num": [g(gt / (R * wx)), g(gt)],
                                     "den": [g(1 / wx), 1.0]}},
            "actuator": {"num": [ka, g(ka * w1)], "den": [1.0, g(w2)]},
        },
        "post": {"freqsep_rad_s": g(r["freqsep_per_sample_rate"] * ws),
                 "highpass": {"num": [k, g(k * w3)], "den": [1.0, g(w4)]}},
    }
    text = ("# H-infinity weights derived from the plant (rotorcli.control.weights."
            "plant_weights)\n" + yaml.safe_dump(spec, sort_keys=False))
    return parse_weights(text, DERIVED_SOURCE)
