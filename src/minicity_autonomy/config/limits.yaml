# Physical limits of a MiniCity 1/10-scale car (Ackermann steering). Every command that reaches the
# motor driver is clamped to these, whatever its source (autonomy, safety, teleop, noisy driver).
max_steering_angle: 0.42     # rad, |front wheel angle| the steering servo can reach (default 0.42)
max_steering_rate: 3.2       # rad/s, servo slew rate used by rate limiting (default 3.2, as the vehicle model)
max_speed: 1.5               # m/s, forward speed limit (default 1.5; nominal driving is 0.3)
min_speed: -0.5              # m/s, reverse speed limit, negative = backwards (default -0.5)
max_acceleration: 2.0        # m/s^2, speed-up rate the motor can deliver (default 2.0)
max_deceleration: 3.0        # m/s^2, braking rate, positive number (default 3.0)
