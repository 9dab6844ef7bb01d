# A car's streaming-detector state, published by an intersection computer for the next one
# (latched, /intersection/handover/<car>): the next computer continues from it (failure_detector.yaml
# handover_max_age_s).
Header header            # stamp: grid time of the last pose sample the state includes; frame_id unused
string vehicle_id        # e.g. car1
string intersection_id   # the publishing computer
string model             # the network it belongs to (kind:training data sha256:parameters); others refuse it
float32[] state          # the recurrent state
float32 cusum            # the alarm's evidence S
bool alarmed             # the alarm (the car is flagged)
