"""The results of a robustness run or a sweep: the growing work file and the final artifact.

While a run goes, every finished sample is appended to a work file beside the output,
``<output>.partial.h5`` (flushed after each sample); when all samples are in, the
"rotor-robust" artifact is written atomically and the work file removed. ``--resume`` reads
the samples already done from the work file of an interrupted run, or from an existing
output, if its ``job_key`` matches (same model, controller, spread, settings and seed:
sample i depends on (seed, i) only, so a larger N extends a finished run).

Artifact "rotor-robust" v1: root attrs ``kind`` (robust | sweep), ``job_key``, ``seed``,
``n_samples``, ``parameter_names`` (JSON), ``spread`` (JSON), ``summary`` (JSON: the
distribution of each figure, the zone probabilities), ``worst_index``, ``notes``;
``/samples/{index, factor (N, P), bias_current (N,), worker, error}``;
``/results/<metric>`` (N,) per :data:`~rotorcli.robust.evaluate.METRICS` with units;
``/zones/{names, count, probability}``; ``/worst/{truth_yaml, frequency_hz, sensitivity}``;
``/rundowns/{index, <RUNDOWN_METRICS>}`` with ``--rundowns M`` (root attr ``rundowns``: the
touchdown probability and its 95 % Wilson interval); ``/config`` the model's rig text.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import h5py
import numpy as np

from ..artifacts import Artifact, atomic_h5, write_array, write_text
from .evaluate import METRICS, ZONES

FORMAT = "rotor-robust"
VERSION = 1
WORK_FORMAT = "rotor-robust-work"


def work_path(output: str | Path) -> Path:
    """The work file of ``output``: ``<output>.partial.h5`` beside it."""
    p = Path(output)
    return p.with_name(p.name + ".partial.h5")


class WorkFile:
    """Append-only record of the finished samples of one job (see module docstring)."""

    def __init__(self, path: Path, job_key: str, P: int):
        self.path = Path(path)
        self.f = h5py.File(self.path, "w")
        self.f.attrs["format"] = WORK_FORMAT
        self.f.attrs["job_key"] = job_key
        s = h5py.string_dtype()
        self.f.create_dataset("index", (0,), "i8", maxshape=(None,))
        self.f.create_dataset("factor", (0, P), "f8", maxshape=(None, P))
        self.f.create_dataset("bias_current", (0,), "f8", maxshape=(None,))
        self.f.create_dataset("worker", (0,), s, maxshape=(None,))
        self.f.create_dataset("error", (0,), s, maxshape=(None,))
        for k in METRICS:
            self.f.create_dataset(f"m/{k}", (0,), "f8", maxshape=(None,))
        self.f.flush()

    def add(self, row: dict) -> None:
        """Append one finished sample (a :func:`rows` entry) and flush."""
        n = self.f["index"].shape[0]
        for name in ("index", "factor", "bias_current", "worker", "error"):
            ds = self.f[name]
            ds.resize(n + 1, axis=0)
            ds[n] = row[name]
        for k in METRICS:
            ds = self.f[f"m/{k}"]
            ds.resize(n + 1, axis=0)
            ds[n] = row["metrics"][k]
        self.f.flush()

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.f.close()


def result_row(index, factor, bias, worker, error, metrics) -> dict:
    return {"index": int(index), "factor": np.asarray(factor, float),
            "bias_current": float("nan") if bias is None else float(bias),
            "worker": str(worker), "error": str(error), "metrics": metrics}


def read_done(path: Path, job_key: str) -> tuple[dict[int, dict], str]:
    """Samples finished by an earlier run of the same job in ``path`` (a work file or a
    rotor-robust artifact): ({index: row}, a note on what was read or why not)."""
    if not Path(path).is_file():
        return {}, ""
    try:
        with h5py.File(path, "r") as f:
            fmt = str(f.attrs.get("format", ""))
            if str(f.attrs.get("job_key", "")) != job_key:
                return {}, f"{path}: another job (model, controller, spread, settings or " \
                           "seed differ); not resumed"
            if fmt == WORK_FORMAT:
                idx, fac, bias = f["index"][:], f["factor"][:], f["bias_current"][:]
                wk, err = f["worker"].asstr()[:], f["error"].asstr()[:]
                met = {k: f[f"m/{k}"][:] for k in METRICS}
            elif fmt == FORMAT:
                idx, fac = f["samples/index"][:], f["samples/factor"][:]
                bias = f["samples/bias_current"][:]
                wk, err = f["samples/worker"].asstr()[:], f["samples/error"].asstr()[:]
                met = {k: f[f"results/{k}"][:] for k in METRICS}
            else:
                return {}, f"{path}: not a robustness run ({fmt!r}); not resumed"
    except (OSError, KeyError, ValueError) as exc:
        return {}, f"{path}: unreadable ({exc}); its samples are computed again"
    done = {}
    for j, i in enumerate(idx):
        done[int(i)] = result_row(i, fac[j], None if np.isnan(bias[j]) else bias[j], wk[j],
                            err[j], {k: float(met[k][j]) for k in METRICS})
    return done, f"resumed {len(done)} samples from {path}"


def summarise(rows: list[dict]) -> dict:
    """Distribution of each figure over the samples (finite values: mean, sd, min, p5, p50,
    p95, max), the zone counts and probabilities, the stability probability."""
    out: dict = {"n": len(rows), "figures": {}}
    for k, (units, _) in METRICS.items():
        x = np.array([r["metrics"][k] for r in rows], float)
        x = x[np.isfinite(x)]
        if x.size:
            q = np.percentile(x, [5, 50, 95])
            out["figures"][k] = {"units": units, "n": int(x.size), "mean": float(x.mean()),
                                 "sd": float(x.std()), "min": float(x.min()),
                                 "p5": float(q[0]), "p50": float(q[1]), "p95": float(q[2]),
                                 "max": float(x.max())}
    z = np.array([int(r["metrics"]["zone"]) for r in rows], int)
    counts = np.bincount(z, minlength=len(ZONES)) if z.size else np.zeros(len(ZONES), int)
    n = max(len(rows), 1)
    out["zones"] = {name: {"count": int(c), "probability": float(c / n)}
                    for name, c in zip(ZONES, counts, strict=True)}
    st = np.array([r["metrics"]["stable"] for r in rows], float)
    out["probability_unstable"] = float(np.mean(st < 0.5)) if st.size else float("nan")
    out["probability_outside_zone_b"] = float(np.mean(z >= ZONES.index("C"))) if z.size \
        else float("nan")
    cm = np.array([r["metrics"]["current_margin"] for r in rows], float)
    out["probability_current_exceeded"] = float(np.mean(cm < 1)) if cm.size else float("nan")
    out["failed_evaluations"] = int(sum(1 for r in rows if r["error"]))
    return out


def worst_index(rows: list[dict]) -> int:
    """The worst sample: among unstable ones the one with the largest spectral radius of the
    sampled loop; if all are stable, the largest sensitivity peak."""
    unstable = [r for r in rows if r["metrics"]["stable"] < 0.5]
    if unstable:
        key = [np.nan_to_num(r["metrics"]["spectral_radius_digital"], nan=np.inf)
               for r in unstable]
        return int(unstable[int(np.argmax(key))]["index"])
    return int(rows[int(np.argmax([r["metrics"]["sensitivity_peak"] for r in rows]))]["index"])


def write_robust(path: str | Path, rows: list[dict], names: list[str], attrs: dict,
                 prov: dict, config_text: str, worst: dict | None,
                 rundown_rows: list[dict] | None = None) -> None:
    """Write the artifact (module docstring) atomically; ``rows`` sorted by index."""
    rows = sorted(rows, key=lambda r: r["index"])
    P = len(names)
    with atomic_h5(path, FORMAT, VERSION, prov) as f:
        for k, v in attrs.items():
            f.attrs[k] = v if not isinstance(v, (dict, list)) else json.dumps(v)
        f.attrs["parameter_names"] = json.dumps(names)
        s = f.create_group("samples")
        write_array(s, "index", np.array([r["index"] for r in rows], np.int64), "1")
        write_array(s, "factor", np.array([r["factor"] for r in rows], float).reshape(len(rows), P),
                    "1", note="factor x the config's nominal value, per parameter_names")
        write_array(s, "bias_current", np.array([r["bias_current"] for r in rows]), "A",
                    note="NaN: the model's own bias")
        write_array(s, "worker", np.array([r["worker"] for r in rows], dtype=object), "1")
        write_array(s, "error", np.array([r["error"] for r in rows], dtype=object), "1")
        g = f.create_group("results")
        for k, (units, desc) in METRICS.items():
            write_array(g, k, np.array([r["metrics"][k] for r in rows], float), units,
                        description=desc)
        summ = summarise(rows)
        z = f.create_group("zones")
        write_array(z, "names", np.array(ZONES, dtype=object), "1")
        write_array(z, "count", np.array([summ["zones"][n]["count"] for n in ZONES]), "1")
        write_array(z, "probability", np.array([summ["zones"][n]["probability"]
                                                for n in ZONES]), "1")
        if config_text:
            write_text(f, "config", config_text)
        if rundown_rows:
            from .rundowns import RUNDOWN_METRICS

            rg = f.create_group("rundowns")
            rg.attrs["note"] = ("nonlinear run-downs (rotorcli.rundown) of the first samples, "
                                "the model config's unbalance for all")
            write_array(rg, "index", np.array([r["index"] for r in rundown_rows]), "1")
            for k, (units, desc) in RUNDOWN_METRICS.items():
                write_array(rg, k, np.array([r["metrics"][k] for r in rundown_rows], float),
                            units, description=desc)
        if worst is not None:
            w = f.create_group("worst")
            w.attrs["index"] = worst["index"]
            w.attrs["speed_hz"] = worst["speed_hz"]
            write_text(w, "truth_yaml", worst["truth_yaml"])
            write_array(w, "frequency_hz", worst["frequency_hz"], "Hz")
            write_array(w, "sensitivity", worst["sensitivity"], "1",
                        note="|S_ii| per axis of the digital loop at speed_hz")


def load_robust(path: str | Path) -> dict:
    """The artifact's results: {"attrs", "names", "index", "factor", "bias_current",
    "metrics": {name: (N,)}, "summary"}."""
    with Artifact(path, FORMAT) as art:
        at = art.attrs()
        names = json.loads(str(at.get("parameter_names", "[]")))
        out = {"attrs": at, "names": names,
               "index": art.array("samples/index"), "factor": art.array("samples/factor"),
               "bias_current": art.array("samples/bias_current", finite=False),
               "metrics": {k: art.array(f"results/{k}", finite=False) for k in METRICS
                           if f"results/{k}" in art.f},
               "summary": json.loads(str(at.get("summary", "{}")))}
        if "worst/truth_yaml" in art.f:
            out["worst_truth_yaml"] = art.text("worst/truth_yaml")
    return out
