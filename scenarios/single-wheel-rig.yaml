# The single-wheel terramechanics rig (docs/scenarios.md, "Single-wheel rig"): one rover wheel
# (r 0.2 m, b 0.15 m) on lunar-nominal soil, loaded through a free vertical slide with the rover's
# mean static wheel load on the Moon (840 kg x 1.632 m/s² / 6 = 228.5 N), carried forward at
# 0.1 m/s and spun at the rate that holds 20 % slip. summary.json -> rig: the means over the
# steady window. sweeps/single-wheel-slip.yaml runs it over slips and loads.
name: single-wheel-rig
description: >
  One wheel of the rover on lunar-nominal soil at a held slip and vertical load: sinkage,
  drawbar pull and resisting torque, the quantities of a terramechanics single-wheel test.
rover:
  set: thesis-ch5
plant: mujoco
terrain:
  kind: flat
  soil:
    model: bekker
    preset: lunar-nominal
    grid: {x_m: [-1.0, 3.0], y_m: [-0.5, 0.5], cell_m: 0.01}
rig:
  speed_mps: 0.1
  load_N: 228.5
  slip: 0.2
  ramp_s: 1.0
  settle_s: 1.0
  # steady_from_s: the means are over the second half of the run by default (here 4 ... 8 s)
sim:
  duration_s: 8.0
  dt_s: 0.002
  control_rate_hz: 100.0
output:
  decimation: 5
variants:
  slip:
    rig: {slip: 0.2}
  torque:  # the same wheel driven by a constant torque (about the torque of 20 % slip) instead
    rig: {slip: null, torque_Nm: 18.0}
