# Command arbitration on the car (nodes/command_mux, minicity_autonomy.mux.MuxParams): priority mux
# teleop > safety > autonomy. limits.yaml is loaded under ~limits; every output is clamped to it and
# moves at most at its acceleration, deceleration and steering-rate limits, whatever its source.
priorities: [teleop, safety, autonomy]   # highest first; names of the mux inputs
timeouts:                    # s, an input older than this (by its stamp) is stale and cannot be selected (default 0.2)
  teleop: 0.2                #    teleop: also how long a teleop/deadman "held" counts
  safety: 0.2
  autonomy: 0.2
teleop_release: stop         # stop | yield: deadman released -> zero command (stop) or hand over to lower inputs (yield)
watchdog_hold: 1.0           # s, after the selected input goes stale the car holds zero speed this long
                             #    before a lower-priority input may take over (default 1.0)
rate: 50.0                   # Hz, output rate on ackermann_cmd (default 50)
allow_reverse: false         # bool, false: a negative speed from any input is output as 0 (default false)
stamp_future_tolerance: 0.05 # s, a command stamped further in the future than this, or stamped 0, is stale (default 0.05)
