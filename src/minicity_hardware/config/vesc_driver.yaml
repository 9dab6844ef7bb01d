# VESC motor controller driver (minicity_hardware.vesc.VescParams). The car's calibration
# (config/cars/<car>/vesc.yaml) is loaded over this file by car.launch.
port: /dev/vesc              # serial device; udev rule in README gives the VESC this stable name (default /dev/vesc)
baud: 115200                 # bit/s (default 115200; USB VESCs ignore it)
# What the commanded speed becomes (default speed): speed = COMM_SET_RPM of the calibrated ERPM (the VESC's
# speed loop); duty = COMM_SET_DUTY of ERPM / erpm_per_duty within +-max_duty (open loop); current =
# COMM_SET_CURRENT of speed_to_current_gain * speed within +-max_current (torque). In duty and current a zero
# command brakes with brake_current, and telemetry ERPM beyond erpm_min..erpm_max gives zero current.
control_mode: speed          # speed | duty | current, as above (default speed)
brake_current: 20.0          # A, brake current on timeout, shutdown (and zero commands in duty/current mode) (default 20.0)
command_timeout: 0.2         # s, no command for this long -> brake + centred servo; at most 0.25 (default 0.2)
rate: 50.0                   # Hz, command and telemetry period (default 50; >= 2/command_timeout)
firmware_timeout: 1.0        # s, no COMM_FW_VERSION reply this long after opening the port -> ERROR, no telemetry (default 1.0)
reconnect_interval: 0.5      # s, between re-open attempts after a serial error (default 0.5)
odom_frame: odom             # frame of the wheel odometry (default odom)
base_frame: base_link        # child frame of the wheel odometry (default base_link)
command_source: ""           # caller id whose commands are obeyed; car_hardware.launch: /<car>/command_mux; "" = any (default "")
