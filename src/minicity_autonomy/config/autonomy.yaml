# Planner + controller node (nodes/autonomy). planner.yaml, controller.yaml and limits.yaml are
# loaded under ~planner, ~controller and ~limits.
rate: 20.0                 # Hz, planning and control rate (default 20; the batch SIL uses the same period)
map: minicity              # HD map name or yaml path (default minicity)
localization:
  body_offset_x: 0.165     # m, mocap rigid-body origin ahead of base_link (rear axle) (default 0.165)
  speed_window: 0.1        # s, speed is estimated from the pose this long ago (default 0.1)
synthetic_manual_driver: true   # manual mode: the SIL's synthetic reckless driver drives (car.launch sets it to $(arg sim))
intersection:              # the car's side of the intelligent intersection (minicity_autonomy.intersection_client)
  request_distance: 1.5    # m before the stop line at which reservations are requested (default 1.5)
  retry_period: 0.5        # s between requests while rejected (default 0.5)
  warning_timeout: 1.5     # s, an intersection warning not refreshed for this long counts as cleared (default 1.5)
