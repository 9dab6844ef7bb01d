# One detected lane line.
string role               # left | right | center (left/right: boundaries of the ego lane)
float32 confidence        # [0, 1]
float32 x1                # end points in pixels of the original image, origin top-left
float32 y1
float32 x2
float32 y2
geometry_msgs/Point[] points_base_link  # the line on the ground plane in base_link (m), near to far
