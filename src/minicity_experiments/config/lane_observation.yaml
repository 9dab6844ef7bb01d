# Lane-observation model of the lane detector (minicity_experiments.lane_observation): batch SIL
# (minicity generate) perturbs the HD-map lane lines the camera would see with these errors
# instead of rendering and detecting every frame.
# MEASURED, not hand-set. Regenerate with (repo root, after `source env.sh`; about a minute):
#   python -m minicity_experiments.lane_observation --measure --sequences 200 --frames 30 --seed 0 --out src/minicity_experiments/config/lane_observation.yaml
# on rendered frames (minicity_sim.camera.CameraRenderer of the map markings, config/camera/render.yaml)
# through minicity_autonomy.lane_detection.LaneDetector (profile minicity).
# Per line role (center = yellow centre line, right = outer white line), each frame:
#   offset error  (m, lateral, + left, at ref_distance_m ahead) ~ bias + AR(1) Gaussian noise
#   heading error (rad, + counter-clockwise)                   ~ bias + AR(1) Gaussian noise
#   the line is dropped with probability <role>_drop_rate (it is visible on the map but not detected)
# Errors beyond 0.1 m / 0.3 rad are gross misdetections (rate under 'measured'); they are not in the
# std and not modelled.
# Keys (default 0 when absent):
#   ref_distance_m            m, base_link x where the offset error is measured and applied
#   camera_rate_hz            Hz, camera frame rate (SIL camera_sim default 15); lines are held between frames
#   <role>_offset_bias_m      m, mean lateral error
#   <role>_offset_std_m       m, std of the lateral error
#   <role>_heading_bias_rad   rad, mean heading error
#   <role>_heading_std_rad    rad, std of the heading error
#   <role>_drop_rate          -, P(line missed | the map line is in view)
#   offset_role_correlation   -, correlation of the centre and right lateral errors in one frame
#   heading_role_correlation  -, same for the heading errors
#   frame_correlation         -, lag-1 (frame to frame) autocorrelation of every error (AR(1) coefficient)
# 'measured' documents the measurement (setup, frames, lane-centre statistics, no/one-line rates); it is
# not read by the model.
ref_distance_m: 0.6
camera_rate_hz: 15.0
center_offset_bias_m: -0.001079
center_offset_std_m: 0.011441
center_heading_bias_rad: 0.007817
center_heading_std_rad: 0.023637
center_drop_rate: 0.062135
right_offset_bias_m: 0.001539
right_offset_std_m: 0.011288
right_heading_bias_rad: -0.002182
right_heading_std_rad: 0.024914
right_drop_rate: 0.112321
offset_role_correlation: 0.334066
heading_role_correlation: 0.14091
frame_correlation: 0.850406
measured:
  setup:
    n_sequences: 200
    frames_per_sequence: 30
    seed: 0
    map_name: minicity
    speed_mps: 0.3
    max_offset_m: 0.08
    max_yaw_rad: 0.15
  frames: 6000
  wall_s: 70.9
  center_frames_with_map_line: 5987
  center_offset_outlier_rate: 0.0
  center_heading_outlier_rate: 0.0
  right_frames_with_map_line: 5787
  right_offset_outlier_rate: 0.0
  right_heading_outlier_rate: 0.000392
  frame_correlation_per_series:
  - 0.938
  - 0.796
  - 0.921
  - 0.746
  center_spurious_rate: 0.0
  right_spurious_rate: 0.000667
  left_spurious_rate: 0.0
  frames_no_line_rate: 0.001167
  frames_one_line_rate: 0.205
  lane_centre_lateral_bias_m: 0.00578
  lane_centre_lateral_std_m: 0.02312
  lane_centre_lateral_outlier_rate: 0.002002
  lane_centre_heading_bias_rad: -0.003024
  lane_centre_heading_std_rad: 0.101239
  lane_centre_heading_outlier_rate: 0.048223
  lane_centre_missing_rate: 0.001167
