# Random periodic control failure (paper, Failure Modes): noise on the controller output,
#   steering += A_delta sin(2 pi t / T_delta), speed += A_v ~ U[a, b] held for T_v.
mode: periodic
description: periodic steering noise and held random speed noise on the controller output
collision_avoidance: false       # the paper switches these off for failing cars
ignore_traffic_rules: true
# Severity s (0 subtle .. 1 gross) drawn per run from this range; the scaled parameters below take
# subtle + s * (gross - subtle). [0.4, 0.8] gives exactly the ranges the validation table was
# generated with (A_delta 0.15-0.25 rad, a -0.08..-0.12, b 0.15-0.22 m/s).
severity: [0.4, 0.8]
parameters:
  desired_speed: [0.27, 0.33]    # m/s
  steering_gain: [0.9, 1.1]      # -
  lookahead_time: [0.6, 1.0]     # s
  speed_kp: [0.4, 0.6]           # (m/s)/(m/s)
  speed_ki: [0.2, 0.4]           # (m/s)/m
  # rad, A_delta: 0.05 (~3 deg, meant to be barely visible) .. 0.30 (~17 deg, 70 % of the 0.42 rad
  # steering limit: a wide slalom)
  steering_amplitude: {subtle: 0.05, gross: 0.30}
  steering_period: [3.0, 5.0]    # s, T_delta (shorter periods are filtered out by the steering lag: hardly any periodic motion)
  # m/s, a and b of the held speed noise A_v ~ U[a, b] on the 0.3 m/s cruise: U[-0.04, 0.08]
  # (-13 %..+27 %) .. U[-0.14, 0.255] (-47 %..+85 %: the car nearly halves or doubles its speed)
  speed_noise_low: {subtle: -0.04, gross: -0.14}
  speed_noise_high: {subtle: 0.08, gross: 0.255}
  speed_hold: [1.5, 2.5]         # s, T_v
