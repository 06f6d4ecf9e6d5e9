# Rough-terrain behaviour over 20 procedural heightfields (issue 11).
#   python -m sil.cli sweep sweeps/terrain-seeds.yaml --out runs/sweep-terrain-seeds
name: terrain-seeds
description: >
  The rough-terrain scenario (8 cm peak-to-peak procedural heightfield, a mu 0.3 patch at
  x = 8..12 m, a slow turn at 20 s) on 20 heightfields: terrain.heightfield.seed is drawn
  (integers in [0, 10^6)), the same 20 for Pinv and the thesis optimum. The controller's
  models assume flat ground and the rover set's friction. SHORTENED: sim.duration_s is 25 s
  instead of 40 s (through the patch, which the rover crosses at about 13-17 s, and the turn),
  so that the 40 runs fit a shared 2-core machine.
scenario: ../scenarios/rough-terrain.yaml
variants: [pinv, optimal]
random:
  terrain.heightfield.seed: {dist: integers, low: 0, high: 1000000}
samples: 20
seed: 0
set:
  sim.duration_s: 25.0
metrics:
  - estimation.normal.rel_rmse
  - traction.utilization_peak
  - traction.slip_events.count
  - tracking.output_error_max_m
