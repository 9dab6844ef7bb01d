# Steering bias: a constant offset on the controller's steering output (a mis-trimmed servo, a bent
# tie rod). An unseen variant of the control failure for the test split: its mode (class label) is
# periodic, its profile name lets an evaluation report it in a column of its own. The closed loop
# compensates most of it, so the car drives with a steady lateral offset to the left instead of
# weaving. No periodic steering or speed noise.
mode: periodic
description: constant steering offset on the controller output (unseen control failure variant)
collision_avoidance: false
ignore_traffic_rules: true
# Severity s (0 subtle .. 1 gross) drawn per run; the full scale by default (this profile is new, no
# earlier data to reproduce); a generator passes its test range explicitly.
severity: [0.0, 1.0]
parameters:
  desired_speed: [0.27, 0.33]    # m/s
  steering_gain: [0.9, 1.1]      # -
  lookahead_time: [0.6, 1.0]     # s
  speed_kp: [0.4, 0.6]           # (m/s)/(m/s)
  speed_ki: [0.2, 0.4]           # (m/s)/m
  # rad, + = left: 0.02 (~1 deg, about a servo's trim error; the car drives < 1 cm left of its
  # nominal track) .. 0.12 (~7 deg; ~4 cm left, measured in the 40 s SIL drive of the unit tests)
  steering_bias: {subtle: 0.02, gross: 0.12}
  steering_amplitude: 0.0        # rad, no periodic weave
  speed_noise_low: 0.0           # m/s, no held speed noise
  speed_noise_high: 0.0          # m/s
