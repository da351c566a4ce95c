"""The thesis's reference numbers and the same quantities computed from a model.

Each row is (what, thesis value, this run, unit, note). The "this run" column and every
note that compares numbers are computed from the artifacts at hand. The thesis column is
filled only for a rig that declares itself a thesis rig (``reference:`` in its YAML,
:data:`rotorcli.config.REFERENCES`): ``thesis_ch3`` (the Section 3.2 case study) and
``thesis_ch6`` (the Chapter 6/7 test rig); any other rig gets the same rows with the thesis
column empty. The report shows them; tests/test_thesis_tables.py checks the thesis rig's
against the tables with stated tolerances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import Rig
from .fe.assembly import Model, assemble
from .fe.modal import coupled_modes, member_modes
from .fe.response import max_singular_value, rms_over_nodes, unbalance_response

TABLE_3_2 = {"rotor": (85, 310, 590), "shaft": (12, 49, 109)}
TABLE_3_2_ANALYTIC = {"rotor": (88, 352, 792), "shaft": (12, 49, 110)}
TABLE_3_3 = {"rotor": (62, 234, 465), "shaft": (12, 49, 105)}
TABLE_6_2 = {"rotor": (46.8, 366.5), "shaft_1": (103, 760), "shaft_2": (114, 774),
             "shaft_y": (129, 805)}
TABLE_6_3 = ((0.0, 47.7, 114.8), (2.0, 47.0, 114.5), (3.0, 44.1, 111.9), (4.0, 41.0, 109.2),
             (5.0, 34.7, 108.5))


@dataclass
class Row:
    what: str
    thesis: str
    ours: str
    unit: str = "Hz"
    note: str = ""


def distinct(freqs: np.ndarray, k: int = 3) -> list[float]:
    out: list[float] = []
    for f in freqs:
        if f > 1e-6 and (not out or abs(f - out[-1]) > 1e-6 * f):
            out.append(float(f))
    return out[:k]


def _fmt(values, digits: int = 1) -> str:
    return " / ".join(f"{v:.{digits}f}" for v in values)


def case_study_rows(rig: Rig, model: Model) -> list[Row]:
    """Tables 3.2, 3.3 and Figures 3.7, 3.8 for configs/case_study.yaml."""
    rows = []
    bare = assemble(rig.model_copy(update={"discs": []}))
    for name in ("rotor", "shaft"):
        f = distinct(member_modes(bare, name, 12).frequency_hz)
        rows.append(Row(f"Table 3.2 {name}, numerical, no discs", _fmt(TABLE_3_2[name], 0),
                        _fmt(f)))
    for name in ("rotor", "shaft"):
        f = distinct(member_modes(model, name, 12).frequency_hz)
        note = ""
        if name == "shaft":
            note = ("the stated 30 kg bearing at mid-span cannot give this row; about 3-4 kg "
                    "would (see configs/case_study.yaml)")
        rows.append(Row(f"Table 3.3 {name}, with discs and bearing mass",
                        _fmt(TABLE_3_3[name], 0), _fmt(f), note=note))
    speeds = np.linspace(40, 90, 1001)
    ub = [(u.node, u.mass * u.radius, u.phase) for u in rig.unbalance]
    rms = rms_over_nodes(unbalance_response(model, speeds, ub, couplings="none"), model)
    rows.append(Row("Figure 3.8 uncoupled unbalance peak", "62-63", f"{speeds[np.argmax(rms)]:.2f}",
                    note="forward whirl only"))
    at = np.array([62.0])
    off = rms_over_nodes(unbalance_response(model, at, ub, couplings="none"), model)[0]
    on = rms_over_nodes(unbalance_response(model, at, ub, couplings="all"), model)[0]
    rows.append(Row("Figure 3.8 reduction at 62 Hz with coupling on", "about 10x",
                    f"{off / on:.1f}x", unit="ratio"))
    f = np.linspace(58, 66, 1601)
    sv = max_singular_value(model, f, 62.0, rotor_alone=True)
    peaks = [f[i] for i in range(1, len(f) - 1) if sv[i] > sv[i - 1] and sv[i] > sv[i + 1]]
    rows.append(Row("Figure 3.7 rotor-alone split (backward / forward) at 62 Hz speed",
                    "61 / 63", _fmt(peaks, 2)))
    return rows


def thesis_rig_rows(rig: Rig, model: Model) -> list[Row]:
    """Section 6.2 state count, Table 6.2 and Table 6.3 for configs/thesis_rig.yaml."""
    rows = [Row("Section 6.2 full-order states", "200", str(2 * model.n_dof), unit="states")]
    f = distinct(member_modes(model, "rotor", 8).frequency_hz, 2)
    rows.append(Row("Table 6.2 rotor first / second", _fmt(TABLE_6_2["rotor"]), _fmt(f)))
    for shaft in [m.name for m in model.members[1:]]:
        f = distinct(member_modes(model, shaft, 8).frequency_hz, 2)
        rows.append(Row(f"Table 6.2 {shaft} first / second (x, y)",
                        "103-129 / 760-805", _fmt(f),
                        note="nominal rig symmetric in x/y and end to end"))
    kn0 = model.kn.copy()
    try:
        for ib, rotor_hz, shaft_hz in TABLE_6_3:
            model.kn = kn0 * (ib / rig.magnetic_bearings[0].bias_current) ** 2
            m = coupled_modes(model, 0.0, 12)
            rot = m.frequency_hz[m.rotor_fraction > 0.5][0]
            sh = m.frequency_hz[(m.rotor_fraction < 0.5) & (m.frequency_hz > 1)][0]
            rows.append(Row(f"Table 6.3 at {ib:g} A: rotor / shaft", f"{rotor_hz} / {shaft_hz}",
                            f"{rot:.1f} / {sh:.1f}",
                            note="bearing constant set from the 3 A rotor ratio only"
                            if ib == 3.0 else ""))
    finally:
        model.kn = kn0
    return rows


#: reference (the rig YAML's ``reference:``) -> the rows of its thesis tables
ROWS = {"thesis_ch3": case_study_rows, "thesis_ch6": thesis_rig_rows}


def rig_rows(rig: Rig, folder) -> list[Row]:
    """Every row of a rig folder: the thesis tables of a reference rig, then the rows of
    the artifacts in ``folder`` (the thesis column empty unless ``rig.reference`` is
    ``thesis_ch6``)."""
    ref = rig.reference
    rows = ROWS[ref](rig, assemble(rig)) if ref in ROWS else []
    return rows + artifact_rows(folder, ref) + rundown_rows(folder, ref)


def _attrs(path, fmt: str) -> dict:
    import json

    from .artifacts import Artifact
    from .errors import InputError

    # issue 23: through the shared reader (the format's attributes checked, errors named)
    with Artifact(path, fmt) as art:
        a = art.attrs()
    if isinstance(a.get("info"), str):
        try:
            a["info"] = json.loads(a["info"])
        except ValueError:
            a["info"] = {}
    if not isinstance(a.get("info"), dict):
        a["info"] = {}
    rm = a.get("info", {}).get("rotor_mode", {})
    keys = ("open_hz", "closed_hz", "open_zeta", "closed_zeta")
    if rm and not (isinstance(rm, dict) and all(
            isinstance(rm.get(k), int | float) and not isinstance(rm.get(k), bool)
            for k in keys)):
        raise InputError(f"attribute 'info' has rotor_mode {rm!r}; expected numbers "
                         f"{', '.join(keys)}", file=str(path), field="info")
    return a


def _floor_note(validation) -> str:
    """How a reduced model's validation normalised structurally-zero channels (old artifacts:
    nothing said)."""
    floor = validation.attrs.get("floor_fraction")
    if floor is None:
        return ""
    return (f" (or {100 * float(floor):g}% of the largest channel peak if larger: the "
            "structurally-zero channels, e.g. x -> y at standstill)")


def _pd_rows(d, ch6: bool) -> list[Row]:
    """Gains of this run's PD (from pd.h5's /gains) and its effect on the rotor mode."""
    from .artifacts import Artifact

    a = _attrs(d / "pd.h5", "rotor-controller")
    rows: list[Row] = []
    with Artifact(d / "pd.h5", "rotor-controller") as art:
        g = dict(art.f["gains"].attrs) if "gains" in art.f else {}
    kp, kd = g.get("kp_n_per_m"), g.get("kd_n_s_per_m")
    corner = g.get("derivative_corner_hz", g.get("corner_hz"))
    if corner is None and g.get("n_rad_per_s") is not None:
        corner = float(g["n_rad_per_s"]) / (2 * np.pi)
    if kp is not None and kd is not None:
        ours = f"{float(kp):.4g} N/m / {float(kd):.4g} N s/m" + (
            f" / {float(corner):.4g} Hz" if corner is not None else "")
        rows.append(Row("Table 7.1 PD gains P / D / derivative corner" if ch6 else
                        "PD gains P / D / derivative corner",
                        "10 N/mm / 0.012 Ns/mm / 1650 rad/s (263 Hz)" if ch6 else "", ours,
                        unit="SI"))
    rm = a["info"].get("rotor_mode", {})
    pc = a["info"].get("pd_consistency", {})
    if rm:
        note = ""
        kpn, knn = pc.get("kp_n_per_m"), pc.get("kn_n_per_m")
        if isinstance(kpn, int | float) and isinstance(knn, int | float):
            rel = "below" if kpn < knn else "above"
            note = (f"P = {kpn:.4g} N/m is {rel} the bearing's negative stiffness "
                    f"{knn:.4g} N/m (net {kpn - knn:+.4g} N/m)")
        rows.append(Row("Section 7.3.3 PD: rotor mode shift" if ch6 else
                        "PD: rotor mode shift", "about +10" if ch6 else "",
                        f"{rm['open_hz']:.1f} -> {rm['closed_hz']:.1f} "
                        f"({rm['closed_hz'] - rm['open_hz']:+.1f})", note=note))
    return rows


def artifact_rows(folder, reference: str | None = None) -> list[Row]:
    """Rows from the later stages' artifacts in a rig folder (reduce, identify, synth);
    ``reference`` "thesis_ch6" fills the thesis column."""
    from pathlib import Path

    d = Path(folder)
    ch6 = reference == "thesis_ch6"
    rows: list[Row] = []
    if (d / "reduced.h5").exists():
        from .artifacts import Artifact

        a = _attrs(d / "reduced.h5", "rotor-reduced")
        rows.append(Row("Section 6.2 reduced order" if ch6 else "reduced order",
                        "12" if ch6 else "", f"{a.get('states')} ({a.get('method')})",
                        unit="states", note=str(a.get("notes", ""))[:300]))
        with Artifact(d / "reduced.h5", "rotor-reduced") as art:  # issue 23: shared reader
            f = art.f
            if "validation" in f:
                sp = art.array("validation/speeds_hz", (None,), kind="real", allow_empty=False)
                err = art.array("validation/max_rel_error_band", (len(sp), None, None),
                                kind="real", allow_empty=False)
                dc = art.array("validation/dc_gain_rel_error", (None,), kind="real",
                               allow_empty=False)
                rows.append(Row("Figures 6.3-6.5: reduced vs full, max error over the band"
                                if ch6 else "reduced vs full, max error over the band",
                                "nearly identical" if ch6 else "", " / ".join(
                                    f"{100 * float(e.max()):.2f}% @ {s:g} Hz"
                                    for s, e in zip(sp, err, strict=True)), unit="",
                                note="per channel: largest |H_r - H_f| over the band / the "
                                f"channel's peak{_floor_note(f['validation'])}; DC error "
                                f"{float(dc.max()):.1e}"))
    if (d / "identified.h5").exists():
        rows += _identified_rows(d, ch6)
    if (d / "pd.h5").exists():
        rows += _pd_rows(d, ch6)
    if (d / "hinf.h5").exists():
        a = _attrs(d / "hinf.h5", "rotor-controller")
        rm = a["info"].get("rotor_mode", {})
        if rm:
            rows.append(Row("Section 7.3.4 H-inf: rotor mode (Hz) / damping ratio" if ch6 else
                            "H-inf: rotor mode (Hz) / damping ratio",
                            "lowered peak, no shift" if ch6 else "",
                            f"{rm['open_hz']:.1f} -> {rm['closed_hz']:.1f} / "
                            f"{rm['open_zeta']:.3f} -> {rm['closed_zeta']:.3f}", unit="Hz / 1"))
        rows.append(Row("H-inf achieved gamma / order", "",
                        f"{float(a['gamma']):.3g} / {int(a['order'])}", unit="1 / states",
                        note=f"ISO 14839-3 zone {a.get('iso14839_zone')}"))
    return rows


def _identified_rows(d, ch6: bool) -> list[Row]:
    """The identified model's first two natural frequencies per member and plane."""
    from .artifacts import Artifact

    table = {"rotor": ((46.8, 46.8), (366, 367)), "shaft_1": ((103, 129), (760, 805)),
             "shaft_2": ((114, 129), (774, 805))}
    rows: list[Row] = []
    with Artifact(d / "identified.h5", "rotor-model") as art:  # issue 23: shared reader
        f = art.f
        names = sorted(f["modal/members"]) if "modal/members" in f else []
        for name in names:
            key = f"modal/members/{name}"
            fr = art.array(f"{key}/frequency_hz", (None,), kind="real")
            pl = list(art.array(f"{key}/plane", (len(fr),), kind="text"))
            xs = [v for v, p in zip(fr, pl, strict=True) if p == "x" and v > 1][:2]
            ys = [v for v, p in zip(fr, pl, strict=True) if p == "y" and v > 1][:2]
            if len(xs) == 2 and len(ys) == 2:
                t1, t2 = table.get(name, (None, None)) if ch6 else (None, None)
                rows.append(Row(f"{'Table 6.2 ' if ch6 else ''}identified {name}: "
                                "w1x / w1y / w2x / w2y",
                                f"{t1[0]} / {t1[1]} / {t2[0]} / {t2[1]}" if t1 else "",
                                f"{xs[0]:.1f} / {ys[0]:.1f} / {xs[1]:.0f} / {ys[1]:.0f}",
                                note="identified from this rig folder's records"))
    return rows


RUNDOWN_THESIS = {  # Section 7.3.2-7.3.4
    "none": "touchdown ~52 Hz on spin-up",
    "pd": "passes 52 Hz, touchdown ~62 Hz; > 2 A near the critical",
    "hinf": "reaches 150 Hz, no touchdown; <= 0.5 A",
}


def _groups(path) -> list[str]:
    from .artifacts import Artifact

    with Artifact(path, "rotor-rundown") as art:
        return list(art.f)


def _calibration_scale(path) -> float:
    from .artifacts import Artifact

    with Artifact(path, "rotor-rundown") as art:
        try:
            return float(art.f["calibration"].attrs.get("scale", float("nan")))
        except (TypeError, ValueError):
            return float("nan")


def rundown_rows(folder, reference: str | None = None) -> list[Row]:
    """Touchdown speed, top speed and maximum current of each run-down in a rig folder
    (``rundown_<kind>.h5``); ``reference`` "thesis_ch6" fills the thesis column."""
    from pathlib import Path

    rows = []
    for p in sorted(Path(folder).glob("rundown_*.h5")):
        from .artifacts import is_failed

        if is_failed(p):
            continue
        a = _attrs(p, "rotor-rundown")
        kind = str(a.get("controller", p.stem.removeprefix("rundown_")))
        td = float(a["touchdown_speed_hz"])
        ours = (f"touchdown {td:.1f} Hz" if np.isfinite(td) else "no touchdown") + (
            f"; top {float(a['max_speed_reached_hz']):.0f} Hz; max current "
            f"{float(a['max_current_a']):.2f} A; max orbit "
            f"{1e6 * float(a['max_rotor_amplitude_m']):.0f} um")
        lines = [x for x in str(a.get("summary", "")).splitlines()[1:]
                 if not x.startswith("unbalance:")]  # the long unbalance note: its factor
        if a.get("unbalance_source") == "calibrated" and "calibration" in _groups(p):
            lines.insert(0, f"unbalance calibrated x {_calibration_scale(p):.3g}")
        note = "; ".join(lines)[:400]
        thesis = RUNDOWN_THESIS.get(kind, "") if reference == "thesis_ch6" else ""
        rows.append(Row(f"Run-down, controller {kind}", thesis, ours, unit="", note=note))
    return rows


def _reid_paragraph(summary: dict) -> str:
    """One paragraph on the re-identification with the effects in place (issue 6, step 3)."""
    import html

    ri = summary.get("reidentification")
    if not ri:
        return ""
    if not ri.get("accepted"):
        return f"<p>structure not re-identified: {html.escape(str(ri.get('reason', '')))}</p>"
    moved = sorted(((n, p["factor"]) for n, p in ri.get("parameters", {}).items()
                    if abs(p["factor"] - 1.0) > 0.01), key=lambda t: -abs(t[1] - 1.0))[:6]
    txt = ", ".join(f"{html.escape(n)} x {f:.3f}" for n, f in moved) or "no factor moved > 1 %"
    return (f"<p>structure re-identified with the effects in place on "
            f"{len(ri.get('records', []))} record(s): NRMSE after the effects "
            f"{summary.get('error_after_effects', float('nan')):.3g} &rarr; "
            f"{summary.get('error_after', float('nan')):.3g}; largest moves: {txt}"
            + (f" ({html.escape(ri['reason'])})" if ri.get("reason") else "") + "</p>")


def diagnosis_table(folder) -> str:
    """HTML table of the diagnosis: error before and after per record and channel, the
    effects added and the ranking (empty string if the folder has no diagnosis)."""
    import html
    import json
    from pathlib import Path

    from .artifacts import Artifact
    from .errors import InputError

    p = Path(folder) / "diagnosed.h5"
    if not p.exists():
        return ""
    with Artifact(p, "rotor-diagnosis") as art:  # issue 23: through the shared reader
        f = art.f
        g = f["diagnosis"]
        summary = json.loads(art.text("diagnosis/summary_json"))
        if not isinstance(summary, dict):
            raise InputError("dataset /diagnosis/summary_json is not a JSON object",
                             file=str(p), field="/diagnosis/summary_json")
        rows = []
        for rec in sorted(g["errors_before"]):
            b, a = g[f"errors_before/{rec}"], g[f"errors_after/{rec}"]
            chans = [c.decode() if isinstance(c, bytes) else str(c) for c in b["channels"][()]]
            src = b.attrs.get("path", rec)  # the record's file name, not record_0 (issue 17)
            label = Path(src.decode(errors="replace") if isinstance(src, bytes)
                         else str(src)).name or rec
            for c, nb, na, pb, pa in zip(chans, b["nrmse"][()], a["nrmse"][()],
                                         b["peak_m"][()], a["peak_m"][()], strict=True):
                rows.append((label, c, nb, na, pb, pa))
    out = ["<h3>Diagnosis: error before and after</h3>",
           f"<p>chosen: {html.escape(', '.join(summary.get('chosen', [])) or 'none')}; "
           f"overall NRMSE {summary.get('error_before', float('nan')):.3g} &rarr; "
           f"{summary.get('error_after', float('nan')):.3g}; "
           f"{len(summary.get('unexplained', []))} unexplained residual signature(s)</p>",
           _reid_paragraph(summary),
           "<table><tr><th>record</th><th>channel</th><th>NRMSE before</th><th>after</th>"
           "<th>peak error before (um)</th><th>after (um)</th></tr>"]
    for rec, c, nb, na, pb, pa in rows:
        out.append(f"<tr><td>{html.escape(rec)}</td><td>{html.escape(c)}</td><td>{nb:.3g}</td>"
                   f"<td>{na:.3g}</td><td>{1e6 * pb:.3g}</td><td>{1e6 * pa:.3g}</td></tr>")
    out.append("</table><table><tr><th>candidate</th><th>score (delta BIC)</th>"
               "<th>error after</th><th>added parameters</th></tr>")
    for c in summary.get("candidates", []):
        out.append(f"<tr><td>{html.escape(str(c['name']))}</td><td>{c['score']:.4g}</td>"
                   f"<td>{c['error_after']:.3g}</td><td>{c['added_params']}</td></tr>")
    out.append("</table>")
    return "\n".join(out)
