# A 15° climb on lunar-nominal soil (issue 20). On this soil the peak drawbar pull over load of a
# wheel at the rover's mean static load is about 0.28 (rovertrac.terramechanics.peak_tractive_ratio),
# and the slope alone asks tan 15° = 0.27 of every wheel: the climb sits at the soil's limit on purpose.
# Pinv against the thesis optimum; the controller's estimates are slope-aware (attitude) but know no soil.
name: soil-climb
description: >
  15° uphill on lunar-nominal soil at 0.1 m/s, at the limit of what this soil gives: the slope
  asks DP/W = tan 15° = 0.27 of the wheels, the soil's peak is about 0.28 at the mean load.
rover:
  set: thesis-ch5
plant: mujoco
terrain:
  kind: incline
  incline_deg: 15.0
  wheel_contact: centre
  soil:
    model: bekker
    preset: lunar-nominal
    grid: {x_m: [-6.0, 6.0], y_m: [-2.0, 2.0], cell_m: 0.01}
trajectory:
  speed_segments:
    - {kind: const_accel, duration_s: 2.0, accel_mps2: 0.05}
    - {kind: hold, duration_s: 18.0}
controller:
  tracking: pid
  distribution: optimal
  inputs: 7
sim:
  duration_s: 20.0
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
