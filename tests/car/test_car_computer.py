"""A car computer's software under the Python running this test (scripts/run_car_tests.sh runs it under
Python 3.8, as on Noetic, and under the ROS Python with the distribution's OpenCV): every node a car starts
imports without the offline stack, and car.launch (sim:=false) runs on emulated hardware with roslaunch and
every node under this interpreter, against a real master."""
import json
import os
import shutil
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import pytest
import rospy
from sensor_msgs.msg import Image, Joy

from minicity_experiments.ros_session import ROOT, TopicProbe
from minicity_hardware import vesc
from minicity_hardware.camera import has_gstreamer
from minicity_hardware.emulators import VescEmulator
from minicity_msgs.msg import LaneLines

pytestmark = pytest.mark.ros
# the launch files of a car computer: its stack with the drivers, and the city's mocap client a car may run
CAR_LAUNCH_FILES = ("launch/car.launch", "launch/car_hardware.launch", "launch/mocap.launch")
# what the car profile does not install (requirements-car.txt), and the packages above the car's layer
OFFLINE = {"torch", "matplotlib", "ncps", "rosbags", "tqdm", "safetensors",
           "minicity_sim", "minicity_learning", "minicity_experiments", "intersection_manager"}
CAR1 = ROOT / "src" / "minicity_hardware" / "config" / "cars" / "car1"


def car_nodes():
    """(package, node file) of every node of ours the car's launch files can start."""
    nodes = set()
    for launch in CAR_LAUNCH_FILES:
        for node in ET.parse(ROOT / launch).getroot().iter("node"):
            path = ROOT / "src" / node.get("pkg") / "nodes" / node.get("type")
            if path.is_file():
                nodes.add((node.get("pkg"), path))
    return sorted(nodes)


def test_every_car_node_imports_without_the_offline_stack():
    nodes = car_nodes()
    assert {path.name for _, path in nodes} >= {"camera_driver", "vesc_driver", "natnet_client", "lane_detector",
                                                "autonomy", "command_mux", "noisy_driver", "failure_manager",
                                                "joy_teleop", "joy_reader"}
    # each node's module runs up to its main() guard in one fresh interpreter; what each one added is reported
    probe = ("import json, runpy, sys\n"
             "pulled = {}\n"
             "for path in sys.argv[1:]:\n"
             "    before = set(sys.modules)\n"
             "    runpy.run_path(path, run_name='car_node_import_check')\n"
             "    pulled[path] = sorted({m.split('.')[0] for m in set(sys.modules) - before})\n"
             "print(json.dumps(pulled))\n")
    out = subprocess.run([sys.executable, "-c", probe, *map(str, (path for _, path in nodes))],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    pulled = json.loads(out.stdout.splitlines()[-1])
    offending = {Path(p).name: sorted(OFFLINE & set(mods)) for p, mods in pulled.items() if OFFLINE & set(mods)}
    assert not offending, f"car nodes importing what a car does not install: {offending}"
    assert {"rospy", "numpy", "cv2", "scipy"} <= set().union(*pulled.values())        # the probe sees imports


def this_python_env(ros):
    """The session's environment with the nodes run by this interpreter: roslaunch starts a node's file through
    its ``#!/usr/bin/env python3``, so this interpreter's directory goes first on PATH, and the workspace's
    devel space (and any other sourced workspace's) leaves CMAKE_PREFIX_PATH (their relays would name the
    Python the workspace was built with); its messages stay on PYTHONPATH."""
    env = dict(ros.env)
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env["PATH"]
    root = str(ROOT.resolve())

    def workspace(p):          # this checkout's, or any other catkin workspace a shell has sourced
        real = os.path.realpath(p)
        return ((real + os.sep).startswith(root + os.sep)
                or (os.path.isfile(os.path.join(real, ".catkin")) and not real.startswith(("/usr", "/opt/ros"))))
    env["CMAKE_PREFIX_PATH"] = os.pathsep.join(
        p for p in env.get("CMAKE_PREFIX_PATH", "").split(os.pathsep) if p and not workspace(p))
    return env


def interpreter_of(pid):
    return os.path.realpath(f"/proc/{pid}/exe")


def test_car_launch_runs_every_node_under_this_python(ros, rospy_node, shared_dir, tmp_path):
    """camera (a 640x480 video of DeepPiCar frames, looped) -> lane detector; Joy -> joy_teleop -> command_mux
    -> vesc_driver -> serial packets of the emulated VESC; deadman released -> zero speed."""
    video = tmp_path / "deeppicar640.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (640, 480))
    for png in sorted((shared_dir / "external" / "lane_images" / "deeppicar" / "frames_every10th").glob("*.png")):
        writer.write(cv2.resize(cv2.imread(str(png)), (640, 480)))
    writer.release()
    emu = VescEmulator(tmp_path / "vesc")
    emu.connect()
    proc = ros.popen([sys.executable, shutil.which("roslaunch"), "--wait", "--screen", str(ROOT / "launch" / "car.launch"),
                      "car:=car1", "sim:=false", "joystick:=true", f"camera_device:={video}", f"vesc_port:={emu.link}"],
                     name="roslaunch-car-this-python", env=this_python_env(ros))
    try:
        ros.wait_for_topic("/car1/vesc/sensors/core", timeout=90)
        names = ["failure_manager", "lane_detector", "autonomy", "noisy_driver", "command_mux", "joy_teleop",
                 "camera_driver", "vesc_driver"]
        python = os.path.realpath(sys.executable)
        assert {n: interpreter_of(ros.node_pid(proc, n)) for n in names} == {n: python for n in names}
        assert interpreter_of(proc.pid) == python                                  # roslaunch itself too
        lines = TopicProbe("/car1/lane_lines", LaneLines)
        lines.wait(5, timeout=60)                                  # camera driver -> lane detector, 640x480
        joy = rospy.Publisher("/car1/joy", Joy, queue_size=1)
        subscribed_by = time.monotonic() + 20
        while joy.get_num_connections() == 0:
            assert time.monotonic() < subscribed_by, "joy_teleop did not subscribe to /car1/joy"
            time.sleep(0.05)
        axes = [0.0, 0.5, 0.0, -0.5, 0.0, 0.0, 0.0, 0.0]
        t0 = time.monotonic()
        while time.monotonic() < t0 + 2.0:                         # deadman (button 4) held, stick forward
            joy.publish(Joy(axes=axes, buttons=[0, 0, 0, 0, 1, 0, 0, 0]))
            time.sleep(0.02)
        driving = [v for _, _, v in emu.commands(t0, vesc.COMM_SET_RPM)]
        assert driving and max(abs(v) for v in driving) > 0, emu.commands(t0)[-10:]
        assert emu.commands(t0, vesc.COMM_SET_SERVO_POS)
        t1 = time.monotonic()
        while time.monotonic() < t1 + 2.0:                         # deadman released
            joy.publish(Joy(axes=axes, buttons=[0] * 8))
            time.sleep(0.02)
        assert {v for _, _, v in emu.commands(t1 + 1.0, vesc.COMM_SET_RPM)} <= {0.0}
        ros.check_alive()
        assert not ros.callback_errors()
        joy.unregister()
        lines.close()
    finally:
        ros.stop(proc)
        emu.disconnect()


def test_camera_driver_with_a_gstreamer_pipeline(ros, rospy_node):
    """Without OpenCV's GStreamer backend (the pip wheel) the driver stops at start-up naming the fix; with it
    (the system's OpenCV) it publishes the pipeline's frames."""
    ns = "/gsttest/camera_driver"
    rospy.set_param(ns, {"device": "videotestsrc pattern=ball ! video/x-raw,width=640,height=480,framerate=30/1 "
                                   "! videoconvert ! video/x-raw,format=BGR ! appsink drop=true max-buffers=1",
                         "width": 640, "height": 480, "fps": 30.0, "frame_id": "car1/camera_optical",
                         "intrinsics": str(CAR1 / "camera_intrinsics.yaml"),
                         "extrinsics": str(CAR1 / "camera_mount.yaml")})
    node = [sys.executable, str(ROOT / "src" / "minicity_hardware" / "nodes" / "camera_driver"), "__ns:=/gsttest",
            "__name:=camera_driver"]
    if not has_gstreamer(cv2.getBuildInformation()):
        assert os.environ.get("MINICITY_EXPECT_GSTREAMER") != "1", f"{cv2.__file__} has no GStreamer backend"
        proc = ros.popen(node, name="camera_driver-gstreamer", env=this_python_env(ros))
        assert proc.wait(60) == 2
        log = Path(proc.log_path).read_text(errors="replace")
        assert "'device' is a GStreamer pipeline" in log and "MINICITY_SYSTEM_OPENCV=1 make setup-car" in log, log
        return
    images = TopicProbe("/gsttest/camera/image_raw", Image)
    proc = ros.popen(node, name="camera_driver-gstreamer", env=this_python_env(ros))
    try:
        msg = images.wait(10, timeout=60)
        assert (msg.width, msg.height, msg.encoding, msg.header.frame_id) == (640, 480, "bgr8", "car1/camera_optical")
        assert any(msg.data) and interpreter_of(proc.pid) == os.path.realpath(sys.executable)
    finally:
        images.close()
        ros.stop(proc)
