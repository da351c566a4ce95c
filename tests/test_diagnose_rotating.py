"""Issue 15 (6): rotating records in the randomised diagnose benchmark.

The benchmark's rotating block (:data:`rotorcli.diagnose.cases.ROTATING_SEEDS`): unbalance,
rotor run-out, aero load and unbalance + run-out on each geometry, diagnosed on balance-kind
runs below the first critical, drawn from a generator of their own so that seeds 1..60 are
the cases they were; two support dead bands (seeds 1..60 draw none) join the default list.
The issue's own failure: with unbalance + run-out only the run-out was chosen (it takes up
part of the unbalance's 1x response, and the unbalance was then refused by the held-out
check beside the distorted run-out); the pair must be found, with its parameters.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from rotorcli.diagnose import cases

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))


def test_rotating_block_leaves_seeds_1_to_60_as_they_were(monkeypatch):
    """Every case of seeds 1..60 is the same with the rotating block or without it (no
    ROTATING_SEEDS: the benchmark before it), and the benchmark's default list holds them."""
    from diagnose_matrix import default_seeds

    seeds = range(1, 61)
    now = {s: dataclasses.asdict(cases.case_for(s)) for s in seeds}
    kinds = {s: cases.draw_kind(s) for s in seeds}
    monkeypatch.setattr(cases, "ROTATING_SEEDS", ())
    for s in seeds:
        assert now[s] == dataclasses.asdict(cases.make_case(s)), s
        assert kinds[s] == cases.draw_kind(s) == now[s]["kind"]
    monkeypatch.undo()
    assert default_seeds()[:60] == list(seeds)


def test_rotating_block_and_dead_bands_in_the_default_seeds():
    """The block covers each rotating effect and the unbalance + run-out pair on each
    geometry, with records below the first critical; two dead bands are in the list."""
    from diagnose_matrix import default_seeds

    seeds = default_seeds()
    assert len(seeds) == len(set(seeds))
    seen = set()
    for s in cases.ROTATING_SEEDS:
        assert s in seeds and s > 60
        c = cases.case_for(s)
        assert c.kind == cases.draw_kind(s) == ("single" if len(c.effects) == 1 else "pair")
        assert set(c.effects) <= set(cases.ROTATING_EFFECTS)
        assert set(c.expect) == set(c.effects)
        seen.add((c.geometry, tuple(c.effects)))
        sp = c.post["rotating"]
        top = sp[-1] / cases.BALANCE_FRACTIONS[-1]  # the default balance speed
        assert 0 < sp[0] < sp[-1] <= top <= c.nominal["speed_range"]["max"]
        t = c.truth_rig["truth"]
        assert bool(t["unbalance"]) == ("unbalance" in c.effects)
        assert bool(t.get("runout")) == ("rotor_runout" in c.effects)
        assert bool(t.get("aero")) == ("aero_load" in c.effects)
    assert seen == {(g, p) for g in cases.ROTATING_GEOMETRIES for p in cases.ROTATING_PLAN}
    dead = [s for s in seeds if cases.case_for(s).effects == ["dead_band"]]
    assert len(dead) >= 2


def test_vector_errors_of_amount_and_angle():
    """A 10 % larger amount at the same angle: amount and vector errors 0.1, angle 0; the
    same amount 10 degrees off: vector error 2 sin(5 deg), the angle's error wrapped."""
    exp = {"unbalance_R5": 2e-4, "angle_R5": 175.0}
    (e,) = cases.vector_errors("unbalance", exp, {"unbalance_R5": 2.2e-4, "angle_R5": 175.0})
    assert e["amount"] == pytest.approx(0.1) and e["vector"] == pytest.approx(0.1)
    assert e["angle_deg"] == pytest.approx(0.0)
    (e,) = cases.vector_errors("unbalance", exp, {"unbalance_R5": 2e-4, "angle_R5": -175.0})
    assert e["amount"] == pytest.approx(0.0)
    assert e["angle_deg"] == pytest.approx(10.0)
    assert e["vector"] == pytest.approx(2 * math.sin(math.radians(5.0)))
    assert cases.vector_errors("aero_load", {"coefficient": 1.0, "angle": 0.0},
                               {"coefficient": 1.0}) == []


@pytest.mark.slow
def test_unbalance_and_runout_both_found():
    """The issue's pair on the case-study rig (seed 108): before, only the run-out was chosen
    (8 % off) and the unbalance left unexplained at 1x speed."""
    case = cases.case_for(108)
    assert case.effects == ["unbalance", "rotor_runout"]
    r = cases.run_case(case)
    assert sorted(r["chosen"]) == ["rotor_runout", "unbalance"], r["chosen"]
    for name in ("unbalance", "rotor_runout"):
        for e in r["param_detail"][name]:
            assert e["vector"] < 0.05, (name, e)
    assert not any("1 x speed" in f for f in r["findings"])
    assert np.isfinite(r["error_after"])
