# Thesis Ch. 6 (§6.3): robust tracking + traction optimisation with and without the disturbance observer.
name: thesis-ch6-observer
description: >
  Table 5.2 rover and traction parameters, Table 4.1 tracking law (ORS), the Fig. 5.6
  trajectory of thesis-ch5-case1, a constant 70 N lateral friction force on the rear wheels
  (the only disturbance), observer gain Ko = 10 (6.4). With the observer the estimated rear
  force enters the tractive and normal force estimates (6.11), (6.12) and the optimum shares
  the lateral force between front and centre axles by their normal loads; without it the
  optimum acts as if there were no disturbance (Fig. 6.3). Ideal plant, as in the thesis.
rover:
  set: thesis-ch5
  control: {Ko: 10.0}
plant: ideal
trajectory:
  speed_segments:
    - {kind: sin2_speed, duration_s: 30.0, gain_mps_per_s: 0.065, period_s: 7.5}
    - {kind: const_accel, duration_s: 8.0, accel_mps2: 0.3}
    - {kind: hold, duration_s: 17.0}
    - {kind: const_accel, duration_s: 5.0, accel_mps2: -0.05}
    - {kind: hold, duration_s: 5.0}
    - {kind: const_accel, duration_s: 10.0, accel_mps2: 0.05}
  steer_segments:
    - {kind: trapezoid, t_start_s: 40.0, rise_s: 0.5, hold_s: 0.0, fall_s: 0.5, angle_rad: 0.08}
controller:
  tracking: ors
  distribution: optimal
  observer: true
  inputs: 7
disturbances:
  rear_lateral: {mode: force, force_N: 70.0}
sim:
  duration_s: 90.0
  dt_s: 0.01
  control_rate_hz: 100.0
  seed: 0
output:
  decimation: 2
  settle_s: 10.0
variants:
  observer:
    controller: {observer: true}
  no-observer:
    controller: {observer: false}
