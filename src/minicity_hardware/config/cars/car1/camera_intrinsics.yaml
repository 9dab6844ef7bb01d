# Intrinsics of car1's forward camera in the camera_calibration / camera_info yaml format. Until car1 is
# calibrated (README "On the real MiniCity", step 5) these are the nominal values of the simulator
# (minicity_common config/camera/front_camera.yaml); `cameracalibrator.py` output replaces this file.
image_width: 640        # px, image width (default 640)
image_height: 480       # px, image height (default 480)
camera_name: front_camera
camera_matrix:          # px, K = [fx 0 cx; 0 fy cy; 0 0 1]; fx=fy=380 -> ~88 deg horizontal FOV
  rows: 3
  cols: 3
  data: [330.0, 0.0, 320.0, 0.0, 330.0, 240.0, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:  # unitless plumb_bob k1 k2 p1 p2 k3 (default all 0: rectified/pinhole)
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:   # unitless, R (identity for a monocular camera)
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:      # px, P = [K | 0] for a monocular camera
  rows: 3
  cols: 4
  data: [330.0, 0.0, 320.0, 0.0, 0.0, 330.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
