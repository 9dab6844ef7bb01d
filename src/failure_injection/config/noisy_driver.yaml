# Periodic control failure (paper, "Random Periodic Control Failure"): noise added to the
# controller OUTPUT (steering angle, speed), never to the motor current.
#   steering += steering_amplitude * sin(2*pi*t/steering_period + steering_phase)
#   speed    += A_v, A_v ~ U[speed_noise_low, speed_noise_high], redrawn every speed_hold seconds
# Defaults make the car visibly weave (about +-0.2 rad, one swing every 3 s at 0.3 m/s) and surge.
steering_amplitude: 0.2      # rad, A_delta (default 0.2; range used by profiles 0.15-0.25)
steering_period: 3.0         # s, T_delta (default 3.0; the periodic profile draws 3-5)
steering_phase: null         # rad, phase of the sine; null = drawn uniformly in [0, 2*pi) from the seed
speed_noise_low: -0.1        # m/s, a, lower bound of A_v (default -0.1)
speed_noise_high: 0.2        # m/s, b, upper bound of A_v (default 0.2)
speed_hold: 2.0              # s, T_v, how long each A_v is held (default 2.0)
steering_noise_std: 0.0      # rad, extra white steering noise per command (default 0; nominal profile uses ~0.01)
speed_noise_std: 0.0         # m/s, extra white speed noise per command (default 0)
