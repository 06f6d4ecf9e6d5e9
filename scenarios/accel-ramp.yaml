# Largest acceleration each allocator sustains before the first slip, on a straight line.
name: accel-ramp
description: >
  A slow constant-jerk acceleration ramp on flat ground (jerk 0.1 m/s³: the acceleration rises
  by 0.025 m/s² every 0.25 s from 0 to 1.3 m/s², beyond mu_long g = 0.98 m/s²; rovertrac.trajectory
  has no jerk segment, so the ramp is a staircase of const_accel steps). traction.max_accel_before_slip_mps2
  in summary.json is the measured forward acceleration reached before the first slip event.
  Reference (measured on a twin of this geometry, docs/results.md): equal torques first slip a
  front wheel at about 0.67 mu g, a split by static loads at about 0.77 mu g, a split by the
  true instantaneous normal loads near 1.0 mu g. One variant per allocator.
rover:
  set: thesis-ch5
plant: mujoco
terrain:
  kind: flat
  cone: box
trajectory:
  speed_segments:
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.025}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.050}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.075}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.100}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.125}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.150}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.175}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.200}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.225}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.250}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.275}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.300}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.325}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.350}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.375}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.400}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.425}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.450}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.475}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.500}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.525}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.550}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.575}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.600}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.625}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.650}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.675}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.700}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.725}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.750}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.775}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.800}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.825}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.850}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.875}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.900}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.925}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.950}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 0.975}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.000}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.025}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.050}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.075}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.100}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.125}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.150}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.175}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.200}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.225}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.250}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.275}
    - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.300}
controller:
  tracking: pid
  distribution: pinv
  inputs: 7
sim:
  duration_s: 13.0
  dt_s: 0.002
  control_rate_hz: 100.0
  seed: 0
output:
  decimation: 1
  settle_s: 2.0
  slip_threshold_mps: 0.02
  slip_min_duration_s: 0.05
variants:
  pinv:
    controller: {distribution: pinv}
  optimal:
    controller: {distribution: optimal}
  ratio-nlp:
    controller: {distribution: ratio-nlp}
  minimax:
    controller: {distribution: minimax}
  bounded:
    controller: {distribution: bounded, torque_limit_Nm: 60.0}
