# Online failure detector of the intersection computer (intersection_manager.online.OnlineDetectorParams).
# Units: s, Hz, m (REP-103).

# Detector: a shipped model name (stream-lstm, stream-gru, stream-cfc: streaming FailureNet with a
# state per car and a calibrated CUSUM alarm; lstm, gru, cfc, mlp, speed-mlp, fft-mlp: windowed
# networks; or a fitted baseline such as speed-threshold; looked up in intersection_manager/models/,
# the detection benchmark's models) or a path to a .safetensors checkpoint / baseline .json.
# Default stream-lstm: the method with the shortest delay at <= 1 false alarm per nominal car-hour
# on the benchmark's selection split (README, "Streaming detection"). Every launch file and command
# that deploys a detector takes this value unless told otherwise.
model: stream-lstm
# Windowed models only (a streaming model flags by its alarm, stored in its checkpoint):
# detection threshold Z_bar on the model's probability; a vehicle with probability >= Z_bar is
# flagged unsafe [-]. Default 0.5.
threshold: 0.5
# Windowed models only: window length L, poses per window; must match the model [poses]. Default 20.
L: 20
# Pose sampling rate of the windows; must match the model [Hz]. Default 2.0.
rate_hz: 2.0
# A step between raw mocap poses longer than this is a dropout (the dataset splits its windows
# there) [s]. Default 0.5.
max_gap_s: 0.5
# Online, a dropout (or a burst of dropped NaN/invalid poses) up to this long is bridged by
# interpolation and counted, so a car's window and flag survive it; a longer one resets that car's
# window [s]. Default 1.0; equal to max_gap_s resets on every dropout.
bridge_gap_s: 1.0
# A raw pose implying a speed above this from the car's last accepted pose (within bridge_gap_s) is a
# mocap outlier or identity swap: dropped and counted ("implausible_jump"); after a reset the first
# pose is kept wherever it is. The dataset builder applies the same gate (minicity_learning
# dataset.yaml; intersection_manager.windows.gap_rule) [m/s]. Default 3.0 (twice the car's 1.5 m/s
# top speed); .inf disables it.
max_plausible_speed_mps: 3.0
# "Now" is the ROS clock (sim or wall), never the data: a pose stamped more than this after now is
# dropped and counted for its car only [s]. Default 0.5.
future_tolerance_s: 0.5
# A pose stamped more than this before now is dropped and counted for its car [s]. Default 2.0
# (a loaded computer at real-time factor 2 may hand over a pose 1 s of sim time late).
max_age_s: 2.0
# Mocap validation: header.frame_id must be this frame (REP-105). Default world.
frame_id: world
# Mocap validation: a quaternion whose norm differs from 1 by more than this (e.g. all zeros) is
# dropped and counted [-]. Default 0.01.
quaternion_tolerance: 0.01
# A vehicle with no accepted pose for this long gets no estimate (its window is not current) [s]. Default 1.0.
stale_s: 1.0
# A vehicle with no accepted pose for this long is forgotten (buffer and counters dropped) [s]. Default 30.0.
forget_s: 30.0
# Windowed models only. Hysteresis: a flagged vehicle is cleared only after its probability has been below Z_bar for
# this many consecutive ticks [ticks]. Default 4 (2 s at 2 Hz).
clear_after_ticks: 4
# Windowed models only. Within this distance of the intersection box estimates neither raise nor clear a flag: the models
# never saw windows there (removed from training, as in the paper) [m]. Default 0.5; 0 disables it.
hold_near_box_m: 0.5
# Windowed models only. A window whose car travelled less than this (standing at a line or in a queue) neither raises
# nor clears a flag: standing still shows no driving behaviour to judge [m]. Default 0.5; 0 disables it.
min_travel_m: 0.5
# Warnings are sent while a flagged vehicle is within this distance of the intersection box (it can
# reach the box soon); a failing car far away does not hold cross traffic [m]. Default 3.0; 0 = anywhere.
threat_distance_m: 3.0
# A flagged vehicle without an estimate (mocap lost, buffer refilling after a dropout) stays
# flagged for this many ticks [ticks]. Default 20 (10 s at 2 Hz, the time to refill L = 20 poses).
absent_hold_ticks: 20
# Windowed models only. A window whose car moved less than stopped_travel_m in its last stopped_s (it is standing now:
# waiting after a warning or in a queue away from the stop line) counts as standing too [s, m].
# Defaults 2.0 s and 0.1 m (cruising covers 0.6 m in 2 s); stopped_travel_m 0 disables it.
stopped_s: 2.0
stopped_travel_m: 0.1
# Windowed models only. A flag held through standing windows (see min_travel_m) is cleared after this many consecutive
# standing ticks: a car that is not moving endangers nobody, and a flagged car gets no reservation,
# so a false flag on a waiting car would hold it for ever [ticks]. Default 20 (10 s at 2 Hz); 0 = never.
standing_clear_ticks: 20
# Only poses within this distance of the intersection's own box are watched (windows, estimates,
# warnings); a car farther away belongs to another intersection computer. Keep it at least the
# entrance length plus the 10 s a window needs to fill (3 m at 0.3 m/s), so a car's window is full
# when it reaches the entrance zone [m]. Default 5.0 (the whole figure-eight: at most 4.4 m from I0);
# 0 = every pose, wherever the car is.
watch_radius_m: 5.0
# Streaming models only: a car's state (recurrent state, alarm evidence, flag) carries across a gap
# in this computer's view, and is handed over between intersection computers (each publishes its
# cars' states, stamped, on /intersection/handover/<car>, latched), when the newest state is at
# most this old at the first sample of the new stretch; older, the state starts from zero [s].
# Default 30.0; 0: no hand-over (a gap longer than bridge_gap_s resets the state, the evidence stays).
handover_max_age_s: 30.0
# Intersection of the map this detector serves: its box (watch radius, threat distance, near box)
# and its entrance zones (who gets warnings); null = any. Default I1. intersection.launch sets it,
# and the node refuses an id that is not an intersection of map_name.
intersection_id: I1
# Map name given to minicity_common.map.load_map: the map this intersection computer runs on; a
# lane-frame network computes its features on it (the checkpoint's recorded map_name is only
# information). Default city.
map_name: city

# ---- node only (nodes/failure_detector) ----------------------------------------------------------
# Vehicle ids to watch: required and non-empty (intersection.launch passes the session's cars);
# the detector never watches a vehicle outside this list. Default [] (refused: the node exits).
vehicles: []
# Mocap pose topic of a car ({car} is replaced by the vehicle id). Default /vrpn_client_node/{car}/pose.
mocap_topic_template: /vrpn_client_node/{car}/pose
# After a new 2 Hz sample, wait this long for the other cars' poses of the same mocap frame before
# the batched inference [s]. Default 0.002.
batch_window: 0.002
# Topic of the failure estimates; relative names resolve in the node's namespace, which
# intersection.launch sets to /intersection/<id>/. Default failure_estimates.
estimates_topic: failure_estimates
# Send intersection warnings to the cars (false: a second detector evaluated side by side). Default true.
send_warnings: true
# Rate of the detector heartbeat /intersection/<id>/detector_status (diagnostic_msgs/DiagnosticStatus),
# published by the inference thread [Hz]. Default 2.0.
heartbeat_rate: 2.0
