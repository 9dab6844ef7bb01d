# Failure manager node (nodes/failure_manager, failure_injection.manager.FailureManagerParams): the
# car's ground-truth failure status, drawn from a profile; car.launch sets every value from its args.
vehicle_id: ""                  # car name in the status (default "": the node's namespace)
mode: nominal                   # nominal | periodic | lane_shift | speeding | manual at start-up (default nominal)
profile: ""                     # profile name in config/profiles/ or (launch file only) a yaml path; "" = the mode's profile (default "")
seed: 0                         # -, rng seed of the drawn parameters (default 0)
allow_failure_injection: true   # bool, false: only nominal, set_failure_mode refuses every switch (default true; car.launch: $(arg sim) or allow_failure_injection)
