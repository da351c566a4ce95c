"""Stage `report`: one self-contained HTML file of a results folder.

For each rig folder (``RESULTS_DIR/<rig>/``): the "thesis against this run" table, every PNG
figure embedded, and the provenance of every artifact. Stages that land later add their
tables through :data:`rotorcli.thesis.ROWS` and their figures as PNGs in the rig folder.
"""

from __future__ import annotations

import base64
import html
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
from .fe.assembly import assemble
from .thesis import ROWS, Row, artifact_rows, diagnosis_table, rundown_rows

CSS = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:4px 8px;
font-size:90%;text-align:left}th{background:#eee}img{max-width:100%;border:1px solid #ddd;
margin:0.5em 0}figure{margin:1em 0}figcaption{font-size:90%;color:#555}code{font-size:85%}"""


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
    ins = "<br>".join(f"{html.escape(i['path'])} ({html.escape(str(i.get('format')))}) "
                      f"<code>{i['sha256'][:16]}</code>" for i in inputs) or "-"
    cells = [path.name, f"{a.get('format')} v{a.get('format_version')}",
             a.get("tool_version", ""), a.get("git_commit", ""), a.get("created_utc", ""),
             str(a.get("config_sha256", ""))[:16], a.get("command", "")]
    return ("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells)
            + f"<td>{ins}</td></tr>")


def _figure(png: Path) -> str:
    data = base64.b64encode(png.read_bytes()).decode()
    return (f'<figure><img alt="{html.escape(png.name)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(png.parent.name)}/{html.escape(png.name)}"
            "</figcaption></figure>")


def rig_section(folder: Path) -> str:
    parts = [f"<h2>{html.escape(folder.name)}</h2>"]
    for p in sorted(folder.glob("*.h5")):
        check_run_set(p)  # a pair written by one run (identify's) is read only as a pair
    model_path = folder / "model.h5"
    if model_path.exists():
        with Artifact(model_path, "rotor-model") as art:  # issue 23: the shared reader
            text = art.text("config")
        rig = parse_rig(text, str(model_path) + ":/config")
        rows = ROWS[rig.name](rig, assemble(rig)) if rig.name in ROWS else []
        rows += artifact_rows(folder) + rundown_rows(folder)
        if rows:
            parts.append("<h3>Thesis against this run</h3>")
            parts.append(_rows_table(rows))
    parts.append(diagnosis_table(folder))
    parts.append("<h3>Figures</h3>")
    parts += [_figure(p) for p in sorted(folder.glob("*.png")) if not is_failed(p)]
    arts = [p for p in sorted(folder.glob("*.h5")) if not is_failed(p)]
    if arts:
        parts.append("<h3>Provenance</h3><table><tr><th>artifact</th><th>format</th>"
                     "<th>tool</th><th>commit</th><th>UTC</th><th>config sha256</th>"
                     "<th>command</th><th>inputs</th></tr>")
        parts += [_provenance(p) for p in arts]
        parts.append("</table>")
    return "\n".join(parts)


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
    body = [f"<h1>rotor report: {html.escape(str(d))}</h1>"]
    body += [rig_section(p) for p in folders]
    page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>rotor report</title>"
            f"<style>{CSS}</style></head><body>{''.join(body)}</body></html>")
    out = Path(output)
    with atomic_path(out) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return out
