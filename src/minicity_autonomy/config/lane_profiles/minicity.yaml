# Lane-detector colour profile: MiniCity floor and the SIL-rendered camera (dark grey floor, white
# outer lines, yellow centre line, right-hand traffic). Keys and units (defaults in lane_detection.py):
name: minicity
work_width: 320                # px, frames are downscaled to this width before detection (default 320)
roi: [[0.0, 1.0], [0.0, 0.28], [1.0, 0.28], [1.0, 1.0]]   # ROI polygon, [x, y] fractions of width/height
ego_x_frac: 0.5                # fraction of width, image column of the car's centre (default 0.5)
max_wrong_lean: 0.3            # dx/dy, how far a left line may lean like a right one and vice versa (default 0.3)
near_pick_conf_ratio: 0.6      # per side, the line nearest the car among those with >= this x the best confidence (default 0.6)
min_lane_width_frac: 0.2       # fraction of width at the ROI bottom, least gap between left and right line (default 0.2)
left_boundary: center          # center | outer: the ego lane's left boundary is the yellow centre line
colours:                       # paint colours: HSV ranges (H 0-180, S/V 0-255) and the role they play
  white:
    role: side                 # side: left or right outer line by position
    hsv_lo: [0, 0, 120]
    hsv_hi: [180, 60, 255]
    v_above_median: 50         # grey levels, V must also exceed the ROI's median V by this (lighting)
  yellow:
    role: center
    hsv_lo: [15, 90, 90]
    hsv_hi: [40, 255, 255]
canny: [50, 150]               # Canny hysteresis thresholds on the binary colour masks
hough:                         # cv2.HoughLinesP on the mask edges (rho 1 px, theta 1 deg)
  threshold: 12                # votes
  min_line_length_frac: 0.05   # fraction of the ROI height
  max_line_gap_frac: 0.05      # fraction of the ROI height
min_abs_slope: 0.25            # |dy/dx|, flatter segments (stop lines) are not lane lines
max_abs_slope: 50.0            # |dy/dx|
cluster_tol_frac: 0.04         # fraction of work_width, segment-to-line distance to join a line
cluster_angle_deg: 15.0        # deg, angle difference to join a line
band_refine_frac: 0.06         # fraction of work_width, half window to re-centre a line on its painted band (default 0.06)
max_segments: 60               # count, longest Hough segments kept per colour (speed; default 60)
min_support_frac: 0.15         # fraction of the ROI height, summed segment length of a line
full_support_frac: 0.6         # fraction of the ROI height per edge for confidence 1
residual_scale_frac: 0.02      # fraction of work_width, fit residual that costs confidence
min_confidence: 0.15           # lines below this are dropped
smoothing: 0.5                 # EMA weight of the previous frame (0 = off, < 1)
smoothing_gate_frac: 0.1       # fraction of width; larger jumps restart the EMA
black_v_max: 20                # mean V at or below this -> "black" frame, no lines
saturated_frac: 0.95           # fraction of V >= 250 -> "saturated" frame, no lines
uniform_v_std: 2.0             # std of V below this -> "uniform" frame, no lines
