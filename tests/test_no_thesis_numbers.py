"""Issue 17: on a rig that is not the thesis's, no thesis number leaks into what the tool
prints, stores or reports.

configs/overhung_rig.yaml (one overhung rotor, one magnetic bearing to one shaft, rotor mode
near 125 Hz) runs through the stages a user runs (build, reduce, measure, identify, synth pd
and hinf, rundown, report); every printed summary and the rig's report section are grepped
for the thesis rig's numbers (Tables 6.2, 6.3, 7.1, Section 7.3's run-down outcomes) and
for thesis table labels. The rig has no `reference:`, so its report rows have an empty
thesis column. Positive control: the same grep finds those numbers in the thesis rig's own
reference rows (so a pattern that could never match would fail the test).
"""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rotorcli.cli import app

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
RIG = CONFIGS / "overhung_rig.yaml"
TRUTH = CONFIGS / "overhung_rig_truth.yaml"
PARAMS = CONFIGS / "overhung_rig_params.yaml"

#: numbers and labels that belong to the thesis rig only (with the unit or context they are
#: quoted with, so that a computed number of this rig is not mistaken for one)
THESIS_PATTERNS = {
    "run-down touchdown 52 Hz (Section 7.3.2)": r"\b52(\.0)? ?Hz",
    "PD touchdown 62 Hz (Section 7.3.3)": r"\b62(\.0)? ?Hz",
    "thesis model's rotor mode 43.4 / 44.1 / 44.2 Hz": r"\b4[34]\.[124] ?Hz",
    "bearing negative stiffness 4.1e4 N/m": r"\b4\.1 ?e\+?0?4\b|\b41000\b",
    "Table 7.1 derivative corner 1650 rad/s": r"\b1650\b",
    "Table 7.1 D = 12 N s/m with P = 1e4 N/m": r"\b1e\+?0?4 N/m / 12 N s/m",
    "Table 6.2 rotor mode 46.8 Hz": r"\b46\.8\b",
    "Table 6.3 0 A rotor mode 47.7 Hz": r"\b47\.7\b",
    "H-inf current bound 0.5 A (Section 7.3.4)": r"<= ?0\.5 ?A",
    "thesis table labels": r"Table (6\.[23]|7\.[13])",
    "comparison with the thesis": r"(agrees with|differs from) the thesis|thesis:",
}


def leaks(text: str) -> dict[str, list[str]]:
    """Pattern name -> the matches in ``text`` (empty: none leaked)."""
    out = {}
    for name, pat in THESIS_PATTERNS.items():
        found = [m.group(0) for m in re.finditer(pat, text)]
        if found:
            out[name] = found
    return out


def test_patterns_find_the_thesis_rig_rows(thesis_rig):
    """Positive control: the thesis rig's reference rows carry the numbers the grep looks
    for, so the grep can fail."""
    from rotorcli.thesis import RUNDOWN_THESIS, rig_rows

    rig, _ = thesis_rig
    text = " ".join(f"{r.what} {r.thesis}" for r in rig_rows(rig, ROOT / "no_such_folder"))
    text += " " + " ".join(RUNDOWN_THESIS.values())
    found = leaks(text)
    for name in ("Table 6.2 rotor mode 46.8 Hz", "Table 6.3 0 A rotor mode 47.7 Hz",
                 "thesis table labels", "run-down touchdown 52 Hz (Section 7.3.2)"):
        assert name in found, name


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    """The overhung rig through the stages; returns (folder, {stage: printed text})."""
    d = tmp_path_factory.mktemp("results") / "overhung_rig"
    d.mkdir()
    runner = CliRunner()
    fast = ["--profile", "ramp:40", "--sample-rate", "1000", "--end-speed", "100"]
    steps = {
        "build": ["build", RIG, "-o", d / "model.h5", "--json"],
        "modes": ["modes", d / "model.h5", "-n", "4"],
        "reduce": ["reduce", d / "model.h5", "-o", d / "reduced.h5", "--json"],
        "measure": ["measure", TRUTH, "--test", "prbs", "--seed", "3", "--duration", "1.5",
                    "--amplitude", "0.02", "--sample-rate", "2000", "-o",
                    d / "records" / "prbs.h5", "--json"],
        "identify": ["identify", d / "model.h5", d / "records" / "prbs.h5", "--params", PARAMS,
                     "-o", d / "identified.h5", "--json"],
        "synth pd": ["synth", "pd", d / "model.h5", "-o", d / "pd.h5", "--json"],
        "synth hinf": ["synth", "hinf", d / "model.h5", "-o", d / "hinf.h5", "--json"],
        "rundown none": ["rundown", d / "model.h5", "--truth", TRUTH, *fast, "-o",
                         d / "rundown_none.h5", "--json"],
        "rundown pd": ["rundown", d / "model.h5", "--truth", TRUTH, "--controller", d / "pd.h5",
                       *fast, "-o", d / "rundown_pd.h5", "--json"],
        "report": ["report", d.parent, "-o", d.parent / "report.html"],
    }
    printed, last = {}, {}
    for name, args in steps.items():
        r = runner.invoke(app, [str(a) for a in args], catch_exceptions=False)
        # a controller whose verification fails (exit 1) still prints its summary: grep it
        ok = (0, 1) if name.startswith("synth") else (0,)
        assert r.exit_code in ok, f"{name}: {r.output}"
        printed[name] = r.stdout + r.stderr
        last[name] = r.stdout.strip().splitlines()[-1]
    return d, printed, last


@pytest.mark.slow
def test_printed_summaries_have_no_thesis_numbers(chain):
    _, printed, _ = chain
    bad = {name: found for name, text in printed.items() if (found := leaks(text))}
    assert not bad, f"thesis numbers in the printed output of a non-thesis rig: {bad}"


@pytest.mark.slow
def test_stored_summaries_have_no_thesis_numbers(chain):
    import h5py

    d, _, _ = chain
    for p in sorted(d.glob("*.h5")):
        with h5py.File(p) as f:
            text = " ".join(str(v) for k, v in f.attrs.items()
                            if k not in ("config", "command", "inputs"))
        assert not leaks(text), f"{p.name}: {leaks(text)}"


@pytest.mark.slow
def test_report_section_has_no_thesis_numbers_and_no_thesis_column(chain):
    d, _, _ = chain
    page = (d.parent / "report.html").read_text()
    page = re.sub(r'src="data:[^"]*"', "", page)  # the embedded PNGs
    start = page.index('<h2 id="overhung_rig"') if '<h2 id="overhung_rig"' in page else \
        page.index("<h2>overhung_rig")
    section = html.unescape(re.sub(r"<[^>]+>", " ", page[start:]))
    assert not leaks(section), leaks(section)
    # the rows' table: this run's numbers, and an empty thesis column
    table = page[start:].split("<table>", 1)[1].split("</table>", 1)[0]
    rows = re.findall(r"<tr>(.*?)</tr>", table, flags=re.S)[1:]
    assert len(rows) >= 5  # reduce, identify, PD, H-inf and run-down rows
    for row in rows:
        cells = re.findall(r"<td>(.*?)</td>", row, flags=re.S)
        assert cells[1] == "", f"thesis column filled on a non-thesis rig: {cells}"
        assert cells[2], f"empty 'this run' cell: {cells}"


@pytest.mark.slow
def test_rundown_summary_numbers_come_from_the_run(chain):
    """The PD run-down's printed figures are this run's: its maximum current, and the
    controller's static stiffness -Ki K(DC) is the PD's own kp (pd.h5's gains; the truth
    rig's bearing constant is the nominal one) against this plant's negative stiffness."""
    import h5py

    d, _, last = chain
    s = json.loads(last["rundown pd"])
    with h5py.File(d / "rundown_pd.h5") as f:
        summary = str(f.attrs["summary"])
        imax = float(f.attrs["max_current_a"])
    with h5py.File(d / "pd.h5") as f:
        kp = float(f["gains"].attrs["kp_n_per_m"])
    assert s["max_current_a"] == pytest.approx(imax)
    assert f"max control current {imax:.3g} A" in summary
    st = s["static_stiffness"]
    assert st["axes"] == ["x1", "y1"]
    assert st["controller_n_per_m"] == pytest.approx([kp, kp], rel=1e-6)
    net = [kp - k for k in st["kn_n_per_m"]]
    assert st["net_n_per_m"] == pytest.approx(net, rel=1e-9)
    j = min(range(2), key=lambda i: net[i])
    assert f"net {net[j]:+.3g} N/m" in summary


def test_thesis_rows_only_for_a_rig_that_declares_itself(case_study, tmp_path):
    """configs/case_study.yaml says `reference: thesis_ch3`: its rows carry Tables 3.2/3.3
    beside this run's values (which agree with Table 3.3's rotor row within 1 %, the
    config's fit); the same rig without the declaration gets no thesis row at all."""
    from rotorcli.thesis import TABLE_3_3, rig_rows

    rig, _ = case_study
    assert rig.reference == "thesis_ch3"
    rows = rig_rows(rig, tmp_path)
    by = {r.what: r for r in rows}
    t33 = by["Table 3.3 rotor, with discs and bearing mass"]
    assert t33.thesis == " / ".join(f"{v:.0f}" for v in TABLE_3_3["rotor"])
    ours = [float(v) for v in t33.ours.split(" / ")]
    assert ours == pytest.approx(TABLE_3_3["rotor"], rel=0.01)
    plain = rig.model_copy(update={"reference": None})
    assert rig_rows(plain, tmp_path) == []
    assert not leaks(" ".join(f"{r.what} {r.thesis}" for r in rig_rows(plain, tmp_path)))
