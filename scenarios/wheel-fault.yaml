# Thesis §5.6-5.7, case study 1 with a failed wheel motor (beyond the thesis): FL dies at 30 s
# (the start of the 0.3 m/s² phase); variants locked and torque_limit, each with the fault
# tolerance known / ignored / detected (rovertrac.adaptive, docs/results.md).
name: wheel-fault
description: >
  Case 1 (Fig. 5.6 trajectory, Table 5.2, the thesis optimum, PID, MuJoCo twin, contacts on the
  wheel mid-plane) with the FL motor dead from 30 s, when the 0.3 m/s² phase begins (the rover is
  at rest there: the rebuilt (5.77) profile returns to 0 at 30 s); a turn follows at 40 s.
  Variants: locked and torque_limit (3 N m) instead of dead; the controller told of the fault
  (tolerant: controller.faults known), not (ignored), or by its detector (detected).
rover:
  set: thesis-ch5
plant: mujoco
terrain:
  kind: flat
  cone: box            # the thesis' "Coulomb Scaled Box" tyre model (§5.5)
  # The thesis models a thin rigid wheel: each wheel's load acts on its mid-plane. MuJoCo's
  # rigid cylinders touch at one rim or the other instead (in the turn the centre/rear load sits
  # 0.075 m off the mid-plane and jumps between rims at ~50 Hz), which no planar estimator can
  # see: with those rim contacts (`--set terrain.wheel_contact=steered`) case 1's estimation
  # error is 6.2 % normal / 11.2 % longitudinal, on the mid-plane 1.4 % / 0.08 % (docs/results.md).
  wheel_contact: centre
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
  tracking: pid
  distribution: optimal
  inputs: 7            # Remark 5.8: port steering only
  faults: known        # the controller is told of the fault at its time (rovertrac.adaptive)
disturbances:
  faults:
    - {wheel: FL, kind: dead, from_s: 30.0}
sim:
  duration_s: 90.0
  dt_s: 0.002
  control_rate_hz: 100.0
  seed: 0
output:
  decimation: 2
  settle_s: 5.0
variants:
  tolerant:            # the fault of disturbances.faults, known (for campaigns over the fault)
    controller: {faults: known}
  ignored:
    controller: {faults: ignored}
  dead-tolerant:
    controller: {faults: known}
  dead-ignored:
    controller: {faults: ignored}
  dead-detected:
    controller: {faults: detected}
  locked-tolerant:
    controller: {faults: known}
    disturbances: {faults: [{wheel: FL, kind: locked, from_s: 30.0}]}
  locked-ignored:
    controller: {faults: ignored}
    disturbances: {faults: [{wheel: FL, kind: locked, from_s: 30.0}]}
  locked-detected:
    controller: {faults: detected}
    disturbances: {faults: [{wheel: FL, kind: locked, from_s: 30.0}]}
  limit-tolerant:
    controller: {faults: known, distribution: bounded}
    disturbances: {faults: [{wheel: FL, kind: torque_limit, from_s: 30.0, value: 3.0}]}
  limit-ignored:
    controller: {faults: ignored}
    disturbances: {faults: [{wheel: FL, kind: torque_limit, from_s: 30.0, value: 3.0}]}
