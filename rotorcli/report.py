"""Stage `report`: one self-contained HTML file of a results folder.

For each rig folder (``RESULTS_DIR/<rig>/``): the "thesis against this run" table, every PNG
figure embedded, and the provenance of every artifact. Stages that land later add their
tables through :func:`rotorcli.thesis.rig_rows` and their figures as PNGs in the rig folder.
"""

from __future__ import annotations

import base64
import hashlib
import html
import re
from pathlib import Path

from .artifacts import (
    Artifact,
    atomic_path,
    check_run_set,
    is_failed,
    provenance_inputs,
    summarize,
)
from .config import parse_rig
from .errors import InputError
from .thesis import Row, diagnosis_table, rig_rows

CSS = """body{font-family:sans-serif;max-width:1100px;margin:1.5em auto;padding:0 1em;
color:#222;line-height:1.35}table{border-collapse:collapse;margin:1em 0;display:block;
overflow-x:auto}td,th{border:1px solid #bbb;padding:4px 8px;font-size:90%;text-align:left;
vertical-align:top}th{background:#eee}img{width:100%;max-width:1100px;border:1px solid #ddd;
margin:0.5em 0}figure{margin:1.5em 0}figcaption{font-size:95%;color:#333}
figcaption .file{color:#777;font-size:85%}code{font-size:85%}nav{background:#f6f6f6;
border:1px solid #ddd;padding:0.2em 1.5em;columns:2}nav h2{margin:0.4em 0;column-span:all}
nav ul{margin:0.2em 0}nav>ul>li{break-inside:avoid}
h2{border-bottom:2px solid #999;margin-top:2em}"""

#: report sections in pipeline order: (anchor, title)
SECTIONS = (
    ("model", "Model: modes, Campbell diagram, API 684 margins, responses (rotor build)"),
    ("reduce", "Reduced model (rotor reduce)"),
    ("records", "Test records (rotor measure, rotor import)"),
    ("identify", "Identification (rotor identify)"),
    ("diagnose", "Diagnosis (rotor diagnose)"),
    ("balance", "Balancing (rotor balance)"),
    ("controllers", "Controllers (rotor synth)"),
    ("closed_loop", "Closed-loop tests (rotor compare)"),
    ("rundown", "Run-downs (rotor rundown)"),
    ("other", "Other figures"),
)
#: artifact format -> section of its figures
FORMAT_SECTION = {"rotor-model": "model", "rotor-reduced": "reduce", "rotor-record": "records",
                  "rotor-diagnosis": "diagnose", "rotor-balance": "balance",
                  "rotor-controller": "controllers", "rotor-robust": "controllers",
                  "rotor-rundown": "rundown", "rotor-bias-study": "identify"}
#: (section, regex on the part of the PNG name after its artifact's stem, caption); the
#: first match wins. Captions say what is drawn and the thesis figure it reproduces.
CAPTIONS = (
    ("model", r"campbell\.png", "Campbell diagram: damped natural frequencies against speed "
     "with their whirl, the 1x line, the operating range shaded and each critical speed "
     "marked with its API 684 amplification factor (thesis Section 3.2)."),
    ("model", r"unbalance\.png", "Unbalance response against speed (RMS over the rotor nodes "
     "of the orbit major semi-axis) for each coupling state: thesis Figure 3.8."),
    ("model", r"probes\.png", "Unbalance response at each sensor: 1x amplitude and phase "
     "against speed, the half-power band of each critical shaded (API 684)."),
    ("model", r"singular_values\.png", "Largest singular value of the rotor receptance "
     "against frequency, rotor alone and coupled: thesis Figure 3.7."),
    ("model", r"response_shape\.png", "Deflected shape of the unbalance response along the "
     "rotor and shafts, couplings off and on: thesis Figures 3.9, 3.10."),
    ("model", r"modes?_.*\.png", "Mode shapes at a speed, x and y planes, with frequency and "
     "whirl direction (rotor modes --plot)."),
    ("reduce", r"\.sv\.png", "Reduced against full model: singular values of the transfer "
     "matrix at several speeds: thesis Figures 6.3-6.5."),
    ("reduce", r"\.step\.png", "Reduced against full model: step responses: thesis Section "
     "6.2."),
    ("records", r"prbs\.png", "PRBS test: spectrum of the current demand and a stretch of the "
     "record: thesis Figure 6.6."),
    ("records", r"impulse\.png", "Impulse test: amplitude spectra of the internal and "
     "external sensors after the burst: thesis Figures 7.9, 7.10."),
    ("records", r"sweep\.png", "Rotating-force sweep: current-to-displacement gain per axis: "
     "thesis Figures 7.12, 7.13."),
    ("records", r"balance\.png", "Balance run: rotor orbits at each end: thesis Figure 6.14."),
    ("records", r"_cascade\.png", "Run-down cascade (waterfall): amplitude spectra against "
     "speed with the 1x and 2x order lines (cf. thesis Figures 7.15, 7.29)."),
    ("records", r"_bode\.png", "Run-down 1x Bode plot per probe: order-tracked amplitude and "
     "phase against speed, criticals with their half-power AF (cf. thesis Figure 7.28)."),
    ("records", r"_polar\.png", "Run-down 1x polar (Nyquist) plot per probe: the 1x vector "
     "against speed (cf. thesis Figure 7.28)."),
    ("records", r"_orbits\.png", "Run-down orbits at chosen speeds: equal axes, keyphasor "
     "dot, whirl direction and the clearance circle (cf. thesis Figure 7.15)."),
    ("identify", r"\.fit\.png", "Identification: measured against identified model, before "
     "and after (thesis Section 6.3)."),
    ("diagnose", r"_residual_spectra\.png", "Diagnosis: spectra of the residual before and "
     "after the effects found (records against model)."),
    ("balance", r"^\.png", "Balancing: model-predicted 1x response of the estimated unbalance "
     "and the residual after the correction masses (thesis Section 6.5.2)."),
    ("controllers", r"\.response\.png", "Controller: closed-loop frequency responses "
     "verified on the full model: thesis Figure 7.7."),
    ("controllers", r"\.unbalance\.png", "Controller: predicted unbalance response with the "
     "controller against speed: thesis Figures 7.20, 7.27."),
    ("controllers", r"\..+\.png", "Controller figure (rotor figures on the controller "
     "artifact)."),
    ("closed_loop", r"impulse_compare\.png", "Impulse test open loop and with each "
     "controller: thesis Figures 7.18, 7.25."),
    ("closed_loop", r"sweep_compare\.png", "Rotating-force sweep open loop and with each "
     "controller: thesis Figures 7.19, 7.26."),
    ("rundown", r"_waterfall\.png", "Run-down: rotor orbit against speed (3-D): thesis "
     "Figures 7.15, 7.29, 7.30."),
    ("rundown", r"_phase\.png", "Run-down: 1x amplitude and phase through the critical "
     "speed: thesis Figure 7.28."),
    ("rundown", r"_axis_.*\.png", "Run-down, one axis: internal and external readings, "
     "current demand and speed against time: thesis Figures 7.16, 7.23, 7.24, 7.31, 7.32."),
    ("rundown", r"_cascade\.png", "Run-down cascade (waterfall) of spectra against speed "
     "with the 1x and 2x order lines."),
    ("rundown", r"_(bode|polar|orbits)\.png", "Run-down analysis: 1x Bode / polar plots or "
     "orbits of the run."),
)
#: figures of a model's folder named without an artifact stem
MODEL_FIGURES = re.compile(r"(campbell|unbalance|probes|singular_values|response_shape|"
                           r"modes?_.*)\.png")


def _rows_table(rows: list[Row]) -> str:
    out = ["<table><tr><th>quantity</th><th>thesis</th><th>this run</th><th>unit</th>"
           "<th>note</th></tr>"]
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in
                                   (r.what, r.thesis, r.ours, r.unit, r.note)) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _provenance(path: Path) -> str:
    a = summarize(path)["attrs"]  # issue 23: InputError for a corrupted or non-HDF5 file
    inputs = provenance_inputs(a.get("inputs", "[]")) or []
    ins = "<br>".join(f"{html.escape(i['path'])} ({html.escape(_input_format(i))}) "
                      f"<code>{i['sha256'][:16]}</code>" for i in inputs) or "-"
    cells = [_label(path), f"{a.get('format')} v{a.get('format_version')}",
             a.get("tool_version", ""), a.get("git_commit", ""), a.get("created_utc", ""),
             str(a.get("config_sha256", ""))[:16], a.get("command", "")]
    return ("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells)
            + f"<td>{ins}</td></tr>")


def api684_table(model_path: Path) -> str:
    """HTML table of the model's critical speeds against its speed range (API 684 AF from
    the modal damping and from the half-power band of the unbalance response, actual and
    required separation margin); '' when the model has none."""
    import math

    from .fe.modal import Campbell
    from .figures_model import api684_of_model

    with Artifact(model_path, "rotor-model") as art:
        sp = art.array("campbell/speeds_hz", (None,), kind="real", allow_empty=False)
        fr = art.array("campbell/frequency_hz", (len(sp), None), kind="real")
        k = (len(sp), fr.shape[1])
        c = Campbell(sp, fr, art.array("campbell/damping_ratio", k, kind="real"),
                     art.array("campbell/whirl", k, kind="text").astype(str),
                     art.array("campbell/rotor_fraction", k, kind="real"))
        crit, op = api684_of_model(art, c)
    if not crit:
        return ""

    def num(v: float, fmt: str) -> str:
        return format(v, fmt) if math.isfinite(v) else ("inf" if v > 0 else "-")

    out = [f"<p>Operating range {op[0]:g}-{op[1]:g} Hz (the rig's speed_range; "
           "<code>rotor campbell --operating</code> takes another).</p><table><tr>"
           "<th>critical (Hz)</th><th>whirl</th><th>damping ratio</th><th>AF modal</th>"
           "<th>AF half-power</th><th>position</th><th>SM (%)</th><th>required SM (%)</th>"
           "<th>verdict</th></tr>"]
    for cr in crit:
        z = cr.damping_ratio if abs(cr.damping_ratio) > 1e-9 else 0.0
        cells = [f"{cr.speed_hz:.2f}", cr.whirl, f"{z:.3g}", num(cr.af_modal, ".3g"),
                 num(cr.af_half_power, ".3g"), cr.position, f"{100 * cr.margin:.1f}",
                 f"{100 * cr.required:.1f}", "met" if cr.ok else "not met"]
        out.append("<tr>" + "".join(f"<td>{html.escape(v)}</td>" for v in cells) + "</tr>")
    out.append("</table>")
    return "".join(out)


def _input_format(item: dict) -> str:
    """An input's format: the artifact format, or for a file that is no artifact (a YAML
    config, a logger file) its kind by suffix."""
    fmt = item.get("format")
    if fmt:
        return str(fmt)
    suffix = Path(str(item.get("path", ""))).suffix.lower()
    return {".yaml": "YAML", ".yml": "YAML", ".csv": "CSV", ".mat": "MATLAB .mat",
            ".tdms": "TDMS", ".h5": "HDF5"}.get(suffix, suffix.lstrip(".") or "file")


def _label(path: Path) -> str:
    """An artifact's name as the report shows it: relative to its rig folder."""
    return f"{path.parent.name}/{path.name}" if path.parent.name == "records" else path.name


def _artifacts(folder: Path) -> dict[str, tuple[Path, str, str]]:
    """stem -> (path, format, record kind or '') of the artifacts in a rig folder and its
    records/ subfolder (failed ones left out)."""
    out = {}
    for p in sorted(folder.glob("*.h5")) + sorted((folder / "records").glob("*.h5")):
        if is_failed(p):
            continue
        a = summarize(p)["attrs"]
        out.setdefault(p.stem, (p, str(a.get("format", "")), str(a.get("kind", ""))))
    return out


def classify(png: Path, arts: dict[str, tuple[Path, str, str]]) -> tuple[str, str, str]:
    """(section, caption, owner artifact label) of a figure: its owner is the artifact
    whose stem the PNG's name starts with (the longest such), its section that artifact's
    stage; a model folder's own figures (campbell.png, ...) belong to the model."""
    name = png.name
    owners = [st for st in arts if name.startswith(st) and name[len(st):len(st) + 1] in "._"]
    if owners:
        st = max(owners, key=len)
        path, fmt, kind = arts[st]
        section = FORMAT_SECTION.get(fmt, "other")
        if fmt == "rotor-model" and st.startswith("identified"):
            section = "identify"
        rest = name[len(st):]
        if section == "records" and rest == ".png":
            rest = f"{kind}.png"
        owner = _label(path)
    elif MODEL_FIGURES.fullmatch(name):
        section, rest, owner = "model", name, "model.h5"
    else:
        section, rest, owner = "other", name, ""
    # the owner's stage first; then any stage whose figure it is (a record's residual
    # spectra belong to the diagnosis, impulse_compare.png to the closed-loop tests)
    for sec, pat, cap in sorted(CAPTIONS, key=lambda c: c[0] != section):
        if re.search(pat + "$", rest if sec == section else name):
            return sec, cap, owner
    return section, "", owner


def _figure(png: Path, caption: str, owner: str) -> str:
    data = base64.b64encode(png.read_bytes()).decode()
    of = f" of {html.escape(owner)}" if owner else ""
    return (f'<figure><img alt="{html.escape(caption or png.name)}" '
            f'src="data:image/png;base64,{data}"><figcaption>{html.escape(caption)} '
            f'<span class="file">({html.escape(png.parent.name)}/{html.escape(png.name)}'
            f"{of})</span></figcaption></figure>")


def _figures_by_section(folder: Path, arts) -> dict[str, list[str]]:
    """The folder's figures as HTML, grouped by section; a PNG identical to one already
    shown (the same bytes under two names) is shown once."""
    seen: set[str] = set()
    out: dict[str, list[str]] = {}
    for png in sorted(folder.glob("*.png")):
        if is_failed(png):
            continue
        digest = hashlib.sha256(png.read_bytes()).hexdigest()
        if digest in seen:
            continue
        seen.add(digest)
        section, caption, owner = classify(png, arts)
        out.setdefault(section, []).append(_figure(png, caption, owner))
    return out


def rig_section(folder: Path) -> tuple[str, list[tuple[str, str]]]:
    """The HTML of one rig folder and its contents entries (anchor, title)."""
    rid = re.sub(r"[^A-Za-z0-9_-]", "_", folder.name)
    parts = [f'<h2 id="{rid}">{html.escape(folder.name)}</h2>']
    toc: list[tuple[str, str]] = []
    for p in sorted(folder.glob("*.h5")):
        check_run_set(p)  # a pair written by one run (identify's) is read only as a pair
    model_path = folder / "model.h5"
    if model_path.exists():
        with Artifact(model_path, "rotor-model") as art:  # issue 23: the shared reader
            text = art.text("config")
        rig = parse_rig(text, str(model_path) + ":/config")
        rows = rig_rows(rig, folder)  # thesis values only for a rig with `reference:`
        if rows:
            title = "Thesis against this run" if rig.reference else "This run"
            parts.append(f'<h3 id="{rid}-tables">{title}</h3>')
            parts.append(_rows_table(rows))
            toc.append((f"{rid}-tables", title))
        table = api684_table(model_path)
        if table:
            parts.append(f'<h3 id="{rid}-api684">Critical speeds: API 684 amplification factor '
                         "and separation margin</h3>" + table)
            toc.append((f"{rid}-api684", "Critical speeds (API 684)"))
    diag = diagnosis_table(folder)
    if diag:
        parts.append(f'<div id="{rid}-diagnosis-table"></div>{diag}')
        toc.append((f"{rid}-diagnosis-table", "Diagnosis: error before and after"))
    arts = _artifacts(folder)
    figs = _figures_by_section(folder, arts)
    for key, title in SECTIONS:
        if key in figs:
            n = len(figs[key])
            parts.append(f'<h3 id="{rid}-{key}">{html.escape(title)}</h3>')
            parts += figs[key]
            toc.append((f"{rid}-{key}", f"{title} ({n} figure{'s' if n > 1 else ''})"))
    paths = [v[0] for v in arts.values()]
    if paths:
        parts.append(f'<h3 id="{rid}-provenance">Provenance</h3><table><tr><th>artifact</th>'
                     "<th>format</th><th>tool</th><th>commit</th><th>UTC</th>"
                     "<th>config sha256</th><th>command</th><th>inputs</th></tr>")
        parts += [_provenance(p) for p in paths]
        parts.append("</table>")
        toc.append((f"{rid}-provenance", "Provenance"))
    return "\n".join(parts), toc


def _contents(entries: list[tuple[str, str, list[tuple[str, str]]]]) -> str:
    out = ["<nav><h2>Contents</h2><ul>"]
    for rid, name, toc in entries:
        out.append(f'<li><a href="#{rid}">{html.escape(name)}</a><ul>')
        out += [f'<li><a href="#{a}">{html.escape(t)}</a></li>' for a, t in toc]
        out.append("</ul></li>")
    out.append("</ul></nav>")
    return "".join(out)


def write_report(results_dir: str | Path, output: str | Path) -> Path:
    """Write the HTML report of every rig folder in ``results_dir``; returns its path."""
    d = Path(results_dir)
    if not d.is_dir():
        raise InputError("not a folder", file=str(d))
    folders = [p for p in sorted(d.iterdir()) if p.is_dir() and p.name != "golden"
               and (any(p.glob("*.h5")) or any(p.glob("*.png")))]
    if not folders:
        raise InputError("no rig folders with artifacts (e.g. results/thesis_rig/model.h5)",
                         file=str(d))
    sections = [(p, *rig_section(p)) for p in folders]
    entries = [(re.sub(r"[^A-Za-z0-9_-]", "_", p.name), p.name, toc) for p, _, toc in sections]
    body = [f"<h1>rotor report: {html.escape(str(d))}</h1>",
            "<p>Units across the figures: displacements in um, frequencies and speeds in Hz, "
            "currents in A. Every number is computed from the artifacts in this folder.</p>",
            _contents(entries)]
    body += [h for _, h, _ in sections]
    page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>rotor report</title>"
            f"<style>{CSS}</style></head><body>{''.join(body)}</body></html>")
    out = Path(output)
    with atomic_path(out) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return out
