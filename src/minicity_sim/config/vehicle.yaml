# Kinematic bicycle model of a 1/10-scale MiniCity car (minicity_sim.vehicle.VehicleParams).
# The pose reference point is the centre of the rear axle. Units: m, rad, s (REP-103).
wheelbase: 0.33            # m, rear to front axle (default 0.33)
max_steer: 0.42            # rad, steering angle limit, both sides (default 0.42)
max_steer_rate: 3.2        # rad/s, steering servo slew limit (default 3.2)
max_speed: 1.5             # m/s, forward speed limit (default 1.5)
max_reverse_speed: 0.5     # m/s, reverse speed limit (default 0.5)
max_accel: 2.0             # m/s^2, acceleration limit (default 2.0)
max_decel: 3.0             # m/s^2, braking limit (default 3.0)
command_delay: 0.15        # s, transport delay command -> actuator: ROS hop + servo PWM frame +
                           # ESC (default 0.15); with it a lookahead controller tuned for 0.3 m/s
                           # oscillates and overshoots turns visibly at 0.5 m/s (test_vehicle)
speed_tau: 0.3             # s, first-order time constant of the speed loop (default 0.3)
steer_tau: 0.12            # s, first-order time constant of the steering servo (default 0.12)
integration_dt: 0.01       # s, internal integration step, <= 0.01 (100 Hz or faster) (default 0.01)
length: 0.50               # m, footprint length (default 0.50)
width: 0.25                # m, footprint width (default 0.25)
rear_overhang: 0.085       # m, footprint behind the rear axle (default 0.085: centred on the wheelbase)
