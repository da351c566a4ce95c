"""Issue 15, the benchmark's out-of-library effects: an unmodelled structural mode.

A small lightly damped absorber (:func:`rotorcli.diagnose.cases.add_absorber`) on a
bearing's shaft node of the truth's rig: a mode no library effect represents (a base plate
stands under the supports and carries the external sensors). The new kind is drawn from a
generator of its own, so that every other case of the benchmark is the one it was.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla
import yaml

from rotorcli.config import parse_rig
from rotorcli.diagnose import cases
from rotorcli.fe.assembly import assemble


def _modes(rig_map: dict) -> tuple[np.ndarray, np.ndarray, object]:
    """(f Hz, mode shapes, model) of the rig's undamped structure at rest: members,
    supports and couplings, the bearings' negative stiffness at the nominal bias."""
    r = {k: v for k, v in rig_map.items() if k != "truth"}
    m = assemble(parse_rig(yaml.safe_dump(r, sort_keys=False), "<test>"))
    K = m.K + m.K_active - m.Bf @ np.diag(m.kn) @ m.Bf.T
    w2, phi = sla.eigh(K, m.M)
    return np.sqrt(np.abs(w2)) / (2 * np.pi), phi, m


@pytest.mark.parametrize("geometry", ["thesis", "case_study"])
def test_absorber_adds_its_own_mode_in_the_band(geometry):
    """The absorber's bounce and rocking modes: a mode within 15 % of its frequency whose
    kinetic energy is mostly the absorber's, which the rig without it does not have; the
    rig's own modes below it barely move (a small mass)."""
    nominal = cases.thesis_rig() if geometry == "thesis" else cases.generated_rig(
        np.random.default_rng(0), jitter=False)
    rig = yaml.safe_load(yaml.safe_dump(nominal))
    p = cases.add_absorber(rig, np.random.default_rng(5))
    assert 40.0 <= p["frequency_hz"] <= 150.0 and 0.15 <= p["mass_kg"] <= 0.4
    assert p["node"] in [b["shaft_node"] for b in rig["magnetic_bearings"]]
    f, phi, m = _modes(rig)
    ab = m.member("absorber").dofs
    share = np.array([float(np.sum((v * (m.M @ v))[ab]) / (v @ m.M @ v)) for v in phi.T])
    own = np.flatnonzero(share > 0.5)
    assert len(own) >= 1
    assert np.min(np.abs(f[own] / p["frequency_hz"] - 1.0)) < 0.15, (f[own], p)
    f0, _, _ = _modes(nominal)
    assert not np.any(np.abs(f0 / p["frequency_hz"] - 1.0) < 1e-3)


def test_new_outside_kind_leaves_the_other_cases_as_they_were(monkeypatch):
    """Seeds 1-30: with the new kind or without it (OUTSIDE_NEW empty: the benchmark before
    it), every case that is not an outside one is identical, and an outside one either keeps
    its drawn kind and parameters or becomes the new kind."""
    def draw(seeds):
        return {s: cases.make_case(s) for s in seeds}

    seeds = range(1, 31)
    now = draw(seeds)
    monkeypatch.setattr(cases, "OUTSIDE_NEW", ())
    monkeypatch.setattr(cases, "OUTSIDE", cases.OUTSIDE_DRAWN)
    before = draw(seeds)
    new = 0
    for s in seeds:
        a, b = dataclasses.asdict(now[s]), dataclasses.asdict(before[s])
        assert b["effects"][0] in cases.OUTSIDE_DRAWN if b["kind"] == "outside" else True
        if a["effects"] == ["structural_mode"]:
            new += 1
            assert b["kind"] == "outside"
            assert "absorber" in [mm["name"] for mm in a["truth_rig"]["members"]]
            continue
        assert a == b, s
    assert 0 < new < sum(1 for s in seeds if now[s].kind == "outside")


def test_support_peak_is_the_static_response_at_low_frequency():
    """The dead band's yardstick: a 1 Hz coil current (far below every mode) moves a support
    as the static compliance says, K^-1 Bf ki i(t) (K with the bearings' negative
    stiffness at the record's bias): the frequency-response route of
    :func:`~rotorcli.diagnose.cases.support_peak` must agree, in either plane, and scale
    with the current."""
    from rotorcli.records import Record
    from rotorcli.reduce import bearing_gains
    from rotorcli.sim.truth import parse_truth, virtual_rig

    d = cases.generated_rig(np.random.default_rng(0), jitter=False)
    d["truth"] = {}
    rig = parse_rig(yaml.safe_dump(d, sort_keys=False), "<test>")
    vr = virtual_rig(rig, parse_truth(rig))
    m = vr.model
    fs, n, bias = 2000.0, 4000, 2.0
    t = np.arange(n) / fs
    for plane, col in (("x", 0), ("y", 1)):
        cur = np.zeros((n, 4))
        cur[:, col] = 0.05 * np.sin(2 * np.pi * 1.0 * t)
        rec = Record(kind="prbs", sample_rate_hz=fs, bias_current_a=bias,
                     axes=["x1", "y1", "x2", "y2"], time=t, current=cur,
                     internal=np.zeros((n, 4)))
        kn, ki = bearing_gains(m.kn, m.ki, m.bias_current, m.bearing_constant, m.gap, bias)
        K = vr.K + m.K_active - m.Bf @ np.diag(kn) @ m.Bf.T
        x = np.linalg.solve(K, m.Bf @ (ki * np.eye(4)[col]))
        j = m.node_index["R1"] + (0 if plane == "x" else 1)
        got = cases.support_peak(d, rec, "rolling_bearing_1")
        assert got == pytest.approx(0.05 * abs(x[j]), rel=0.02)
        rec.current = 2.0 * cur
        assert cases.support_peak(d, rec, "rolling_bearing_1") == pytest.approx(2 * got,
                                                                               rel=1e-9)
