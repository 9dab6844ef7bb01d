# Lane detector of a MiniCity car (minicity_autonomy.lane_detection.LaneDetector).
profile: minicity                 # colour profile name in config/lane_profiles/ or a yaml path (default minicity)
camera_intrinsics: ""             # camera_info yaml path; "" = minicity_common config/camera/front_camera.yaml
camera_extrinsics: ""             # mount yaml path (x, y, z m; roll, pitch, yaw rad in base_link); "" = front_camera_mount.yaml
lane_width: 0.37                  # m, ego lane width used when only one boundary is seen (default 0.37)
lateral_offset_m: 0.0             # m, failure hook: shift of each outer line, + = left (default 0.0 = off; lane_shift mode sets it)
min_confidence: 0.3               # unitless, detections below this count as "no lane" for the planner (default 0.3)
