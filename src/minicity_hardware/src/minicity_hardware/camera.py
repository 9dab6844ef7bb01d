"""Forward camera of a real car through OpenCV: V4L2 device, GStreamer pipeline or a video file.

``device`` selects the source: a path under /dev (V4L2, with ``width``, ``height``, ``fps`` and the
``pixel_format`` fourcc requested from the driver), a digit (V4L2 index), a string containing ``!``
(GStreamer pipeline ending in ``appsink``, e.g. a CSI camera's ``nvarguscamerasrc`` or ``libcamerasrc``;
the pipeline's caps set the frame size), or a video file (replayed at ``fps``, looped when ``loop_file``).
A pipeline needs an OpenCV built with GStreamer: the pip wheel ``opencv-python-headless`` has none, so a
car with a GStreamer camera installs with the system's OpenCV (``MINICITY_SYSTEM_OPENCV=1 make
setup-car``); :func:`check_backend` refuses a pipeline at start-up otherwise, naming that fix.
Frames are stamped when the grab returns. Pacing: frame k is due one period after frame k-1; a frame
grabbed more than a period after it was due (the node fell behind, e.g. after a stall) is dropped and
counted, and the schedule restarts from it. A source that stops delivering is released and re-opened
every ``reconnect_interval`` s (an unplugged USB camera comes back under the same udev name).
"""
from __future__ import annotations

import re
import time
from dataclasses import dataclass
from pathlib import Path

import cv2

from minicity_common.params import ParameterError, require_finite


class CameraError(RuntimeError):
    """The source cannot be opened or read."""


@dataclass
class CameraParams:
    """Parameters of the camera driver (config/camera_driver.yaml; car files from car.launch)."""
    device: str = "/dev/camera"        # V4L2 path/index, GStreamer pipeline or video file
    width: int = 640                   # px, requested capture width (must match the calibration)
    height: int = 480                  # px, requested capture height
    fps: float = 30.0                  # Hz, requested rate and publishing schedule
    pixel_format: str = "MJPG"         # V4L2 fourcc requested (MJPG, YUYV, ...); "" = driver default
    frame_id: str = "camera_optical"   # optical frame of image and camera_info (car.launch: <car>/camera_optical)
    intrinsics: str = ""               # camera_calibration yaml of this camera (required)
    extrinsics: str = ""               # mount yaml of this camera (checked with the intrinsics; required)
    loop_file: bool = True             # a video file restarts at its end
    reconnect_interval: float = 1.0    # s, between re-open attempts

    def validate(self, origin: str) -> None:
        require_finite(origin, fps=self.fps, reconnect_interval=self.reconnect_interval)
        if not str(self.device):
            raise ParameterError(f"{origin}: 'device' is empty")
        if not (isinstance(self.width, int) and isinstance(self.height, int) and self.width > 0 and self.height > 0):
            raise ParameterError(f"{origin}: 'width' and 'height' must be positive integers")
        if self.fps <= 0 or self.reconnect_interval <= 0:
            raise ParameterError(f"{origin}: 'fps' and 'reconnect_interval' must be positive")
        if self.pixel_format and len(self.pixel_format) != 4:
            raise ParameterError(f"{origin}: 'pixel_format' must be a 4-letter fourcc or empty, got {self.pixel_format!r}")
        if not self.intrinsics or not self.extrinsics:
            raise ParameterError(f"{origin}: 'intrinsics' and 'extrinsics' (the car's calibration files) are required")


def source_kind(device: str) -> str:
    device = str(device)
    if "!" in device:
        return "gstreamer"
    if device.isdigit() or device.startswith("/dev/"):
        return "v4l2"
    return "file"


def has_gstreamer(build_info: str) -> bool:
    """Whether ``cv2.getBuildInformation()`` lists the GStreamer video I/O backend ("GStreamer: YES (1.22.0)")."""
    found = re.search(r"^\s*GStreamer:\s*(\S+)", build_info, re.MULTILINE)
    return found is not None and found.group(1) == "YES"


def check_backend(p: CameraParams, origin: str = "camera_driver", build_info: str | None = None) -> None:
    """Start-up check: a GStreamer pipeline as ``device`` needs an OpenCV with the GStreamer backend. Without
    it every open fails the same way, so the driver stops at once instead of retrying."""
    if source_kind(p.device) != "gstreamer":
        return
    if not has_gstreamer(cv2.getBuildInformation() if build_info is None else build_info):
        raise CameraError(
            f"{origin}: 'device' is a GStreamer pipeline ({p.device!r}), but this OpenCV {cv2.__version__} "
            f"({cv2.__file__}) was built without GStreamer (the pip wheel opencv-python-headless has none). "
            "Install the car with the system's OpenCV: MINICITY_SYSTEM_OPENCV=1 make setup-car (JetPack's OpenCV "
            "or the distribution's python3-opencv, both with GStreamer); or set 'device' to a V4L2 device")


def open_capture(p: CameraParams, build_info: str | None = None, capture=cv2.VideoCapture) -> cv2.VideoCapture:
    """Open ``p.device`` with the backend of its kind (``capture``: OpenCV's VideoCapture, or a stand-in)."""
    kind = source_kind(p.device)
    if kind == "gstreamer":
        check_backend(p, build_info=build_info)
        cap = capture(p.device, cv2.CAP_GSTREAMER)
    elif kind == "v4l2":
        cap = capture(int(p.device) if p.device.isdigit() else p.device, cv2.CAP_V4L2)
        if cap.isOpened():
            if p.pixel_format:
                cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*p.pixel_format))
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, p.width)
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, p.height)
            cap.set(cv2.CAP_PROP_FPS, p.fps)
            cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)     # a short driver queue keeps capture stamps fresh
    else:
        if not Path(p.device).is_file():
            raise CameraError(f"camera device {p.device!r}: no such video file (or use /dev/videoN)")
        cap = capture(p.device)
    if not cap.isOpened():
        cap.release()
        raise CameraError(f"cannot open camera {p.device!r} ({kind})")
    return cap


class FramePacer:
    """The publishing schedule: which grabbed frames to publish and which are late (dropped, counted)."""

    def __init__(self, fps: float):
        self.period = 1.0 / fps
        self.due = None
        self.published = self.dropped = 0

    def wait(self, now: float) -> float:
        """Seconds until the next frame is due (0 when due or never started)."""
        return 0.0 if self.due is None else max(0.0, self.due - now)

    def accept(self, t: float) -> bool:
        if self.due is None:
            self.due = t
        late = t - self.due > self.period
        self.due = (t if late else self.due) + self.period
        if late:
            self.dropped += 1
            return False
        self.published += 1
        return True

    def restart(self) -> None:
        self.due = None


class CameraSource:
    """Grabs frames, re-opening the source when it stops; ``grab`` returns (frame, stamp wall s) or None."""

    def __init__(self, params: CameraParams, opener=open_capture, clock=time.time, sleep=time.sleep):
        self.p = params
        self.kind = source_kind(params.device)
        self._open, self._clock, self._sleep = opener, clock, sleep
        self.cap = None
        self.pacer = FramePacer(params.fps)
        self.reconnects = 0
        self.bad_frames = 0
        self.last_error = ""
        self._next_try = 0.0
        self._opened_once = False

    def _ensure_open(self) -> bool:
        if self.cap is not None:
            return True
        now = time.monotonic()
        if now < self._next_try:
            self._sleep(min(0.1, self._next_try - now))
            return False
        self._next_try = now + self.p.reconnect_interval
        try:
            self.cap = self._open(self.p)
        except CameraError as exc:
            self.last_error = str(exc)
            return False
        self.reconnects += int(self._opened_once)
        self._opened_once = True
        self.pacer.restart()
        return True

    def _lost(self, why: str) -> None:
        self.last_error = why
        if self.cap is not None:
            self.cap.release()
        self.cap = None

    def grab(self):
        if not self._ensure_open():
            return None
        if self.kind == "file":
            self._sleep(self.pacer.wait(time.monotonic()))   # a file is replayed at fps, not as fast as it decodes
        if not self.cap.grab():
            if self.kind == "file" and self.p.loop_file and self.cap.set(cv2.CAP_PROP_POS_FRAMES, 0) \
                    and self.cap.grab():
                pass
            else:
                self._lost(f"{self.p.device}: no frame (device gone or end of file)")
                return None
        stamp = self._clock()
        if not self.pacer.accept(time.monotonic()):
            return None
        ok, frame = self.cap.retrieve()
        if not ok or frame is None:
            self._lost(f"{self.p.device}: frame could not be decoded")
            return None
        if frame.ndim == 2:
            frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
        if (frame.shape[1], frame.shape[0]) != (self.p.width, self.p.height):
            self.bad_frames += 1
            self.last_error = (f"{self.p.device}: frame {frame.shape[1]}x{frame.shape[0]} does not match "
                               f"width x height {self.p.width}x{self.p.height} of the calibration")
            return None
        return frame, stamp

    def close(self) -> None:
        if self.cap is not None:
            self.cap.release()
        self.cap = None
