# Lane detector node of a MiniCity car (minicity_autonomy.lane_detection.LaneDetectorNodeParams; unknown keys refused).
# The planner's own lane parameters (lane width from the map, detection_min_confidence) are in planner.yaml.
profile: minicity                 # colour profile name in config/lane_profiles/ or a yaml path (default minicity)
camera_intrinsics: ""             # camera_info yaml path; "" = minicity_common config/camera/front_camera.yaml
camera_extrinsics: ""             # mount yaml path (x, y, z m; roll, pitch, yaw rad in base_link); "" = front_camera_mount.yaml
lateral_offset_m: 0.0             # m, failure hook: shift of each outer line, + = left (default 0.0 = off; lane_shift mode sets it)
