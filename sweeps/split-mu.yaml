# Split friction: the port wheels' mu from 0.15 to 0.6 (starboard 0.6), allocators x controller.friction.
#   python -m sil.cli sweep sweeps/split-mu.yaml --out runs/sweep-split-mu
name: split-mu
description: >
  scenarios/split-mu.yaml (0.40 m/s² straight then a turn, MuJoCo twin) with the port wheels on
  mu 0.15, 0.3, 0.45, 0.6; the optimum and minimax with the friction nominal,
  estimated (mu_hat) and true (oracle), and pinv. The controller's rover set keeps 0.6.
scenario: ../scenarios/split-mu.yaml
variants: [nominal, estimated, oracle, pinv, minimax-nominal, minimax-estimated, minimax-oracle]
grid:
  terrain.friction.mu_long:
    - [0.15, 0.6, 0.15, 0.6, 0.15, 0.6]
    - [0.3, 0.6, 0.3, 0.6, 0.3, 0.6]
    - [0.45, 0.6, 0.45, 0.6, 0.45, 0.6]
    - [0.6, 0.6, 0.6, 0.6, 0.6, 0.6]
seed: 0
metrics: [traction.first_slip_t_s, traction.utilization_peak, tracking.output_error_max_after_settle_m,
          adaptive.friction.utilization_long_peak_after_learning]
