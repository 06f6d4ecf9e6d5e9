# Wheel faults on case 1: each wheel x each fault kind x fault tolerance (known) on / off.
#   python -m sil.cli sweep sweeps/wheel-faults.yaml --out runs/sweep-wheel-faults
name: wheel-faults
description: >
  scenarios/wheel-fault.yaml (case 1, the thesis optimum, MuJoCo twin) with one wheel's motor
  dead, locked or limited to 3 N m from 30 s, shortened to 45 s (the 0.3 m/s² phase and the turn
  at 40 s); the controller told of the fault (known) or not (ignored).
scenario: ../scenarios/wheel-fault.yaml
variants: [tolerant, ignored]
grid:
  disturbances.faults:
    - [{wheel: FL, kind: dead, from_s: 30.0}]
    - [{wheel: FR, kind: dead, from_s: 30.0}]
    - [{wheel: CL, kind: dead, from_s: 30.0}]
    - [{wheel: CR, kind: dead, from_s: 30.0}]
    - [{wheel: RL, kind: dead, from_s: 30.0}]
    - [{wheel: RR, kind: dead, from_s: 30.0}]
    - [{wheel: FL, kind: locked, from_s: 30.0}]
    - [{wheel: FR, kind: locked, from_s: 30.0}]
    - [{wheel: CL, kind: locked, from_s: 30.0}]
    - [{wheel: CR, kind: locked, from_s: 30.0}]
    - [{wheel: RL, kind: locked, from_s: 30.0}]
    - [{wheel: RR, kind: locked, from_s: 30.0}]
    - [{wheel: FL, kind: torque_limit, from_s: 30.0, value: 3.0}]
    - [{wheel: FR, kind: torque_limit, from_s: 30.0, value: 3.0}]
    - [{wheel: CL, kind: torque_limit, from_s: 30.0, value: 3.0}]
    - [{wheel: CR, kind: torque_limit, from_s: 30.0, value: 3.0}]
    - [{wheel: RL, kind: torque_limit, from_s: 30.0, value: 3.0}]
    - [{wheel: RR, kind: torque_limit, from_s: 30.0, value: 3.0}]
seed: 0
set:
  sim.duration_s: 45.0
metrics: [adaptive.after_fault.output_error_max_m, adaptive.after_fault.slip_events_healthy_wheels,
          traction.first_slip_t_s, adaptive.status.friction_steps]
