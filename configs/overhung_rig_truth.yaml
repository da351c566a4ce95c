# The VIRTUAL overhung rig: a text copy of configs/overhung_rig.yaml (the nominal model) plus
# a `truth:` section (schema: rotorcli/sim/truth.py) that differs from the nominal in
# STRUCTURE, not only in parameters: the ball bearings stand on a flexible base plate (an
# extra mass-spring mode the model has no member for), the impeller adds a cross-coupled
# (circulatory) stiffness the model has no term for, the amplifier has a lag and a delay,
# the external sensor reads 1.3 / 1.25 times the displacement, the rotor has run-out, and
# the actual unbalance is in two planes instead of the declared one.
name: overhung_rig
description: single-overhung rotor, virtual rig (nominal model + truth effects)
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
truth:
  base_plate: {mass: 25, frequency_hz: 70, damping_ratio: 0.03,
               supports: [ball_bearing_1, ball_bearing_2]}
  supports:
    - {support: clamp, x: 0.85, y: 1.15}
  cross_coupling:
    - {node: R6, kxy: 2.0e+4, kyx: -2.0e+4}
  bearings:
    eccentricity: {x1: 8.0e-6, y1: -5.0e-6}
    loss_damping: 3
  amplifier: {bandwidth_hz: 2500, delay_s: 5.0e-5}
  sensors:
    internal: {noise: 0.2e-6}
    external: {noise: 0.3e-6, scale: {x1: 1.3, y1: 1.25}}
    adc_lsb: 2.0e-8
  runout:
    - {end: 1, amplitude: 6.0e-6, phase: -30}
  unbalance:
    - {node: R6, mass: 0.0015, radius: 0.06, phase: 40}
    - {node: R4, mass: 0.002, radius: 0.02, phase: 250}
  touchdown: {stiffness: 5.0e+7, damping: 800, friction: 0.1, radius: 0.03}
