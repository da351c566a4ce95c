# Thesis Section 3.2: the worked example of a hollow steel rotor with a concentric,
# non-rotating steel secondary shaft running through it (Figure 3.5, Tables 3.1-3.3,
# Figures 3.7-3.10). All values SI.
#
# What the thesis states: rotor OD 0.3 m, ID 0.25 m, 20 elements, rolling bearings 1e9 N/m
# with negligible damping; secondary shaft 22 elements, pinned supports 1e9 N/m; both steel
# (E = 2.1e11 Pa, 7850 kg/m^3, Euler-Bernoulli, no rotary inertia); discs of Table 3.1; a
# 30 kg magnetic bearing on the shaft; a 5e7 N/m coupling at mid-span when active; 1 kg
# unbalance at 0.1 m at node 9 of 21.
#
# What had to be inferred (Figure 3.5 is lost), and how:
# - Rotor length 3.0 m: the analytical pinned-pinned first mode of Table 3.2, 88 Hz, of eq.
#   3.23 for this tube gives L = 3.00 m. The FE model with 1e9 N/m bearings at the ends then
#   gives 85.4 / 310.3 / 590.4 Hz against the table's 85 / 310 / 590.
# - Shaft length 3.3 m and diameter 65.4 mm (solid): 22 elements of the rotor's element
#   length 0.15 m, i.e. one element beyond each rotor end, centred (z0 = -0.15 m); the
#   diameter then follows from Table 3.2's 12 Hz shaft mode (analytic 12.2 Hz); FE gives
#   12.2 / 48.8 / 109.7 Hz against 12 / 49 / 109. Mid-span is R11 (rotor) and S12 (shaft).
# - Disc positions: an exhaustive search over the rotor's inner nodes, discs in order
#   D1, D2, D3 along the rotor, for the best match to Table 3.3's rotor row (62/234/465 Hz).
#   Best: D1 at R5, D2 at R12, D3 at R15 (z = 0.6, 1.65, 2.1 m), giving 62.2 / 234.3 /
#   464.7 Hz. The solution is not unique: other placements are within 1% too. Disc inertias
#   are those of uniform annular discs of Table 3.1's diameter and thickness on the 0.3 m
#   tube (bore 0.3 m).
#
# Caution on Table 3.3's shaft row (12 / 49 / 105 Hz): a 30 kg bearing at mid-span of this
# pinned shaft gives 9.4 / 48.8 / 91.7 Hz, and so would any pinned steel shaft whose bare
# first mode is 12.2 Hz. The table's row is reproduced by a bearing mass of about 3-4 kg
# (2.7 kg in least squares, 4.3 kg for exactly 105 Hz), not 30 kg. This config keeps the
# stated 30 kg rather than bending the geometry; `rotor build` reports the frequencies it
# gives and tests/test_thesis_tables.py checks both statements.
name: case_study
reference: thesis_ch3         # the thesis Section 3.2 example: Tables 3.2, 3.3 beside this run
description: Thesis Section 3.2 example, hollow rotor with concentric secondary shaft
materials:
  steel: {E: 2.1e+11, density: 7850}
members:
  - name: rotor
    rotating: true
    material: steel
    node_prefix: R
    elements:
      - {length: 0.15, od: 0.3, id: 0.25, repeat: 20}
  - name: shaft
    material: steel
    node_prefix: S
    z0: -0.15
    elements:
      - {length: 0.15, od: 0.0654, id: 0, repeat: 22}
discs:
  - {name: D1, node: R5, mass: 75, diameter: 0.7, thickness: 0.12, bore: 0.3}
  - {name: D2, node: R12, mass: 100, diameter: 0.8, thickness: 0.10, bore: 0.3}
  - {name: D3, node: R15, mass: 150, diameter: 0.9, thickness: 0.15, bore: 0.3}
  - {name: bearing_mass, node: S12, mass: 30}
supports:
  - {name: bearing_1, node: R1, k: 1.0e+9}
  - {name: bearing_2, node: R21, k: 1.0e+9}
  - {name: pin_1, node: S1, k: 1.0e+9}
  - {name: pin_2, node: S23, k: 1.0e+9}
couplings:
  # the magnetic coupling under spring-like control (eq. 3.19), off for Tables 3.2/3.3
  - {name: midspan, nodes: [R11, S12], k: 5.0e+7, active: false}
speed_range: {min: 0, max: 150}
unbalance:
  - {node: R9, mass: 1.0, radius: 0.1, phase: 0}
analysis:
  n_modes: 12
  campbell_speeds: 61
  response_speeds: 1000
  sv_points: 500
  sv_max_hz: 150
  sv_speed: 62
  shape_speed: 62               # Figures 3.9, 3.10
