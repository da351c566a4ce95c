# The thesis rig's H-infinity weights (controller 2 of the thesis, Table 7.3, eq. 7.12-7.13),
# passed explicitly by pipelines/thesis_rig.mk; other rigs get weights derived from their
# plant (rotorcli.control.weights.plant_weights).
# H-infinity "controller 2" of the thesis (Section 7.2.3, Figure 7.6, Table 7.3, eq. 7.12-7.13).
# Every weight is a SISO transfer function in s (rad/s), applied identically to each of the
# four bearing axes (x1, y1, x2, y2). A weight is one of
#   {gain: k}                              a constant
#   {num: [b_m, ..., b_0], den: [a_n, ..., a_0]}   polynomials in s, highest power first
#   {sum: [w, w, ...]}                     the sum of weights
#   {inverse_of: w}                        1 / w (w must be biproper with minimum-phase zeros)
# Signals (SI): d1 unbalance force on the rotor at each bearing axis (N per unit d1),
# d2 sensor noise (m per unit d2), u control current (A), relative and absolute displacement
# in m.
kind: hinf
weights:
  # W_UNBAL = 1e-4 s^2 / (s/100 + 1)^2 : expected unbalance force, ~ speed^2 (Table 7.3)
  unbalance: {num: [1.0e-4, 0, 0], den: [1.0e-4, 2.0e-2, 1]}
  # W_NOISE = 1/(s + 1e5) + 1e-5 : 10 um of noise plus 10 um of run-out offset (Table 7.3)
  noise:
    sum:
      - {num: [1], den: [1, 1.0e+5]}
      - {gain: 1.0e-5}
  # W_SENS = 3.7e3 1/m : reciprocal of the permitted relative motion (Table 7.3)
  sensor: {gain: 3.7e+3}
  # W_ROTOR = 1 / target, target = 1.73e-7 (s + 900)/(s + 60) m/N (eq. 7.12)
  rotor:
    inverse_of: {num: [1.73e-7, 1.557e-4], den: [1, 60]}
  # W_ACT = 100 (s + 7)/(s + 7000) 1/A : penalises large and fast current demands (Table 7.3)
  actuator: {num: [100, 700], den: [1, 7000]}
post:
  # keep the controller's dynamics below this, |pole| in rad/s (MATLAB freqsep, Section 7.2.3)
  freqsep_rad_s: 1.0e+4
  # multiply the whole controller by 0.7 (s + 50)/(s + 80) (eq. 7.13); null to skip
  highpass: {num: [0.7, 35.0], den: [1, 80]}
