# Lane-detector colour profile: DeepPiCar (1/10 hobby car, orange wooden floor, blue/green painter's
# tape lane lines on both sides). Keys and units as in minicity.yaml.
name: deeppicar
work_width: 320                # px
roi: [[0.0, 1.0], [0.0, 0.45], [1.0, 0.45], [1.0, 1.0]]
ego_x_frac: 0.5                # fraction of width, image column of the car centre (default 0.5)
max_wrong_lean: 0.3            # dx/dy, how far a left line may lean like a right one and vice versa (default 0.3)
near_pick_conf_ratio: 0.6      # per side, the line nearest the car among those with >= this x the best confidence (default 0.6)
min_lane_width_frac: 0.3       # fraction of width at the ROI bottom, least gap between left and right line (default 0.2)
left_boundary: outer
colours:
  tape:
    role: side                 # anything bluish/greenish on the orange floor (floor H ~15-26, S > 140)
    hsv_lo: [30, 35, 30]
    hsv_hi: [130, 255, 255]
canny: [50, 150]
hough: {threshold: 10, min_line_length_frac: 0.08, max_line_gap_frac: 0.1}
min_abs_slope: 0.2
max_abs_slope: 50.0
cluster_tol_frac: 0.06
cluster_angle_deg: 20.0
band_refine_frac: 0.06         # fraction of work_width, half window to re-centre a line on its painted band (default 0.06)
max_segments: 60               # count, longest Hough segments kept per colour (speed; default 60)
min_support_frac: 0.2
full_support_frac: 0.5
residual_scale_frac: 0.04
min_confidence: 0.15
smoothing: 0.5
smoothing_gate_frac: 0.1
black_v_max: 15
saturated_frac: 0.95
uniform_v_std: 2.0
