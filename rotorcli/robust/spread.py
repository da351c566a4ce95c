"""Where the plants of a robustness run come from: a distribution of parameter factors and a
bias-current range, and the draw of sample i from (seed, i) alone.

A *factor* scales a quantity of the rig description (the convention of `rotor identify`,
docs/params.md: value = factor x the config's nominal value). Sources, combined:

- the model artifact's ``/identification`` (a model from `rotor identify` or `rotor diagnose`):
  the identified factors theta (P,) and their covariance diag(se) R diag(se) (R the
  correlation, se the standard errors); the model already sits at theta, so a draw moves it
  by (draw - theta);
- a ``--spread`` YAML (:func:`parse_spread`)::

      parameters:       # entries of a params file (docs/params.md) plus a distribution
        - {name: clamp_x, kind: support_lateral, supports: [clamp], planes: [x], sd: 0.1}
        - {name: kn_x1, kind: bearing_kn, axes: [x1], min: 0.9, max: 1.1}
      bias_current: {min: 2.5, max: 3.5}     # A, uniform, every bearing alike

  ``sd``: normal with mean 1 and this relative standard deviation; ``min``/``max``: uniform
  relative factor. A spread entry with the name of an identified parameter replaces that
  parameter's distribution (relative to its identified value);
- ``--bias MIN:MAX`` (A, uniform) overrides the file's bias range.

Draws: ``np.random.default_rng([seed, i])`` for sample i, on the client, never on workers:
sample i is the same whatever the number of workers, the order the results arrive in or N.
A normal draw that would make a factor below ``MIN_FACTOR`` is clipped there (counted in
the artifact: a physical stiffness cannot change sign).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

MIN_FACTOR = 0.05
"""Lowest factor a normal draw may give (clipped): quantities keep their sign."""


@dataclass
class Spread:
    """Distribution of P factors and of the bias current.

    ``entries`` (P,) params-file dicts (name, kind, axes/supports/member, planes);
    ``center`` (P,) the factor the model already sits at; ``mean`` (P,) and ``cov`` (P, P)
    of the normal part (rows of uniform parameters are zero); ``uniform`` (P, 2) relative
    [min, max] about ``center`` (NaN where the parameter is normal); ``bias`` (2,) A or None
    (nominal bias)."""

    entries: list[dict]
    center: np.ndarray
    mean: np.ndarray
    cov: np.ndarray
    uniform: np.ndarray
    bias: tuple[float, float] | None = None
    sources: list[str] = field(default_factory=list)

    @property
    def names(self) -> list[str]:
        return [e["name"] for e in self.entries]

    @property
    def size(self) -> int:
        return len(self.entries)

    def describe(self) -> dict:
        """JSON-able description (stored in the artifact; part of the job key)."""
        return {"names": self.names, "center": self.center.tolist(), "mean": self.mean.tolist(),
                "cov": self.cov.tolist(), "uniform": np.nan_to_num(self.uniform, nan=-1).tolist(),
                "bias": list(self.bias) if self.bias else None, "sources": self.sources}


def _factor_root(cov: np.ndarray) -> np.ndarray:
    """L (P, P) with L L^T = cov for a symmetric positive semi-definite ``cov`` (eigen
    decomposition, negative round-off eigenvalues set to 0: identified covariances of
    parameter pairs with |r| ~ 0.999 are near singular)."""
    if cov.size == 0:
        return cov
    w, V = np.linalg.eigh(0.5 * (cov + cov.T))
    return V * np.sqrt(np.clip(w, 0.0, None))


def draw(spread: Spread, seed: int, index: int) -> tuple[np.ndarray, float | None, int]:
    """Sample ``index`` of the run seeded ``seed``: (factors (P,), bias A or None, number of
    factors clipped at MIN_FACTOR). Depends on (seed, index) and the spread only."""
    rng = np.random.default_rng([int(seed), int(index)])
    P = spread.size
    z = rng.standard_normal(P)
    u = rng.random(P)
    theta = spread.mean + _factor_root(spread.cov) @ z
    uni = ~np.isnan(spread.uniform[:, 0]) if P else np.zeros(0, bool)
    lo, hi = spread.uniform[:, 0], spread.uniform[:, 1]
    theta = np.where(uni, spread.center * (lo + u * (hi - lo)), theta)
    clipped = int(np.sum(theta < MIN_FACTOR))
    theta = np.maximum(theta, MIN_FACTOR)
    ub = rng.random()
    bias = None if spread.bias is None else float(spread.bias[0] + ub * (spread.bias[1]
                                                                           - spread.bias[0]))
    return theta, bias, clipped


def identification_spread(ident: dict) -> Spread:
    """The spread of an identification (:func:`read_identification`'s dict)."""
    names = ident["names"]
    theta = np.asarray(ident["factor"], float)
    se = np.asarray(ident["factor_stderr"], float)
    R = np.asarray(ident["correlation"], float)
    se = np.where(np.isfinite(se), se, 0.0)
    R = np.where(np.isfinite(R), R, 0.0)
    np.fill_diagonal(R, 1.0)
    cov = se[:, None] * R * se[None, :]
    P = len(names)
    return Spread(list(ident["entries"]), theta.copy(), theta.copy(), cov,
                  np.full((P, 2), np.nan), None, ["identification"])


def read_identification(art) -> dict | None:
    """The ``/identification`` group of a model artifact (open :class:`Artifact`) as a dict
    (names, kinds, factor, factor_stderr, correlation, params entries), or None if absent or
    without the parameters file the factors refer to."""
    from ..yaml_safe import safe_load

    if "identification" not in art.f:
        return None
    g = "identification"
    names = [str(x) for x in art.array(f"{g}/names", kind="text")]
    P = len(names)
    if P == 0 or f"{g}/params_yaml" not in art.f:
        return None
    data = safe_load(art.text(f"{g}/params_yaml"), f"{art.path}:/{g}/params_yaml")
    entries = {str(p.get("name")): _entry(p) for p in (data or {}).get("parameters", [])
               if isinstance(p, dict)}
    missing = [n for n in names if n not in entries]
    if missing:
        raise InputError(f"parameters {missing[:3]} are not in /identification/params_yaml",
                         file=art.path, field="/identification/names")
    return {"names": names, "entries": [entries[n] for n in names],
            "factor": art.array(f"{g}/factor", (P,), kind="real"),
            "factor_stderr": art.array(f"{g}/factor_stderr", (P,), kind="real"),
            "correlation": art.array(f"{g}/correlation", (P, P), kind="real")}


_DIST_KEYS = ("sd", "min", "max")
_ENTRY_KEYS = ("name", "kind", "axes", "member", "supports", "planes")


def _entry(p: dict) -> dict:
    return {k: p[k] for k in _ENTRY_KEYS if k in p}


def _number(v, file: str, fld: str, low: float, high: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or not (low <= v <= high):
        raise InputError(f"value {v!r}: allowed a number {low:g} .. {high:g}", file=file,
                         field=fld)
    return float(v)


def parse_spread(text: str, file: str = "<spread>") -> tuple[list[dict], list[tuple], tuple |
                                                                None]:
    """A spread YAML (module docstring): (params entries, distributions [('sd', s) or
    ('uniform', lo, hi)] per entry, bias (min, max) A or None). InputError naming the file
    and the field otherwise; the entries are checked as a params file (docs/params.md)."""
    import yaml

    from ..identify import parse_params
    from ..yaml_safe import safe_load

    try:
        data = safe_load(text, file)
    except yaml.YAMLError as exc:
        raise InputError(f"not valid YAML ({exc})", file=file) from None
    if not isinstance(data, dict):
        raise InputError("expected a mapping with 'parameters' and/or 'bias_current'",
                         file=file)
    unknown = sorted(set(data) - {"parameters", "bias_current"})
    if unknown:
        raise InputError(f"unknown key {unknown[0]!r}; allowed: parameters, bias_current",
                         file=file, field=unknown[0])
    params = data.get("parameters") or []
    if not isinstance(params, list):
        raise InputError("expected a list", file=file, field="parameters")
    entries, dists = [], []
    for i, p in enumerate(params):
        fld = f"parameters[{i}]"
        if not isinstance(p, dict):
            raise InputError("expected a mapping", file=file, field=fld)
        if "sd" in p and ("min" in p or "max" in p):
            raise InputError("give either sd (normal) or min and max (uniform), not both",
                             file=file, field=fld)
        if "sd" in p:
            dists.append(("sd", _number(p["sd"], file, f"{fld}.sd", 0.0, 1.0)))
        elif "min" in p and "max" in p:
            lo = _number(p["min"], file, f"{fld}.min", MIN_FACTOR, 20.0)
            hi = _number(p["max"], file, f"{fld}.max", MIN_FACTOR, 20.0)
            if hi < lo:
                raise InputError(f"max {hi:g} is below min {lo:g}", file=file, field=fld)
            dists.append(("uniform", lo, hi))
        else:
            raise InputError(f"no distribution in {p}; allowed: sd (normal about 1, "
                             "relative) or min and max (uniform factor)", file=file, field=fld)
        entries.append({k: v for k, v in p.items() if k not in _DIST_KEYS})
    if entries:  # schema of the entries: a params file's (names, kinds, planes, ...)
        parse_params(json.dumps({"parameters": entries}), file)
        entries = [_entry(e) for e in entries]
    bias = None
    if data.get("bias_current") is not None:
        b = data["bias_current"]
        if not isinstance(b, dict) or set(b) != {"min", "max"}:
            raise InputError("expected {min: A, max: A}", file=file, field="bias_current")
        bias = parse_range((b["min"], b["max"]), file, "bias_current")
    return entries, dists, bias


def param_entries(text: str, file: str = "<params>") -> list[dict]:
    """The parameter entries of a params file (docs/params.md) or of a spread file (their
    distributions ignored), checked as a params file."""
    import yaml

    from ..identify import parse_params
    from ..yaml_safe import safe_load

    try:
        data = safe_load(text, file)
    except yaml.YAMLError as exc:
        raise InputError(f"not valid YAML ({exc})", file=file) from None
    if not isinstance(data, dict):
        raise InputError("expected a mapping with 'parameters'", file=file)
    data = {k: v for k, v in data.items() if k != "bias_current"}
    if isinstance(data.get("parameters"), list):
        data["parameters"] = [{k: v for k, v in p.items() if k not in _DIST_KEYS}
                              if isinstance(p, dict) else p for p in data["parameters"]]
    ps = parse_params(json.dumps(data), file)
    return [_entry(p.model_dump()) for p in ps.parameters]


def parse_range(value, file: str | None, fld: str, high: float = 1e3) -> tuple[float, float]:
    """(min, max) from 'MIN:MAX' or a pair of numbers, 0 <= min <= max <= high."""
    if isinstance(value, str):
        parts = value.split(":")
        try:
            value = tuple(float(x) for x in parts)
        except ValueError:
            value = ()
        if len(value) != 2:
            raise InputError(f"{value!r}: expected MIN:MAX", file=file, field=fld)
    lo = _number(value[0], file or "<option>", fld, 0.0, high)
    hi = _number(value[1], file or "<option>", fld, 0.0, high)
    if hi < lo:
        raise InputError(f"max {hi:g} is below min {lo:g}", file=file, field=fld)
    return lo, hi


def combine(ident: dict | None, entries: list[dict], dists: list[tuple],
            bias: tuple[float, float] | None) -> Spread:
    """The run's spread: the identification's (if any) with the spread file's entries
    replacing or adding parameters (relative to the identified value where one exists)."""
    base = identification_spread(ident) if ident is not None else Spread(
        [], np.zeros(0), np.zeros(0), np.zeros((0, 0)), np.zeros((0, 2)), None, [])
    names = base.names
    ents, center = list(base.entries), list(base.center)
    P0, P = len(names), len(names) + sum(1 for e in entries if e["name"] not in names)
    mean, cov = np.zeros(P), np.zeros((P, P))
    mean[:P0], cov[:P0, :P0] = base.mean, base.cov
    uni = np.full((P, 2), np.nan)
    for e, d in zip(entries, dists, strict=True):
        if e["name"] in names:
            k = names.index(e["name"])
            if {kk: v for kk, v in ents[k].items()} != e:
                raise InputError(f"parameter {e['name']!r} differs from the identified one "
                                 f"({ents[k]})", field="--spread")
            cov[k, :], cov[:, k] = 0.0, 0.0
        else:
            k = len(ents)
            ents.append(e)
            center.append(1.0)
            names = [x["name"] for x in ents]
        c = center[k]
        if d[0] == "sd":
            mean[k], cov[k, k] = c, (c * d[1]) ** 2
        else:
            mean[k], uni[k] = c, (d[1], d[2])
    src = list(base.sources) + (["spread file"] if entries else [])
    return Spread(ents, np.asarray(center, float), mean, cov, uni, bias,
                  src + (["bias range"] if bias else []))
