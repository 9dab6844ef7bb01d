"""minicity_hardware.camera: source selection, the late-frame policy, reconnects, on a real video file;
GStreamer pipelines (CSI cameras): refused at start-up without OpenCV's GStreamer backend, opened with it."""
import os

import cv2
import numpy as np
import pytest

from minicity_common.params import ParameterError, params_from_dict
from minicity_hardware.camera import (CameraError, CameraParams, CameraSource, FramePacer, check_backend, has_gstreamer,
                                      open_capture, source_kind)

# the Video I/O lines of cv2.getBuildInformation(): the pip wheel's, and Debian 12's python3-opencv's
WITHOUT_GSTREAMER = "  Video I/O:\n    DC1394:                      NO\n    FFMPEG:                      YES\n" \
                    "    GStreamer:                   NO\n    v4l/v4l2:                    YES (linux/videodev2.h)\n"
WITH_GSTREAMER = WITHOUT_GSTREAMER.replace("GStreamer:                   NO", "GStreamer:                   YES (1.22.0)")
PIPELINE = "nvarguscamerasrc ! video/x-raw(memory:NVMM),width=320,height=240 ! nvvidconv ! videoconvert ! appsink"


def test_source_kinds():
    assert source_kind("/dev/video0") == "v4l2" and source_kind("2") == "v4l2"
    assert source_kind("v4l2src device=/dev/video0 ! videoconvert ! appsink") == "gstreamer"
    assert source_kind("drive.avi") == "file"


def test_pacer_publishes_on_time_frames_and_drops_late_ones():
    pacer = FramePacer(10.0)
    assert all(pacer.accept(t * 0.1) for t in range(5))
    assert not pacer.accept(0.4 + 0.35)                 # the node stalled: more than a period late
    assert pacer.accept(0.8)                            # schedule restarted from the dropped frame
    assert (pacer.published, pacer.dropped) == (6, 1)


def test_video_file_frames_and_reconnect(shared_dir, tmp_path):
    video = shared_dir / "external" / "lane_images" / "deeppicar" / "video01.avi"
    p = CameraParams(device=str(video), width=320, height=240, fps=200.0, intrinsics="x", extrinsics="y",
                     reconnect_interval=0.01)
    src = CameraSource(p)
    frames = [src.grab() for _ in range(230)]          # 222 frames, then the file loops
    got = [f for f in frames if f is not None]
    # every call grabbed a frame (the file looped after its 222nd): published, or dropped as late when
    # this process was descheduled for more than a period (a loaded machine), never lost
    assert len(got) + src.pacer.dropped == 230 and len(got) >= 115
    assert got[0][0].shape == (240, 320, 3) and got[1][1] >= got[0][1]
    assert src.reconnects == 0
    wrong = CameraSource(CameraParams(device=str(video), width=640, height=480, intrinsics="x", extrinsics="y"))
    assert wrong.grab() is None and "does not match" in wrong.last_error and wrong.bad_frames == 1
    missing = CameraSource(CameraParams(device=str(tmp_path / "gone.avi"), intrinsics="x", extrinsics="y",
                                        reconnect_interval=0.01))
    assert missing.grab() is None and "no such video file" in missing.last_error
    with pytest.raises(CameraError, match="cannot open"):
        open_capture(CameraParams(device="/dev/video_does_not_exist", intrinsics="x", extrinsics="y"))


def test_parameters_checked_by_name():
    with pytest.raises(ParameterError, match="intrinsics"):
        params_from_dict(CameraParams, {}, origin="/car1/camera_driver")
    with pytest.raises(ParameterError, match="pixel_format"):
        params_from_dict(CameraParams, {"pixel_format": "MJPEG", "intrinsics": "a", "extrinsics": "b"}, origin="/c")


def test_a_source_that_disappears_is_reopened_when_it_is_back(shared_dir, tmp_path):
    import shutil
    video = tmp_path / "camera.avi"
    shutil.copyfile(shared_dir / "external" / "lane_images" / "deeppicar" / "video01.avi", video)
    src = CameraSource(CameraParams(device=str(video), width=320, height=240, fps=500.0, intrinsics="x",
                                    extrinsics="y", loop_file=False, reconnect_interval=0.01))
    frames = calls = 0
    while "no frame" not in src.last_error and calls < 400:             # to the end of the "stream": lost
        frames += src.grab() is not None
        calls += 1
    assert src.cap is None and frames + src.pacer.dropped == 222 and frames >= 111   # late frames are dropped
    video.rename(tmp_path / "unplugged.avi")
    import time
    for _ in range(5):
        assert src.grab() is None
        time.sleep(0.02)
    assert "no such video file" in src.last_error and src.reconnects == 0
    (tmp_path / "unplugged.avi").rename(video)
    time.sleep(0.02)
    got = [src.grab() for _ in range(5)]
    assert any(g is not None for g in got) and src.reconnects == 1


def test_gstreamer_backend_read_from_the_build_information():
    assert has_gstreamer(WITH_GSTREAMER) and not has_gstreamer(WITHOUT_GSTREAMER)
    assert not has_gstreamer("  Video I/O:\n    FFMPEG:                      YES\n")      # no line at all
    if hasattr(cv2.videoio_registry, "hasBackend"):          # this OpenCV's own word agrees (not in 4.2)
        assert has_gstreamer(cv2.getBuildInformation()) == cv2.videoio_registry.hasBackend(cv2.CAP_GSTREAMER)


def test_a_pipeline_without_gstreamer_is_refused_at_start_up_naming_the_fix():
    p = CameraParams(device=PIPELINE, width=320, height=240, intrinsics="x", extrinsics="y")
    infos = [WITHOUT_GSTREAMER]
    if not has_gstreamer(cv2.getBuildInformation()):
        infos.append(None)                      # this machine's OpenCV as it is (the pip wheel has no GStreamer)
    for info in infos:
        with pytest.raises(CameraError) as err:
            check_backend(p, origin="/car1/camera_driver", build_info=info)
        message = str(err.value)
        assert message.startswith("/car1/camera_driver: 'device' is a GStreamer pipeline")
        assert PIPELINE in message and "MINICITY_SYSTEM_OPENCV=1 make setup-car" in message
        with pytest.raises(CameraError, match="MINICITY_SYSTEM_OPENCV=1"):
            open_capture(p, build_info=info, capture=lambda *a: pytest.fail("opened without a GStreamer backend"))
    for device in ("/dev/camera", "0", "drive.avi"):                 # other sources need no GStreamer
        check_backend(CameraParams(device=device, intrinsics="x", extrinsics="y"), build_info=WITHOUT_GSTREAMER)


class RecordingCapture:
    """A VideoCapture stand-in: records how it was opened and what was set, delivers 320x240 frames."""
    opened = []

    def __init__(self, *args):
        RecordingCapture.opened.append(args)
        self.props = {}

    def isOpened(self):
        return True

    def set(self, prop, value):
        self.props[prop] = value
        return True

    def grab(self):
        return True

    def retrieve(self):
        return True, np.zeros((240, 320, 3), np.uint8)

    def release(self):
        pass


def test_a_pipeline_is_opened_with_the_gstreamer_backend_when_opencv_has_it():
    RecordingCapture.opened = []
    p = CameraParams(device=PIPELINE, width=320, height=240, intrinsics="x", extrinsics="y")
    check_backend(p, build_info=WITH_GSTREAMER)
    cap = open_capture(p, build_info=WITH_GSTREAMER, capture=RecordingCapture)
    assert RecordingCapture.opened == [(PIPELINE, cv2.CAP_GSTREAMER)]
    assert cap.props == {}                                   # the pipeline's caps set size and rate, not V4L2 properties
    src = CameraSource(p, opener=lambda params: open_capture(params, build_info=WITH_GSTREAMER, capture=RecordingCapture))
    frame, _ = src.grab()
    assert frame.shape == (240, 320, 3) and src.kind == "gstreamer" and len(RecordingCapture.opened) == 2
    v4l2 = open_capture(CameraParams(device="/dev/video7", intrinsics="x", extrinsics="y"), capture=RecordingCapture)
    assert RecordingCapture.opened[-1] == ("/dev/video7", cv2.CAP_V4L2) and v4l2.props[cv2.CAP_PROP_FRAME_WIDTH] == 640


def test_a_real_gstreamer_pipeline_delivers_frames():
    """With an OpenCV built with GStreamer (the system's: MINICITY_SYSTEM_OPENCV=1, as the car tests' venv of the
    ROS Python is made, which sets MINICITY_EXPECT_GSTREAMER=1 so that a missing backend fails here)."""
    if not has_gstreamer(cv2.getBuildInformation()):
        if os.environ.get("MINICITY_EXPECT_GSTREAMER") == "1":
            pytest.fail(f"{cv2.__file__} (OpenCV {cv2.__version__}) has no GStreamer backend")
        pytest.skip(f"OpenCV {cv2.__version__} ({cv2.__file__}) has no GStreamer backend")
    pipeline = ("videotestsrc pattern=ball num-buffers=300 ! video/x-raw,width=320,height=240,framerate=30/1 "
                "! videoconvert ! video/x-raw,format=BGR ! appsink")
    src = CameraSource(CameraParams(device=pipeline, width=320, height=240, fps=30.0, intrinsics="x", extrinsics="y"))
    frames = [src.grab() for _ in range(10)]
    assert src.cap is not None and src.cap.getBackendName() == "GSTREAMER", src.last_error
    got = [f for f in frames if f is not None]
    assert len(got) + src.pacer.dropped == 10 and len(got) >= 5
    assert got[0][0].shape == (240, 320, 3) and got[0][0].dtype == np.uint8 and got[0][0].any()
    src.close()
    wrong = CameraSource(CameraParams(device=pipeline, width=640, height=480, intrinsics="x", extrinsics="y"))
    assert wrong.grab() is None and wrong.bad_frames == 1 and "does not match" in wrong.last_error
    wrong.close()
