# SIL camera node (nodes/camera_sim, minicity_sim.node_params.CameraSimParams). Calibration files are in
# minicity_common/config/camera/ (camera_info format and mount extrinsics, the same files a real
# calibration produces); render.yaml is loaded under ~render. Unknown keys stop the node.
# intrinsics: path       # required, no default: camera_info yaml (sil.launch arg intrinsics)
# extrinsics: path       # required, no default: mount x y z (m) roll pitch yaw (rad) in base_link (arg extrinsics)
cars: 2                  # number of cars (car1..carN) or a list of names (default 2; sil.launch arg cars)
map: city                # map name or yaml path whose markings are rendered (default city)
rate: 15.0               # Hz, frame rate per car (default 15)
