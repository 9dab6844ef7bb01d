# Reservation manager of one intersection (intersection_manager.reservations.ReservationParams).
# AIM-style (Dresner & Stone): the box is a grid of square tiles, time is cut into slots, and a
# request is granted iff the tiles its footprint sweeps (grown by the buffers) are free.
# Units: m, s, m/s (REP-103).

# Side of one square tile of the intersection grid [m]. Default 0.1.
tile_size_m: 0.1
# Length of one reservation time slot [s]. Default 0.1.
time_slot_s: 0.1
# Footprint length of a car, bumper to bumper [m]. Default 0.50 (minicity_sim vehicle.yaml).
vehicle_length_m: 0.50
# Footprint width of a car [m]. Default 0.25 (minicity_sim vehicle.yaml).
vehicle_width_m: 0.25
# Spatial safety buffer added on every side of the footprint [m]. Default 0.05.
spatial_buffer_m: 0.05
# Temporal safety buffer: two cars never hold the same tile closer than this in time [s]. Default 0.5.
temporal_buffer_s: 0.5
# A reservation (with its buffer) must end within this time from now [s]; also the size of the
# occupancy table. Default 60.0.
horizon_s: 60.0
# A grant is dropped this long after its valid_until even if never released (vanished car) [s]. Default 2.0.
expiry_margin_s: 2.0
# A flagged unsafe vehicle blocks all paths of its approach from the flag time for this long;
# flag_unsafe again to extend it (the online detector refreshes it every tick) [s]. Default 10.0.
unsafe_horizon_s: 10.0
# Requested crossing speeds outside [min_speed_mps, max_speed_mps] are rejected [m/s]. Defaults 0.05, 1.5.
min_speed_mps: 0.05
max_speed_mps: 1.5
# An expected arrival time at most this far in the past is accepted (message latency) [s]. Default 0.5.
arrival_tolerance_s: 0.5
# A car whose last request was rejected counts as waiting at its approach (red light) for this long [s]. Default 5.0.
request_memory_s: 5.0
# Vehicle ids allowed to reserve (more can be registered at run time); others are rejected. Default [].
known_vehicles: []

# ---- node only (nodes/reservation_manager) -------------------------------------------------------
# The node runs the controller the map's `control` of its intersection selects: the reservations
# above (control reservation) or the fixed-time light of the map's signal_plan (control signal;
# the plan inline in the map or in the per-intersection yaml the map names).
# Map name given to minicity_common.map.load_map. Default city (the figure-eight: minicity).
map: city
# Intersection of the map this node serves (refused, naming this parameter and the map, if the map
# has no such intersection). Default I1 (the city's 4-way; the figure-eight's is I0).
intersection_id: I1
# Rate of /intersection/<id>/signal_state (latched; the light or the reservation display, and this
# node's part of the intersection heartbeat) [Hz]. Default 2.0.
signal_rate: 2.0
# Control signal: the plan is refused unless every yellow + all_red before a conflicting phase lets
# a car at this speed clear the box's longest turn path (path + vehicle_length_m) [m/s].
# Default 0.225 (the slowest nominal turn speed: 0.75 x 0.3 m/s); 0 = not checked.
clearance_speed_mps: 0.225
