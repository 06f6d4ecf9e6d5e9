# The Ch. 4 laws on the MuJoCo twin, speeds scaled so that the turns stay within friction.
name: thesis-ch4-figure8-twin
description: >
  Same path geometry and laws as thesis-ch4-figure8, on the MuJoCo twin (box friction cone,
  Table 4.1 rover with the Table 5.1 springs). The printed 0.18 m/s² for 100 s reaches 18 m/s,
  a lateral acceleration of 15 m/s² on the 21.5 m circle, far beyond mu_lat g = 2 m/s². The
  acceleration is scaled by 1/6 (0.03 m/s², 3 m/s after 100 s, 0.42 m/s² lateral at the end),
  so that the lateral demand stays below about a fifth of the friction limit and the tracking
  errors come from the laws, not from sliding. The inertial uncertainties (payload, unbalanced
  wheel) exist only in the ideal plant; the rear lateral friction acts as contact friction of
  the rear wheels (mu_lat 0.35: 141 N of sliding friction at the rear static load of 2 x 202 N, the Table 4.1 value of 140 N).
rover:
  set: thesis-ch4
plant: mujoco
terrain:
  kind: flat
  cone: box
trajectory:
  speed_segments:
    - {kind: const_accel, duration_s: 100.0, accel_mps2: 0.03}
  steer_segments:
    - {kind: trapezoid, t_start_s: 10.0, rise_s: 1.0, hold_s: 0.0, fall_s: 1.0, angle_rad: 0.0465}
    - {kind: trapezoid, t_start_s: 40.0, rise_s: 1.0, hold_s: 0.0, fall_s: 1.0, angle_rad: -0.093}
  initial_error_m: [0.0, 0.5]
controller:
  tracking: ors
  distribution: pinv
  inputs: 8
disturbances:
  rear_lateral: {mode: friction, mu_lat: 0.35}
sim:
  duration_s: 115.0
  dt_s: 0.002
  control_rate_hz: 250.0
  seed: 0
output:
  decimation: 5
  settle_s: 10.0
variants:
  opid:
    controller: {tracking: opid}
  ors:
    controller: {tracking: ors}
