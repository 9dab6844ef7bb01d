# The SIL forward camera: front_camera.yaml (minicity_common config/camera/) binned 2x2 to 320x240,
# the resolution the lane detector works at (its profile's work_width). The simulator renders and
# publishes at this size, so nobody renders, ships and downscales four times the pixels; sil.launch's
# camera_sim and car.launch's lane detector (sim:=true) both use this file. K and P are the 640x480
# ones halved (tests/unit/test_camera.py checks it). camera_info yaml format, as front_camera.yaml.
image_width: 320        # px, image width (default 320 = 640 / 2)
image_height: 240       # px, image height (default 240 = 480 / 2)
camera_name: front_camera
camera_matrix:          # px, K = [fx 0 cx; 0 fy cy; 0 0 1], front_camera.yaml's halved
  rows: 3
  cols: 3
  data: [165.0, 0.0, 160.0, 0.0, 165.0, 120.0, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:  # unitless plumb_bob k1 k2 p1 p2 k3 (default all 0: the renderer's ideal pinhole)
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:   # unitless, R (identity for a monocular camera)
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:      # px, P = [K | 0]
  rows: 3
  cols: 4
  data: [165.0, 0.0, 160.0, 0.0, 0.0, 165.0, 120.0, 0.0, 0.0, 0.0, 1.0, 0.0]
