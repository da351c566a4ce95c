"""Run-down analysis (rotorcli/order_tracking.py, rundown_figures.py, figures_record.py):
order tracking gives exactly the 1x (and 2x) vector of a synthetic run-down, the cascade
gives a sinusoid's amplitude, orbits know their whirl, and `rotor figures record.h5` draws
the cascade, Bode, polar and orbit figures with labelled axes and units; the half-power AF
of the order-tracked 1x peak of a single-mode run-down matches its closed form to 2 %."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from rotorcli.api684 import half_power
from rotorcli.cli import app
from rotorcli.order_tracking import cascade, rotor_angle, track_orders, whirl_of_orbit
from rotorcli.records import Record, write_record

runner = CliRunner()
FS = 2000.0
FN, ZETA = 40.0, 0.04


def sdof(speed_hz: np.ndarray) -> np.ndarray:
    """Complex 1x response per unit e of a single mode at FN Hz, damping ZETA."""
    r = speed_hz / FN
    return r**2 / (1 - r**2 + 2j * ZETA * r)


def synthetic_rundown(duration: float = 12.0, top: float = 60.0, low: float = 20.0,
                      a1: float = 50e-6) -> Record:
    """A quasi-steady coast-down through a single mode: 1x vector a1 * sdof(speed), a 2x
    component of 10 % of it, a constant offset; x and y in quadrature (forward whirl)."""
    t = np.arange(int(duration * FS)) / FS
    speed = top - (top - low) * t / duration
    th = rotor_angle(t, speed)
    P = a1 * sdof(speed)
    cols = []
    for shift in (0.0, -np.pi / 2, 0.0, -np.pi / 2):  # x1, y1, x2, y2 (y lags x: forward)
        cols.append(np.real(P * np.exp(1j * (th + shift)))
                    + 0.1 * np.abs(P) * np.cos(2 * th) + 3e-6)
    y = np.column_stack(cols)
    return Record(kind="rundown", sample_rate_hz=FS, bias_current_a=1.0,
                  axes=["x1", "y1", "x2", "y2"], time=t, current=0 * y, internal=y,
                  external=y.copy(), speed=speed, rig="synthetic")


def test_order_tracking_recovers_exact_1x_and_2x():
    rec = synthetic_rundown(duration=30.0)
    tr = track_orders(rec.time, rec.speed, rec.external)
    P = 50e-6 * sdof(tr.speed_hz)
    amp1, amp2 = tr.amplitude(1.0)[:, 0], tr.amplitude(2.0)[:, 0]
    # the 1x vector varies inside a block of 4 turns (speed falls 1.3 Hz/s, 0.13 Hz per
    # block near the 40 Hz peak, whose half-power band is 3.2 Hz wide): compare with the
    # truth at the block's mean speed, where the error is second order in the block length
    assert np.max(np.abs(amp1 - np.abs(P)) / np.abs(P).max()) < 5e-3
    ph = np.angle(tr.phasors[:, 0, 0] / P)
    assert np.max(np.abs(ph[np.abs(P) > 0.2 * np.abs(P).max()])) < np.radians(1.0)
    assert np.max(np.abs(amp2 - 0.1 * np.abs(P)) / np.abs(P).max()) < 5e-3
    # a constant-amplitude pure 1x tone is recovered to round-off in every block
    t, s = rec.time, rec.speed
    tone = 7e-6 * np.cos(rotor_angle(t, s) + 0.3)
    tr2 = track_orders(t, s, tone[:, None], orders=(1.0,))
    np.testing.assert_allclose(tr2.amplitude(1.0)[:, 0], 7e-6, rtol=1e-9)
    np.testing.assert_allclose(np.angle(tr2.phasors[:, 0, 0]), 0.3, atol=1e-9)


def test_half_power_af_of_order_tracked_run_down():
    """API 684 AF from the order-tracked 1x Bode of a single-mode run-down against the exact
    half-power AF of the mode's unbalance response (tests/test_api684.py's closed form)."""
    from tests.test_api684 import sdof_half_power_af

    rec = synthetic_rundown(duration=30.0)
    tr = track_orders(rec.time, rec.speed, rec.external)
    o = np.argsort(tr.speed_hz)
    amp = tr.amplitude(1.0)[o, 0]
    hp = half_power(tr.speed_hz[o], amp, int(np.argmax(amp)))
    exact = sdof_half_power_af(ZETA)
    assert abs(hp.af - exact) / exact < 0.02, (hp, exact)


def test_cascade_amplitude_and_whirl():
    t = np.arange(8000) / FS
    m = 8000 // 20
    f0 = 50 * FS / m  # on a bin of the 400-sample blocks: no scalloping
    y = 4e-6 * np.sin(2 * np.pi * f0 * t)
    c = cascade(t, np.full_like(t, 30.0), y[:, None], n_spectra=20)
    k = int(np.argmin(np.abs(c.freq_hz - f0)))
    np.testing.assert_allclose(c.amplitude[:, k, 0], 4e-6, rtol=1e-3)
    th = np.linspace(0, 2 * np.pi, 100)
    assert whirl_of_orbit(np.cos(th), np.sin(th)) == "forward"
    assert whirl_of_orbit(np.cos(th), -np.sin(th)) == "backward"
    assert whirl_of_orbit(np.cos(th), np.cos(th)) == "none"


def _labels_with_units(fig) -> list[str]:
    """Every axis label of a figure's visible plot axes; each panel must have a y label
    (panels sharing x below another may leave their x label to it)."""
    out = []
    for ax in fig.axes:
        if not ax.get_visible() or ax.get_label() == "<colorbar>":
            continue
        assert ax.get_ylabel(), ax.get_title()
        out += [lab for lab in (ax.get_xlabel(), ax.get_ylabel()) if lab]
    return out


def test_rotor_figures_on_a_rundown_record(tmp_path):
    """A record that is not from the virtual rig (written here, as an import would):
    `rotor figures` writes the four run-down analysis figures; each axis is labelled with
    a unit; the orbit reports the forward whirl of the synthetic signal."""
    from rotorcli.figures_record import rundown_analysis

    rec = synthetic_rundown(duration=6.0)
    p = tmp_path / "coast.h5"
    write_record(p, rec, {})
    res = runner.invoke(app, ["figures", str(p), "-d", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    written = json.loads(res.stdout.strip().splitlines()[-1])["figures"]
    names = sorted(str(w).rsplit("/", 1)[-1] for w in written)
    assert names == ["coast_bode.png", "coast_cascade.png", "coast_orbits.png",
                     "coast_polar.png"]
    for w in written:
        assert (tmp_path / w.rsplit("/", 1)[-1]).stat().st_size > 20_000
    figs = rundown_analysis(rec, {"1": 300e-6, "2": 300e-6})
    for name, fig in figs.items():
        labels = _labels_with_units(fig)
        assert labels and all(("(" in lab and ")" in lab) for lab in labels), (name, labels)
    orbit_titles = [a.get_title() for a in figs["orbits"].axes if a.get_visible()]
    assert orbit_titles and all("forward whirl" in t for t in orbit_titles)
    # the clearance circle is drawn with the clearance's radius (um)
    circle = [ln for a in figs["orbits"].axes for ln in a.get_lines()
              if ln.get_label() == "clearance"]
    assert circle and math.isclose(float(np.max(circle[0].get_xdata())), 300.0, rel_tol=1e-3)
    for a in figs["orbits"].axes:
        if a.get_visible():
            assert a.get_aspect() == 1.0  # equal axes


@pytest.mark.slow
def test_rotor_figures_on_a_rundown_artifact(tmp_path):
    """`rotor figures rundown.h5 --model model.h5`: the coast-down of a `rotor rundown`
    artifact gets the same analysis (four PNGs), the clearance from the model."""
    from pathlib import Path

    cfg = Path(__file__).resolve().parents[1] / "configs" / "thesis_rig.yaml"
    m, rd = tmp_path / "model.h5", tmp_path / "rd.h5"
    assert runner.invoke(app, ["build", str(cfg), "-o", str(m)]).exit_code == 0
    res = runner.invoke(app, ["rundown", str(m), "--top-speed", "50", "--end-speed", "38",
                              "--profile", "ramp:5", "--sample-rate", "1000", "--no-figures",
                              "--unbalance", "R7:0.001:0.02:0", "-o", str(rd)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["figures", str(rd), "-d", str(tmp_path), "--model", str(m),
                              "--json"])
    assert res.exit_code == 0, res.output
    names = sorted(p.rsplit("/", 1)[-1] for p in
                   json.loads(res.stdout.strip().splitlines()[-1])["figures"])
    assert names == ["rd_bode.png", "rd_cascade.png", "rd_orbits.png", "rd_polar.png"]
