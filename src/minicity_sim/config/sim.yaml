# SIL world node (nodes/sim, minicity_sim.node_params.SimNodeParams). Vehicle and mocap parameters are
# in vehicle.yaml and mocap.yaml (loaded under ~vehicle and ~mocap). Unknown keys stop the node.
cars: 2                  # number of cars (car1..carN) or a list of names (default 2; sil.launch arg cars)
map: city                # map name (minicity_common/config/maps/NAME.yaml) or a yaml path (default city)
seed: 0                  # rng seed of spawn placement and mocap noise (default 0)
spawn: []                # optional [lane_id, s in m] per car; [] = seeded spread over the map's lanes (default [])
dt: 0.01                 # s, world step (default 0.01 = 100 Hz; a multiple of vehicle integration_dt)
real_time_factor: 1.0    # sim s per wall s on sim time (default 1.0; 0 = as fast as possible)
clock_rate: 100.0        # Hz, /clock messages on sim time, every node receives each (default 100 = every step;
                         # must divide 1/dt; timers on sim time fire on these ticks)
ground_truth_rate: 50.0  # Hz, /<car>/ground_truth/pose (the SIL cameras render from the latest; recordings score it on a 50 ms grid);
                         # must divide 1/dt (default 50: half the mocap rate, fewer messages for the cameras and rosbag)
perception:              # the lidar stand-in: other cars a car's own sensors see
  range_m: 3.5           # m, sensing range (default 3.0; 3.5 covers the box and the other stop lines from a stop line, which the all-way stop needs)
  fov_rad: 2.1           # rad, full field of view centred ahead (default 2.1, about 120 deg)
  rate: 10.0             # Hz, publication rate of perceived_cars (default 10)
duration: 0.0            # s of sim time after which the simulator exits (default 0 = run forever)
lockstep:                # sim time only: hold the clock while a car's stamped output lags (minicity_sim.lockstep)
  enabled: false         # default false (the clock keeps its pace; sil.launch lockstep:=true, the tests and evaluations turn it on)
  max_lag_s: 0.2         # s of sim time a car's output may lag the clock before the clock waits (default 0.2)
  max_wait_s: 1.0        # s of wall time the clock waits for one silent topic before going on without it (default 1.0)
  topics: [lane_lines, autonomy/cmd_raw]   # per-car topics (header stamp first) waited for (default these two)
cpu_priority: 0          # nice value (-20..19) of this node's scheduling group (autogroup and process); 0 = leave it (default 0).
                         # -10 keeps the world from lagging the wall clock on a saturated SIL machine (the world and mocap stand in for
                         # hardware that does not share the cars' computers; README "Live SIL city"); it then takes CPU from the other
                         # nodes: a CI run beside a live session measured a SIL camera at 12.6 of 15 Hz with it. Needs root or CAP_SYS_NICE.
