# Simulated motion capture (minicity_sim.mocap.MocapParams). The real MiniCity streams each car's
# rigid-body pose through vrpn_client_ros; the SIL does the same. Units: m, rad, s, Hz.
rate_hz: 100.0                         # Hz, pose sample rate per car (default 100)
position_noise_std_m: 0.001            # m, Gaussian noise std on x and y (default 0.001)
yaw_noise_std_rad: 0.005               # rad, Gaussian noise std on yaw (default 0.005)
dropout_rate_per_s: 0.05               # 1/s, expected dropout starts per car per second (default 0.05)
dropout_duration_s: [0.05, 0.3]        # s, [min, max] of a dropout's uniform duration (default [0.05, 0.3])
body_offset_x_m: 0.165                 # m, rigid-body origin ahead of the rear axle along the car's x
                                       # (default 0.165: mid-wheelbase, where the markers sit)
topic_template: /vrpn_client_node/{car}/pose   # PoseStamped topic per car (default: the vrpn_client_ros convention)
frame_id: world                        # frame of the published poses (default world)
