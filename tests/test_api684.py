"""API 684 amplification factor and separation margin (rotorcli/api684.py) against closed
forms: a single-degree-of-freedom oscillator under unbalance, whose half-power bandwidth is
2 zeta of its natural frequency (AF = 1/(2 zeta)), and the API 617 / 684 margin rule."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rotorcli.api684 import (
    assess,
    half_power,
    modal_af,
    peak_near,
    required_margin,
    separation_margin,
)
from rotorcli.cli import app

runner = CliRunner()


def sdof_unbalance(speeds: np.ndarray, fn: float, zeta: float) -> np.ndarray:
    """|X| per unit e of m x'' + c x' + k x = m e Omega^2 cos(Omega t):
    r^2 / |1 - r^2 + 2 j zeta r|."""
    r = speeds / fn
    return r**2 / np.abs(1 - r**2 + 2j * zeta * r)


def sdof_half_power_af(zeta: float) -> float:
    """Exact half-power AF of :func:`sdof_unbalance`: peak P = 1/(2 zeta sqrt(1 - zeta^2)) at
    r_p = 1/sqrt(1 - 2 zeta^2); the half-power points solve, in u = r^2,
    (P^2 - 2) u^2 + (4 zeta^2 P^2 - 2 P^2) u + P^2 = 0."""
    p2 = 1 / (4 * zeta**2 * (1 - zeta**2))
    u = np.roots([p2 - 2, 4 * zeta**2 * p2 - 2 * p2, p2]).real
    r1, r2 = np.sqrt(np.sort(u))
    return (1 / math.sqrt(1 - 2 * zeta**2)) / (r2 - r1)


@pytest.mark.parametrize("zeta", [0.01, 0.03, 0.08])
def test_half_power_af_of_a_single_mode(zeta):
    """The half-power AF of a sampled single-mode unbalance response equals its exact value
    to 0.5 %, and 1/(2 zeta) (the modal AF) to 2 % for the light damping API 684 is about
    (zeta <= 0.03; at zeta 0.08 the r^2 of the unbalance force moves it by 2.6 %)."""
    fn = 47.0
    sp = np.linspace(0.0, 2 * fn, 20001)
    amp = sdof_unbalance(sp, fn, zeta)
    i = peak_near(sp, amp, fn)
    hp = half_power(sp, amp, i)
    assert abs(hp.af - sdof_half_power_af(zeta)) / sdof_half_power_af(zeta) < 0.005
    if zeta <= 0.03:
        assert abs(hp.af - modal_af(zeta)) / modal_af(zeta) < 0.02
    assert hp.n1 < hp.peak_speed < hp.n2
    assert abs(amp[np.searchsorted(sp, hp.n1)] / hp.peak_amplitude - 1 / math.sqrt(2)) < 1e-2


def test_half_power_unresolved_on_a_coarse_grid_or_an_open_side():
    fn, zeta = 30.0, 1e-4  # bandwidth 0.006 Hz, far below the 0.5 Hz grid
    sp = np.arange(0.0, 60.0, 0.5)
    amp = sdof_unbalance(sp, fn, zeta)
    assert math.isnan(half_power(sp, amp, peak_near(sp, amp, fn)).af)
    sp2 = np.linspace(0, fn * 1.01, 500)  # the curve stops before falling on the right
    amp2 = sdof_unbalance(sp2, fn, 0.05)
    assert math.isnan(half_power(sp2, amp2, int(np.argmax(amp2))).af)
    assert modal_af(0.0) == math.inf and modal_af(-1e-14) == math.inf


def test_required_margin_rule():
    assert required_margin(2.4, above=False) == 0 and required_margin(2.4, above=True) == 0
    af = 5.0
    assert required_margin(af, False) == pytest.approx(0.17 * (1 - 1 / 3.5))
    assert required_margin(af, True) == pytest.approx(0.10 + 0.17 * (1 - 1 / 3.5))
    assert required_margin(1e6, False) == pytest.approx(0.16)  # capped at 16 %
    assert required_margin(1e6, True) == pytest.approx(0.26)  # capped at 26 %
    assert required_margin(math.nan, True) == pytest.approx(0.26)


def test_separation_margin_sides():
    assert separation_margin(40.0, 50.0, 80.0) == (pytest.approx(0.25), "below")
    assert separation_margin(100.0, 50.0, 80.0) == (pytest.approx(0.25), "above")
    sm, pos = separation_margin(70.0, 50.0, 80.0)
    assert pos == "inside" and sm == pytest.approx(-0.125)


def test_assess_single_mode_closed_form():
    """A 47 Hz mode of zeta 0.04 (AF 12.5) below a 55-70 Hz operating range: the SM is
    (55 - 47)/47 = 17 %, the requirement min(16, 17(1 - 1/11)) = 15.45 %: met."""
    fn, zeta = 47.0, 0.04
    sp = np.linspace(1.0, 100.0, 5000)
    out = assess([(fn, "forward")], [zeta], 55.0, 70.0, sp, sdof_unbalance(sp, fn, zeta))
    (c,) = out
    assert abs(c.af_half_power - 12.5) / 12.5 < 0.02 and c.af_modal == pytest.approx(12.5)
    assert c.margin == pytest.approx(8 / 47) and c.position == "below"
    assert abs(c.required - 0.17 * (1 - 1 / (c.af_half_power - 1.5))) < 1e-12
    assert c.ok
    (c2,) = assess([(fn, "forward")], [zeta], 50.0, 70.0, sp, sdof_unbalance(sp, fn, zeta))
    assert not c2.ok  # 6.4 % < 15.45 %
    d = c.as_json()
    assert json.dumps(d) and d["position"] == "below"


def test_backward_critical_gets_no_half_power_of_the_forward_peak():
    sp = np.linspace(1.0, 100.0, 5000)
    amp = sdof_unbalance(sp, 50.0, 0.03)
    b, f = assess([(48.0, "backward"), (50.0, "forward")], [0.03, 0.03], 60, 80, sp, amp)
    assert math.isnan(b.af_half_power) and math.isfinite(f.af_half_power)


CASE = Path(__file__).resolve().parents[1] / "configs" / "case_study.yaml"
DAMPED = """name: damped_beam
materials: {steel: {E: 2.1e+11, density: 7850}}
members:
  - name: rotor
    rotating: true
    material: steel
    node_prefix: R
    elements: [{length: 0.1, od: 0.05, id: 0, repeat: 8}]
discs: [{name: d, node: R5, mass: 8.0, diameter: 0.2, thickness: 0.03}]
supports:
  - {node: R1, k: 2.0e+6, c: 300}
  - {node: R9, k: 2.0e+6, c: 300}
speed_range: {min: 0, max: 80}
unbalance: [{node: R5, mass: 0.001, radius: 0.05, phase: 0}]
analysis: {n_modes: 6, campbell_speeds: 41, response_speeds: 1500, sv_points: 20}
"""


def test_campbell_cli_af_matches_modal_damping_on_a_damped_rig(tmp_path):
    """A rig that is not the thesis's (damped flexible supports): the half-power AF of the
    first forward critical in `rotor campbell --json` agrees with 1/(2 zeta) of its mode to
    2 %; no PNG is written unless -o is given (issue 17); a bad --operating is exit 2."""
    cfg = tmp_path / "rig.yaml"
    cfg.write_text(DAMPED)
    m = tmp_path / "m.h5"
    res = runner.invoke(app, ["build", str(cfg), "-o", str(m), "--json"])
    assert res.exit_code == 0, res.output
    built = json.loads(res.stdout.strip().splitlines()[-1])
    res = runner.invoke(app, ["campbell", str(m), "--operating", "65:80", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["figure"] is None and not list(tmp_path.glob("*.png"))
    fwd = [c for c in out["api684"] if c["whirl"] == "forward" and c["af_half_power"]]
    assert fwd, out
    c = fwd[0]
    assert abs(c["af_half_power"] - c["af_modal"]) / c["af_modal"] < 0.02, c
    assert c["position"] == "below" and c["margin"] == pytest.approx(
        (65 - c["speed_hz"]) / c["speed_hz"], rel=1e-4)
    assert c["ok"] is (c["margin"] >= c["required"])
    assert "api684" in built and built["api684"][0]["speed_hz"] == pytest.approx(
        out["api684"][0]["speed_hz"], rel=1e-6)
    res = runner.invoke(app, ["campbell", str(m), "--operating", "70:45"])
    assert res.exit_code == 2 and "--operating" in res.output
    res = runner.invoke(app, ["campbell", str(m), "-o", str(tmp_path / "c.png")])
    assert res.exit_code == 0 and (tmp_path / "c.png").stat().st_size > 10_000
