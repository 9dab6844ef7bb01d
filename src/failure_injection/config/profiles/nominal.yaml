# Nominal driving: the autonomy stack as designed. Runs still differ (domain randomization):
# desired speed, controller gains and a little actuation noise are drawn per run.
# Values: [low, high] = uniform draw per run, a single number = fixed. Units in profiles.PARAMETERS.
mode: nominal
description: nominal autonomous driving with randomized speed, gains and actuation jitter
collision_avoidance: true        # keep distance to perceived cars ahead
ignore_traffic_rules: false      # stop at stop lines, obey the intersection
parameters:
  desired_speed: [0.27, 0.33]    # m/s
  steering_gain: [0.9, 1.1]      # -
  lookahead_time: [0.6, 1.0]     # s
  speed_kp: [0.4, 0.6]           # (m/s)/(m/s)
  speed_ki: [0.2, 0.4]           # (m/s)/m
  steering_noise_std: [0.0, 0.015]  # rad
  speed_noise_std: [0.0, 0.01]   # m/s
