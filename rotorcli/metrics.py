"""Key metrics of a results folder, and their comparison against golden copies.

``collect(results_dir)`` reads every artifact in the folder and, for each known format,
extracts a few numbers that characterise it. Each number is a :class:`Metric`: its value and
its *kind*, and the kind says how far it may move between two correct runs on different
machines (BLAS and numpy builds, CPUs). The kinds and their tolerances (``KINDS``):

- ``exact``: strings, flags, counts, model orders. Must match.
- ``linear``: deterministic linear algebra (natural frequencies, critical speeds, gains,
  reduction errors, controller verification on the linear model). Round-off only: rtol 1e-4.
- ``fit``: the end point of an iterative fit or search (identified frequencies, diagnosis
  errors, balance corrections from noisy records, H-infinity gamma from bisection): rtol 1e-2.
- ``simulation``: nonlinear time-domain results before any contact (deterministic seeds, but
  the integration path is sensitive to the last bit): rtol 1e-2.
- ``event``: the time or speed of an event in a simulation (touchdown speed): rtol 5e-3.
- ``bound``: quantities that are round-off by nature (DC gain error): pass while below ``max``.

After a touchdown the orbit of a rotor bouncing in its clearance is chaotic, so no peak after
contact is a metric: a run-down reports whether it touched down, where, and its peaks before.

``diff(current, golden)`` uses the tolerance stored with each *golden* metric, so a golden file
says what it promises. A new stage adds its extractor to ``EXTRACTORS``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .artifacts import Artifact, artifact_format, check_run_set, is_failed
from .errors import InputError

METRICS_FORMAT = "rotor-metrics"
METRICS_VERSION = 2


@dataclass(frozen=True)
class Kind:
    """How far a metric may move between correct runs: |c - g| <= atol + rtol |g|."""

    rtol: float
    atol: float = 0.0
    meaning: str = ""


KINDS: dict[str, Kind] = {
    "exact": Kind(0.0, 0.0, "strings, flags, counts and orders: must match"),
    "linear": Kind(1e-4, 0.0, "deterministic linear algebra: round-off only"),
    "fit": Kind(1e-2, 0.0, "end point of an iterative fit or search"),
    "simulation": Kind(1e-2, 0.0, "nonlinear time-domain result before any contact"),
    "event": Kind(5e-3, 0.0, "speed or time of an event in a simulation"),
    "bound": Kind(0.0, 0.0, "round-off by nature: passes while below its max"),
}


@dataclass(frozen=True)
class Metric:
    """One key number of an artifact: value, kind (a key of ``KINDS``), and for kind 'bound'
    the largest value that passes."""

    value: float | int | str
    kind: str = "linear"
    max: float | None = None

    def to_json(self) -> dict[str, Any]:
        k = KINDS[self.kind]
        d: dict[str, Any] = {"value": self.value, "kind": self.kind, "rtol": k.rtol,
                             "atol": k.atol}
        if self.max is not None:
            d["max"] = self.max
        return d


Metrics = dict[str, Metric]


def _exact(v: str | int | bool) -> Metric:
    return Metric(str(v) if isinstance(v, bool) else v, "exact")


def _distinct(values: np.ndarray, k: int) -> list[float]:
    out: list[float] = []
    for v in np.sort(values):
        if v > 1e-6 and (not out or abs(v - out[-1]) > 1e-4 * v):
            out.append(float(v))
    return out[:k]


def model_metrics(f: h5py.File, kind: str = "linear") -> Metrics:
    """rotor-model: state count, first natural frequencies, critical speeds, response peak.

    ``kind`` is 'fit' for an identified model (its numbers are the end point of a fit)."""
    m: Metrics = {"states": _exact(int(f.attrs["states"]))}
    for name in f["modal/members"]:
        g = f[f"modal/members/{name}"]
        ok = g["damping_ratio"][()] < 1.0
        for i, v in enumerate(_distinct(g["frequency_hz"][()][ok], 3)):
            m[f"{name}_hz[{i}]"] = Metric(v, kind)
    g = f["modal/coupled"]
    ok = g["damping_ratio"][()] < 1.0
    for i, v in enumerate(_distinct(g["frequency_hz"][()][ok], 4)):
        m[f"coupled_hz[{i}]"] = Metric(v, kind)
    for i, v in enumerate(f["campbell/critical_speeds_hz"][()][:4]):
        m[f"critical_speed_hz[{i}]"] = Metric(float(v), kind)
    if "unbalance" in f:
        sp = f["unbalance/speeds_hz"][()]
        for case in f["unbalance"]:
            if case == "speeds_hz":
                continue
            rms = f[f"unbalance/{case}/rms_rotor_m"][()]
            m[f"unbalance_{case}_peak_hz"] = Metric(float(sp[np.argmax(rms)]), kind)
            m[f"unbalance_{case}_peak_m"] = Metric(float(rms.max()), kind)
    return m


def identified_metrics(f: h5py.File) -> Metrics:
    """rotor-model written by identify: the model's metrics, as the end point of a fit."""
    return model_metrics(f, kind="fit")


def reduced_metrics(f: h5py.File) -> Metrics:
    """rotor-reduced: orders, worst band error per validation speed, DC gain error."""
    m: Metrics = {"states_full": _exact(int(f.attrs["states_full"])),
                  "states": _exact(int(f.attrs["states"])),
                  "method": _exact(str(f.attrs["method"]))}
    if "validation" not in f:  # reduced without validation data (e.g. identify's sibling)
        return m
    speeds = f["validation/speeds_hz"][()]
    err = f["validation/max_rel_error_band"][()]
    for s, e in zip(speeds, err, strict=True):
        m[f"max_rel_error_0_200hz@{s:g}hz"] = Metric(float(np.max(e)))
    # round-off by nature (1e-11 here, other values elsewhere): it only has to stay round-off
    m["dc_gain_rel_error_max"] = Metric(float(np.max(f["validation/dc_gain_rel_error"][()])),
                                        "bound", max=1e-6)
    return m


def controller_metrics(f: h5py.File) -> Metrics:
    """rotor-controller: order, achieved gamma, verification, sensitivity peak, unbalance."""
    kind = str(f.attrs["kind"])
    # a PD is set by formulas, so its verification is linear algebra; an H-infinity design is
    # the end point of a gamma bisection, and everything verified on it inherits that
    k = "linear" if kind == "pd" else "fit"
    m: Metrics = {"kind": _exact(kind), "order": _exact(int(f.attrs["order"])),
                  "verified": _exact(bool(f.attrs["verified"])),
                  "iso14839_zone": _exact(str(f.attrs["iso14839_zone"]))}
    if "gamma" in f.attrs and np.isfinite(f.attrs["gamma"]):
        m["gamma"] = Metric(float(f.attrs["gamma"]), "fit")
    v = f["verification"]
    m["sensitivity_peak_max"] = Metric(float(np.max(v["sensitivity_peak"][()])), k)
    m["stable_all_speeds"] = _exact(bool(np.all(v["stable_continuous"][()])
                                         and np.all(v["stable_digital"][()])))
    if "unbalance" in v:
        m["unbalance_peak_open_m"] = Metric(float(np.max(v["unbalance/open"][()])))
        m["unbalance_peak_closed_m"] = Metric(float(np.max(v["unbalance/closed"][()])), k)
        m["unbalance_peak_current_a"] = Metric(float(np.max(np.abs(v["unbalance/current"][()]))),
                                               k)
    return m


def balance_metrics(f: h5py.File) -> Metrics:
    """rotor-balance: correction per plane and the predicted 1x reduction (least-squares fits
    to noisy records)."""
    m: Metrics = {}
    planes = [p.decode() if isinstance(p, bytes) else str(p) for p in f["planes"][()]]
    for p, mass, ang in zip(planes, f["correction_mass"][()], f["correction_angle"][()],
                            strict=True):
        m[f"{p}_correction_g"] = Metric(float(mass) * 1e3, "fit")
        m[f"{p}_correction_deg"] = Metric(float(ang), "fit")
    asis = f["asis"][()]
    m["predicted_reduction"] = Metric(float(1 - np.linalg.norm(f["predicted_residual"][()])
                                            / np.linalg.norm(asis)), "fit")
    return m


def rundown_metrics(f: h5py.File) -> Metrics:
    """rotor-rundown: whether and where it touched down on spin-up, top speed, and the current
    and rotor amplitude before the first contact (after it the orbit is chaotic)."""
    a = f.attrs
    touched = bool(a["touchdown"])
    m: Metrics = {"controller": _exact(str(a["controller"])), "touched_down": _exact(touched),
                  "max_speed_reached_hz": Metric(float(a["max_speed_reached_hz"]),
                                                 "event" if touched else "exact")}
    if touched:
        m["touchdown_speed_hz"] = Metric(float(a["touchdown_speed_hz"]), "event")
    m["max_current_before_contact_a"] = Metric(float(a["max_current_before_contact_a"]),
                                               "simulation")
    m["max_rotor_amplitude_before_contact_m"] = Metric(
        float(a["max_rotor_amplitude_before_contact_m"]), "simulation")
    return m


def diagnosis_metrics(f: h5py.File) -> Metrics:
    """rotor-diagnosis: the effects chosen and the error before and after."""
    g = f["diagnosis"]
    s = json.loads(g["summary_json"][()])
    ri = s.get("reidentification") or {}
    return {"chosen": _exact(",".join(s.get("chosen", [])) or "none"),
            "error_before": Metric(float(g.attrs["error_before"]), "fit"),
            "error_after": Metric(float(g.attrs["error_after"]), "fit"),
            "error_after_effects": Metric(float(s.get("error_after_effects",
                                                      g.attrs["error_after"])), "fit"),
            "reidentified": _exact(bool(ri.get("accepted", False))),
            "unexplained": _exact(len(s.get("unexplained", [])))}


EXTRACTORS: dict[str, Callable[[h5py.File], Metrics]] = {
    "rotor-rundown": rundown_metrics, "rotor-diagnosis": diagnosis_metrics,
    "rotor-model": model_metrics, "rotor-reduced": reduced_metrics,
    "rotor-controller": controller_metrics, "rotor-balance": balance_metrics}


def _extractor(f: h5py.File, fmt: str) -> Callable[[h5py.File], Metrics]:
    if fmt == "rotor-model" and "identification" in f:
        return identified_metrics
    return EXTRACTORS[fmt]


def collect(results_dir: str | Path) -> dict[str, Metrics]:
    """{artifact stem: metrics} for every known artifact directly in ``results_dir``."""
    d = Path(results_dir)
    if not d.is_dir():
        raise InputError("not a folder", file=str(d))
    out: dict[str, Metrics] = {}
    for p in sorted(d.glob("*.h5")):
        if is_failed(p):  # a failed run's result beside the good artifact: not a metric
            continue
        # issue 23: through the shared reader (corrupted, tampered or mistyped content is an
        # InputError naming the file), and no non-finite number into metrics.json
        fmt = artifact_format(p)
        check_run_set(p)  # e.g. identified.h5 and identified.reduced.h5 from one run
        if fmt in EXTRACTORS:
            with Artifact(p, fmt) as art:
                out[p.stem] = _extractor(art.f, fmt)(art.f)
            for k, m in out[p.stem].items():
                if isinstance(m.value, float) and not math.isfinite(m.value):
                    raise InputError(f"metric {k} is {m.value!r}: the artifact holds a "
                                     "non-finite value there", file=str(p), field=k)
    return out


def to_json(metrics: dict[str, Metrics]) -> dict[str, Any]:
    """The metrics.json document: format, version, the kinds' rules and every metric."""
    return {"format": METRICS_FORMAT, "format_version": METRICS_VERSION,
            "kinds": {n: {"rtol": k.rtol, "atol": k.atol, "meaning": k.meaning}
                      for n, k in KINDS.items()},
            "artifacts": {a: {n: m.to_json() for n, m in ms.items()}
                          for a, ms in metrics.items()}}


@dataclass
class Change:
    key: str
    golden: Any
    current: Any
    rel: float
    ok: bool
    kind: str = "exact"
    tolerance: str = ""


def _flatten(doc: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {f"{a}.{k}": v for a, ms in doc["artifacts"].items() for k, v in ms.items()}


def _compare(key: str, g: dict[str, Any], c: Any, rtol: float | None) -> Change:
    kind = g["kind"]
    gv = g["value"]
    if kind == "exact" or isinstance(gv, str) or isinstance(c, str):
        return Change(key, gv, c, 0.0 if c == gv else math.inf, c == gv, kind, "equal")
    rel = abs(c - gv) / abs(gv) if gv != 0 else (0.0 if c == 0 else math.inf)
    if kind == "bound":
        return Change(key, gv, c, rel, bool(c <= g["max"]), kind, f"<= {g['max']:g}")
    r = g["rtol"] if rtol is None else rtol
    return Change(key, gv, c, rel, bool(abs(c - gv) <= g["atol"] + r * abs(gv)), kind,
                  f"rtol {r:g}")


def diff(current: dict[str, Any], golden: dict[str, Any],
         rtol: float | None = None) -> list[Change]:
    """Every key of either metrics document, its relative change and whether it is within the
    tolerance the *golden* metric states (``rtol`` overrides it for the numeric kinds).

    A key present on one side only is a failure.
    """
    cur, gold = _flatten(current), _flatten(golden)
    out = []
    for key in sorted(set(cur) | set(gold)):
        c, g = cur.get(key), gold.get(key)
        if c is None or g is None:
            kind = (g or c or {}).get("kind", "?")
            out.append(Change(key, g and g["value"], c and c["value"], math.inf, False, kind,
                              "missing"))
        else:
            out.append(_compare(key, g, c["value"], rtol))
    return out


def read_metrics(path: str | Path) -> dict[str, Any]:
    """A metrics.json document (or the one in folder ``path``), checked for its format."""
    p = Path(path)
    if p.is_dir():
        p = p / "metrics.json"
    try:
        doc = json.loads(p.read_text())
    except FileNotFoundError:
        raise InputError("metrics file does not exist", file=str(p)) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"not valid JSON: {exc}", file=str(p)) from None
    fmt = doc.get("format") if isinstance(doc, dict) else None
    if fmt != METRICS_FORMAT:
        raise InputError(f"field 'format' is {fmt!r}; expected {METRICS_FORMAT!r} (regenerate "
                         "it with `rotor metrics`)", file=str(p))
    if doc.get("format_version") != METRICS_VERSION:
        raise InputError(f"field 'format_version' is {doc.get('format_version')!r}; supported: "
                         f"{METRICS_VERSION}", file=str(p))
    for a, ms in doc.get("artifacts", {}).items():
        for k, v in ms.items():
            if not isinstance(v, dict) or v.get("kind") not in KINDS or "value" not in v:
                raise InputError(f"metric {a}.{k} is {v!r}; expected an object with 'value' and "
                                 f"a 'kind' of {', '.join(KINDS)}", file=str(p))
    return doc
