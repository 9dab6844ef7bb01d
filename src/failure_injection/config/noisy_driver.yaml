# Noisy driver node (nodes/noisy_driver): wraps the controller output with the periodic control
# failure's noise when the car's failure_status asks for it; pass-through otherwise.
seed: 0                          # -, rng seed of the noise phase and held speed draws (default 0; car.launch sets $(arg seed))
allow_failure_injection: true    # bool, false: failure_status is ignored, no noise ever (default true; car.launch: $(arg sim) or allow_failure_injection)
failure_manager: failure_manager # node name (relative to the car's namespace) whose failure_status is accepted; others are logged and ignored (default failure_manager)
# Periodic control failure (paper, "Random Periodic Control Failure"): noise added to the
# controller OUTPUT (steering angle, speed), never to the motor current; the profile's drawn values
# replace these defaults.
#   steering += steering_bias + steering_amplitude * sin(2*pi*t/steering_period + steering_phase)
#   speed    += A_v, A_v ~ U[speed_noise_low, speed_noise_high], redrawn every speed_hold seconds
# Defaults make the car visibly weave (about +-0.2 rad, one swing every 3 s at 0.3 m/s) and surge.
noise:
  steering_amplitude: 0.2      # rad, A_delta (default 0.2; range used by profiles 0.15-0.25)
  steering_period: 3.0         # s, T_delta (default 3.0; the periodic profile draws 3-5)
  # steering_phase: (rad) phase of the sine; not set (default) = drawn uniformly in [0, 2*pi) from the seed
  speed_noise_low: -0.1        # m/s, a, lower bound of A_v (default -0.1)
  speed_noise_high: 0.2        # m/s, b, upper bound of A_v (default 0.2)
  speed_hold: 2.0              # s, T_v, how long each A_v is held (default 2.0)
  steering_noise_std: 0.0      # rad, extra white steering noise per command (default 0; nominal profile uses ~0.01)
  speed_noise_std: 0.0         # m/s, extra white speed noise per command (default 0)
  steering_bias: 0.0           # rad, constant steering offset, + = left (default 0; the steering_bias profile draws 0.02-0.12)
