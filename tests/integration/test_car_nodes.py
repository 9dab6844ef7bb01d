"""The car-side nodes with a real master: mux priorities/deadman/watchdog, joystick teleop,
runtime failure-mode switching, the noisy driver and the lane detector on real frames."""
import math
import time

import numpy as np
import pytest
import rospy
from ackermann_msgs.msg import AckermannDriveStamped
from sensor_msgs.msg import Image, Joy
from std_msgs.msg import Bool, String

from minicity_autonomy.limits import load_limits
from minicity_msgs.msg import FailureStatus, LaneLines
from minicity_msgs.srv import SetFailureMode
from minicity_experiments.ros_session import TopicProbe
from minicity_sim.camera import CameraModel, CameraRenderer
from minicity_common.map import load_map
from minicity_common.rosutil import ackermann

pytestmark = pytest.mark.ros
NS = "/cartest"


@pytest.fixture(scope="module")
def car(ros, rospy_node):
    proc = ros.launch("tests/launch/car_io.launch", ns=NS.strip("/"))
    ros.wait_for_topic(f"{NS}/ackermann_cmd", timeout=60)
    ros.wait_for_topic(f"{NS}/lane_lines", timeout=60)
    yield ros
    ros.stop(proc)


def stream(pub, msg_fn, seconds, hz=50.0):
    end = time.time() + seconds
    while time.time() < end:
        pub.publish(msg_fn())
        time.sleep(1.0 / hz)


def last_speed(probe, settle=0.3):
    time.sleep(settle)
    return probe.msgs[-1].drive.speed, probe.msgs[-1].drive.steering_angle


def test_mux_priorities_deadman_and_watchdog(car):
    out = TopicProbe(f"{NS}/ackermann_cmd", AckermannDriveStamped)
    selected = TopicProbe(f"{NS}/mux/selected", String)
    auto = rospy.Publisher(f"{NS}/autonomy/cmd", AckermannDriveStamped, queue_size=1)
    joy = rospy.Publisher(f"{NS}/joy", Joy, queue_size=1)
    stop = rospy.Publisher(f"{NS}/safety/stop", Bool, queue_size=1, latch=True)
    time.sleep(1.0)
    # autonomy alone is selected, and clamped to the car's limits (config/limits.yaml)
    limits = load_limits()
    stream(auto, lambda: ackermann(rospy.Time.now(), 0.9, 3.0), 1.0)
    speed, steer = out.msgs[-1].drive.speed, out.msgs[-1].drive.steering_angle
    assert selected.msgs[-1].data == "autonomy"
    assert speed == pytest.approx(limits.max_speed) and steer == pytest.approx(limits.max_steering_angle)
    # teleop with the deadman (button 4) held overrides autonomy; axis 1 -> speed, axis 3 -> steering
    axes = [0.0, 0.5, 0.0, -0.5, 0.0, 0.0, 0.0, 0.0]
    def both(buttons):
        auto.publish(ackermann(rospy.Time.now(), 0.0, 0.3))
        return Joy(axes=axes, buttons=buttons)
    stream(joy, lambda: both([0, 0, 0, 0, 1, 0, 0, 0]), 1.0)
    assert selected.msgs[-1].data == "teleop"
    assert out.msgs[-1].drive.speed == pytest.approx(0.4) and out.msgs[-1].drive.steering_angle == pytest.approx(-0.21)
    # deadman released -> zero command, even though autonomy still asks for 0.3 m/s
    stream(joy, lambda: both([0] * 8), 1.0)
    assert out.msgs[-1].drive.speed == 0.0
    # joystick silent -> within the teleop timeout (0.2 s) the watchdog zeroes the speed
    stream(joy, lambda: both([0, 0, 0, 0, 1, 0, 0, 0]), 0.5)
    t_silent = time.monotonic()
    deadline = t_silent + 2.0
    while time.monotonic() < deadline and out.msgs[-1].drive.speed != 0.0:
        auto.publish(ackermann(rospy.Time.now(), 0.0, 0.3))
        time.sleep(0.01)
    assert out.msgs[-1].drive.speed == 0.0
    assert time.monotonic() - t_silent < 0.2 + 0.2   # timeout plus one mux period and transport
    # a malformed Joy (too few axes) is rejected: the car stops, the node survives
    stream(joy, lambda: Joy(axes=[0.5], buttons=[0, 0, 0, 0, 1]), 0.5)
    assert out.msgs[-1].drive.speed == 0.0
    # safety stop request zeroes autonomy
    stream(auto, lambda: ackermann(rospy.Time.now(), 0.0, 0.3), 1.5)   # past the watchdog hold
    assert out.msgs[-1].drive.speed == pytest.approx(0.3)
    stop.publish(Bool(True))
    stream(auto, lambda: ackermann(rospy.Time.now(), 0.0, 0.3), 0.5)
    assert out.msgs[-1].drive.speed == 0.0
    stop.publish(Bool(False))
    stream(auto, lambda: ackermann(rospy.Time.now(), 0.0, 0.3), 0.5)
    assert out.msgs[-1].drive.speed == pytest.approx(0.3)
    # autonomy silent -> watchdog -> zero speed
    time.sleep(0.6)
    assert out.msgs[-1].drive.speed == 0.0
    for p in (auto, joy, stop):
        p.unregister()


def test_runtime_mode_switch_changes_ground_truth_and_noise(car):
    text = car.rostopic_echo(f"{NS}/failure_status")         # the real rostopic prints the latched status
    assert 'mode: "nominal"' in text and "param_names" in text
    status = TopicProbe(f"{NS}/failure_status", FailureStatus)
    first = status.wait(1, timeout=10)
    assert first.mode == "nominal" and not first.unsafe
    noisy_in = rospy.Publisher(f"{NS}/autonomy/cmd_raw", AckermannDriveStamped, queue_size=1)
    noisy_out = TopicProbe(f"{NS}/autonomy/cmd", AckermannDriveStamped, keep=5000)
    rospy.wait_for_service(f"{NS}/set_failure_mode", timeout=10)
    switch = rospy.ServiceProxy(f"{NS}/set_failure_mode", SetFailureMode)
    bad = switch(mode="flying", profile="")
    assert not bad.success and "flying" in bad.message
    assert switch(mode="periodic", profile="").success
    msg = status.wait(2, timeout=10)
    assert msg.mode == "periodic" and msg.unsafe
    params = dict(zip(msg.param_names, msg.param_values))
    time.sleep(0.5)
    n0 = noisy_out.total
    stream(noisy_in, lambda: ackermann(rospy.Time.now(), 0.0, 0.3), 2.0 * params["steering_period"])
    steer = np.array([m.drive.steering_angle for m in noisy_out.msgs[n0 - noisy_out.total:]])
    # the sine's amplitude shows in the wrapped output; the controller asked for straight ahead
    assert steer.max() - steer.min() == pytest.approx(2 * params["steering_amplitude"], rel=0.15)
    assert switch(mode="nominal", profile="").success
    assert status.wait(3, timeout=10).mode == "nominal"
    noisy_in.unregister()


def test_lane_detector_node_on_rendered_and_bad_frames(car):
    camera = CameraModel.default()
    city = load_map("minicity")
    renderer = CameraRenderer(camera, city.markings, {"seed": 1})
    lane = city.lanes["south_to_west"]
    x, y, yaw = city.pose_at(lane.id, 1.0, 0.0)
    img = renderer.render(x, y, yaw)
    pub = rospy.Publisher(f"{NS}/camera/image_raw", Image, queue_size=1)
    lines = TopicProbe(f"{NS}/lane_lines", LaneLines)
    time.sleep(0.5)

    def frame(data, encoding="bgr8", w=640, h=480, ch=3):
        return Image(width=w, height=h, encoding=encoding, step=w * ch, data=data)
    echo = car.popen(["rostopic", "echo", "-n", "1", f"{NS}/lane_lines"], name="echo-lanes")
    stream(pub, lambda: frame(img.tobytes()), 1.0, hz=10)
    echo.wait(10)
    from pathlib import Path
    assert 'role: "center"' in Path(echo.log_path).read_text()
    good = lines.msgs[-1]
    roles = {ln.role for ln in good.lines}
    assert {"right", "center"} <= roles and good.confidence > 0.5
    # wrong encoding, then an all-black frame: empty, zero-confidence detections; the node keeps serving
    stream(pub, lambda: frame(bytes(640 * 480), "mono8", ch=1), 0.5, hz=10)
    assert lines.msgs[-1].lines == [] and lines.msgs[-1].confidence == 0.0
    stream(pub, lambda: frame(bytes(640 * 480 * 3)), 0.5, hz=10)
    assert lines.msgs[-1].lines == [] and lines.msgs[-1].confidence == 0.0
    stream(pub, lambda: frame(img.tobytes()), 0.5, hz=10)
    assert len(lines.msgs[-1].lines) >= 2
    pub.unregister()
