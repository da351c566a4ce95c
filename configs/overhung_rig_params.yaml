# Parameters identified on the overhung rig (configs/overhung_rig.yaml): factors on the
# nominal quantities (value = factor x nominal). Schema: docs/params.md. The magnetic
# bearing's negative stiffness and current gain per axis, the member damping, the ball
# bearings' and the clamp's lateral stiffness per plane.
stage_width: 0.2
widen_factor: 2.0
max_extra_stages: 0
freeze_unidentifiable: true
basis_max_hz: 2500
frequency: {f_min_hz: 5, f_max_hz: 450, segment_s: 0.5, phase_weight: 0.3}
stages:
  - {domain: frequency, kinds: [bearing_kn, bearing_ki, support_lateral]}
  - {domain: frequency}
  - {domain: time}
parameters:
  - {name: kn_x1, kind: bearing_kn, axes: [x1]}
  - {name: kn_y1, kind: bearing_kn, axes: [y1]}
  - {name: ki_x1, kind: bearing_ki, axes: [x1]}
  - {name: ki_y1, kind: bearing_ki, axes: [y1]}
  - {name: rotor_damping, kind: member_damping, member: rotor}
  - {name: shaft_damping, kind: member_damping, member: shaft}
  - {name: ball_bearings_x, kind: support_lateral, supports: [ball_bearing_1, ball_bearing_2], planes: [x]}
  - {name: ball_bearings_y, kind: support_lateral, supports: [ball_bearing_1, ball_bearing_2], planes: [y]}
  - {name: clamp_x, kind: support_lateral, supports: [clamp], planes: [x]}
  - {name: clamp_y, kind: support_lateral, supports: [clamp], planes: [y]}
