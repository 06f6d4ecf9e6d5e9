# Estimation-error and traction distribution of thesis case 1 over a population of rovers (issue 11).
#   python -m sil.cli sweep sweeps/case1-montecarlo.yaml --out runs/sweep-case1-montecarlo
name: case1-montecarlo
description: >
  Thesis Ch. 5 case study 1 on the MuJoCo twin, Pinv against the thesis optimum, over 50
  Monte Carlo draws of the rover and its sensors (the same 50 draws for both variants). Drawn:
  total chassis mass mr (chassis plus payload), CoM height zcm above the axle plane, CoM
  fore-aft offset xcm (where the payload sits), wheel-rate and accelerometer noise, and the
  noise seed. The twin has no separate payload body, so the payload is its mass (in mr) and
  its placement (in xcm). Controller and twin share these parameters (the controller knows
  the rover it drives); the sensor noise is what it does not know. SHORTENED: sim.duration_s
  is 30 s instead of the scenario's 90 s, i.e. the growing acceleration/deceleration phase
  (the Pinv front wheels slip at about 24 s in the thesis) without the turn at 40 s, so that
  the 100 runs fit a shared 2-core machine.
scenario: ../scenarios/thesis-ch5-case1.yaml
variants: [pinv, optimal]
random:
  rover.inertia.mr: {dist: normal, mean: 620.0, std: 30.0, low: 540.0, high: 700.0}     # [kg]
  rover.geometry.zcm: {dist: normal, mean: 0.1, std: 0.05, low: 0.0, high: 0.3}         # [m]
  rover.geometry.xcm: {dist: uniform, low: -0.05, high: 0.15}                           # [m]
  sensing.noise.wheel_rate_radps: {dist: uniform, low: 0.0, high: 0.02}                 # [rad/s]
  sensing.noise.accel_mps2: {dist: uniform, low: 0.0, high: 0.05}                       # [m/s^2]
  sim.seed: {dist: integers, low: 0, high: 2147483648}
samples: 50
seed: 0
set:
  sim.duration_s: 30.0
metrics:
  - estimation.normal.rel_rmse
  - estimation.longitudinal.rel_rmse
  - traction.utilization_peak
  - traction.slip_events.count
  - tracking.output_error_max_m
