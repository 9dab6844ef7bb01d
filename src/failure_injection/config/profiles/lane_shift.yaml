# Lane detection offset failure: each outer detected lane line shifted laterally by s_bar
# (lane_offset, + = left), so the planner's centreline shifts by about s_bar/2. Non-catastrophic:
# with the 0.36 m MiniCity lane the car stays on the road.
mode: lane_shift
description: outer lane lines shifted by s_bar; the planned centreline moves by ~s_bar/2
collision_avoidance: false
ignore_traffic_rules: true
parameters:
  desired_speed: [0.27, 0.33]    # m/s
  steering_gain: [0.9, 1.1]      # -
  lookahead_time: [0.6, 1.0]     # s
  speed_kp: [0.4, 0.6]           # (m/s)/(m/s)
  speed_ki: [0.2, 0.4]           # (m/s)/m
  lane_offset: [0.08, 0.15]      # m, s_bar
