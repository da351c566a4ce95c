# A second rig, not the thesis's: a single-overhung rotor (an impeller outboard of two
# rolling bearings) with ONE magnetic bearing, at the overhang, coupling it to ONE
# cantilevered, non-rotating secondary shaft. Only axes x1, y1. Its first coupled rotor mode
# is the overhung impeller's, far from the thesis rig's 45 Hz; `rotor build` reports it.
# Used to check that every default derives from the plant and that no thesis number leaks
# into a run that is not the thesis rig (tests/test_no_thesis_numbers.py). Geometry is made
# up; it is no reference rig, so it declares no `reference:`.
name: overhung_rig
description: single-overhung rotor, one magnetic bearing to one cantilevered shaft
materials:
  steel: {E: 2.1e+11, density: 7850}
members:
  - name: rotor
    rotating: true
    material: steel
    node_prefix: R
    damping: {stiffness: 2.0e-5}
    elements:
      - {length: 0.10, od: 0.035, id: 0, repeat: 3}       # R1-R4, rolling bearings R1, R4
      - {length: 0.10, od: 0.05, id: 0.038, repeat: 2}    # R4-R6 overhang, bearing R5
  - name: shaft
    material: steel
    nodes: [S1, S2, S3, S4]                               # clamped at S1, tip S4
    z0: 0.12
    damping: {stiffness: 3.0e-5}
    elements:
      - {length: 0.08, od: 0.022, repeat: 3}
discs:
  - {name: impeller, node: R6, mass: 4.0, diameter: 0.18, thickness: 0.025}
  - {name: bearing_stator, node: S4, mass: 0.3}
supports:
  - {name: ball_bearing_1, node: R1, k: "1.5e5 N/mm", kr: 100}
  - {name: ball_bearing_2, node: R4, k: "1.5e5 N/mm", kr: 100}
  - {name: clamp, node: S1, k: 2.0e+8, kr: 5.0e+5}
magnetic_bearings:
  - {name: mb, rotor_node: R5, shaft_node: S4, axes: [x1, y1], turns: 100,
     pole_area: 0.6e-4, gap: 0.6 mm, bias_current: 2.5, current_limit: 5, clearance: 0.3 mm}
sensors:
  internal: [{name: internal, rotor_node: R5, shaft_node: S4, axes: [x1, y1]}]
  external: [{name: external, rotor_node: R6, axes: [x1, y1]}]
speed_range: {min: 0, max: 200}
unbalance:
  - {node: R6, mass: 0.002, radius: 0.06, phase: 0}
analysis:
  n_modes: 12
  campbell_speeds: 60
  response_speeds: 400
  sv_points: 300
  sv_max_hz: 600
  sv_speed: 100
