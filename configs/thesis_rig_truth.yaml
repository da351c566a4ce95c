# The VIRTUAL thesis rig: a text copy of configs/thesis_rig.yaml (the nominal model) plus a
# `truth:` section (schema: rotorcli/sim/truth.py) with what the "real" rig does and the
# nominal model does not declare. `rotor measure` runs tests on it; identification and the
# later stages see only the records it writes and the nominal configs/thesis_rig.yaml.
#
# Truth effects (each also documented at its line below):
# - Table 6.2's x/y and end-to-end spread of the secondary shafts' first mode (shaft 1 x 103
#   Hz, shaft 2 x 114 Hz, both y 129 Hz, against the nominal 116 Hz) as stiffness scale
#   factors on the clamp supports per plane (lateral and rotational), each fitted to the first
#   mode of its shaft alone. The nominal clamps are already stiff, so 129 Hz needs the y-plane
#   clamps almost rigid (x 37.7); the second modes then come out at 641 / 760 / 917 Hz
#   against Table 6.2's 760 / 774 / 805 Hz (a single factor cannot fit both).
# - Table 4.5's external/internal sensor scale factors (1.6, 1.7, 1.4, 1.4) on the external
#   sensors; sensor noise; ADC quantisation; amplifier bandwidth and one-sample loop delay.
# - Undeclared: rotor run-out at both ends, magnetic-bearing eccentricity (static force
#   growing as ib^2, Section 6.3 / 6.5.1), bearing loss damping growing as ib^2 (Figure 6.12,
#   Section 6.5.1: damping rises with bias), an actual unbalance different from the declared
#   example (two planes), and a small aerodynamic side load on the turbine.
name: thesis_rig
reference: thesis_ch6         # the thesis rig: its report rows show Tables 6.2-7.3 beside this run
description: Chapter 6 test rig, virtual rig (nominal model + truth effects)
materials:
  steel: {E: 2.1e+11, density: 7850}
members:
  - name: rotor
    rotating: true
    material: steel
    node_prefix: R
    damping: {stiffness: 3.4e-5}   # about 0.5% at the 47 Hz mode
    elements:
      - {length: 0.12, od: 0.09, id: 0.08}     # R1-R2  hollow tube, end 1
      - {length: 0.12, od: 0.09, id: 0.08}     # R2-R3
      - {length: 0.07, od: 0.09, id: 0.08}     # R3-R4  sensor R3, bearing R4
      - {length: 0.04, od: 0.09, id: 0.08}     # R4-R5  closed tube end at R5
      - {length: 0.06, od: 0.0245, id: 0}      # R5-R6  thin solid centre
      - {length: 0.06, od: 0.0245, id: 0}      # R6-R7  turbine at R7
      - {length: 0.06, od: 0.0245, id: 0}      # R7-R8
      - {length: 0.06, od: 0.0245, id: 0}      # R8-R9
      - {length: 0.04, od: 0.09, id: 0.08}     # R9-R10 bearing R10
      - {length: 0.07, od: 0.09, id: 0.08}     # R10-R11 sensor R11
      - {length: 0.12, od: 0.09, id: 0.08}     # R11-R12
      - {length: 0.12, od: 0.09, id: 0.08}     # R12-R13 hollow tube, end 2
  - name: shaft_1
    material: steel
    nodes: [S1, S2, S3, S4, S5, S6]          # clamped at S1 and S3, tip S6 inside the rotor
    z0: -0.17
    damping: {stiffness: 2.7e-5}             # about 1% at the 116 Hz mode
    elements:
      - {length: 0.07, od: 0.0288}
      - {length: 0.07, od: 0.0288}
      - {length: 0.137, od: 0.0288}
      - {length: 0.133, od: 0.0288}
      - {length: 0.07, od: 0.0288}
  - name: shaft_2                            # the mirror image at end 2, listed from its tip
    material: steel
    nodes: [S12, S11, S10, S9, S8, S7]       # S7 ~ S1, ..., S12 ~ S6
    z0: 0.63
    damping: {stiffness: 2.7e-5}
    elements:
      - {length: 0.07, od: 0.0288}
      - {length: 0.133, od: 0.0288}
      - {length: 0.137, od: 0.0288}
      - {length: 0.07, od: 0.0288}
      - {length: 0.07, od: 0.0288}
discs:
  - {name: tube_end_1, node: R5, mass: 0.4, Id: 0, Ip: 0}
  - {name: tube_end_2, node: R9, mass: 0.4, Id: 0, Ip: 0}
  - {name: turbine, node: R7, mass: 1.0, diameter: 0.12, thickness: 0.03}
  - {name: bearing_1, node: S6, mass: 0.4}
  - {name: bearing_2, node: S12, mass: 0.4}
supports:
  - {name: rolling_bearing_1, node: R1, k: 2.0e+8, kr: 50}
  - {name: rolling_bearing_2, node: R13, k: 2.0e+8, kr: 50}
  - {name: clamp_1a, node: S1, k: 1.0e+8, kr: 2.0e+5}
  - {name: clamp_1b, node: S3, k: 1.0e+8, kr: 2.0e+5}
  - {name: clamp_2a, node: S7, k: 1.0e+8, kr: 2.0e+5}
  - {name: clamp_2b, node: S9, k: 1.0e+8, kr: 2.0e+5}
couplings:
  # Figure 6.10's "complete system": the bearings as a simple stiffness equal in size to the
  # bearing's negative stiffness (the thesis's guide to a feedback controller). Off by
  # default; `rotor build` evaluates the unbalance response and singular values with it on.
  - {name: control_stiffness_1, nodes: [R4, S6], k: 4.1e+4, active: false}
  - {name: control_stiffness_2, nodes: [R10, S12], k: 4.1e+4, active: false}
magnetic_bearings:
  - {name: mb_1, rotor_node: R4, shaft_node: S6, axes: [x1, y1], turns: 120, pole_area: 0.866e-4,
     gap: 0.7e-3, bias_current: 3.0, current_limit: 6.0, clearance: 0.4e-3}
  - {name: mb_2, rotor_node: R10, shaft_node: S12, axes: [x2, y2], turns: 120, pole_area: 0.866e-4,
     gap: 0.7e-3, bias_current: 3.0, current_limit: 6.0, clearance: 0.4e-3}
sensors:
  internal:
    - {name: internal_1, rotor_node: R3, shaft_node: S5, axes: [x1, y1]}
    - {name: internal_2, rotor_node: R11, shaft_node: S11, axes: [x2, y2]}
  external:
    - {name: external_1, rotor_node: R3, axes: [x1, y1]}
    - {name: external_2, rotor_node: R11, axes: [x2, y2]}
speed_range: {min: 0, max: 150}
unbalance:
  # an example: a 5 g mass at 40 mm radius in the end-1 balancing plane (Figure 6.14's trial)
  - {node: R5, mass: 0.005, radius: 0.04, phase: 0}
analysis:
  n_modes: 12
  campbell_speeds: 100
  response_speeds: 1000
  sv_points: 600
  sv_max_hz: 200
  sv_speed: 50
truth:
  # Table 6.2's x/y and end-to-end differences, as far as a bounded identification (Section
  # 6.3: +-20 % stages, factors in [0.5, 2]) can follow them from the nominal clamps: shaft 1
  # x 111.4 / y 119.8 Hz, shaft 2 x 114.2 / y 119.8 Hz. (The table's full spread, 103 / 114 /
  # 129 Hz, needs clamp factors x 0.29 and x 37.7 on these stiff clamps: no parameter
  # identification started from this nominal model reaches them, and every stage after it
  # then works on a model stuck on its bounds.)
  supports:
    - {support: clamp_1a, x: 0.6, y: 1.6}
    - {support: clamp_1b, x: 0.6, y: 1.6}
    - {support: clamp_2a, x: 0.8, y: 1.6}
    - {support: clamp_2b, x: 0.8, y: 1.6}
  bearings:
    eccentricity: {x1: 1.0e-5, y1: -6.0e-6, x2: -5.0e-6, y2: 8.0e-6}   # m, undeclared
    loss_damping: 5                # N s/m at 3 A, ~ ib^2: Figure 6.12's damping growing with bias
                                   # (30 doubled the shafts' damping and the rotor's x 4: the
                                   # model has no bearing-damping parameter to follow it)
  amplifier: {bandwidth_hz: 2000, delay_s: 1.0e-4}
  sensors:
    internal: {noise: 0.3e-6}
    external: {noise: 0.3e-6, scale: {x1: 1.6, y1: 1.7, x2: 1.4, y2: 1.4}}   # Table 4.5
    adc_lsb: 2.0e-8
  runout:                          # undeclared: seen by both sensor sets at 1x rotation
    - {end: 1, amplitude: 1.2e-5, phase: 35}
    - {end: 2, amplitude: 0.8e-5, phase: -60}
  unbalance:                       # the actual unbalance (undeclared; replaces the example)
    - {node: R5, mass: 0.004, radius: 0.04, phase: 20}
    - {node: R9, mass: 0.002, radius: 0.04, phase: 200}
  aero:                            # undeclared: side load on the turbine, 0.9 N at 150 Hz
    - {node: R7, coefficient: 4.0e-5, angle: 90}
  touchdown: {stiffness: 1.0e+8, damping: 1000, friction: 0.1, radius: 0.04}
