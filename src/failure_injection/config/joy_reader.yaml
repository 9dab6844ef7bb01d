# joy_reader node (failure_injection.joystick.JoyReaderParams; unknown keys refused): sensor_msgs/Joy
# from the Linux joystick API when the ROS `joy` driver is not installed.
device: /dev/input/js0        # joystick-API path, an evdev path of a joystick (mapped to its js twin) or its name,
                              # e.g. "Logitech Gamepad F710"; car.launch sets it from joy_device (default /dev/input/js0)
rate: 50.0                    # Hz, Joy publishing rate (default 50)
retry: 1.0                    # s, between attempts to (re)open a missing device (default 1.0)
sysfs_dir: /sys/class/input   # where the kernel lists input devices (default /sys/class/input)
input_dir: /dev/input         # their device nodes (default /dev/input)
