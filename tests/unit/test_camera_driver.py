"""minicity_hardware.camera: source selection, the late-frame policy, reconnects, on a real video file."""
import pytest

from minicity_common.params import ParameterError, params_from_dict
from minicity_hardware.camera import CameraError, CameraParams, CameraSource, FramePacer, open_capture, source_kind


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
