# Command arbitration on the car: priority mux teleop > safety > autonomy.
# The selected command is finally clamped to config/limits.yaml whatever its source.
priorities: [teleop, safety, autonomy]   # highest first; names of the mux inputs
timeouts:                    # s, an input older than this is stale and cannot be selected (default 0.2)
  teleop: 0.2
  safety: 0.2
  autonomy: 0.2
teleop_release: stop         # stop | yield: deadman released -> zero command (stop) or hand over to lower inputs (yield)
watchdog_hold: 1.0           # s, after the selected input goes stale the car holds zero speed this long
                             #    before a lower-priority input may take over (default 1.0)
