# SIL camera node (nodes/camera_sim). Calibration files are in config/camera/ (camera_info format
# and mount extrinsics, the same files a real calibration produces); render.yaml is loaded under ~render.
rate: 15.0               # Hz, frame rate per car (default 15)
