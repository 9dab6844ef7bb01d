# Batch SIL data generation (`minicity generate`, minicity_experiments.generate).
# Every key is optional; the values below are the defaults. CLI flags override the matching keys.
run_minutes: 5.0              # min, simulated length of one run (one bag); --run-minutes
control_period_s: 0.05        # s, period of each car's autonomy tick (the autonomy node's ~rate 20 Hz); a multiple of world_dt_s
world_dt_s: 0.01              # s, world step (vehicle integration; the 100 Hz mocap samples on this grid)
epoch_s: 1700000000.0         # s, ROS time of sim time 0: the first stamp in every bag (2023-11-14T22:13:20Z)
map_name: minicity            # HD map name or yaml path
lane_observation: ""          # path of the lane-observation model yaml ("" = config/lane_observation.yaml)
handover: respawn             # respawn | end | none: what happens when a car is off the road or stuck
                              #   respawn: out of the mocap volume handover_gap_s, then back on the nearest lane
                              #   end: the run (bag) ends there;  none: only recorded in the manifest
off_road_handover_s: 3.0      # s, continuously off the paved area before a handover
stuck_timeout_s: 30.0         # s, without stuck_min_progress_m of progress before a handover (all-way stop waits < 8 s)
stuck_min_progress_m: 0.1     # m, progress that resets the stuck timer
handover_gap_s: 2.0           # s, the car is carried (no mocap poses, frozen) before it is put back
write_collisions: true        # write /sim/collisions (minicity_msgs/CollisionEvent) for collisions and road departures
compression: none             # none | lz4 | bz2, bag chunk compression; --compression
status_topic: "/{car}/failure_status"   # minicity_msgs/FailureStatus, latched, at the start of the run and at every change
command_topic: "/{car}/ackermann_cmd"   # ackermann_msgs/AckermannDriveStamped, mux output at the control rate
collision_topic: "/sim/collisions"      # minicity_msgs/CollisionEvent
# The mocap pose topic and noise come from minicity_sim config/mocap.yaml (/vrpn_client_node/{car}/pose).
scenario: free                # free | city_traffic; --scenario
                              #   free: the cars drive the map with the planners' all-way stop, no intersection
                              #     computer, each car in one mode for the whole run (the figure-eight data)
                              #   city_traffic: the batch city (every intersection's light or reservations; the
                              #     detectors do not warn), endless seeded missions, failures on a schedule:
severity: []                  # -, [low, high] in [0, 1]: the failing profiles' severity draw; [] = each
                              #   profile's own severity range (default []); --severity LOW HIGH
onset_s: [30.0, 180.0]        # s, city_traffic: a mid-run failure starts at a uniform draw in this range
from_start_fraction: 0.25     # -, city_traffic: share of the failing cars that fail from the start (default 0.25)
recover_fraction: 0.3         # -, city_traffic: share of the mid-run failures that stop again (default 0.3)
failure_duration_s: [60.0, 120.0]   # s, city_traffic: how long a failure that stops lasts
min_phase_s: 20.0             # s, city_traffic: no failure change closer than this to the start, the end or
                              #   another change, so every phase fills a 10 s window (default 20)
