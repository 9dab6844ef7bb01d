# MiniCity HD map: a 1/10-scale figure-eight of two square city blocks (NE and SW of the origin)
# joined at one signalized 4-way intersection, two-lane roads, right-hand traffic.
# Every approach (N, E, S, W) can turn left, go straight or turn right, and every exit loops back
# to the intersection. Units: metres, degrees for authored angles (converted to rad on load),
# m/s for speeds. Frame: world (x east, y north).
#
# Format (read by minicity_common.map.load_map; roundabouts, intersection control and signal plans
# are documented in city.yaml):
#   name              map name
#   lane_width        m, width of one lane (default none, required); roads are 2 lanes wide
#   sample_step       m, lane centre-line sampling step (default 0.02)
#   speed_limit       m/s, default lane speed limit (default 0.5)
#   connect_tolerance m, max gap between a lane end and its successor's start (default 0.03)
#   line_width        m, painted line width (default 0.05)
#   intersections:    list of {id, center [x, y] m, half_size m (square box, stop lines on its
#                     edges), entrance_length m (entrance zone before each stop line, default 1.5),
#                     arms {name: outward heading deg}}
#   roads:            list of {id, start {intersection, arm} | {pose: [x, y, heading_deg]},
#                     segments [{straight: m} | {arc: deg (+ left), radius: m}],
#                     end {intersection, arm} (optional, checked to within connect_tolerance),
#                     speed_limit m/s (optional),
#                     lanes {forward: {id, successors?, speed_limit?}, backward: {...}}}
#   Lanes ending at an intersection arm get the turn paths through the box as successors
#   automatically; other lanes must list successors explicitly.
name: minicity
lane_width: 0.36
sample_step: 0.02
speed_limit: 0.5
connect_tolerance: 0.03
line_width: 0.05

intersections:
  - id: I0
    center: [0.0, 0.0]
    half_size: 1.1          # m: right turns follow r = 1.1 - 0.18 = 0.92 m, left turns r = 1.28 m
    entrance_length: 1.5
    arms: {east: 0.0, north: 90.0, west: 180.0, south: 270.0}

roads:
  # north-east block: out of the east arm, counter-clockwise around (2, 2), back in from the north
  - id: ne_block
    start: {intersection: I0, arm: east}
    segments:
      - {straight: 1.7}
      - {arc: 90.0, radius: 1.2}
      - {straight: 1.6}
      - {arc: 90.0, radius: 1.2}
      - {straight: 1.6}
      - {arc: 90.0, radius: 1.2}
      - {straight: 1.7}
    end: {intersection: I0, arm: north}
    lanes:
      forward: {id: east_to_north}
      backward: {id: north_to_east}
  # south-west block: the point mirror of the north-east one
  - id: sw_block
    start: {intersection: I0, arm: west}
    segments:
      - {straight: 1.7}
      - {arc: 90.0, radius: 1.2}
      - {straight: 1.6}
      - {arc: 90.0, radius: 1.2}
      - {straight: 1.6}
      - {arc: 90.0, radius: 1.2}
      - {straight: 1.7}
    end: {intersection: I0, arm: south}
    lanes:
      forward: {id: west_to_south}
      backward: {id: south_to_west}
