# Thesis Chapter 6 test rig (Sections 4.1-4.2, 6.1-6.2; Figure 6.1, Tables 6.1-6.3): a
# multi-section hollow rotor on two rolling-element bearings, with a cantilevered,
# non-rotating secondary shaft inserted into each hollow end carrying an internal-stator
# magnetic bearing. All values SI.
#
# What the thesis fixes: 13 rotor nodes symmetric about R7, rolling bearings at R1/R13;
# two 6-node secondary shafts clamped at S1 and S3 (lateral + torsional stiffness, stiffer
# in torsion than the rotor supports); internal sensor at R3/S5, bearing force at R4/S6;
# discs at S6 (bearing and ancillaries), R5 (closed tube end), R7 (turbine) (Table 6.1);
# overall length <= 1.5 m, tube inner diameter >= 80 mm, 5 mm tube wall (Section 4.2.1),
# a thin solid steel centre section; 2 x 4 x (13 + 2 x 6) = 200 states (Section 6.2); bias
# 3 A, gap 0.7 mm, touchdown clearance 0.4 mm (Sections 4.2.3, 6.5.1).
#
# What was chosen, and how (Figure 6.1's dimensions are lost): the tube is ID 80 mm, OD 90
# mm, 0.35 m long each side; the solid centre is 4 x 0.06 m. Then two least-squares fits,
# each of two unknowns to two targets, with everything else fixed at plausible values:
# - secondary shaft: solid diameter 28.8 mm and overhang length (clamp S3 to tip S6: 0.34 m)
#   for Table 6.2's first and second modes, taken at the middle of their x/y/end spread
#   (116 Hz of 103-129, 783 Hz of 760-805), with clamp stiffness 1e8 N/m lateral and 2e5
#   N m/rad torsional and 0.4 kg of bearing, sensors and touchdown disc at S6;
# - rotor: centre diameter 24.5 mm and turbine mass 1.0 kg for Table 6.2's 46.8 / 366 Hz,
#   with rolling bearings of 2e8 N/m and 0.4 kg closed tube ends at R5/R9.
# The nominal rig is symmetric end to end and in x/y; the x/y and end differences of Table
# 6.2 belong to the "real" rig (configs/thesis_rig_truth.yaml) and to identification.
# Magnetic bearings: coil turns and pole area (120 turns, 0.866 cm^2, i.e. N^2 Ag mu0 =
# 1.57e-6 N m^2/A^2) chosen so that the 3 A bias lowers the rotor mode of the coupled system
# by the ratio Table 6.3 measured (47.7 -> 44.1 Hz, x 0.925); eq. 5.12 then gives
# Ky = -4.1e4 N/m and Ki = 9.6 N/A per axis. With that one number fixed, the model's trend
# at the other bias currents follows: x 0.969 / 0.847 / 0.708 at 2 / 4 / 5 A against the
# table's 0.985 / 0.860 / 0.727.
name: thesis_rig
reference: thesis_ch6         # the thesis rig: its report rows show Tables 6.2-7.3 beside this run
description: Chapter 6 test rig, nominal model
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
