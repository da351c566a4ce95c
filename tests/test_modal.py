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
    # the Ritz basis of rotorcli.fe.modal.campbell_basis, checked by its own estimate
    np.testing.assert_allclose(proj.frequency_hz, full.frequency_hz, rtol=1e-6)
    assert proj.truncation_error is not None and proj.truncation_error <= 2e-7
    # the old basis of twice as many rest modes alone is far less accurate
    rest = campbell(model, speeds, 12, n_basis=48)
    assert _rel_freq_error(rest, full) > 100 * _rel_freq_error(proj, full)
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


def _rel_freq_error(proj, full) -> float:
    ok = full.frequency_hz > 0
    assert ((proj.frequency_hz > 0) == ok).all()  # the same 0 Hz (rigid, real) modes
    return float((np.abs(proj.frequency_hz - full.frequency_hz)
                  / np.where(ok, full.frequency_hz, 1.0))[ok].max(initial=0.0))


@pytest.mark.parametrize("which", ["overhung_rig", "thesis_rig"])
def test_ritz_campbell_matches_full_eigenproblem_to_1e_6(which, thesis_rig):
    """The default Campbell basis (rest modes + their static gyroscopic/damping corrections,
    rotorcli.fe.modal.campbell_basis) against the full first-order problem at every speed,
    on the damped rigs (the undamped case study: test_projected_campbell_matches_full_
    eigenproblem): the overhung rig and the thesis rig with its magnetic bearings'
    negative stiffness."""
    from pathlib import Path

    from rotorcli.config import load_rig

    configs = Path(__file__).resolve().parents[1] / "configs"
    if which == "overhung_rig":
        model = assemble(load_rig(configs / "overhung_rig.yaml")[0])
        speeds, n_modes = np.array([0.0, 100.0, 250.0]), 8
    else:
        model = thesis_rig[1]
        speeds, n_modes = np.array([0.0, 150.0]), 12
    proj = campbell(model, speeds, n_modes)
    full = campbell(model, speeds, n_modes, n_basis=0)
    assert _rel_freq_error(proj, full) <= 1e-6
    # the basis' own truncation estimate (change to the next level) is small and honest
    assert proj.truncation_error is not None and proj.truncation_error <= 2e-7
    assert _rel_freq_error(proj, full) <= 10 * max(proj.truncation_error, 1e-8)
    np.testing.assert_allclose(proj.damping_ratio, full.damping_ratio, atol=1e-7)
    np.testing.assert_allclose(proj.rotor_fraction, full.rotor_fraction, atol=1e-6)
    rotor = (full.rotor_fraction > 0.1) & (speeds[:, None] > 0) & (full.frequency_hz > 0)
    assert (proj.whirl[rotor] == full.whirl[rotor]).all()


def test_ritz_campbell_of_free_free_rotor_keeps_rigid_modes():
    """Free-free rotor: rigid-body basis modes keep exactly zero stiffness, and with speed
    the conical rigid mode whirls forward at w = (Ip / Id) Omega, for a uniform beam
    without rotary inertia Ip / Id = (r^2 / 2) / (L^2 / 12) = 6 r^2 / L^2 (the shaft's
    flexibility bends this by ~1e-7). The elastic modes agree with the full problem to
    1e-6 (the full problem's own rigid modes carry stiffness noise ~eps |K|, so which of
    them come out at 0 Hz depends on round-off: elastic modes are compared in order)."""
    length, od = 2.0, 0.05
    model = assemble(parse_rig(beam_rig(16, length=length, od=od, supports="free")))
    speeds = np.array([50.0, 100.0])
    proj = campbell(model, speeds, 12)
    full = campbell(model, speeds, 12, n_basis=0)
    for i in range(len(speeds)):
        pe = np.sort(proj.frequency_hz[i][proj.frequency_hz[i] > 1.0])
        fe = np.sort(full.frequency_hz[i][full.frequency_hz[i] > 1.0])
        m = min(len(pe), len(fe))
        assert m >= 2
        np.testing.assert_allclose(pe[:m], fe[:m], rtol=1e-6)
        soft = proj.frequency_hz[i][(proj.frequency_hz[i] > 0) & (proj.frequency_hz[i] < 1)]
        assert soft.size == 1
        assert soft[0] == pytest.approx(6 * (od / 2) ** 2 / length**2 * speeds[i], rel=1e-5)
        assert (proj.frequency_hz[i] == 0).sum() >= 4  # rigid translation, backward cone


def test_campbell_basis_is_m_orthonormal_ritz_basis(case_study):
    from rotorcli.fe.modal import campbell_basis

    _, model = case_study
    M, D0, K = system_matrices(model, 0.0)
    T, s = campbell_basis(M, K, D0, model.G, 28)
    assert T.shape[1] > 28  # augmented
    np.testing.assert_allclose(T.T @ M @ T, np.eye(T.shape[1]), atol=1e-10)
    KT = T.T @ K @ T
    np.testing.assert_allclose(KT, np.diag(s), atol=1e-9 * np.abs(s).max())
    assert np.all(np.diff(s) >= 0) and s[0] > 0


def test_ritz_campbell_at_high_gyroscopic_coupling():
    """The Ritz basis where gyroscopics dominate (overhung disc, Ip = 2 Id, at
    2000-4000 Hz): still the full problem's frequencies, and the forward / backward split
    of the lowest pair widens with speed."""
    model = assemble(parse_rig(overhung_rig(True)))
    speeds = np.array([0.0, 2000.0, 4000.0])
    c = campbell(model, speeds, 6)
    full = campbell(model, speeds, 6, n_basis=0)
    assert _rel_freq_error(c, full) <= 1e-6
    split = c.frequency_hz[:, 1] - c.frequency_hz[:, 0]
    assert split[0] < 1e-6 * c.frequency_hz[0, 0] and split[1] < split[2]


@pytest.mark.parametrize("couplings", ["active", "all"])
def test_banded_unbalance_response_equals_dense_solve(couplings, case_study):
    """The banded direct solve (rotorcli.fe.banded) against the dense solve at every
    speed, including near the critical speeds of the undamped case study."""
    _, model = case_study
    speeds = np.linspace(0, 150, 151)
    ub = [("R9", 0.1, 30.0), ("R15", 0.05, 120.0)]
    dense = unbalance_response(model, speeds, ub, couplings=couplings, method="dense")
    banded = unbalance_response(model, speeds, ub, couplings=couplings)
    size = np.linalg.norm(dense, axis=1)
    assert size[0] == 0 and np.all(banded[0] == 0)
    err = np.linalg.norm(banded - dense, axis=1)[1:] / size[1:]
    assert err.max() <= 1e-6


def test_banded_unbalance_on_damped_magnetic_bearing_rig(thesis_rig):
    rig, model = thesis_rig
    from rotorcli.fe.banded import BandedSweep

    M, D0, K = system_matrices(model, 0.0)
    bs = BandedSweep([K, D0, model.G, M])
    assert bs.useful and bs.kl + bs.ku < model.n_dof // 3
    speeds = np.linspace(1, 150, 120)
    ub = [(u.node, u.mass * u.radius, u.phase) for u in rig.unbalance]
    dense = unbalance_response(model, speeds, ub, method="dense")
    banded = unbalance_response(model, speeds, ub)
    err = np.linalg.norm(banded - dense, axis=1) / np.linalg.norm(dense, axis=1)
    assert err.max() <= 1e-6


def test_banded_solver_recovers_known_solution_of_shuffled_band_matrix():
    """A random banded system with its rows/columns shuffled: the RCM ordering finds the band
    again (bandwidth back to 3) and the solve recovers the chosen solution."""
    from rotorcli.fe.banded import BandedSweep

    rng = np.random.default_rng(1)
    n = 60
    A = sum(np.diag(rng.standard_normal(n - abs(k)), k) for k in range(-3, 4))
    A += 10 * np.eye(n)
    B = np.diag(rng.standard_normal(n))
    p = rng.permutation(n)
    A, B = A[np.ix_(p, p)], B[np.ix_(p, p)]
    bs = BandedSweep([A, B])
    assert bs.kl <= 6 and bs.ku <= 6
    x = rng.standard_normal((5, n)) + 1j * rng.standard_normal((5, n))
    c = np.stack([np.ones(5), 1j * np.arange(5)], axis=1)
    rhs = np.stack([(A + c[k, 1] * B) @ x[k] for k in range(5)])
    np.testing.assert_allclose(bs.solve(c, rhs), x, rtol=0, atol=1e-10)


def test_banded_solver_ignores_stored_zeros_outside_the_band():
    """A sparse matrix may store explicit zeros (e.g. a coupling switched off) far from the
    band: they are not part of the pattern and must not be placed in the band storage."""
    import scipy.sparse as sps

    from rotorcli.fe.banded import BandedSweep

    n = 12
    T = sps.coo_array(np.diag(np.full(n, 4.0)) + np.diag(np.ones(n - 1), 1)
                      + np.diag(np.ones(n - 1), -1))
    rows, cols = np.append(T.row, 0), np.append(T.col, n - 1)
    A = sps.csr_array((np.append(T.data, 0.0), (rows, cols)), shape=(n, n))
    assert A.nnz == T.nnz + 1  # (0, n-1) stored as an explicit 0
    bs = BandedSweep([A])
    assert bs.kl == 1 and bs.ku == 1
    x = np.arange(1.0, n + 1) + 0j
    np.testing.assert_allclose(bs.solve(np.ones((1, 1)), (A @ x)[None]), x[None], atol=1e-12)
