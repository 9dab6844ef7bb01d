# Random periodic control failure (paper, Failure Modes): noise on the controller output,
#   steering += A_delta sin(2 pi t / T_delta), speed += A_v ~ U[a, b] held for T_v.
mode: periodic
description: periodic steering noise and held random speed noise on the controller output
collision_avoidance: false       # the paper switches these off for failing cars
ignore_traffic_rules: true
parameters:
  desired_speed: [0.27, 0.33]    # m/s
  steering_gain: [0.9, 1.1]      # -
  lookahead_time: [0.6, 1.0]     # s
  speed_kp: [0.4, 0.6]           # (m/s)/(m/s)
  speed_ki: [0.2, 0.4]           # (m/s)/m
  steering_amplitude: [0.15, 0.25]  # rad, A_delta
  steering_period: [3.0, 5.0]    # s, T_delta (shorter periods are filtered out by the steering lag: hardly any periodic motion)
  speed_noise_low: [-0.12, -0.08]   # m/s, a
  speed_noise_high: [0.15, 0.22]    # m/s, b
  speed_hold: [1.5, 2.5]         # s, T_v
