# The single-wheel rig over slip and vertical load (issue 20): the curves of a terramechanics
# single-wheel test (drawbar pull over load, resisting torque and sinkage against slip, per load).
#   python -m sil.cli sweep sweeps/single-wheel-slip.yaml --out runs/sweep-single-wheel-slip
#   python tools/rig_figures.py runs/sweep-single-wheel-slip    # the three panels with the quadrature
name: single-wheel-slip
description: >
  scenarios/single-wheel-rig.yaml (one rover wheel on lunar-nominal, 0.1 m/s) at slips
  0.05 ... 0.6 and vertical loads 0.5, 1, 1.5 and 2 times the rover's mean static wheel load
  on the Moon (228.5 N). The means of summary.json -> rig are over the second half of each run,
  t = 3.5 ... 7 s (sim.duration_s shortened from 8 to 7 s so that the 24 runs fit a shared 2-core machine).
scenario: ../scenarios/single-wheel-rig.yaml
variants: [slip]  # the grid holds the slip; the scenario's torque variant drives at a torque instead
grid:
  rig.load_N: [114.25, 228.5, 342.75, 457.0]
  rig.slip: [0.05, 0.1, 0.2, 0.3, 0.45, 0.6]
seed: 0
set:
  sim.duration_s: 7.0
metrics:
  - rig.drawbar_pull_over_load
  - rig.torque_Nm
  - rig.sinkage_m
  - rig.slip
  - rig.load_N
