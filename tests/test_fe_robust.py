"""The finite-element stages on rigs that are physically or numerically awkward (issue 23):
free-free rotors, ill-conditioned materials and meshes, a statically unstable bias current,
mirror members, the size limit; and the sparse solvers against the dense ones."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rotorcli.build import build_model, summary
from rotorcli.cli import app
from rotorcli.config import load_rig, parse_rig
from rotorcli.errors import InputError
from rotorcli.fe import checks
from rotorcli.fe.assembly import assemble
from rotorcli.fe.modal import (
    _damped_projected,
    coupled_modes,
    member_matrices,
    member_modes,
    system_matrices,
)

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
runner = CliRunner()

E, RHO, OD, LENGTH = 2.1e11, 7850.0, 0.05, 2.0
BETA_L = [4.730040744862704, 7.853204624095838]  # free-free beam, cos(bL) cosh(bL) = 1


def free_free(n: int, length: float = LENGTH) -> str:
    return f"""
name: freefree
materials: {{steel: {{E: {E}, density: {RHO}}}}}
members:
  - {{name: rotor, rotating: true, material: steel, node_prefix: R,
     elements: [{{length: {length / n}, od: {OD}, repeat: {n}}}]}}
speed_range: {{min: 0, max: 100}}
unbalance: [{{node: R2, mass: 0.001, radius: 0.02}}]
analysis: {{campbell_speeds: 11, response_speeds: 50, sv_points: 50}}
"""


def analytic_free_free_hz(mode: int) -> float:
    inertia, area = np.pi * OD**4 / 64, np.pi * OD**2 / 4
    return BETA_L[mode] ** 2 / (2 * np.pi) * np.sqrt(E * inertia / (RHO * area * LENGTH**4))


@pytest.fixture(scope="module")
def thesis():
    return load_rig(CONFIGS / "thesis_rig.yaml")


# ------------------------------------------------------------------------------------------
# free-free


def test_free_free_beam_against_analytic():
    rig = parse_rig(free_free(20))
    result = build_model(rig)
    rotor = result.members["rotor"]
    assert int(rotor.rigid.sum()) == 4  # two per plane: translation and rotation
    flexible = np.unique(np.round(rotor.frequency_hz[~rotor.rigid], 6))
    for mode in range(2):
        assert flexible[mode] == pytest.approx(analytic_free_free_hz(mode), rel=5e-3)
    # at exactly zero speed the unbalance force is 0: no singular static solve
    q = result.unbalance["declared"].rms_rotor_m
    assert result.response_speeds_hz[0] == 0 and q[0] == 0 and np.all(np.isfinite(q))
    s = summary(result)
    assert s["rigid_body_modes"] == 4 and "unstable_modes" not in s


def test_free_free_fine_mesh_sparse_against_analytic():
    """1,000 elements through the sparse solvers: rigid-body modes still found as such (the
    round-off floor of w^2 is ~0.1 Hz there), the flexible ones at the analytic values."""
    model = assemble(parse_rig(free_free(1000)), sparse=True)
    m = member_modes(model, "rotor", 8)
    assert int(m.rigid.sum()) == 4
    flexible = np.unique(np.round(m.frequency_hz[~m.rigid], 4))
    assert flexible[0] == pytest.approx(analytic_free_free_hz(0), rel=5e-3)
    assert flexible[1] == pytest.approx(analytic_free_free_hz(1), rel=5e-3)


def test_single_free_element(tmp_path):
    cfg = tmp_path / "one.yaml"
    cfg.write_text(free_free(1, length=0.5))
    r = runner.invoke(app, ["build", str(cfg), "-o", str(tmp_path / "one.h5"), "--json"])
    assert r.exit_code == 0, r.output
    assert "Traceback" not in r.output
    s = json.loads(r.output[r.output.index("{"):])
    assert s["rigid_body_modes"] == 4
    assert s["critical_speeds_hz"] == []  # the rigid modes at 0 Hz are no critical speeds


# ------------------------------------------------------------------------------------------
# ill-conditioned rigs: warn or refuse, never a silent wrong number


def _material(rig, **kw):
    steel = rig.materials["steel"].model_copy(update=kw)
    return rig.model_copy(update={"materials": {**rig.materials, "steel": steel}})


def test_nominal_thesis_rig_has_no_warning(thesis):
    rig, text = thesis
    result = build_model(rig, text)
    assert result.warnings == []
    assert max(m.error.max() for m in result.members.values()) < 1e-7


def test_tiny_density_recovered_with_warnings(thesis):
    result = build_model(_material(thesis[0], density=1e-6))
    assert any("resolved to about" in w for w in result.warnings)


def test_huge_modulus_refused(thesis):
    with pytest.raises(InputError, match="resolved to about .* relative only"):
        build_model(_material(thesis[0], E=1e20))


def test_micrometre_element_refused_before_solving(thesis):
    rig = thesis[0]
    r = rig.members[0]
    els = list(r.elements)
    els.insert(2, els[1].model_copy(update={"length": 1e-6}))
    short = rig.model_copy(update={"members": [r.model_copy(update={"elements": els}),
                                               *rig.members[1:]]})
    with pytest.raises(InputError, match="element 3 of member rotor is 1e-06 m long.*merge it"):
        checks.check_mesh(short)


def test_circulatory_supports_not_refused():
    """Cross-coupled (nonsymmetric) supports: the error estimate uses the left eigenvectors
    (x^T P' x would vanish and fake a 1e0 error)."""
    from test_failed_runs import CIRCULATORY
    from test_reduce import toy_text

    rig = parse_rig(toy_text().replace("supports:\n", "supports:\n" + CIRCULATORY))
    model = assemble(rig)
    c = coupled_modes(model, 0.0, 12)
    assert c.error.max() < 1e-9
    assert c.unstable.any()


# ------------------------------------------------------------------------------------------
# static instability: the 60 A bias


def test_60_amp_bias_statically_unstable(thesis):
    rig, _ = thesis
    b60 = rig.model_copy(update={"magnetic_bearings": [
        b.model_copy(update={"bias_current": 60.0}) for b in rig.magnetic_bearings]})
    result = build_model(b60)
    c = result.coupled
    assert int(c.unstable.sum()) == 4
    assert np.all(c.eigenvalues[c.unstable].real > 0)
    assert np.all(c.eigenvalues[c.unstable].imag == 0)  # divergence, not flutter
    assert np.flatnonzero(c.unstable).tolist() == [0, 1, 2, 3]  # listed first
    s = summary(result)
    assert len(s["unstable_modes"]) == 4
    assert all(u["frequency_hz"] == 0 and u["growth_rate_1_s"] > 0 for u in s["unstable_modes"])
    assert all(f > 0 for f in s["coupled_natural_frequencies_hz"])
    assert all(cs["speed_hz"] > 1.0 for cs in s["critical_speeds_hz"])
    assert any("statically unstable" in w for w in result.warnings)


# ------------------------------------------------------------------------------------------
# mirror members


def test_mirror_members_agree(thesis):
    rig, _ = thesis
    model = assemble(rig)
    assert ("shaft_1", "shaft_2") in checks.mirror_pairs(model)
    members = {m.name: member_modes(model, m.name, 12) for m in model.members}
    assert checks.check_mirrors(model, members) == []
    # a disagreement beyond 1e-6 is reported
    bad = dict(members)
    m2 = members["shaft_2"]
    bad["shaft_2"] = type(m2)(m2.frequency_hz * (1 + 1e-5), m2.damping_ratio, m2.eigenvalues,
                              m2.shapes, m2.plane, m2.whirl, m2.rotor_fraction, m2.error)
    (w,) = checks.check_mirrors(model, bad)
    assert "shaft_1 and shaft_2 are mirror images" in w


# ------------------------------------------------------------------------------------------
# dense and sparse solvers


def test_dense_and_sparse_agree_on_thesis_rig(thesis):
    rig, _ = thesis
    dense, sparse = assemble(rig), assemble(rig, sparse=True)
    for name in ("rotor", "shaft_1"):
        a = member_modes(dense, name, 12, method="dense")
        b = member_modes(sparse, name, 12, method="sparse")
        np.testing.assert_allclose(b.frequency_hz, a.frequency_hz, rtol=1e-8)
    a = coupled_modes(dense, 0.0, 12, method="dense")
    b = coupled_modes(sparse, 0.0, 12, method="sparse")
    np.testing.assert_allclose(b.frequency_hz, a.frequency_hz, rtol=1e-8)
    # the projection used above DENSE_MAX_DOF DOFs, forced on the small model
    # (its error estimate, the truncation error of the smaller of two bases, bounds the
    # difference from the dense eigenvalues)
    M, C, K = member_matrices(sparse, "rotor")
    for (M, D, K), ref in [
        (member_matrices(sparse, "rotor"), member_modes(dense, "rotor", 8, method="dense")),
        (system_matrices(sparse, 0.0), coupled_modes(dense, 0.0, 8, method="dense")),
    ]:
        lam, _, err = _damped_projected(M, D, K, 8)
        near = np.abs(lam[:, None] - ref.eigenvalues[None, :]).min(axis=1) / np.abs(lam)
        assert near.max() < 1e-6
        assert np.all(near <= np.maximum(err, ref.error.max())) and err.max() < 1e-3


# ------------------------------------------------------------------------------------------
# size limit


def test_size_limit_exit_2(tmp_path, thesis):
    """More than 8,000 DOFs: refused (exit 2) before anything is assembled, by the config's
    node limit from the YAML and by the build's own check for a rig made in code."""
    cfg = tmp_path / "huge.yaml"
    half = "{length: 0.001, od: 0.05, repeat: 1000}"
    cfg.write_text(free_free(1).replace("elements: [{", f"elements: [{half}, {half}, {{"))
    out = tmp_path / "huge.h5"
    r = runner.invoke(app, ["build", str(cfg), "-o", str(out)])
    assert r.exit_code == 2, r.output
    assert "more than 2000 nodes" in r.output
    assert not out.exists()
    rig = thesis[0]
    rotor = rig.members[0]
    els = [e.model_copy(update={"length": e.length / 200, "repeat": e.repeat * 200})
           for e in rotor.elements]
    big = rig.model_copy(update={"members": [rotor.model_copy(update={"elements": els}),
                                             *rig.members[1:]]})
    with pytest.raises(InputError, match="the model has 9652 DOFs .* Reduce the mesh") as e:
        build_model(big)
    assert e.value.exit_code == 2


def test_reduced_basis_sweeps_agree_with_dense(thesis):
    """The checked reduced-basis sweeps of large models (rotorcli.fe.sweep), forced on the
    thesis rig: singular values and unbalance response as the dense solves give them."""
    from rotorcli.fe.response import max_singular_value, unbalance_response

    rig, _ = thesis
    model = assemble(rig)
    freqs = np.linspace(200 / 600, 200, 600)
    for alone, rtol in ((True, 1e-7), (False, 1e-5)):
        notes: list[str] = []
        dense = max_singular_value(model, freqs, 50.0, rotor_alone=alone, couplings="all")
        reduced = max_singular_value(model, freqs, 50.0, rotor_alone=alone, couplings="all",
                                     method="reduced", notes=notes)
        np.testing.assert_allclose(reduced, dense, rtol=rtol)
        assert notes == []
    speeds = np.linspace(0, 150, 200)
    ub = [(u.node, u.mass * u.radius, u.phase) for u in rig.unbalance]
    dense = unbalance_response(model, speeds, ub)
    reduced = unbalance_response(model, speeds, ub, method="reduced")
    assert np.abs(reduced - dense).max() <= 1e-7 * np.abs(dense).max()
