# Hand annotations of the real lane images under ../shared/external/lane_images (read off the images
# with a pixel ruler): the column (px, original image, origin top-left) where the centre of the ego
# lane's left / right boundary (or the yellow centre line) crosses image row `row`. null = the line
# is not painted on that row (dash gap, out of view); the test then only checks the other roles.
# tol_frac: allowed |detected - annotated| as a fraction of the image width.
tol_frac: 0.04
images:
  - {path: udacity_lanelines_p1/test_images/solidWhiteRight.jpg, profile: udacity, row: 459, left: null, right: 720}
  - {path: udacity_lanelines_p1/test_images/solidYellowLeft.jpg, profile: udacity, row: 459, left: 270, right: 720}
  - {path: udacity_advanced_lane_lines/test_images/test3.jpg, profile: udacity, row: 612, left: 384, right: 960}
  - {path: udacity_advanced_lane_lines/test_images/straight_lines1.jpg, profile: udacity, row: 612, left: 361, right: null}
  - {path: duckietown/lib_dt_computer_vision/image0.jpg, profile: duckietown, row: 408, center: 46, right: 569}
  - {path: duckietown/lx_visual_control/pic3_rect.png, profile: duckietown, row: 408, center: 34, right: 555}
  - {path: duckietown/lx_visual_control/pic10.png, profile: duckietown, row: 408, center: 53, right: 569}
  - {path: deeppicar/frames_every10th/video01_040_054.png, profile: deeppicar, row: 204, right: 194}
  - {path: deeppicar/frames_every10th/video01_090_077.png, profile: deeppicar, row: 204, left: 58}
  - {path: deeppicar/frames_every10th/video01_190_069.png, profile: deeppicar, row: 204, left: 103}
