# Simulated motion capture (minicity_sim.mocap.MocapParams). The real MiniCity streams each car's
# rigid-body pose through vrpn_client_ros; the SIL does the same. Units: m, rad, s, Hz.
# Rates are expected starts per car (swaps: per pair of nearby cars) per second; durations and
# ranges are [min, max] of a uniform draw. A rate of 0 (or latency [0, 0]) turns that artefact off;
# with all of the occlusion, outlier, swap rates and the latency at 0 the stream is the one of the
# noise-and-dropouts model before them, draw for draw.
# Where the figures come from: optical mocap vendors quote sub-millimetre static position error for
# a calibrated volume (OptiTrack Prime / Vicon Vero class cameras: ~0.1-0.5 mm) and end-to-end
# latency of a few ms (OptiTrack Motive: ~5 ms at 120 Hz and above; Vicon Tracker: ~3-10 ms);
# VRPN/NatNet over the LAN adds well under 1 ms. Occlusion, outlier and swap rates are not published
# (they depend on the volume, markers and scene); the values below are small, conservative guesses
# for a 1/10-scale city with model buildings, to be replaced by rates measured on the real volume.
rate_hz: 100.0                         # Hz, pose sample rate per car (default 100)
position_noise_std_m: 0.001            # m, Gaussian noise std on x and y (default 0.001: above the
                                       # vendors' sub-mm figure, for a small car's marker set)
yaw_noise_std_rad: 0.005               # rad, Gaussian noise std on yaw (default 0.005)
dropout_rate_per_s: 0.05               # 1/s, expected short dropout starts per car per second (default 0.05)
dropout_duration_s: [0.05, 0.3]        # s, [min, max] of a dropout's uniform duration (default [0.05, 0.3])
occlusion_rate_per_s: 0.01             # 1/s, expected marker-occlusion starts per car per second outside
                                       # the map's mocap_occlusion_zones (inside: times the zone's
                                       # occlusion_rate_multiplier); separate from dropouts (default 0.01)
occlusion_duration_s: [0.3, 2.0]       # s, [min, max] of an occlusion's uniform duration (default [0.3, 2.0])
outlier_rate_per_s: 0.01               # 1/s, expected single-frame outliers per car per second (default 0.01)
outlier_jump_m: [0.2, 1.0]             # m, [min, max] of an outlier's position jump, random direction
                                       # (default [0.2, 1.0]: a mislabelled marker / ghost marker)
swap_rate_per_s: 0.05                  # 1/s, expected rigid-body identity swaps per second of each pair of
                                       # cars within swap_distance_m (default 0.05)
swap_distance_m: 0.5                   # m, rigid bodies this close (or closer) can swap (default 0.5)
swap_duration_s: [0.05, 0.3]           # s, [min, max] of a swap's uniform duration (default [0.05, 0.3])
latency_s: [0.005, 0.010]              # s, [min, max] of the per-frame delay from capture (the stamp) to
                                       # delivery (default [0.005, 0.010]: the vendors' figures above);
                                       # frames are delivered in capture order
body_offset_x_m: 0.165                 # m, rigid-body origin ahead of the rear axle along the car's x
                                       # (default 0.165: mid-wheelbase, where the markers sit)
topic_template: /vrpn_client_node/{car}/pose   # PoseStamped topic per car (default: the vrpn_client_ros convention)
frame_id: world                        # frame of the published poses (default world)
