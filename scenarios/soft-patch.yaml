# A loose patch across the path in rigid ground (issue 20): rigid box-friction ground (the rover
# set's μ) with a 4 m strip of loose lunar simulant (ROBOMECH J. 2020 Table 3: n 1.1, kc 1 kN/m^2.1,
# kφ 500 kN/m^3.1, c 762 Pa, φ 22.3°) across x = 4 ... 8 m. Pinv against the thesis optimum.
name: soft-patch
description: >
  Rigid ground with a strip of loose lunar simulant across the path at x = 4 ... 8 m; the rover
  accelerates to 0.4 m/s and holds it, so every wheel crosses the strip (the front first).
rover:
  set: thesis-ch5
plant: mujoco
terrain:
  kind: flat
  wheel_contact: centre
  soil:
    model: bekker
    everywhere: false
    patches:
      - {x_m: [4.0, 8.0], y_m: [-3.0, 3.0], preset: lunar-simulant}
    grid: {x_m: [3.5, 8.5], y_m: [-2.0, 2.0], cell_m: 0.01}
trajectory:
  speed_segments:
    - {kind: const_accel, duration_s: 4.0, accel_mps2: 0.1}
    - {kind: hold, duration_s: 26.0}
controller:
  tracking: pid
  distribution: optimal
  inputs: 7
sim:
  duration_s: 30.0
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
