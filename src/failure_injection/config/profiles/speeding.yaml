# Speeding driver: desired speed 0.3 -> 0.5 m/s; steering unaffected. Oscillation and turn
# overshoot come from the car's dynamics, not from added noise.
mode: speeding
description: planner desired speed raised to ~0.5 m/s
collision_avoidance: false
ignore_traffic_rules: true
# Severity s (0 subtle .. 1 gross) drawn per run; [0.48, 0.72] gives exactly the validation table's
# desired_speed range 0.47-0.53 m/s.
severity: [0.48, 0.72]
parameters:
  # m/s: 0.35 (1.17 x the nominal 0.3 m/s, just above the nominal draws 0.27-0.33) .. 0.60 (2 x
  # nominal: wide turn overshoot)
  desired_speed: {subtle: 0.35, gross: 0.60}
  steering_gain: [0.9, 1.1]      # -
  lookahead_time: [0.6, 1.0]     # s
  speed_kp: [0.4, 0.6]           # (m/s)/(m/s)
  speed_ki: [0.2, 0.4]           # (m/s)/m
