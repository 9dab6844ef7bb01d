# A second, smaller MiniCity map (same format as minicity.yaml, see the comments there): the
# intersection is off the origin, the blocks sit NW (made of two chained roads, to exercise explicit
# successors) and SE (a rectangle), lanes are 0.38 m wide. Units: m, deg (authored), m/s.
name: minicity_small
lane_width: 0.38
sample_step: 0.02
speed_limit: 0.45
connect_tolerance: 0.03
line_width: 0.05

intersections:
  - id: X1
    center: [1.0, -0.5]
    half_size: 1.15         # m
    entrance_length: 1.2    # m
    arms: {east: 0.0, north: 90.0, west: 180.0, south: 270.0}

roads:
  - id: nw_first
    start: {intersection: X1, arm: north}
    segments:
      - {straight: 1.35}
      - {arc: 90.0, radius: 1.1}
      - {straight: 0.7}
    lanes:
      forward: {id: nw_out, successors: [nw_out_2]}
      backward: {id: nw_in_2}
  - id: nw_second
    start: {pose: [-0.8, 3.1, 180.0]}
    segments:
      - {straight: 0.7}
      - {arc: 90.0, radius: 1.1}
      - {straight: 1.4}
      - {arc: 90.0, radius: 1.1}
      - {straight: 1.35}
    end: {intersection: X1, arm: west}
    lanes:
      forward: {id: nw_out_2}
      backward: {id: nw_in, successors: [nw_in_2]}
  - id: se_block
    start: {intersection: X1, arm: south}
    speed_limit: 0.4
    segments:
      - {straight: 1.35}
      - {arc: 90.0, radius: 1.1}
      - {straight: 2.0}
      - {arc: 90.0, radius: 1.1}
      - {straight: 1.4}
      - {arc: 90.0, radius: 1.1}
      - {straight: 1.95}
    end: {intersection: X1, arm: east}
    lanes:
      forward: {id: south_to_east}
      backward: {id: east_to_south}
