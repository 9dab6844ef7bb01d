# MiniCity "city" HD map (issue 15): the default map of the launch files and the live/batch city commands.
# A 1/10-scale town on a 10 m grid, two-lane roads (one lane per direction), right-hand traffic:
#
#      west loop          I3 (T) ---------------- R1 (roundabout) -- NE block loop
#         |                 |                          |
#         +----------- I1 (4-way) ---------------- I2 (T) ---+
#                           |                                |
#                           +------- south hook -------------+
#
#   I1 (0, 0)   signalized 4-way intersection, arms east/north/west/south
#   I2 (10, 0)  signalized T-junction, arms west/north/east (no south)
#   I3 (0, 10)  signalized T-junction, arms east/south/west (no north)
#   R1 (10, 10) one-lane roundabout, counter-clockwise, arms west/south/east/north; entries yield
# Every lane is reachable from every other through the lane graph (no U-turns in the boxes; the
# roundabout allows them). Units: metres, degrees for authored angles (converted to rad on load),
# m/s for speeds, seconds for signal times. Frame: world (x east, y north).
#
# Format (read by minicity_common.map.load_map; minicity.yaml uses the subset without roundabouts
# and signal plans):
#   name              map name
#   lane_width        m, width of one lane (required); two-way roads are 2 lanes wide
#   sample_step       m, lane centre-line sampling step (default 0.02)
#   speed_limit       m/s, default lane speed limit (default 0.5)
#   connect_tolerance m, max gap between a lane end and its successor's start (default 0.03)
#   line_width        m, painted line width (default 0.05)
#   intersections:    list of {id, center [x, y] m, half_size m (square box, stop lines on its
#                     edges), entrance_length m (entrance zone before each stop line, default 1.5),
#                     arms {name: outward heading deg},
#                     control: reservation | signal (default reservation: the AIM reservation
#                       manager; signal: the fixed-time plan below),
#                     signal_plan (required with control signal, optional otherwise): a mapping, or
#                       the name of a yaml file (relative to this map file) holding that mapping:
#                       {offset s (phase 0 turns green at t = offset mod the cycle, default 0),
#                        phases: [{approaches: [arm names], green s > 0, yellow s > 0,
#                                  all_red s >= 0 (every approach red before the next phase)}]}
#                       Phases run in order, cyclically; every approach arm is in exactly one phase.
#                       intersection_manager.signal_plan also refuses conflicting approaches in one
#                       phase and a zero all_red before a conflicting phase.}
#   roundabouts:      list of {id, center [x, y] m, radius m (circulating lane centre line),
#                     entry_radius m (arcs of the entry and exit connectors), arm_distance m (centre
#                     to the yield lines and road ends; at least the entry arcs' tangent distance
#                     sqrt((radius + entry_radius)^2 - (lane_width / 2 + entry_radius)^2)),
#                     entrance_length m (entrance zone before each yield line, default 1.5),
#                     arms {name: outward heading deg}; each arm takes one two-way road.
#                     The loader builds the ring lanes (split at every merge and diverge point),
#                     entry connectors (yield to the ring) and exit connectors, kerbs, splitter
#                     islands and dashed yield lines.}
#   roads:            list of {id, start {intersection|roundabout: id, arm} | {pose: [x, y, heading_deg]},
#                     segments [{straight: m} | {arc: deg (+ left), radius: m}],
#                     end {intersection|roundabout: id, arm} (optional, checked to within
#                     connect_tolerance), speed_limit m/s (optional),
#                     lanes {forward: {id, successors?, speed_limit?}, backward: {...}}}
#   mocap_occlusion_zones (optional, default none): list of {id, polygon [[x, y], ...] m (world
#                     frame, >= 3 vertices), occlusion_rate_multiplier (>= 0; the mocap's
#                     occlusion_rate_per_s is multiplied by it for a car whose rigid body is inside:
#                     a building hides it from part of the cameras)}. Read by the SIL mocap
#                     (minicity_sim.mocap.Mocap occlusion_zones).
#   Lanes ending at an intersection arm get the turn paths through the box as successors, lanes
#   ending at a roundabout arm its entry; other lanes must list successors explicitly.
#
# Signal timing: one phase per approach (every pair of approaches of these boxes has crossing or
# merging paths). yellow + all_red = 12.5 s exceeds the 12.0 s a car needs to clear the longest path
# through a 2.2 m box (2.2 m + its 0.5 m length) at 0.225 m/s, the slowest nominal turn speed
# (planner: 0.75 x 0.3 m/s). Cycles: 84 s at I1, 63 s at the T-junctions; offsets stagger them.
name: city
lane_width: 0.36
sample_step: 0.02
speed_limit: 0.5
connect_tolerance: 0.03
line_width: 0.05

intersections:
  - id: I1
    center: [0.0, 0.0]
    half_size: 1.1          # m, as the figure-eight's I0: right turns r = 0.92 m, left r = 1.28 m
    entrance_length: 1.5
    arms: {east: 0.0, north: 90.0, west: 180.0, south: 270.0}
    control: signal
    signal_plan:
      offset: 0.0
      phases:
        - {approaches: [east], green: 8.5, yellow: 3.0, all_red: 9.5}
        - {approaches: [north], green: 8.5, yellow: 3.0, all_red: 9.5}
        - {approaches: [west], green: 8.5, yellow: 3.0, all_red: 9.5}
        - {approaches: [south], green: 8.5, yellow: 3.0, all_red: 9.5}
  - id: I2
    center: [10.0, 0.0]
    half_size: 1.1
    entrance_length: 1.5
    arms: {west: 180.0, north: 90.0, east: 0.0}
    control: signal
    signal_plan:
      offset: 10.0
      phases:
        - {approaches: [west], green: 8.5, yellow: 3.0, all_red: 9.5}
        - {approaches: [east], green: 8.5, yellow: 3.0, all_red: 9.5}
        - {approaches: [north], green: 8.5, yellow: 3.0, all_red: 9.5}
  - id: I3
    center: [0.0, 10.0]
    half_size: 1.1
    entrance_length: 1.5
    arms: {east: 0.0, south: 270.0, west: 180.0}
    control: signal
    signal_plan:
      offset: 30.0
      phases:
        - {approaches: [east], green: 8.5, yellow: 3.0, all_red: 9.5}
        - {approaches: [west], green: 8.5, yellow: 3.0, all_red: 9.5}
        - {approaches: [south], green: 8.5, yellow: 3.0, all_red: 9.5}

roundabouts:
  - id: R1
    center: [10.0, 10.0]
    radius: 1.1             # m: island kerb at 0.92 m, outer edge at 1.28 m
    entry_radius: 1.0       # m: entries and exits turn on 1.0 m arcs (the car's tightest is 0.74 m)
    arm_distance: 1.8       # m: tangent distance 1.737 m, so 6 cm of straight before each entry arc
    entrance_length: 1.5
    arms: {west: 180.0, south: 270.0, east: 0.0, north: 90.0}

roads:
  - id: i1_i2
    start: {intersection: I1, arm: east}
    segments: [{straight: 7.8}]
    end: {intersection: I2, arm: west}
    lanes:
      forward: {id: I1_to_I2}
      backward: {id: I2_to_I1}
  - id: i1_i3
    start: {intersection: I1, arm: north}
    segments: [{straight: 7.8}]
    end: {intersection: I3, arm: south}
    lanes:
      forward: {id: I1_to_I3}
      backward: {id: I3_to_I1}
  - id: i2_r1
    start: {intersection: I2, arm: north}
    segments: [{straight: 7.1}]
    end: {roundabout: R1, arm: south}
    lanes:
      forward: {id: I2_to_R1}
      backward: {id: R1_to_I2}
  - id: i3_r1
    start: {intersection: I3, arm: east}
    segments: [{straight: 7.1}]
    end: {roundabout: R1, arm: west}
    lanes:
      forward: {id: I3_to_R1}
      backward: {id: R1_to_I3}
  # south hook: out of I1 southwards, east under I2, up and back west into I2's east arm
  - id: south_hook
    start: {intersection: I1, arm: south}
    segments:
      - {straight: 2.5}
      - {arc: 90.0, radius: 1.2}
      - {straight: 11.2}
      - {arc: 90.0, radius: 1.2}
      - {straight: 2.4}
      - {arc: 90.0, radius: 1.2}
      - {straight: 1.3}
    end: {intersection: I2, arm: east}
    lanes:
      forward: {id: I1_to_I2_south}
      backward: {id: I2_to_I1_south}
  # west loop: out of I1 westwards, north, back east into I3's west arm
  - id: west_loop
    start: {intersection: I1, arm: west}
    segments:
      - {straight: 2.0}
      - {arc: -90.0, radius: 1.2}
      - {straight: 7.6}
      - {arc: -90.0, radius: 1.2}
      - {straight: 2.0}
    end: {intersection: I3, arm: west}
    lanes:
      forward: {id: I1_to_I3_west}
      backward: {id: I3_to_I1_west}
  # north-east block: out of R1's east arm, counter-clockwise around the block, back in from the north
  - id: ne_block
    start: {roundabout: R1, arm: east}
    segments:
      - {straight: 2.0}
      - {arc: 90.0, radius: 1.2}
      - {straight: 3.0}
      - {arc: 90.0, radius: 1.2}
      - {straight: 2.6}
      - {arc: 90.0, radius: 1.2}
      - {straight: 2.4}
    end: {roundabout: R1, arm: north}
    lanes:
      forward: {id: R1_block_ccw}
      backward: {id: R1_block_cw}

# Where the mocap loses cars more often. The map draws no buildings; these assume one on the corner of
# the central block next to I1 (a model house at x 1.0..4.5, y 1.0..4.5, an assumed spot),
# which hides the two lane pairs along its south side (road i1_i2) and its west side (road i1_i3)
# from the cameras on the far walls. x10 of mocap.yaml's 0.01/s: 0.1 occlusions/s there, about one
# per pass of a 3 m zone at 0.3 m/s.
mocap_occlusion_zones:
  - id: block_sw_south
    polygon: [[1.5, -0.5], [4.5, -0.5], [4.5, 0.5], [1.5, 0.5]]
    occlusion_rate_multiplier: 10.0
  - id: block_sw_west
    polygon: [[-0.5, 1.5], [0.5, 1.5], [0.5, 4.5], [-0.5, 4.5]]
    occlusion_rate_multiplier: 10.0
