# Camera driver (minicity_hardware.camera.CameraParams). car.launch sets the car's intrinsics/extrinsics
# (config/cars/<car>/camera_intrinsics.yaml, camera_mount.yaml) and frame_id <car>/camera_optical.
device: /dev/camera          # V4L2 device (udev symlink, README), index, GStreamer pipeline or video file (default /dev/camera)
# A CSI camera is a GStreamer pipeline ending in appsink, with the calibration's size in its caps, e.g.
#   Jetson: nvarguscamerasrc ! video/x-raw(memory:NVMM),width=640,height=480,framerate=30/1 ! nvvidconv ! video/x-raw,format=BGRx ! videoconvert ! video/x-raw,format=BGR ! appsink drop=true max-buffers=1
#   Raspberry Pi: libcamerasrc ! video/x-raw,width=640,height=480,framerate=30/1 ! videoconvert ! video/x-raw,format=BGR ! appsink drop=true max-buffers=1
# It needs an OpenCV with GStreamer, the system's: install the car with MINICITY_SYSTEM_OPENCV=1 make setup-car
# (the pip wheel has none; the driver then stops at start-up saying so).
width: 640                   # px, capture width; must equal the calibration's image_width (default 640)
height: 480                  # px, capture height; must equal image_height (default 480)
fps: 30.0                    # Hz, requested frame rate and publishing schedule (default 30)
pixel_format: MJPG           # V4L2 fourcc to request (MJPG, YUYV, ...); "" = driver default (default MJPG)
frame_id: camera_optical     # optical frame of the image and camera_info (default camera_optical)
intrinsics: ""               # camera_calibration yaml (required; car.launch passes the car's)
extrinsics: ""               # mount yaml x y z roll pitch yaw (required; car.launch passes the car's)
loop_file: true              # a video file as device restarts at its end (default true)
reconnect_interval: 1.0      # s, between re-open attempts when the source is gone (default 1.0)
