# Planner + controller node (nodes/autonomy, minicity_autonomy.car_step.AutonomyParams). planner.yaml,
# controller.yaml and limits.yaml are loaded under ~planner, ~controller and ~limits.
rate: 20.0                 # Hz, planning and control rate (default 20; the batch SIL uses the same period)
map: city                  # HD map name or yaml path (default city; the figure-eight: minicity)
seed: 0                    # -, rng seed of routes, all-way-stop dwell jitter and the synthetic reckless driver (default 0; car.launch sets $(arg seed))
localization:
  body_offset_x: 0.165     # m, mocap rigid-body origin ahead of base_link (rear axle) (default 0.165)
  speed_window: 0.1        # s, speed is estimated from the pose this long ago (default 0.1)
  max_plausible_speed_mps: 3.0   # m/s, a pose implying more than this since the last accepted one is a mocap
                                 # outlier or identity swap and is dropped; after a gap longer than the planner's
                                 # localization_timeout any pose is accepted (the car was carried) (default 3.0)
synthetic_manual_driver: true   # bool, manual mode: the SIL's synthetic reckless driver drives (default true; car.launch sets it to $(arg sim))
allow_failure_injection: true   # bool, false: failure_status is ignored, the car stays nominal (default true; car.launch: $(arg sim) or allow_failure_injection)
failure_manager: failure_manager  # node name (relative to the car's namespace) whose failure_status is accepted; others are logged and ignored (default failure_manager)
intersection:              # the car's side of the intelligent intersection (minicity_autonomy.intersection_client)
  request_distance: 1.5    # m before the stop line at which reservations are requested (default 1.5)
  retry_period: 0.5        # s between requests while rejected (default 0.5)
  warning_timeout: 1.5     # s, an intersection warning not refreshed for this long counts as cleared (default 1.5)
  min_request_speed: 0.1   # m/s, arrival-time estimates of a request use at least this speed (default 0.1)
  heartbeat_timeout: 1.5   # s, a heard /intersection/<id>/signal_state or detector_status of the intersection the route approaches silent this long = intersection lost: hold at the stop line; also the age beyond which its light is dead (default 1.5)
  manager_gone_s: 30.0     # s, lost this long = gone for good: the all-way-stop rule applies (default 30)
