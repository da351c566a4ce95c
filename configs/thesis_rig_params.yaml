# Parameters identified on the thesis rig (Section 6.3): magnetic-bearing negative stiffness
# and current gain, rotor and secondary-shaft damping, rolling-element bearing lateral
# stiffness, secondary-shaft clamp lateral and torsional stiffness; per axis (x, y) and per
# end, so that Table 6.2's x/y and end-to-end differences can be reached. 23 factors on the
# nominal quantities of configs/thesis_rig.yaml (value = factor x nominal). Schema:
# docs/params.md. kn and ki are per axis: both follow from the axis's own
# bearing constant k0 (eq. 5.12), so a per-end ki cannot follow an axis whose k0 differs
# (with ki per end the fit stalls at 3x NRMSE reduction on a rig whose k0 differ by axis).
# Factors these records cannot determine (the rolling bearings' lateral stiffness; of each
# clamp's lateral / torsional pair, |r| ~ 0.999, the less sensitive one) are fixed after
# the first time stage and reported as not identifiable.
stage_width: 0.2          # +-20 % about the previous values per stage (Section 6.3)
widen_factor: 2.0         # a factor that ended on a stage bound and may widen: +-40 % next
max_extra_stages: 0        # (an extra time stage here gains nothing: cost 1.824e-3 both)
freeze_unidentifiable: true
basis_max_hz: 2500
frequency: {f_min_hz: 5, f_max_hz: 450, segment_s: 0.5, phase_weight: 0.3}
# time-domain stages only: on this rig both frequency stages (bearings and supports, then
# all factors) raise the time-domain error (6.41 -> 11.9 and 10.3: the nominal model lacks
# the external sensor gains and the amplifier lag that the FRF fit then absorbs in the
# bearing factors) and were rejected every time, so they cost 3 s and changed nothing
stages:
  - {domain: time}
  - {domain: time}
parameters:
  - {name: kn_x1, kind: bearing_kn, axes: [x1]}
  - {name: kn_y1, kind: bearing_kn, axes: [y1]}
  - {name: kn_x2, kind: bearing_kn, axes: [x2]}
  - {name: kn_y2, kind: bearing_kn, axes: [y2]}
  - {name: ki_x1, kind: bearing_ki, axes: [x1]}
  - {name: ki_y1, kind: bearing_ki, axes: [y1]}
  - {name: ki_x2, kind: bearing_ki, axes: [x2]}
  - {name: ki_y2, kind: bearing_ki, axes: [y2]}
  - {name: rotor_damping, kind: member_damping, member: rotor}
  - {name: shaft_1_damping, kind: member_damping, member: shaft_1}
  - {name: shaft_2_damping, kind: member_damping, member: shaft_2, }
  - {name: rolling_bearing_1_x, kind: support_lateral, supports: [rolling_bearing_1], planes: [x]}
  - {name: rolling_bearing_1_y, kind: support_lateral, supports: [rolling_bearing_1], planes: [y]}
  - {name: rolling_bearing_2_x, kind: support_lateral, supports: [rolling_bearing_2], planes: [x]}
  - {name: rolling_bearing_2_y, kind: support_lateral, supports: [rolling_bearing_2], planes: [y]}
  - {name: clamp_1_x, kind: support_lateral, supports: [clamp_1a, clamp_1b], planes: [x]}
  - {name: clamp_1_y, kind: support_lateral, supports: [clamp_1a, clamp_1b], planes: [y]}
  - {name: clamp_2_x, kind: support_lateral, supports: [clamp_2a, clamp_2b], planes: [x]}
  - {name: clamp_2_y, kind: support_lateral, supports: [clamp_2a, clamp_2b], planes: [y]}
  - {name: clamp_1_torsional_x, kind: support_rotational, supports: [clamp_1a, clamp_1b], planes: [x]}
  - {name: clamp_1_torsional_y, kind: support_rotational, supports: [clamp_1a, clamp_1b], planes: [y]}
  - {name: clamp_2_torsional_x, kind: support_rotational, supports: [clamp_2a, clamp_2b], planes: [x]}
  - {name: clamp_2_torsional_y, kind: support_rotational, supports: [clamp_2a, clamp_2b], planes: [y]}
