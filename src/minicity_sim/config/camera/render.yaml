# SIL camera renderer (minicity_sim.camera.CameraRenderer): a top-down floor texture of the map's
# markings, warped into the camera each frame, with per-frame lighting, blur and noise variation.
texture_resolution_m: 0.005        # m per texture pixel (default 0.005; smaller = sharper, more memory)
texture_margin_m: 1.0              # m of floor drawn around the markings' bounding box (default 1.0)
floor_bgr: [88, 90, 92]            # bgr8 floor colour (default [88, 90, 92], dark grey MiniCity floor)
floor_texture_std: 6.0             # grey levels, std dev of the static floor grain (default 6.0)
white_bgr: [235, 235, 235]         # bgr8 white outer lines (default [235, 235, 235])
yellow_bgr: [30, 200, 235]         # bgr8 yellow centre line (default [30, 200, 235])
stop_bgr: [235, 235, 235]          # bgr8 stop lines (default [235, 235, 235])
background_bgr: [150, 140, 130]    # bgr8 wall above the horizon / beyond max_range_m (default [150, 140, 130])
max_range_m: 6.0                   # m, farther ground is drawn as background (default 6.0)
dash_length_m: 0.10                # m, dash length of dashed markings (default 0.10)
dash_gap_m: 0.10                   # m, gap between dashes (default 0.10)
gain_range: [0.8, 1.2]             # unitless, per-frame lighting gain range (default [0.8, 1.2])
offset_range: [-15.0, 15.0]        # grey levels, per-frame brightness offset range (default [-15, 15])
blur_sigma_range: [0.0, 1.0]       # px, per-frame Gaussian blur sigma range; < 0.3 = no blur (default [0, 1])
noise_std: 3.0                     # grey levels, per-pixel Gaussian noise std dev (default 3.0; 0 = off)
noise_bank: 4                      # count, pre-generated noise frames cycled randomly (default 4)
reference_width: 640               # px, camera width at which blur_sigma_range and noise_std are given; a camera
                                   # of another width scales both by width/reference_width (the SIL's 320x240
                                   # camera: half), so its frames match 640x480 ones downscaled (default 640)
seed: 0                            # rng seed of the per-frame variation (default 0)
