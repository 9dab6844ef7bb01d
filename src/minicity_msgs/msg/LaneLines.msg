# Lane lines detected in one camera frame.
Header header             # stamp and frame of the source image
LaneLine[] lines
float32 confidence        # overall confidence of the detection [0, 1]
float32 lane_offset_applied  # lateral shift (m) applied to the outer lines by the lane-offset failure (0 nominal)
