# The intersection's estimate that one vehicle is failing (FailureNet or a baseline).
Header header            # stamp: time of the newest pose in the input window; frame_id: world
string vehicle_id        # e.g. car1
float32 probability      # estimated P(unsafe) in [0, 1]
bool unsafe              # the vehicle is flagged (windowed: probability >= Z_bar with the hold rules; streaming: its alarm)
float32 threshold        # the detection threshold Z_bar used (streaming: 0.5 on the step's probability, not the decision)
string model             # e.g. failurenet-lstm, speed-threshold
uint32 window_length     # number of poses L in the input window; 0: a streaming model (state over the whole track)
