# Lane-detector colour profile: Udacity highway dash-cam frames (yellow solid left line, white
# solid/dashed right line, hood at the bottom). Keys and units as in minicity.yaml.
name: udacity
work_width: 320                # px
roi: [[0.06, 0.92], [0.44, 0.62], [0.56, 0.62], [0.98, 0.92]]   # trapezoid above the hood
ego_x_frac: 0.5                # fraction of width, image column of the car centre (default 0.5)
max_wrong_lean: 0.3            # dx/dy, how far a left line may lean like a right one and vice versa (default 0.3)
near_pick_conf_ratio: 0.6      # per side, the line nearest the car among those with >= this x the best confidence (default 0.6)
min_lane_width_frac: 0.2       # fraction of width at the ROI bottom, least gap between left and right line (default 0.2)
left_boundary: outer           # the yellow line is the road's left edge, an outer line
colours:
  white:
    role: side
    hsv_lo: [0, 0, 180]
    hsv_hi: [180, 45, 255]
    v_above_median: 45         # grey levels above the ROI median V
  yellow:
    role: left
    hsv_lo: [12, 70, 110]
    hsv_hi: [35, 255, 255]
canny: [50, 150]
hough: {threshold: 10, min_line_length_frac: 0.08, max_line_gap_frac: 0.2}
min_abs_slope: 0.35
max_abs_slope: 20.0
cluster_tol_frac: 0.05
cluster_angle_deg: 12.0
band_refine_frac: 0.06         # fraction of work_width, half window to re-centre a line on its painted band (default 0.06)
max_segments: 60               # count, longest Hough segments kept per colour (speed; default 60)
min_support_frac: 0.15
full_support_frac: 0.5
residual_scale_frac: 0.03
min_confidence: 0.15
smoothing: 0.5
smoothing_gate_frac: 0.1
black_v_max: 20
saturated_frac: 0.95
uniform_v_std: 2.0
