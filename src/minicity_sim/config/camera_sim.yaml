# SIL camera node (nodes/camera_sim, minicity_sim.node_params.CameraSimParams). Calibration files are in
# minicity_common/config/camera/ (camera_info format and mount extrinsics, the same files a real
# calibration produces); render.yaml is loaded under ~render. Unknown keys stop the node.
# intrinsics: path       # required, no default: camera_info yaml (sil.launch arg intrinsics)
# extrinsics: path       # required, no default: mount x y z (m) roll pitch yaw (rad) in base_link (arg extrinsics)
cars: 2                  # number of cars (car1..carN) or a list of names (default 2; sil.launch arg cars)
map: city                # map name or yaml path whose markings are rendered (default city)
rate: 15.0               # Hz, frame rate per car (default 15)
cpu_priority: 0          # nice value (-20..19) of this node's scheduling group (see sim.yaml); default 0: measured with 6 cars, -10 starved
                         # the lane detectors that read the frames (6.4 Hz of 10) and the autonomy nodes (15.8 Hz of 20) (in a run that also had the since-reverted pose prediction)
