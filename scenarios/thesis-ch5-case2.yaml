# Thesis §5.7, case study 2: Table 5.3 (total CoM at the body origin), friction (5.79), upsilon 1.
name: thesis-ch5-case2
description: >
  Fig. 5.21 is not printed as numbers, only as "more intense acceleration commands". Rebuilt
  (docs/scenarios.md): the (5.77) shape with g = 0.075 m/s² (Pinv's front wheels cross
  mu_long = 0.9 near the 24 s acceleration peak, not at 17 s), the later accelerations scaled by
  the friction ratio 0.9/0.6 = 1.5, and a sharper steering command (0.12 rad, body-origin radius
  L/tan(0.12) + c = 8.84 m) that puts the rover near the verge of lateral traction loss at the top
  speed: at 3.975 m/s (75 s) the whole lateral force m v²/R = 1501 N is 91% of what the centre
  axle can carry (mu_lat 3.6 x 457 N), the axle on which the Pinv split puts it. The first rebuild
  (0.145 rad, R 7.40 m: 1793 N, 109%) is beyond what the rigid rover transmits with either split:
  both leave the path near 75 s (docs/scenarios.md). Wheel motors limited to 100 N m, above any torque a wheel can
  transmit (0.9 x 480 N x 0.2 m = 86 N m). Thesis: the optimum saves the longitudinal traction at
  24 s and the lateral traction at 75 s.
rover:
  set: thesis-ch5-case2
plant: mujoco
terrain:
  kind: flat
  cone: box
  # The thesis models a thin rigid wheel: each wheel's load acts on its mid-plane. MuJoCo's
  # rigid cylinders touch at one rim or the other instead (in the turn the load sits 0.075 m off
  # the mid-plane and jumps between rims), which no planar estimator can see; the rim-contact
  # figures (`--set terrain.wheel_contact=steered`) are kept beside these in docs/results.md.
  wheel_contact: centre
trajectory:
  speed_segments:
    - {kind: sin2_speed, duration_s: 30.0, gain_mps_per_s: 0.075, period_s: 7.5}
    - {kind: const_accel, duration_s: 8.0, accel_mps2: 0.45}
    - {kind: hold, duration_s: 17.0}
    - {kind: const_accel, duration_s: 5.0, accel_mps2: -0.075}
    - {kind: hold, duration_s: 5.0}
    - {kind: const_accel, duration_s: 10.0, accel_mps2: 0.075}
  steer_segments:
    - {kind: trapezoid, t_start_s: 40.0, rise_s: 0.5, hold_s: 0.0, fall_s: 0.5, angle_rad: 0.12}
controller:
  tracking: pid
  distribution: optimal
  inputs: 7
  torque_limit_Nm: 100.0   # wheel motors' peak torque (saturation + anti-windup); binds only after traction is lost
sim:
  duration_s: 90.0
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
