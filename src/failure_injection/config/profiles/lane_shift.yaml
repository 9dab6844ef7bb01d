# Lane detection offset failure: each outer detected lane line shifted laterally by s_bar
# (lane_offset, + = left), so the planner's centreline shifts by about s_bar/2. Non-catastrophic:
# with the 0.36 m MiniCity lane the car stays on the road.
mode: lane_shift
description: outer lane lines shifted by s_bar; the planned centreline moves by ~s_bar/2
collision_avoidance: false
ignore_traffic_rules: true
# Severity s (0 subtle .. 1 gross) drawn per run; [0.4, 0.8] gives exactly the validation table's
# lane_offset range 0.08-0.15 m.
severity: [0.4, 0.8]
parameters:
  desired_speed: [0.27, 0.33]    # m/s
  steering_gain: [0.9, 1.1]      # -
  lookahead_time: [0.6, 1.0]     # s
  speed_kp: [0.4, 0.6]           # (m/s)/(m/s)
  speed_ki: [0.2, 0.4]           # (m/s)/m
  # m, s_bar: 0.01 (centreline 5 mm off, well inside the nominal tracking error of up to ~4 cm) ..
  # 0.185 (centreline ~9 cm off, a quarter of the 0.36 m lane)
  lane_offset: {subtle: 0.01, gross: 0.185}
