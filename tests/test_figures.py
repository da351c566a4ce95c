"""`rotor figures` on a controller artifact (Figures 7.7, 7.20, 7.27)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rotorcli.cli import app

runner = CliRunner()
CFG = Path(__file__).resolve().parents[1] / "configs" / "thesis_rig.yaml"


@pytest.fixture(scope="module")
def pd_rig(thesis_model_h5, thesis_pd_h5) -> tuple[Path, Path]:
    """The thesis rig and its PD through the CLI (conftest's session `rotor build` and
    `rotor synth pd`): (model.h5, pd.h5), in folders no test writes into."""
    return thesis_model_h5[0], thesis_pd_h5[0]


def test_controller_figures(pd_rig, tmp_path):
    _, pd = pd_rig
    res = runner.invoke(app, ["figures", str(pd), "-d", str(tmp_path)])
    assert res.exit_code == 0, res.output
    for name in ("pd.response.png", "pd.unbalance.png"):
        png = tmp_path / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    bad = tmp_path / "bad.h5"
    bad.write_text("no")
    res = runner.invoke(app, ["figures", str(bad)])
    assert res.exit_code == 2 and "not an HDF5" in res.output


def test_compare_open_and_closed_loop_impulse(pd_rig, tmp_path):
    """`rotor compare` (Figures 7.18 / 7.25): with the PD in the loop the closed-loop impulse
    record is analysed from the end of the burst (not from the controller's own current)."""
    from rotorcli.records import read_record
    from rotorcli.sim.analysis import impulse_spectrum

    truth = CFG.parent / "thesis_rig_truth.yaml"
    _, pd = pd_rig
    for name, extra in (("open", []), ("pd", ["--controller", str(pd)])):
        res = runner.invoke(app, ["measure", str(truth), "--test", "impulse", "--duration", "1",
                                  "--seed", "2", *extra, "-o",
                                  str(tmp_path / f"impulse_{name}.h5")])
        assert res.exit_code == 0, res.output
    out = tmp_path / "cmp.png"
    res = runner.invoke(app, ["compare", str(tmp_path / "impulse_open.h5"),
                              str(tmp_path / "impulse_pd.h5"),
                              "--labels", "none,pd", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert out.stat().st_size > 20_000
    # both spectra show the rotor mode (~43-45 Hz) clearly above the noise floor
    for name in ("open", "pd"):
        sp = impulse_spectrum(read_record(tmp_path / f"impulse_{name}.h5"), "external")
        f, a = sp.peak(35, 55)
        floor = float(np.median(sp.magnitude[(sp.freq_hz > 150) & (sp.freq_hz < 200), 0]))
        assert 40 < f < 50 and a > 20 * floor, (name, f, a, floor)
    res = runner.invoke(app, ["compare", str(tmp_path / "impulse_open.h5"), "-o", str(out),
                              "--labels", "a,b"])
    assert res.exit_code == 2 and "labels" in res.output


def _unit_labels(fig) -> list[str]:
    """The axis labels of a figure's visible panels (x, y and, in 3-D, z); each panel has
    a y label, a panel sharing x with the one below may leave its x label to it."""
    out = []
    for ax in fig.axes:
        if not ax.get_visible() or ax.get_label() == "<colorbar>":
            continue
        labs = [ax.get_xlabel(), ax.get_ylabel()]
        if hasattr(ax, "get_zlabel"):
            labs.append(ax.get_zlabel())
        assert ax.get_ylabel(), ax.get_title()
        out += [lab for lab in labs if lab]
    return out


def test_model_figures_have_axes_with_units(tmp_path):
    """Every model figure kind (Campbell with operating range and AF marks, unbalance
    response, probe amplitude and phase, mode shapes 2-D and 3-D) labels its axes with a
    unit, and uses um for displacements (issue 19); on a rig that is not the thesis's."""
    import matplotlib.pyplot as plt

    from rotorcli.artifacts import Artifact
    from rotorcli.fe.modal import Campbell, coupled_modes
    from rotorcli.fe.model_io import load_model
    from rotorcli.figures_model import (
        _rest_modes_figure,
        api684_of_model,
        mode_shape_data,
        probe_figure,
    )
    from rotorcli.plots import campbell_figure, mode_orbits_3d_figure, unbalance_figure
    from tests.test_api684 import DAMPED

    cfg = tmp_path / "rig.yaml"
    cfg.write_text(DAMPED)
    m = tmp_path / "m.h5"
    assert runner.invoke(app, ["build", str(cfg), "-o", str(m)]).exit_code == 0
    with Artifact(m, "rotor-model") as art:
        model = load_model(art)
        c = Campbell(art.array("campbell/speeds_hz"), art.array("campbell/frequency_hz"),
                     art.array("campbell/damping_ratio"),
                     art.array("campbell/whirl").astype(str),
                     art.array("campbell/rotor_fraction"))
        crit, op = api684_of_model(art, c)
        figs = {"campbell": campbell_figure(c, operating=op, criticals=crit),
                "unbalance": unbalance_figure(art.array("unbalance/speeds_hz"),
                                              {"declared": art.array(
                                                  "unbalance/declared/rms_rotor_m")}),
                "probes": probe_figure(model, art, crit),
                "modes": _rest_modes_figure(model, art),
                "modes_3d": mode_orbits_3d_figure(
                    mode_shape_data(model, coupled_modes(model, 30.0, 4), [1, 2]), 30.0)}
    for name, fig in figs.items():
        labels = _unit_labels(fig)
        assert labels and all("(" in lab and ")" in lab for lab in labels), (name, labels)
        motion = [lab for lab in labels if any(w in lab for w in ("amplitude", "orbit",
                                                                  "displacement"))]
        assert all("(um)" in lab for lab in motion), (name, motion)
        plt.close(fig)
    # the Campbell diagram marks each critical with its AF and shades the operating range
    texts = [t.get_text() for t in figs["campbell"].axes[0].texts]
    assert len(texts) == len(crit) and all("AF" in t for t in texts)
    assert any("operating range" in t.get_text()
               for t in figs["campbell"].axes[0].get_legend().get_texts())


def test_balance_figure_draws_the_residual_not_two_identical_curves():
    """Issue 19: where the correction's response equals the as-is one (the estimated
    unbalance lies in the planes) it is one curve, and the influence-coefficient residual
    after correction is drawn at the balance speed with its 2-norm in um."""
    import matplotlib.pyplot as plt

    from rotorcli.plots import balance_prediction_figure

    sp = np.linspace(0, 100, 201)
    before = 1e-4 * sp / (1 + np.abs(50 - sp))
    fig = balance_prediction_figure(sp, before, before.copy(), 39.0,
                                    asis=np.array([3e-5 + 4e-5j, 0]),
                                    residual=np.array([3e-7, 4e-7j]))
    ax = fig.axes[0]
    curves = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
    assert len(curves) == 1 and "= correction masses alone" in curves[0].get_label()
    marks = {ln.get_label(): float(ln.get_ydata()[0]) for ln in ax.get_lines()
             if len(ln.get_xdata()) == 1 and not ln.get_label().startswith("_")}
    assert np.isclose(marks["measured as is at the balance speed"], 50.0)
    (res,) = [v for k, v in marks.items() if k.startswith("predicted residual")]
    assert np.isclose(res, 0.5)
    assert ax.get_ylabel() == "1x amplitude (um)"
    plt.close(fig)
    fig = balance_prediction_figure(sp, before, 0.5 * before, 39.0)
    assert len([ln for ln in fig.axes[0].get_lines() if len(ln.get_xdata()) > 2]) == 2
    plt.close(fig)
