# Case 1's speed profile (thesis §5.6-5.7) on lunar-nominal soil instead of rigid box-friction
# ground (issue 20); Pinv against the thesis optimum. Straight: case 1's steering at 40 s is left
# out, and the run ends after case 1's 17 s hold (t = 55 s), the constant-speed stretch where the
# multi-pass effect (centre and rear wheels in the front wheels' ruts) is measured.
# The controller is told nothing about soil (its estimators and allocator assume Coulomb friction).
name: lunar-soil-straight
description: >
  Case 1's speed profile, straight, on Wong's lunar soil estimate (lunar-nominal: n 1, kc 1.4 kN/m²,
  kφ 820 kN/m³, c 0.17 kPa, φ 35°, K 1.78 cm). Ruts: the centre and rear wheels roll in the front
  wheels' tracks (same half track c).
rover:
  set: thesis-ch5
plant: mujoco
terrain:
  kind: flat
  wheel_contact: centre
  soil:
    model: bekker
    preset: lunar-nominal
    grid: {x_m: [-6.0, 70.0], y_m: [-2.0, 2.0], cell_m: 0.01}
trajectory:
  speed_segments:
    - {kind: sin2_speed, duration_s: 30.0, gain_mps_per_s: 0.065, period_s: 7.5}
    - {kind: const_accel, duration_s: 8.0, accel_mps2: 0.3}
    - {kind: hold, duration_s: 17.0}
controller:
  tracking: pid
  distribution: optimal
  inputs: 7
sim:
  duration_s: 55.0
  dt_s: 0.002
  control_rate_hz: 100.0
  seed: 0
output:
  decimation: 2
  settle_s: 5.0
variants:
  pinv:
    controller: {distribution: pinv}
  optimal:
    controller: {distribution: optimal}
