"""The thesis's numbers: Tables 3.2, 3.3, 6.2, 6.3 and Figures 3.7, 3.8.

Tolerances are stated per check; the geometry the thesis does not give was inferred once
(see the comments in the configs) and is not tuned here.
"""

from __future__ import annotations

import numpy as np
import pytest

from rotorcli.fe.modal import coupled_modes, member_modes
from rotorcli.fe.response import max_singular_value, rms_over_nodes, unbalance_response


def first_three_distinct(freqs: np.ndarray) -> np.ndarray:
    out: list[float] = []
    for f in freqs:
        if not out or abs(f - out[-1]) > 1e-6 * f:
            out.append(f)
    return np.array(out[:3])


def bare_members(rig):
    """Table 3.2's setting: discs and the bearing mass removed."""
    from rotorcli.fe.assembly import assemble

    return assemble(rig.model_copy(update={"discs": []}))


def test_table_3_2_numerical_within_3_percent(case_study):
    """Table 3.2, numerical columns: rotor 85/310/590 Hz, shaft 12/49/109 Hz (3%)."""
    rig, _ = case_study
    model = bare_members(rig)
    rotor = first_three_distinct(member_modes(model, "rotor", 12).frequency_hz)
    shaft = first_three_distinct(member_modes(model, "shaft", 12).frequency_hz)
    np.testing.assert_allclose(rotor, [85, 310, 590], rtol=0.03)
    np.testing.assert_allclose(shaft, [12, 49, 109], rtol=0.03)


def test_table_3_2_analytical_eq_3_23(case_study):
    """Table 3.2, analytical columns (eq. 3.23, pinned ends): rotor 88/352/792, shaft
    12/49/110 Hz, for the inferred lengths 3.0 m and 3.3 m (3%)."""
    rig, _ = case_study
    E, rho = 2.1e11, 7850

    def eq_3_23(od, id_, length):
        area = np.pi / 4 * (od**2 - id_**2)
        inertia = np.pi / 64 * (od**4 - id_**4)
        return np.array([(n * np.pi) ** 2 * np.sqrt(E * inertia / (rho * area * length**4))
                         / (2 * np.pi) for n in (1, 2, 3)])

    r_el, s_el = rig.members[0].elements[0], rig.members[1].elements[0]
    np.testing.assert_allclose(eq_3_23(r_el.od, r_el.id, 3.0), [88, 352, 792], rtol=0.03)
    np.testing.assert_allclose(eq_3_23(s_el.od, s_el.id, 3.3), [12, 49, 110], rtol=0.03)


def test_table_3_3_rotor_row_within_3_percent(case_study):
    """Table 3.3, rotor with discs: 62/234/465 Hz (3%)."""
    _, model = case_study
    rotor = first_three_distinct(member_modes(model, "rotor", 12).frequency_hz)
    np.testing.assert_allclose(rotor, [62, 234, 465], rtol=0.03)


def test_table_3_3_shaft_row_is_not_consistent_with_a_30_kg_bearing(case_study):
    """Table 3.3's shaft row (12/49/105 Hz) cannot come from the stated 30 kg bearing at
    mid-span: the model gives about 9.4 / 48.8 / 91.7 Hz. A mass of a few kg reproduces the
    row within 3%. This documents the disagreement instead of bending the geometry."""
    rig, model = case_study
    shaft = first_three_distinct(member_modes(model, "shaft", 12).frequency_hz)
    assert shaft[0] == pytest.approx(9.4, abs=0.1)
    assert shaft[1] == pytest.approx(48.8, abs=0.3)  # mid-span mass: node of mode 2
    assert shaft[2] == pytest.approx(91.7, abs=0.5)
    assert not np.allclose(shaft, [12, 49, 105], rtol=0.03)

    from rotorcli.fe.assembly import assemble

    def with_mass(m):
        discs = [d if d.name != "bearing_mass" else d.model_copy(update={"mass": m})
                 for d in rig.discs]
        return first_three_distinct(
            member_modes(assemble(rig.model_copy(update={"discs": discs})), "shaft", 12)
            .frequency_hz)

    np.testing.assert_allclose(with_mass(3.5), [12, 49, 105], rtol=0.03)


def test_figure_3_8_unbalance_peak_and_coupling_benefit(case_study):
    """Figure 3.8: 1 kg at 0.1 m at node 9 of 21; RMS over rotor nodes peaks near 62-63 Hz
    (forward whirl only); with the 5e7 N/m mid-span coupling on, about an order of magnitude
    less at 62 Hz."""
    _, model = case_study
    speeds = np.linspace(40, 90, 1001)
    Q = unbalance_response(model, speeds, [("R9", 1.0 * 0.1, 0.0)], couplings="active")
    rms = rms_over_nodes(Q, model)
    peak = speeds[np.argmax(rms)]
    assert 62.0 <= peak <= 63.5
    at62 = np.array([62.0])
    off = rms_over_nodes(unbalance_response(model, at62, [("R9", 0.1, 0.0)],
                                            couplings="none"), model)[0]
    on = rms_over_nodes(unbalance_response(model, at62, [("R9", 0.1, 0.0)],
                                           couplings="all"), model)[0]
    assert off / on > 8.0, off / on


def test_figure_3_7_gyroscopic_split_near_61_and_63_hz(case_study):
    """Figure 3.7: the rotor-alone singular values show a double peak at about 61 and 63 Hz
    (backward and forward whirl) around the 62 Hz mode, at a running speed near 62 Hz."""
    _, model = case_study
    f = np.linspace(58, 66, 1601)
    sv = max_singular_value(model, f, 62.0, rotor_alone=True)
    peaks = [f[i] for i in range(1, len(f) - 1) if sv[i] > sv[i - 1] and sv[i] > sv[i + 1]]
    assert len(peaks) == 2, peaks
    assert peaks[0] == pytest.approx(61.0, abs=0.7)
    assert peaks[1] == pytest.approx(63.0, abs=0.7)


def test_thesis_rig_has_200_states(thesis_rig):
    """Section 6.2: 2 x 4 x (13 + 2 x 6) = 200 states."""
    _, model = thesis_rig
    assert 2 * model.n_dof == 200
    assert [len(m.nodes) for m in model.members] == [13, 6, 6]


def test_table_6_2_member_frequencies(thesis_rig):
    """Table 6.2: rotor 46.8/366 Hz (3%); secondary shafts first 103-129 Hz and second
    760-805 Hz (the table's x/y and end-to-end range; the nominal rig is symmetric)."""
    _, model = thesis_rig
    rotor = first_three_distinct(member_modes(model, "rotor", 8).frequency_hz)
    np.testing.assert_allclose(rotor[:2], [46.8, 366.5], rtol=0.03)
    for shaft in ("shaft_1", "shaft_2"):
        f = first_three_distinct(member_modes(model, shaft, 8).frequency_hz)
        assert 103 <= f[0] <= 129
        assert 760 <= f[1] <= 805


def test_table_6_3_bias_current_lowers_rotor_frequency(thesis_rig):
    """Table 6.3: the rotor natural frequency falls as the bias rises 0 -> 5 A (47.7, 47.0,
    44.1, 41.0, 34.7 Hz measured). The bearing constant was set from the 3 A ratio alone;
    the 2/4/5 A ratios are predictions, checked against the table within 3%."""
    _, model = thesis_rig
    kn0 = model.kn.copy()
    freqs = []
    try:
        for ib in (0.0, 2.0, 3.0, 4.0, 5.0):
            model.kn = kn0 * (ib / 3.0) ** 2
            m = coupled_modes(model, 0.0, 12)
            rotor = m.frequency_hz[m.rotor_fraction > 0.5]
            freqs.append(rotor[0])
    finally:
        model.kn = kn0
    freqs = np.array(freqs)
    assert np.all(np.diff(freqs) < 0)
    thesis = np.array([47.7, 47.0, 44.1, 41.0, 34.7])
    np.testing.assert_allclose(freqs / freqs[0], thesis / thesis[0], rtol=0.03)


def test_eq_5_12_gains_from_coil_geometry(thesis_rig):
    """eq. 5.12: Ky = -N^2 Ag mu0 ib^2 / g0^3 and Ki = N^2 Ag mu0 ib / g0^2, and both follow
    from differentiating the force law eq. 5.9 at y = 0, ic = 0."""
    rig, _ = thesis_rig
    b = rig.magnetic_bearings[0]
    mu0 = 4e-7 * np.pi
    k0 = b.turns**2 * b.pole_area * mu0
    ky, ki = b.gains()
    assert ky == pytest.approx(-k0 * 3.0**2 / 0.7e-3**3, rel=1e-12)
    assert ki == pytest.approx(k0 * 3.0 / 0.7e-3**2, rel=1e-12)

    def f59(ic, y, ib=3.0, g0=0.7e-3):  # eq. 5.9: force towards actuator 2, y towards 1
        return k0 / 4 * ((ib + ic) ** 2 / (g0 + y) ** 2 - (ib - ic) ** 2 / (g0 - y) ** 2)

    h = 1e-9
    assert (f59(0, h) - f59(0, -h)) / (2 * h) == pytest.approx(ky, rel=1e-6)
    assert (f59(1e-6, 0) - f59(-1e-6, 0)) / 2e-6 == pytest.approx(ki, rel=1e-6)
    ky5, ki5 = b.gains(5.0)
    assert ky5 == pytest.approx(ky * (5 / 3) ** 2) and ki5 == pytest.approx(ki * 5 / 3)
