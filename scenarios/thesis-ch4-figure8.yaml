# Thesis §4.5: robust optimal output tracking (OPID vs ORS) on the ideal plant, Table 4.1.
name: thesis-ch4-figure8
description: >
  §4.5.1: figure-eight path while accelerating at 0.18 m/s² for 100 s, steering commands at
  10 s and 40 s, initial output error [0, 0.5] m, all Ch. 4 uncertainties (moving payload,
  unbalanced port-centre wheel, 140 N rear lateral friction). OPID (v_eq only) against ORS
  (v_eq + boundary-layer switching, kappa 0.55). Thesis result: max error about 0.2 m (OPID)
  and 0.02 m (ORS) over 1.2 km. The steering amplitude is not printed; 0.0465 rad gives a
  21.5 m radius, one full loop between the two commands (docs/scenarios.md).
rover:
  set: thesis-ch4
plant: ideal
trajectory:
  speed_segments:
    - {kind: const_accel, duration_s: 100.0, accel_mps2: 0.18}
  steer_segments:
    - {kind: trapezoid, t_start_s: 10.0, rise_s: 1.0, hold_s: 0.0, fall_s: 1.0, angle_rad: 0.0465}
    - {kind: trapezoid, t_start_s: 40.0, rise_s: 1.0, hold_s: 0.0, fall_s: 1.0, angle_rad: -0.093}
  initial_error_m: [0.0, 0.5]
controller:
  tracking: ors
  distribution: pinv
  inputs: 8            # Ch. 4 actuates both steering joints (3.35)
disturbances:
  payload: true
  unbalanced_wheel: true
  rear_lateral: {mode: force, force_N: 140.0}
sim:
  duration_s: 115.0    # about 1.2 km of travel
  dt_s: 0.005
  control_rate_hz: 200.0
  seed: 0
  max_error_m: 10.0
output:
  recording: true
  decimation: 2
  settle_s: 10.0       # tf of Table 4.1
variants:
  opid:
    controller: {tracking: opid}
  ors:
    controller: {tracking: ors}
