"""Key metrics of a results folder, and their comparison against golden copies.

``collect(results_dir)`` reads every artifact in the folder and, for each known format,
extracts a few numbers that characterise it (flat ``{"model.coupled_hz[0]": 43.38, ...}``).
``diff(current, golden, rtol, atol)`` lists what changed beyond tolerance. A new stage adds
its extractor to ``EXTRACTORS``.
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

from .errors import InputError

Metrics = dict[str, float | int | str]


def _distinct(values: np.ndarray, k: int) -> list[float]:
    out: list[float] = []
    for v in np.sort(values):
        if v > 1e-6 and (not out or abs(v - out[-1]) > 1e-4 * v):
            out.append(float(v))
    return out[:k]


def model_metrics(f: h5py.File) -> Metrics:
    """rotor-model: state count, first natural frequencies, critical speeds, response peak."""
    m: Metrics = {"states": int(f.attrs["states"])}
    for name in f["modal/members"]:
        g = f[f"modal/members/{name}"]
        ok = g["damping_ratio"][()] < 1.0
        for i, v in enumerate(_distinct(g["frequency_hz"][()][ok], 3)):
            m[f"{name}_hz[{i}]"] = v
    g = f["modal/coupled"]
    ok = g["damping_ratio"][()] < 1.0
    for i, v in enumerate(_distinct(g["frequency_hz"][()][ok], 4)):
        m[f"coupled_hz[{i}]"] = v
    for i, v in enumerate(f["campbell/critical_speeds_hz"][()][:4]):
        m[f"critical_speed_hz[{i}]"] = float(v)
    if "unbalance" in f:
        sp = f["unbalance/speeds_hz"][()]
        for case in f["unbalance"]:
            if case == "speeds_hz":
                continue
            rms = f[f"unbalance/{case}/rms_rotor_m"][()]
            m[f"unbalance_{case}_peak_hz"] = float(sp[np.argmax(rms)])
            m[f"unbalance_{case}_peak_m"] = float(rms.max())
    return m


def reduced_metrics(f: h5py.File) -> Metrics:
    """rotor-reduced: orders, worst band error per validation speed, DC gain error."""
    m: Metrics = {"states_full": int(f.attrs["states_full"]), "states": int(f.attrs["states"]),
                  "method": str(f.attrs["method"])}
    if "validation" not in f:  # reduced without validation data (e.g. identify's sibling)
        return m
    speeds = f["validation/speeds_hz"][()]
    err = f["validation/max_rel_error_band"][()]
    for s, e in zip(speeds, err, strict=True):
        m[f"max_rel_error_0_200hz@{s:g}hz"] = float(np.max(e))
    # floored at 1e-9: below that it is round-off, which differs from machine to machine
    m["dc_gain_rel_error_max"] = max(float(np.max(f["validation/dc_gain_rel_error"][()])), 1e-9)
    return m


def controller_metrics(f: h5py.File) -> Metrics:
    """rotor-controller: order, achieved gamma, verification, sensitivity peak, unbalance."""
    m: Metrics = {"kind": str(f.attrs["kind"]), "order": int(f.attrs["order"]),
                  "verified": str(bool(f.attrs["verified"])),
                  "iso14839_zone": str(f.attrs["iso14839_zone"])}
    if "gamma" in f.attrs and np.isfinite(f.attrs["gamma"]):
        m["gamma"] = float(f.attrs["gamma"])
    v = f["verification"]
    m["sensitivity_peak_max"] = float(np.max(v["sensitivity_peak"][()]))
    m["stable_all_speeds"] = str(bool(np.all(v["stable_continuous"][()])
                                      and np.all(v["stable_digital"][()])))
    if "unbalance" in v:
        m["unbalance_peak_open_m"] = float(np.max(v["unbalance/open"][()]))
        m["unbalance_peak_closed_m"] = float(np.max(v["unbalance/closed"][()]))
        m["unbalance_peak_current_a"] = float(np.max(np.abs(v["unbalance/current"][()])))
    return m


def balance_metrics(f: h5py.File) -> Metrics:
    """rotor-balance: correction per plane and the predicted 1x reduction."""
    m: Metrics = {}
    planes = [p.decode() if isinstance(p, bytes) else str(p) for p in f["planes"][()]]
    for p, mass, ang in zip(planes, f["correction_mass"][()], f["correction_angle"][()],
                            strict=True):
        m[f"{p}_correction_g"] = float(mass) * 1e3
        m[f"{p}_correction_deg"] = float(ang)
    asis = f["asis"][()]
    m["predicted_reduction"] = float(1 - np.linalg.norm(f["predicted_residual"][()])
                                     / np.linalg.norm(asis))
    return m


def rundown_metrics(f: h5py.File) -> Metrics:
    """rotor-rundown: first touchdown speed on spin-up, top speed, current, amplitude."""
    td = float(f.attrs["touchdown_speed_hz"])
    return {"controller": str(f.attrs["controller"]),
            "touchdown_speed_hz": td if np.isfinite(td) else "none",
            "max_speed_reached_hz": float(f.attrs["max_speed_reached_hz"]),
            "max_current_a": float(f.attrs["max_current_a"]),
            "max_rotor_amplitude_m": float(f.attrs["max_rotor_amplitude_m"])}


def diagnosis_metrics(f: h5py.File) -> Metrics:
    """rotor-diagnosis: the effects chosen and the error before and after."""
    import json as _json

    g = f["diagnosis"]
    s = _json.loads(g["summary_json"][()])
    ri = s.get("reidentification") or {}
    return {"chosen": ",".join(s.get("chosen", [])) or "none",
            "error_before": float(g.attrs["error_before"]),
            "error_after": float(g.attrs["error_after"]),
            "error_after_effects": float(s.get("error_after_effects", g.attrs["error_after"])),
            "reidentified": str(bool(ri.get("accepted", False))),
            "unexplained": len(s.get("unexplained", []))}


EXTRACTORS: dict[str, Callable[[h5py.File], Metrics]] = {
    "rotor-rundown": rundown_metrics, "rotor-diagnosis": diagnosis_metrics,
    "rotor-model": model_metrics, "rotor-reduced": reduced_metrics,
    "rotor-controller": controller_metrics, "rotor-balance": balance_metrics}


def collect(results_dir: str | Path) -> dict[str, Metrics]:
    """{artifact stem: metrics} for every known artifact directly in ``results_dir``."""
    d = Path(results_dir)
    if not d.is_dir():
        raise InputError("not a folder", file=str(d))
    out: dict[str, Metrics] = {}
    for p in sorted(d.glob("*.h5")):
        if not h5py.is_hdf5(p):
            raise InputError("not an HDF5 file", file=str(p))
        with h5py.File(p, "r") as f:
            fmt = f.attrs.get("format", "")
            fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
            if fmt in EXTRACTORS:
                out[p.stem] = EXTRACTORS[fmt](f)
    return out


@dataclass
class Change:
    key: str
    golden: Any
    current: Any
    rel: float
    ok: bool


def _flatten(metrics: dict[str, Metrics]) -> dict[str, Any]:
    return {f"{a}.{k}": v for a, ms in metrics.items() for k, v in ms.items()}


def diff(current: dict[str, Metrics], golden: dict[str, Metrics], rtol: float = 1e-3,
         atol: float = 1e-12) -> list[Change]:
    """Every key of either side, with its relative change and whether it is within tolerance.

    A key present on one side only is a failure; strings must match exactly.
    """
    cur, gold = _flatten(current), _flatten(golden)
    out = []
    for key in sorted(set(cur) | set(gold)):
        c, g = cur.get(key), gold.get(key)
        if c is None or g is None:
            out.append(Change(key, g, c, math.inf, False))
        elif isinstance(c, str) or isinstance(g, str):
            out.append(Change(key, g, c, 0.0 if c == g else math.inf, c == g))
        else:
            rel = abs(c - g) / max(abs(g), atol)
            out.append(Change(key, g, c, rel, abs(c - g) <= atol + rtol * abs(g)))
    return out


def read_metrics(path: str | Path) -> dict[str, Metrics]:
    p = Path(path)
    if p.is_dir():
        p = p / "metrics.json"
    try:
        return json.loads(p.read_text())
    except FileNotFoundError:
        raise InputError("metrics file does not exist", file=str(p)) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc}", file=str(p)) from None
