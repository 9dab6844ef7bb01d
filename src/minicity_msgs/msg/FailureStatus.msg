# Ground truth a car publishes about its own injected failure (latched, on change) so that
# every recording carries labels.
Header header
string vehicle_id        # e.g. car1
string mode              # nominal | periodic | lane_shift | speeding | manual
bool unsafe              # false for nominal, true for every failure mode
string profile           # profile file name the parameters were drawn from
string[] param_names     # parameter names (SI units, see the profile yaml; `severity` in [0, 1] for a
                         # severity-scaled failure profile)
float64[] param_values   # values actually drawn for this run, same order
