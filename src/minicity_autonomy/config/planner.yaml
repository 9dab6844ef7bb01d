# Planner of a MiniCity car: route on the map's lane graph, lane-centre path fused from detected
# lines and the HD map, and a speed profile (turns, stop lines, car ahead).
desired_speed: 0.3           # m/s, nominal cruise speed (failure injection sets 0.5 for speeding)
respect_speed_limit: true    # cap at the map lane's speed_limit unless ignore_traffic_rules
ignore_traffic_rules: false  # true: drive through stop lines (failing cars)
collision_avoidance: true    # false: do not slow for cars ahead (failing cars)
# route
route_mode: scripted         # scripted: cycle route_turns at each intersection | random: seeded random turns | mission: shortest routes to seeded destinations (minicity_autonomy.missions)
route_turns: [left, straight, right]   # turn sequence for scripted routes
route_horizon: 4             # lanes kept planned ahead of the car
mission_kind: endless        # route_mode mission: endless (a new random destination each time one is reached) | sequence (mission_destinations, then park at the last)
mission_destinations: 3      # -, destinations of a sequence mission (>= 1)
mission_seed: 0              # -, 0: destinations drawn from the car's own seeded stream (autonomy seed); > 0: from this seed (every car with it gets the same destinations)
mission_margin: 0.8          # m, drawn destinations keep this far from both ends of their road lane
# path
path_length: 2.0             # m of path ahead of the car
path_step: 0.05              # m between path points
path_behind: 0.2             # m of path kept behind the car (pure pursuit needs the nearest point)
detection_weight: 1.0        # 0..1, share of the detected-lane lateral correction applied to the map path
detection_min_confidence: 0.3  # below this a detection is ignored (map only)
intersection_fade: 0.3       # m, the detected correction fades to 0 over this distance into the box
# speed
max_lateral_accel: 0.06      # m/s^2, turn speed v = sqrt(a/curvature) (0.3 m/s needs curvature < 0.67 1/m)
min_turn_speed_ratio: 0.75   # -, turns never slow below this fraction of desired_speed
min_speed: 0.1               # m/s, slowest non-zero planned speed (below it the car stops)
curvature_preview: 0.8       # m ahead over which the tightest curvature sets the speed
stop_decel: 0.4              # m/s^2, comfortable deceleration for stop lines and cars ahead
yellow_decel: 0.5            # m/s^2, signal: on yellow the car stops if it can at this deceleration after stop_lag, else it drives on (also the braking for red)
stop_lag: 0.45               # s, the car keeps its speed this long before braking takes effect (0.15 s command delay + 0.3 s speed lag)
stop_line_margin: 0.50       # m, the pose (rear axle) stops this far before the stop line: the front bumper (0.42 m ahead) 8 cm before it (default 0.50; 0.45 left 3 cm, and loaded live loops overshot it by up to 10 cm: README, live SIL city)
yield_line_margin: 0.45      # m, the same at a roundabout's yield line (default 0.45: the gap acceptance at the merge point is tuned to it)
stop_tolerance: 0.06         # m, within this of the stop point counts as stopped at the line
stop_dwell: 1.0              # s, all-way-stop: wait at least this long at the line
stop_dwell_jitter: 0.5       # s, extra random wait U[0, jitter] (breaks ties between cars)
stop_max_wait: 6.0           # s, all-way stop deadlock breaker: this long after the box was last busy the car earliest in the map's arm order goes; after twice this (+ a random patience up to this) a car at its line that does not go no longer holds others
at_line_distance: 0.25       # m, all-way stop: a perceived car whose rear axle is within this of its stop point (or past it) is at its stop line
standing_speed: 0.05         # m/s, all-way stop: a car at its line whose least-squares speed along its lane over standing_time is below this stands (nominal cars never drive slower than min_speed 0.1)
standing_time: 0.8           # s, all-way stop: window of that speed fit (a car 2 m to the side, seen through a heading with 5 mrad noise, jitters by ~1 cm: ~0.01 m/s over 0.8 s)
tie_tolerance: 0.4           # s, all-way stop: cars that stopped within this of each other are tied (right-hand rule)
timing_uncertainty: 0.5      # s, all-way stop: how far two cars' estimates of who stopped first may differ (each sees itself at once and the other through its sensor: both perception delays, two planning periods); a car on our right keeps its tie this much longer
car_front_reach: 0.42        # m, rear axle to front bumper of a perceived car (its body for the box-occupied check)
track_timeout: 0.5           # s, all-way stop: a car at a stop line not perceived for this long is forgotten
critical_gap: 8.0            # s, roundabout entry: yield while a circulating car would reach the merge point within this (at circulating_speed)
circulating_speed: 0.3       # m/s, roundabout entry: speed assumed for a perceived circulating car (its arc distance to the merge point / this = its time to reach it)
# other cars (perceived by the car's own sensors, relative positions in base_link)
sensor_range: 3.5            # m, perceived cars farther away are ignored (the all-way stop needs the other stop lines and the whole box in range: 3.1 m to the opposite stop point on minicity)
sensor_fov: 2.1              # rad, full field of view centred on the heading
car_length: 0.5             # m, bumper-to-bumper length used for gaps
corridor_half_width: 0.25    # m, a car within this lateral distance of our path is "ahead"
min_gap: 0.35                # m, standstill gap to the car ahead
time_gap: 1.0                # s, gap grows with speed
perception_timeout: 0.5      # s, an older perceived_cars report (or none yet) makes the car stop (default 0.5; 0 = no check)
# localization
localization_timeout: 0.5    # s, an older pose makes the planner stop
