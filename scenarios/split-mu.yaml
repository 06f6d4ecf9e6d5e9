# Split friction (beyond the thesis): the port wheels FL CL RL on mu 0.3, the starboard wheels on
# the nominal 0.6; the controller's rover set keeps the nominal 0.6 everywhere. A straight, then a
# turn. Variants: the thesis optimum with the nominal friction (today), with the online
# estimates mu_hat, and with the true friction (an oracle); pinv for reference (rovertrac.adaptive).
name: split-mu
description: >
  Straight: 0.40 m/s² for 5 s, which asks for 55 % of what the ground can carry (the friction
  potential sum(mu_i N_i) / m = (3 x 0.3 + 3 x 0.6)/6 x 840 kg x 1.632 m/s² / 840 kg = 0.734 m/s²
  at the static loads, Table 5.2), then the speed held; a 0.08 rad trapezoidal steering command at
  9 s (a turn at 2 m/s) held to the end. PID (Table 5.1 gains), MuJoCo twin, box friction, contacts
  on the wheel mid-plane (the thesis' thin wheel).
rover:
  set: thesis-ch5
plant: mujoco
terrain:
  kind: flat
  cone: box
  wheel_contact: centre   # set explicitly: the thesis' thin wheel (the default may change)
  friction:
    mu_long: [0.3, 0.6, 0.3, 0.6, 0.3, 0.6]   # FL FR CL CR RL RR: port on 0.3
trajectory:
  speed_segments:
    - {kind: const_accel, duration_s: 5.0, accel_mps2: 0.40}
    - {kind: hold, duration_s: 15.0}
  steer_segments:
    - {kind: trapezoid, t_start_s: 9.0, rise_s: 0.5, hold_s: 0.0, fall_s: 0.5, angle_rad: 0.08}
controller:
  tracking: pid
  distribution: optimal
  inputs: 7
  friction: nominal
sim:
  duration_s: 20.0
  dt_s: 0.002
  control_rate_hz: 100.0
  seed: 0
output:
  decimation: 2
  settle_s: 5.0
variants:
  nominal:
    controller: {friction: nominal}
  estimated:
    controller: {friction: estimated}
  oracle:
    controller: {friction: "true"}
  pinv:
    controller: {distribution: pinv}
  minimax-nominal:
    controller: {distribution: minimax, friction: nominal}
  minimax-estimated:
    controller: {distribution: minimax, friction: estimated}
  minimax-oracle:
    controller: {distribution: minimax, friction: "true"}
