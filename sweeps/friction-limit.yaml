# Traction limit against ground friction, per allocator (issue 11).
#   python -m sil.cli sweep sweeps/friction-limit.yaml --out runs/sweep-friction-limit
name: friction-limit
description: >
  accel-ramp (constant jerk 0.1 m/s^3 on flat ground, MuJoCo twin, box cone) at a uniform
  ground friction mu = 0.2 ... 1.0 for the allocators pinv, optimal, minimax and bounded (60 N m).
  The controller is told the ground's friction (rover.friction.mu_long zipped with
  terrain.friction.mu_long). The metric is the forward acceleration reached before the first
  slip event, and the same in units of mu g (g = rover.inertia.gu = 1.632 m/s^2, lunar).
  Changed from the scenario file: the ramp is extended from 1.3 to 1.8 m/s^2 (72 steps of
  0.025 m/s^2 every 0.25 s, sim.duration_s 18.5) so that mu g = 1.632 m/s^2 at mu = 1.0 is
  inside the ramp.
scenario: ../scenarios/accel-ramp.yaml
variants: [pinv, optimal, minimax, bounded]
zip:
  - terrain.friction.mu_long: [0.2, 0.4, 0.6, 0.8, 1.0]
    rover.friction.mu_long:
      - [0.2, 0.2, 0.2, 0.2, 0.2, 0.2]
      - [0.4, 0.4, 0.4, 0.4, 0.4, 0.4]
      - [0.6, 0.6, 0.6, 0.6, 0.6, 0.6]
      - [0.8, 0.8, 0.8, 0.8, 0.8, 0.8]
      - [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
seed: 0
set:
  sim.duration_s: 18.5
  trajectory.speed_segments:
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
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.325}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.350}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.375}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.400}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.425}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.450}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.475}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.500}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.525}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.550}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.575}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.600}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.625}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.650}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.675}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.700}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.725}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.750}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.775}
      - {kind: const_accel, duration_s: 0.25, accel_mps2: 1.800}
metrics: [traction.max_accel_before_slip_mps2, traction.first_slip_t_s, tracking.output_error_max_m]
derived:
  traction_limit_mu_g: {metric: traction.max_accel_before_slip_mps2, per_axis: terrain.friction.mu_long, scale: 1.632, unit: "mu g"}
