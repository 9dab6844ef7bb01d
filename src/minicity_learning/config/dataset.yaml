# minicity dataset: bags -> resampled pose windows with labels and splits (minicity_learning.dataset)

# Window length L: number of consecutive resampled poses per sample [poses]. Default 20 (paper's L).
L: 20
# Resampling rate of the pose stream [Hz]. Default 2.0 (FailureNet receives poses at 2 Hz).
rate_hz: 2.0
# Step between consecutive windows of one run [samples]. Default 1 (sliding-window augmentation).
stride: 1
# A step between raw poses longer than this is a mocap dropout (counted as "dropouts") [s]. Default 0.5.
max_gap_s: 0.5
# A dropout up to this long is bridged by interpolation (counted as "dropouts_bridged"); a longer
# one splits the stream. The same rule as the online detector (intersection_manager
# failure_detector.yaml bridge_gap_s; intersection_manager.windows.gap_rule) [s]. Default 1.0;
# >= max_gap_s; equal to max_gap_s splits at every dropout.
bridge_gap_s: 1.0
# A raw pose implying a speed above this from the last accepted pose (within bridge_gap_s) is a
# mocap outlier or identity swap: dropped and counted ("poses_implausible_jump"); after a longer gap
# the first pose is kept wherever it is. The online detector uses the same gate [m/s]. Default 3.0
# (twice the car's 1.5 m/s top speed); .inf disables it.
max_plausible_speed_mps: 3.0
# Pose topic per car; {car} is the vehicle id (leading slash optional). Default the vrpn convention.
pose_topic: /vrpn_client_node/{car}/pose
# Ground-truth label topic (minicity_msgs/FailureStatus) per car. Default /{car}/failure_status.
label_topic: /{car}/failure_status
# Timestamps: "header" = header.stamp (bag time where the stamp is 0), "bag" = record time. Default header.
time_source: header
# Drop windows with any pose within intersection_margin_m of an intersection box of the map. Default true.
intersection_filter: true
# Map name given to minicity_common.map.load_map. Default minicity.
map_name: minicity
# Margin around each intersection box [m]. Default 0.3.
intersection_margin_m: 0.3
# Fractions of RUNS (one bag x one vehicle) per split, stratified by the run's mode [-]. Sum 1.
split_fractions: {train: 0.7, val: 0.15, test: 0.15}
# Seed of the run-to-split assignment [-]. Default 0.
seed: 0
