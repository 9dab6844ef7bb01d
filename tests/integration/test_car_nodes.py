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
    # frames until the real rostopic (seconds to start on a loaded machine) has printed one detection
    deadline = time.time() + 30.0
    while echo.poll() is None and time.time() < deadline:
        stream(pub, lambda: frame(img.tobytes()), 0.5, hz=10)
    assert echo.poll() == 0, "rostopic echo printed no lane_lines within 30 s"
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


# ---- issue 14 hole 4: the mux's limits, no reverse, stale stamps (through the real command_mux) ----
def _outputs_while(pub, msg_fn, seconds, out, hz=50.0, until=None, timeout=10.0):
    """Stream for ``seconds``, then on until ``until(last output)`` holds (at most ``timeout`` s): on a
    loaded machine the node's outputs arrive later, and the limits are checked on their stamps."""
    n0 = out.total
    stream(pub, msg_fn, seconds, hz)
    deadline = time.time() + timeout
    while until is not None and not until(out.msgs[-1]) and time.time() < deadline:
        stream(pub, msg_fn, 0.1, hz)
    return out.msgs[n0 - out.total:]


def test_mux_applies_rate_limits_and_never_reverses(car):
    limits = load_limits()
    out = TopicProbe(f"{NS}/ackermann_cmd", AckermannDriveStamped, keep=5000)
    auto = rospy.Publisher(f"{NS}/autonomy/cmd", AckermannDriveStamped, queue_size=1)
    safety = rospy.Publisher(f"{NS}/safety/cmd", AckermannDriveStamped, queue_size=1)
    time.sleep(1.5)                                        # past any watchdog hold: output at rest
    assert out.msgs[-1].drive.speed == 0.0
    msgs = _outputs_while(auto, lambda: ackermann(rospy.Time.now(), 0.42, 1.2), 1.5, out,
                          until=lambda m: m.drive.speed == pytest.approx(1.2) and m.drive.steering_angle == pytest.approx(0.42))
    t = np.array([m.header.stamp.to_sec() for m in msgs])
    speed = np.array([m.drive.speed for m in msgs])
    steer = np.array([m.drive.steering_angle for m in msgs])
    dt = np.diff(t)
    # a step from rest to 1.2 m/s and 0.42 rad is followed at the motor's and servo's limits only
    assert speed[-1] == pytest.approx(1.2) and steer[-1] == pytest.approx(0.42)
    assert np.all(np.diff(speed) <= limits.max_acceleration * dt + 0.01)
    assert np.all(np.diff(steer) <= limits.max_steering_rate * dt + 0.02)
    ramp = speed[(speed > 0.0) & (speed < 1.2)]
    assert len(ramp) >= int(1.2 / limits.max_acceleration * 50) - 5     # ~0.6 s of ramp at 50 Hz
    # slowing down to 0.2 m/s follows max_deceleration
    msgs = _outputs_while(auto, lambda: ackermann(rospy.Time.now(), 0.0, 0.2), 1.0, out,
                          until=lambda m: m.drive.speed == pytest.approx(0.2))
    speed = np.array([m.drive.speed for m in msgs])
    t = np.array([m.header.stamp.to_sec() for m in msgs])
    assert speed[-1] == pytest.approx(0.2) and np.any((speed > 0.25) & (speed < 1.15))
    assert np.all(np.diff(speed) >= -limits.max_deceleration * np.diff(t) - 0.01)
    # the safety input asks for -0.5 m/s (reverse): the output stops at once and never reverses
    msgs = _outputs_while(safety, lambda: ackermann(rospy.Time.now(), 0.0, -0.5), 1.0, out)
    speed = np.array([m.drive.speed for m in msgs])
    assert speed.min() == 0.0 and speed.max() <= 0.2 + 1e-6 and np.all(speed[3:] == 0.0)   # allow_reverse false (0.2 as float32)
    for p in (auto, safety):
        p.unregister()


def test_mux_treats_stamp_zero_and_future_stamps_as_stale(car):
    out = TopicProbe(f"{NS}/ackermann_cmd", AckermannDriveStamped, keep=5000)
    selected = TopicProbe(f"{NS}/mux/selected", String)
    auto = rospy.Publisher(f"{NS}/autonomy/cmd", AckermannDriveStamped, queue_size=1)
    time.sleep(1.5)
    # a good stream is selected and drives
    _outputs_while(auto, lambda: ackermann(rospy.Time.now(), 0.0, 0.3), 1.0, out)
    assert selected.msgs[-1].data == "autonomy" and out.msgs[-1].drive.speed == pytest.approx(0.3)
    # the same stream stamped 0: stale at once, the watchdog stops the car
    msgs = _outputs_while(auto, lambda: ackermann(rospy.Time(0), 0.0, 0.3), 1.0, out)
    assert msgs[-1].drive.speed == 0.0 and selected.msgs[-1].data != "autonomy"
    _outputs_while(auto, lambda: ackermann(rospy.Time.now(), 0.0, 0.3), 2.0, out)
    assert out.msgs[-1].drive.speed == pytest.approx(0.3)
    # stamped an hour in the future: stale too
    msgs = _outputs_while(auto, lambda: ackermann(rospy.Time.now() + rospy.Duration(3600.0), 0.0, 0.3), 1.0, out)
    assert msgs[-1].drive.speed == 0.0 and selected.msgs[-1].data != "autonomy"
    auto.unregister()


# ---- issue 14 hole 3: failure injection cannot be spoofed ----------------------------------------
def _feed_autonomy(city, lane_id, s, seconds, gap_ahead=None):
    """Mocap poses of a car standing on ``lane_id`` at station ``s`` and perceived_cars reports
    (one car ``gap_ahead`` m ahead), at 50 Hz for ``seconds``."""
    from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped

    from minicity_common.rosutil import pose_stamped, quaternion_from_yaw

    pose_pub = _feed_autonomy.pubs.setdefault("pose", rospy.Publisher(f"{NS}/localization", PoseStamped, queue_size=10))
    seen_pub = _feed_autonomy.pubs.setdefault("seen", rospy.Publisher(f"{NS}/perceived_cars", PoseArray, queue_size=1))
    x, y, yaw = city.pose_at(lane_id, s, 0.0)
    off = 0.165
    end = time.time() + seconds
    while time.time() < end:
        stamp = rospy.Time.now()
        pose_pub.publish(pose_stamped(stamp, x + off * math.cos(yaw), y + off * math.sin(yaw), yaw))
        seen = PoseArray()
        seen.header.stamp, seen.header.frame_id = stamp, "base_link"
        if gap_ahead is not None:
            seen.poses = [Pose(position=Point(x=gap_ahead, y=0.0), orientation=quaternion_from_yaw(0.0))]
        seen_pub.publish(seen)
        time.sleep(0.02)


_feed_autonomy.pubs = {}


def test_spoofed_failure_status_is_ignored_and_paths_refused(car):
    from failure_injection.profiles import PROFILES_DIR

    city = load_map("minicity")
    lane_id = max((lid for lid in city.road_lane_ids()), key=lambda lid: city.lanes[lid].length)
    status = TopicProbe(f"{NS}/plan/status", String)
    cmd = TopicProbe(f"{NS}/autonomy_under_test/cmd_raw", AckermannDriveStamped, keep=2000)
    noisy_in = rospy.Publisher(f"{NS}/autonomy/cmd_raw", AckermannDriveStamped, queue_size=1)
    noisy_out = TopicProbe(f"{NS}/autonomy/cmd", AckermannDriveStamped, keep=5000)
    switch = rospy.ServiceProxy(f"{NS}/set_failure_mode", SetFailureMode)
    rospy.wait_for_service(f"{NS}/set_failure_mode", timeout=10)
    assert switch(mode="nominal", profile="").success
    # a nominal car standing 0.7 m behind another car: it holds (collision avoidance)
    _feed_autonomy(city, lane_id, 0.6, 2.0, gap_ahead=0.7)
    assert status.msgs[-1].data == "car_ahead" and cmd.msgs[-1].drive.speed == 0.0
    # another node publishes the car's failure_status: 1.5 m/s, collision avoidance and rules off
    spoof = rospy.Publisher(f"{NS}/failure_status", FailureStatus, queue_size=1, latch=True)
    time.sleep(0.5)
    spoof.publish(FailureStatus(vehicle_id=NS.strip("/"), mode="periodic", unsafe=True, profile="periodic",
                                param_names=["collision_avoidance", "desired_speed", "ignore_traffic_rules",
                                             "steering_amplitude", "steering_period"],
                                param_values=[0.0, 1.5, 1.0, 0.4, 1.0]))
    _feed_autonomy(city, lane_id, 0.6, 2.0, gap_ahead=0.7)
    assert status.msgs[-1].data == "car_ahead" and max(m.drive.speed for m in cmd.msgs[-20:]) == 0.0
    # nor does the noisy driver take the spoofed noise (0.4 rad sine): straight ahead stays straight
    n0 = noisy_out.total
    stream(noisy_in, lambda: ackermann(rospy.Time.now(), 0.0, 0.3), 1.5)
    steer = [m.drive.steering_angle for m in noisy_out.msgs[n0 - noisy_out.total:]]
    assert steer and max(abs(s) for s in steer) < 0.05
    spoof.unregister()
    # a profile given as a file path is refused, even one of the shipped files
    reply = switch(mode="speeding", profile=str(PROFILES_DIR / "speeding.yaml"))
    assert not reply.success and "never a path" in reply.message
    # the genuine switch through this car's failure_manager is applied: the speeding car
    # (collision avoidance off) drives on regardless of the car ahead
    assert switch(mode="speeding", profile="speeding").success
    _feed_autonomy(city, lane_id, 0.6, 2.0, gap_ahead=0.7)
    assert status.msgs[-1].data == "driving" and cmd.msgs[-1].drive.speed > 0.1
    assert switch(mode="nominal", profile="").success
    noisy_in.unregister()


def test_real_car_launch_disables_failure_injection(ros, rospy_node):
    proc = ros.launch("launch/car.launch", car="car1", sim="false")
    try:
        rospy.wait_for_service("/car1/set_failure_mode", timeout=60)
        status = TopicProbe("/car1/failure_status", FailureStatus)
        assert status.wait(1, timeout=20).mode == "nominal"
        switch = rospy.ServiceProxy("/car1/set_failure_mode", SetFailureMode)
        reply = switch(mode="speeding", profile="speeding")
        assert not reply.success and "disabled" in reply.message
        time.sleep(1.0)
        assert status.msgs[-1].mode == "nominal" and status.total == 1
    finally:
        ros.stop(proc)
    # explicitly allowed on a real car: shipped profiles by name only
    proc = ros.launch("launch/car.launch", car="car1", sim="false", allow_failure_injection="true")
    try:
        rospy.wait_for_service("/car1/set_failure_mode", timeout=60)
        switch = rospy.ServiceProxy("/car1/set_failure_mode", SetFailureMode)
        assert switch(mode="speeding", profile="speeding").success
        assert not switch(mode="speeding", profile="/tmp/speeding.yaml").success
    finally:
        ros.stop(proc)
