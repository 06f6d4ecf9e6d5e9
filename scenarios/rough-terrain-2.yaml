# The second heightfield of the estimation verdict (docs/results.md): rough-terrain with a new seed
# and 1.5x the amplitude.
name: rough-terrain-2
description: >
  As rough-terrain, on a second seeded heightfield (seed 7, 12 cm peak to peak: 1.5x). The seed
  was chosen to show an effect: it is the first seed after 1 whose path band (|y| < 1.2 m)
  crosses a bump of more than 2 cm peak to peak within its first 20 m (seeds 2, 3 leave the path
  flat; 4, 5 meet bumps only beyond x = 20 m). Seeded procedural heightfield (0.25 m cells, flat 2 m disc at the start) on
  the MuJoCo twin, with a low-friction patch (mu 0.3 long and lateral) across the path at
  x = 8..12 m. Gentle acceleration to 1 m/s and a slow turn at 20 s. The controller's models
  assume flat ground and the rover set's friction, so the estimates and the distribution are
  tested against terrain they do not know. Variants: Pinv and the thesis optimum.
rover:
  set: thesis-ch5
plant: mujoco
terrain:
  kind: heightfield
  heightfield:
    seed: 7
    size_m: 80.0
    cell_m: 0.25
    amplitude_m: 0.12
    flat_radius_m: 2.0
  cone: box
  patches:
    - {x_m: [8.0, 12.0], y_m: [-20.0, 20.0], mu_long: 0.3, mu_lat: 0.3}
trajectory:
  speed_segments:
    - {kind: const_accel, duration_s: 10.0, accel_mps2: 0.1}
  steer_segments:
    - {kind: trapezoid, t_start_s: 20.0, rise_s: 1.0, hold_s: 0.0, fall_s: 1.0, angle_rad: 0.05}
controller:
  tracking: pid
  distribution: optimal
  inputs: 7
sim:
  duration_s: 40.0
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
