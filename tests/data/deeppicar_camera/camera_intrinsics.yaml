# Nominal intrinsics for replaying the DeepPiCar drive (../shared/external/lane_images/deeppicar/video01.avi,
# 320x240, a PiCar-V's ~62 deg wide camera) through the camera driver in tests; not a measured calibration.
image_width: 320
image_height: 240
camera_name: deeppicar_front
camera_matrix: {rows: 3, cols: 3, data: [265.0, 0.0, 160.0, 0.0, 265.0, 120.0, 0.0, 0.0, 1.0]}
distortion_model: plumb_bob
distortion_coefficients: {rows: 1, cols: 5, data: [0.0, 0.0, 0.0, 0.0, 0.0]}
rectification_matrix: {rows: 3, cols: 3, data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]}
projection_matrix: {rows: 3, cols: 4, data: [265.0, 0.0, 160.0, 0.0, 0.0, 265.0, 120.0, 0.0, 0.0, 0.0, 1.0, 0.0]}
