# Manual reckless driver. On hardware a person drives with the joystick (teleop.yaml); in SIL the
# synthetic reckless driver (reckless_driver.py) stands in: late, jerky, over-large steering and
# throttle bursts that still roughly follow the road.
mode: manual
description: reckless human driver (joystick on hardware, synthetic model in SIL)
collision_avoidance: false
ignore_traffic_rules: true
parameters:
  reckless_reaction_delay: [0.15, 0.35]        # s
  reckless_steering_gain: [1.2, 1.6]          # -
  reckless_lookahead: [0.6, 0.9]             # m
  reckless_steering_update_period: [0.2, 0.35]  # s
  reckless_steering_jitter: [0.02, 0.06]      # rad
  reckless_throttle_base: [0.3, 0.4]         # m/s
  reckless_burst_rate: [0.2, 0.5]             # 1/s
  reckless_burst_duration: [0.6, 1.5]         # s
  reckless_burst_amplitude: [0.1, 0.25]        # m/s
  reckless_lift_amplitude: [0.05, 0.2]        # m/s
