# Joystick teleop (sensor_msgs/Joy -> steering angle, speed) for the manual reckless driver, in the
# style of joy_teleop / racecar teleop configs. Axis/button indices follow the joy driver's layout
# (defaults: Logitech F710 / Xbox pad in XInput mode).
deadman_buttons: [4]         # button indices; teleop commands only while ALL of these are held (LB)
axis_mappings:
  - axis: 1                  # left stick vertical: forward is +1
    target: drive.speed      # m/s
    scale: 0.8               # m/s at full deflection (default 0.8)
    offset: 0.0              # m/s added after scaling
  - axis: 3                  # right stick horizontal: left is +1 (REP-103: + steering = left)
    target: drive.steering_angle   # rad
    scale: 0.42              # rad at full deflection (default 0.42, the car's steering limit)
    offset: 0.0              # rad
deadzone: 0.05               # |axis| below this counts as 0 (stick drift), unitless
