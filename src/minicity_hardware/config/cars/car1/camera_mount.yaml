# Mounting extrinsics of car1's forward camera (measure on the car, README step 5): pose of the camera body (x forward, y left, z up, like
# base_link) in base_link (REP-103; base_link on the ground under the rear axle). Positive pitch looks down.
# With front_camera.yaml this sees the ground from ~0.35 m to beyond 2.5 m ahead (horizon at row ~93).
x: 0.25       # m, forward of base_link (default 0.25)
y: 0.0        # m, left of base_link (default 0.0)
z: 0.18       # m, height above the ground (default 0.18)
roll: 0.0     # rad (default 0.0)
pitch: 0.42   # rad, down tilt, ~24 deg (default 0.42)
yaw: 0.0      # rad, left of straight ahead (default 0.0)
