# Calibration of car1's drive train (written by `minicity calibrate`, see README "On the real MiniCity").
# erpm = speed_to_erpm_gain * speed + speed_to_erpm_offset; servo = steering_angle_to_servo_gain * angle + offset.
car: car1                             # car name (namespace, mocap rigid body)
speed_to_erpm_gain: 4614.0            # ERPM per m/s (default 4614: F1TENTH 1/10 car, 3.5 T motor)
speed_to_erpm_offset: 0.0             # ERPM at 0 m/s (default 0.0)
steering_angle_to_servo_gain: -1.2135 # servo units per rad, negative = servo mounted reversed (default -1.2135)
steering_angle_to_servo_offset: 0.5304  # servo position that drives straight (default 0.5304)
servo_min: 0.15                       # servo units, mechanical end stop (default 0.15)
servo_max: 0.85                       # servo units, mechanical end stop (default 0.85)
erpm_min: -10000.0                    # ERPM, reverse limit (default -10000, about -2.2 m/s)
erpm_max: 10000.0                     # ERPM, forward limit (default 10000, about 2.2 m/s; limits.yaml caps speed lower)
wheelbase: 0.33                       # m, axle distance for wheel odometry (default 0.33)
