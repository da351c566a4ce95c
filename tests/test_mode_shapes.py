"""`rotor modes --plot` (rotorcli/figures_model.mode_shape_data, plots.mode_planes_figure,
plots.mode_orbits_3d_figure): the chosen modes drawn in both planes and as 3-D orbits, on a
rig that is not the thesis's (a stiffly supported shaft with a central disc): the first
mode is the half sine of a pinned beam, and its forward and backward whirl (split by the
disc's gyroscopic moment) show in the orbit direction drawn."""

from __future__ import annotations

import json

import numpy as np
from typer.testing import CliRunner

from rotorcli.cli import app

runner = CliRunner()
RIG = """name: disc_shaft
materials: {steel: {E: 2.1e+11, density: 7850}}
members:
  - name: rotor
    rotating: true
    material: steel
    node_prefix: R
    elements: [{length: 0.1, od: 0.04, id: 0, repeat: 10}]
discs: [{name: d, node: R6, mass: 5.0, diameter: 0.3, thickness: 0.01}]
supports:
  - {node: R1, k: 1.0e+10}
  - {node: R11, k: 1.0e+10}
speed_range: {min: 0, max: 100}
analysis: {n_modes: 6, campbell_speeds: 5, response_speeds: 20, sv_points: 20}
"""


def test_modes_plot_shapes_and_whirl(tmp_path):
    from rotorcli.artifacts import Artifact
    from rotorcli.fe.modal import coupled_modes
    from rotorcli.fe.model_io import load_model
    from rotorcli.figures_model import mode_shape_data

    cfg = tmp_path / "rig.yaml"
    cfg.write_text(RIG)
    m = tmp_path / "m.h5"
    assert runner.invoke(app, ["build", str(cfg), "-o", str(m)]).exit_code == 0
    res = runner.invoke(app, ["modes", str(m), "--speed", "80", "-n", "4", "--plot", "1,2",
                              "-d", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert sorted(out["whirl"][:2]) == ["backward", "forward"]
    for p in out["figures"]:
        assert (tmp_path / p.rsplit("/", 1)[-1]).stat().st_size > 20_000
    with Artifact(m, "rotor-model") as art:
        model = load_model(art)
    md = coupled_modes(model, 80.0, 4)
    data = mode_shape_data(model, md, [1, 2])
    for d in data:
        (_, z, x, y), = d["members"]
        # a pinned beam's first mode: the half sine, in each plane (the disc is central)
        L = z[-1] - z[0]
        s = np.sin(np.pi * (z - z[0]) / L)
        for v in (x, y):
            w = v * np.exp(-1j * np.angle(v[len(v) // 2]))
            assert abs(np.dot(w.real, s)) / (np.linalg.norm(w.real) * np.linalg.norm(s)) > 0.999
        assert np.isclose(np.max(np.abs(np.concatenate([x, y]))), 1.0)  # normalised
        # the orbit at mid-span turns with the spin (x -> y) for forward whirl: the dot
        # drawn a tenth of a period after t = 0 is counter-clockwise from the t = 0 point
        k = len(z) // 2
        p0 = np.array([x[k].real, y[k].real])
        wt = 2 * np.pi * 6 / 59  # the dot of plots.mode_orbits_3d_figure
        p1 = np.array([np.real(x[k] * np.exp(1j * wt)), np.real(y[k] * np.exp(1j * wt))])
        turn = p0[0] * p1[1] - p0[1] * p1[0]
        assert (turn > 0) == (d["whirl"] == "forward"), (d["whirl"], turn)
    for bad in ("0", "1,x", "7"):
        res = runner.invoke(app, ["modes", str(m), "-n", "6", "--plot", bad])
        assert res.exit_code == 2 and "--plot" in res.output, (bad, res.output)
