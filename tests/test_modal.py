"""Modal analysis against analytic solutions and rotordynamic physics."""

from __future__ import annotations

import numpy as np
import pytest

from rotorcli.config import parse_rig
from rotorcli.fe.assembly import assemble
from rotorcli.fe.modal import (
    campbell,
    coupled_modes,
    damped_modes,
    member_modes,
    system_matrices,
)
from rotorcli.fe.response import orbit_radii, unbalance_response

STEEL = "materials: {steel: {E: 2.1e+11, density: 7850}}"


def beam_rig(n_el: int, length: float = 2.0, od: float = 0.05, supports: str = "pinned",
             extra: str = "") -> str:
    sup = ""
    if supports == "pinned":
        sup = f"""supports:
  - {{node: B1, k: 1.0e+13}}
  - {{node: B{n_el + 1}, k: 1.0e+13}}"""
    return f"""
name: beam
{STEEL}
members:
  - name: beam
    rotating: true
    material: steel
    node_prefix: B
    elements: [{{length: {length / n_el}, od: {od}, repeat: {n_el}}}]
{sup}
{extra}
speed_range: {{max: 100}}
"""


def analytic_pinned_hz(n: int, length: float, od: float) -> float:
    """eq. 3.23: w_n = (n pi)^2 sqrt(EI / (mu l^4)), in Hz."""
    E, rho = 2.1e11, 7850
    area, inertia = np.pi * od**2 / 4, np.pi * od**4 / 64
    return (n * np.pi) ** 2 * np.sqrt(E * inertia / (rho * area * length**4)) / (2 * np.pi)


def test_pinned_pinned_beam_converges_to_eq_3_23():
    exact = np.array([analytic_pinned_hz(n, 2.0, 0.05) for n in (1, 2, 3)])
    errors = []
    for n_el in (2, 4, 8, 16):
        m = assemble(parse_rig(beam_rig(n_el)))
        f = member_modes(m, "beam", 12).frequency_hz
        x_plane = f[::2][:3]  # each frequency twice (x and y planes)
        errors.append(np.abs(x_plane / exact - 1).max())
    assert errors[-1] < 1e-4
    assert all(b < a for a, b in zip(errors, errors[1:], strict=False)), errors


def test_free_free_member_has_rigid_body_modes():
    m = assemble(parse_rig(beam_rig(10, supports="free")))
    modes = member_modes(m, "beam", 8)
    # two per plane (translation and rotation), then the first flexible pair
    assert np.sum(modes.frequency_hz < 1e-3) == 4
    # free-free first flexible mode: (4.730)^2 sqrt(EI/(mu l^4)) / (2 pi)
    free = 4.7300408**2 / np.pi**2 * analytic_pinned_hz(1, 2.0, 0.05)
    assert modes.frequency_hz[4] == pytest.approx(free, rel=1e-4)


def overhung_rig(disc: bool = True) -> str:
    disc_txt = ("discs:\n  - {name: d, node: B6, mass: 20, Id: 0.1, Ip: 0.2}" if disc else "")
    return f"""
name: overhung
{STEEL}
members:
  - name: shaft
    rotating: true
    material: steel
    node_prefix: B
    elements: [{{length: 0.1, od: {0.04 if disc else 0.3}, repeat: 5}}]
supports:
  - {{node: B1, k: 1.0e+9}}
  - {{node: B3, k: 1.0e+9}}
{disc_txt}
speed_range: {{max: 200}}
"""


@pytest.mark.parametrize("disc", [True, False])
def test_overhung_rotor_forward_above_backward_split_grows(disc):
    """Gyroscopic stiffening: forward whirl rises, backward falls, with speed; holds both for
    a disc's g_d (eq. 3.16) and for a thick shaft's own element g (A.5), so the two agree."""
    model = assemble(parse_rig(overhung_rig(disc)))
    splits = []
    for speed in (20.0, 60.0, 120.0):
        m = coupled_modes(model, speed, 2)
        f, w = m.frequency_hz, m.whirl
        assert w[0] == "backward" and w[1] == "forward", w
        assert f[1] > f[0]
        splits.append(f[1] - f[0])
    assert splits[0] < splits[1] < splits[2]


def test_projected_campbell_matches_full_eigenproblem(case_study):
    _, model = case_study
    speeds = np.array([0.0, 75.0, 150.0])
    proj = campbell(model, speeds, 12)
    full = campbell(model, speeds, 12, n_basis=0)
    np.testing.assert_allclose(proj.frequency_hz, full.frequency_hz, rtol=2e-4)
    # whirl is defined for rotor modes split by speed (degenerate pairs at rest are arbitrary)
    rotor = (full.rotor_fraction > 0.1) & (speeds[:, None] > 0)
    assert rotor.sum() >= 8
    assert (proj.whirl[rotor] == full.whirl[rotor]).all()
    assert set(proj.whirl[full.rotor_fraction < 0.01]) == {"none"}


def test_isotropic_rotor_unbalance_orbit_is_forward_circular(case_study):
    """Synchronous unbalance forcing excites forward whirl only (Section 3.2.2): for
    isotropic supports every orbit is a forward circle (backward radius zero)."""
    _, model = case_study
    Q = unbalance_response(model, np.array([30.0, 63.0]), [("R9", 0.1, 0.0)])
    first = model.rotor.first_dof + 4 * np.arange(len(model.rotor.nodes))
    major, rf = orbit_radii(Q, first)
    np.testing.assert_allclose(rf, major, rtol=1e-9)


def test_anisotropic_supports_give_elliptical_orbits_and_xy_split():
    extra = ""
    txt = beam_rig(8).replace("- {node: B1, k: 1.0e+13}", "- {node: B1, kxx: 1.0e+6, kyy: 4.0e+6}")
    txt = txt.replace("- {node: B9, k: 1.0e+13}", "- {node: B9, kxx: 1.0e+6, kyy: 4.0e+6}")
    model = assemble(parse_rig(txt + extra))
    m = member_modes(model, "beam", 4)
    assert m.plane[0] == "x" and m.plane[1] == "y" and m.frequency_hz[1] > m.frequency_hz[0]
    Q = unbalance_response(model, np.array([0.5 * (m.frequency_hz[0] + m.frequency_hz[1])]),
                           [("B4", 0.01, 0.0)])
    first = np.array([model.dof("B5", "x")])
    major, rf = orbit_radii(Q, first)
    assert rf[0, 0] < 0.99 * major[0, 0]  # a backward component appears


def test_damped_modes_recover_damping_ratio_of_rayleigh_damping():
    txt = beam_rig(8).replace("    elements:", "    damping: {stiffness: 1.0e-4}\n    elements:")
    model = assemble(parse_rig(txt))
    M, D, K = system_matrices(model, 0.0)
    m = damped_modes(M, D, K, 2)
    wn = np.abs(m.eigenvalues[0])
    # stiffness-proportional damping: zeta = beta * w_n / 2
    assert m.damping_ratio[0] == pytest.approx(1e-4 * wn / 2, rel=1e-6)
