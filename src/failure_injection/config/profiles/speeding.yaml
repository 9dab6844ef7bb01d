# Speeding driver: desired speed 0.3 -> 0.5 m/s; steering unaffected. Oscillation and turn
# overshoot come from the car's dynamics, not from added noise.
mode: speeding
description: planner desired speed raised to ~0.5 m/s
collision_avoidance: false
ignore_traffic_rules: true
parameters:
  desired_speed: [0.47, 0.53]    # m/s
  steering_gain: [0.9, 1.1]      # -
  lookahead_time: [0.6, 1.0]     # s
  speed_kp: [0.4, 0.6]           # (m/s)/(m/s)
  speed_ki: [0.2, 0.4]           # (m/s)/m
