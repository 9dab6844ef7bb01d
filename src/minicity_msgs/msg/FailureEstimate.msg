# The intersection's estimate that one vehicle is failing (FailureNet or a baseline).
Header header            # stamp: time of the newest pose in the input window; frame_id: world
string vehicle_id        # e.g. car1
float32 probability      # estimated P(unsafe) in [0, 1]
bool unsafe              # probability > detection threshold Z_bar
float32 threshold        # the detection threshold Z_bar used
string model             # e.g. failurenet-lstm, speed-threshold
uint32 window_length     # number of poses L in the input window
