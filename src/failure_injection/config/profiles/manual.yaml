# Manual reckless driver. On hardware a person drives with the joystick (teleop.yaml); in SIL the
# synthetic reckless driver (reckless_driver.py) stands in: late, jerky, over-large steering and
# throttle bursts that still roughly follow the road.
mode: manual
description: reckless human driver (joystick on hardware, synthetic model in SIL)
collision_avoidance: false
ignore_traffic_rules: true
# Severity s (0 subtle: an attentive human, a little late and jittery, rare small bursts .. 1 gross:
# the validation table's worst driver) drawn per run; [0.2, 1.0] gives exactly the validation
# table's ranges (the ones in brackets below).
severity: [0.2, 1.0]
parameters:
  reckless_reaction_delay: {subtle: 0.10, gross: 0.35}         # s [0.15, 0.35]
  reckless_steering_gain: {subtle: 1.1, gross: 1.6}            # - [1.2, 1.6], 1 = exact pure pursuit
  reckless_lookahead: {subtle: 0.975, gross: 0.6}              # m [0.6, 0.9], shorter = twitchier
  reckless_steering_update_period: {subtle: 0.1625, gross: 0.35}  # s [0.2, 0.35], stick sample-and-hold
  reckless_steering_jitter: {subtle: 0.01, gross: 0.06}        # rad [0.02, 0.06]
  reckless_throttle_base: [0.3, 0.4]                           # m/s, base speed: not a severity
  reckless_burst_rate: {subtle: 0.125, gross: 0.5}             # 1/s [0.2, 0.5]
  reckless_burst_duration: {subtle: 0.375, gross: 1.5}         # s [0.6, 1.5]
  reckless_burst_amplitude: {subtle: 0.0625, gross: 0.25}      # m/s [0.1, 0.25]
  reckless_lift_amplitude: {subtle: 0.0125, gross: 0.2}        # m/s [0.05, 0.2]
