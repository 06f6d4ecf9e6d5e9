# Beyond the thesis: a 10° straight climb, the slope-aware estimator beside the thesis' flat one.
name: incline-climb
description: >
  The Table 5.2 rover climbs a 10° incline (uphill = +x) on the MuJoCo twin with the thesis
  optimum and box friction: 5 s at rest, then the speed rises (0.1 m/s² for 10 s, held, 0.05 m/s²
  for 10 s, held). Gravity along the slope (m gu sin 10° = 238 N) must be carried by the wheels.
  Variants: `attitude` (the default slope-aware estimator: the measured roll/pitch put gravity
  along the body axes into (5.14) and (5.15)) and `flat` (the thesis' level-ground estimates).
  All six wheels touch at their mid-plane (`wheel_contact: centre`, the thesis' thin rigid
  wheel; docs/results.md says why).
rover:
  set: thesis-ch5
plant: mujoco
terrain:
  kind: incline
  incline_deg: 10.0
  incline_heading_deg: 0.0
  cone: box
  wheel_contact: centre
trajectory:
  speed_segments:
    - {kind: hold, duration_s: 5.0}
    - {kind: const_accel, duration_s: 10.0, accel_mps2: 0.1}
    - {kind: hold, duration_s: 5.0}
    - {kind: const_accel, duration_s: 10.0, accel_mps2: 0.05}
    - {kind: hold, duration_s: 10.0}
controller:
  tracking: pid
  distribution: optimal
  inputs: 7
  estimator: attitude
sim:
  duration_s: 40.0
  dt_s: 0.002
  control_rate_hz: 100.0
  seed: 0
output:
  decimation: 2
  settle_s: 5.0
variants:
  attitude:
    controller: {estimator: attitude}
  flat:
    controller: {estimator: thesis-flat}
