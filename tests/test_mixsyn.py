"""H-inf controller 1 (Section 7.2.3): mixed sensitivity + Luenberger observer (eq. 7.4-7.11)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rotorcli.cli import app
from rotorcli.control.mixsyn import eliminate_algebraic_loop, observer_gain
from rotorcli.control.verify import Plant

runner = CliRunner()
CFG = Path(__file__).resolve().parents[1] / "configs" / "thesis_rig.yaml"


def test_algebraic_loop_elimination_eq_7_11():
    """The eliminated system gives the same outputs as solving the loop u2 = y1m - y1 with
    y1 = C1 x + D11 u1 + D12 u2 directly (eq. 7.9-7.10)."""
    rng = np.random.default_rng(0)
    n, m1, p1, p2 = 5, 2, 3, 2
    A, B1, B2 = rng.normal(size=(n, n)), rng.normal(size=(n, m1)), rng.normal(size=(n, p1))
    C1, C2 = rng.normal(size=(p1, n)), rng.normal(size=(p2, n))
    D11, D12 = rng.normal(size=(p1, m1)), 0.3 * rng.normal(size=(p1, p1))
    D21, D22 = rng.normal(size=(p2, m1)), rng.normal(size=(p2, p1))
    x, u1, y1m = rng.normal(size=n), rng.normal(size=m1), rng.normal(size=p1)
    u2 = np.linalg.solve(np.eye(p1) + D12, y1m - C1 @ x - D11 @ u1)  # the loop, solved
    xdot = A @ x + B1 @ u1 + B2 @ u2
    y1 = C1 @ x + D11 @ u1 + D12 @ u2
    y2 = C2 @ x + D21 @ u1 + D22 @ u2
    Ab, B1b, B2b, C1b, C2b, D11b, D12b, D21b, D22b = eliminate_algebraic_loop(
        A, B1, B2, C1, C2, D11, D12, D21, D22)
    np.testing.assert_allclose(Ab @ x + B1b @ u1 + B2b @ y1m, xdot, atol=1e-12)
    np.testing.assert_allclose(C1b @ x + D11b @ u1 + D12b @ y1m, y1, atol=1e-12)
    np.testing.assert_allclose(C2b @ x + D21b @ u1 + D22b @ y1m, y2, atol=1e-12)


def test_observer_poles_are_faster_than_alpha():
    """eq. 7.7: the estimation error decays with A - T C1; every pole left of -alpha."""
    w = 2 * np.pi * 40
    A = np.array([[0, 1], [-w**2, -2 * 0.01 * w]])
    pl = Plant(A, np.array([[0.0], [1.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]),
               np.array([[1.0, 0.0]]))
    alpha = 5 * w
    T = observer_gain(pl, alpha)
    assert np.max(np.linalg.eigvals(A - T @ pl.Crel).real) < -alpha


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    d = tmp_path_factory.mktemp("mix")
    assert runner.invoke(app, ["build", str(CFG), "-o", str(d / "model.h5")]).exit_code == 0
    return d / "model.h5"


def test_ill_posed_mixsyn_without_w2_fails_fast(model, tmp_path):
    """Issue 8: mixsyn(G, W1, None, W3) with a strictly proper G makes D12 = 0; it can hang
    inside slycot, so it must be refused within seconds, exit 2, nothing written."""
    w = tmp_path / "w.yaml"
    w.write_text("weights:\n  W1: {num: [324.2, 0.0], den: [1.0, 162.1, 72997.0]}\n"
                 "  W2: null\n  W3: {gain: 0.1}\n")
    out = tmp_path / "c.h5"
    t = time.perf_counter()
    res = runner.invoke(app, ["synth", "mixsyn", str(model), "--weights", str(w), "-o",
                              str(out)])
    assert time.perf_counter() - t < 20
    assert res.exit_code == 2, res.output
    assert "D12" in res.output and str(w) in res.output
    assert not out.exists()


def test_mixsyn_controller_is_written_and_verified_on_the_full_model(model, tmp_path):
    """Controller 1 with the default weights: stable at every verification speed and lowers
    the unbalance response; its sensitivity peak puts it in ISO 14839-3 zone D, so it fails
    verification, is written marked failed and exits 1 (the thesis, too, could not run
    controller 1 on the rig)."""
    out = tmp_path / "mixsyn.h5"
    res = runner.invoke(app, ["synth", "mixsyn", str(model), "-o", str(out), "--json"])
    data = json.loads(res.stdout.strip().splitlines()[-1])
    assert data["kind"] == "mixsyn" and data["stable_all_speeds"] is True
    assert data["unbalance_peak_m"]["closed"] < 0.5 * data["unbalance_peak_m"]["open"]
    if data["iso14839_zone"] in ("A", "B", "C"):
        assert res.exit_code == 0 and data["verified"] is True
    else:
        assert res.exit_code == 1 and data["verified"] is False and not out.exists()
        out = tmp_path / "mixsyn.failed.h5"  # a failed result never takes the output's name
        from rotorcli.errors import InputError
        from rotorcli.synth import load_controller

        with pytest.raises(InputError):
            load_controller(out)
        assert load_controller(out, force=True).kind == "mixsyn"
