"""The real car's drivers through their real nodes on a real master, against devices that speak the real
protocols: a pseudo-terminal VESC, a video file as the camera (feeding the lane detector), Motive's
NatNet stream over UDP on 127.0.0.1."""
import math
import time
from pathlib import Path

import pytest
import rospy
from ackermann_msgs.msg import AckermannDriveStamped
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo, Image

from minicity_common.params import load_params_yaml
from minicity_common.rosutil import ackermann, yaw_from_quaternion
from minicity_experiments.ros_session import TopicProbe, free_port
from minicity_hardware import vesc
from minicity_hardware.cars import CONFIG_DIR
from minicity_hardware.emulators import MotiveEmulator, VescEmulator
from minicity_hardware.msg import VescStateStamped
from minicity_hardware.natnet import RigidBody
from minicity_msgs.msg import LaneLines

# the VESC driver's 0.25 s brake deadline is real time: these run in the group of the closed-loop
# x1 sessions (one after another on one worker), never beside one of them on this 2-core machine
# (a CI run measured the brake 0.257 s after the last command while a 2-car city session ran)
pytestmark = [pytest.mark.ros, pytest.mark.xdist_group("live_sil")]
TEST_DATA = Path(__file__).resolve().parents[1] / "data"
CAR1 = load_params_yaml(vesc.VescParams, CONFIG_DIR / "cars" / "car1" / "vesc.yaml")


def diagnostics_of(probe, name_part):
    """The newest DiagnosticStatus whose name contains ``name_part``."""
    for msg in reversed(probe.msgs):
        for status in msg.status:
            if name_part in status.name:
                return status
    return None


def wait_until(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def drive_for(pub, speed, steer, seconds):
    """Commands at 50 Hz for ``seconds``; returns the monotonic time of the last publish."""
    end = time.monotonic() + seconds
    while True:
        pub.publish(ackermann(rospy.Time.now(), steer, speed))
        sent = time.monotonic()
        if sent >= end:
            return sent
        time.sleep(0.02)


def vesc_diagnostics(probe):
    """(level, message, {key: value}) of the newest VESC driver status."""
    status = diagnostics_of(probe, "vesc") or DiagnosticStatus(level=DiagnosticStatus.STALE)
    return status.level, status.message, {kv.key: kv.value for kv in status.values}


def vesc_io(ns):
    """The publisher of the driver's commands and probes of its telemetry, odometry and the diagnostics, once
    the driver in ``ns`` listens."""
    cmd = rospy.Publisher(f"/{ns}/ackermann_cmd", AckermannDriveStamped, queue_size=1)
    probes = (TopicProbe(f"/{ns}/vesc/sensors/core", VescStateStamped), TopicProbe(f"/{ns}/odom", Odometry),
              TopicProbe("/diagnostics", DiagnosticArray))
    wait_until(lambda: cmd.get_num_connections() > 0, 10, "the driver to subscribe")
    return (cmd,) + probes


def start_vesc_driver(ros, ros_procs, ns, port, **params):
    """The vesc_driver node with the yaml files car_hardware.launch loads (vesc_driver.yaml, then car1's
    vesc.yaml), ``port`` and ``params`` over them."""
    for yaml_file in (CONFIG_DIR / "vesc_driver.yaml", CONFIG_DIR / "cars" / "car1" / "vesc.yaml"):
        out = ros.run(["rosparam", "load", str(yaml_file), f"/{ns}/vesc_driver"])
        assert out.returncode == 0, out.stderr
    return ros_procs.rosrun("minicity_hardware", "vesc_driver", f"__ns:=/{ns}", f"_port:={port}",
                            *(f"_{key}:={value}" for key, value in params.items()))


def test_vesc_driver_commands_brakes_and_recovers(ros, rospy_node, ros_procs, tmp_path):
    emu = VescEmulator(tmp_path / "vesc")
    emu.connect()
    proc = ros_procs.launch("tests/launch/hardware_io.launch", ns="vesctest", vesc_port=str(emu.link))
    ros.wait_for_topic("/vesctest/odom", timeout=60)
    cmd, state, odom, diags = vesc_io("vesctest")

    def drive(speed, steer, seconds):
        return drive_for(cmd, speed, steer, seconds)

    # known commands -> ERPM = gain * v + offset, servo = gain * angle + offset (car1's calibration)
    t0 = time.monotonic()
    drive(1.0, 0.2, 1.0)
    rpm = emu.commands(t0 + 0.5, vesc.COMM_SET_RPM)
    servo = emu.commands(t0 + 0.5, vesc.COMM_SET_SERVO_POS)
    assert rpm and {v for _, _, v in rpm} == {round(CAR1.speed_to_erpm_gain * 1.0 + CAR1.speed_to_erpm_offset)}
    expected_servo = CAR1.steering_angle_to_servo_gain * 0.2 + CAR1.steering_angle_to_servo_offset
    assert {round(v, 3) for _, _, v in servo} == {round(expected_servo, 3)}
    # the emulator's telemetry echoes the ERPM: VESC state and wheel odometry speed follow it
    assert state.msgs[-1].speed == pytest.approx(CAR1.speed_to_erpm_gain) and state.msgs[-1].voltage_input == 12.3
    assert odom.msgs[-1].twist.twist.linear.x == pytest.approx(1.0, rel=1e-3)
    # decoded by the layout of the firmware the VESC reported (6.02): its fields, in the message and diagnostics
    assert emu.commands(0.0, vesc.COMM_FW_VERSION), "the driver never asked the firmware version"
    s = state.msgs[-1]
    assert (s.firmware, s.temperature_pcb, s.temperature_motor, s.current_motor, s.fault_code) == (
        "6.02", 31.5, 28.5, 3.5, 0)
    assert list(s.temperature_mos) == [31.0, 31.5, 32.0] and s.displacement == -1951 and s.status == 0
    wait_until(lambda: vesc_diagnostics(diags)[2].get("firmware") == "6.02"
               and vesc_diagnostics(diags)[0] == DiagnosticStatus.OK, 5.0, "the firmware in OK diagnostics")
    values = vesc_diagnostics(diags)[2]
    assert (values["layout"], values["hardware"], values["control mode"]) == ("6.x", "60", "speed")
    assert (values["voltage"], values["temperature pcb/fet"], values["temperature motor"], values["fault"]) == (
        "12.3 V", "31.5 C", "28.5 C", "0 NONE")
    assert values["temperature mos"] == "31.0 31.5 32.0"
    assert odom.msgs[-1].header.frame_id == "odom" and odom.msgs[-1].child_frame_id == "base_link"
    # beyond the car's limits -> clamped
    t1 = time.monotonic()
    drive(9.0, -1.0, 0.6)
    assert {v for _, _, v in emu.commands(t1 + 0.3, vesc.COMM_SET_RPM)} == {CAR1.erpm_max}
    assert {v for _, _, v in emu.commands(t1 + 0.3, vesc.COMM_SET_SERVO_POS)} <= {CAR1.servo_min, CAR1.servo_max}
    # command timeout: brake with a centred servo within 0.25 s of the last command
    t_last = drive(1.0, 0.2, 0.5)
    wait_until(lambda: emu.commands(t_last, vesc.COMM_SET_CURRENT_BRAKE), 2.0, "the timeout brake")
    t_brake, _, amps = emu.commands(t_last, vesc.COMM_SET_CURRENT_BRAKE)[0]
    print(f"timeout brake {t_brake - t_last:.3f} s after the last command")
    assert t_brake - t_last <= 0.25, f"brake {t_brake - t_last:.3f} s after the last command"
    assert amps == pytest.approx(20.0)
    centre = [v for t, _, v in emu.commands(t_brake, vesc.COMM_SET_SERVO_POS)]
    assert centre and centre[0] == pytest.approx(round(CAR1.steering_angle_to_servo_offset, 3))
    assert not emu.commands(t_brake, vesc.COMM_SET_RPM)       # it keeps braking, it does not drive on
    # the cable is pulled: the driver reports it and survives; the VESC comes back: driving resumes
    emu.disconnect()
    drive(1.0, 0.0, 1.5)
    wait_until(lambda: (diagnostics_of(diags, "vesc") or DiagnosticStatus()).level == DiagnosticStatus.ERROR,
               5.0, "the VESC diagnostics to report the lost port")
    status = diagnostics_of(diags, "vesc")
    values = {kv.key: kv.value for kv in status.values}
    assert values["device"] == str(emu.link) and values["open"] == "False" and str(emu.link) in values["last error"]
    assert proc.poll() is None
    emu.firmware = (3, 40)                         # another VESC comes back: the driver asks again
    emu.connect()
    t2 = time.monotonic()
    wait_until(lambda: (drive(1.0, 0.0, 0.1) and emu.commands(t2, vesc.COMM_SET_RPM)), 5.0, "driving to resume")
    wait_until(lambda: {kv.key: kv.value for kv in (diagnostics_of(diags, "vesc") or DiagnosticStatus()).values}
               .get("reconnects") == "1", 5.0, "one reconnect in the diagnostics")
    assert emu.commands(t2, vesc.COMM_FW_VERSION), "no COMM_FW_VERSION after the reconnect"
    wait_until(lambda: drive(1.0, 0.0, 0.1) and state.msgs[-1].firmware == "3.40", 5.0, "telemetry of 3.40")
    assert state.msgs[-1].speed == pytest.approx(CAR1.speed_to_erpm_gain) and state.msgs[-1].voltage_input == 12.3
    wait_until(lambda: vesc_diagnostics(diags)[2].get("layout") == "3.33-4.x", 5.0, "the 3.40 layout in diagnostics")
    # shutdown while commands still arrive: the last packets brake with the servo centred
    drive(1.0, 0.3, 0.5)
    t_stop = time.monotonic()
    ros.stop(proc)
    after = emu.commands(t_stop)
    brakes = [t for t, c, _ in after if c == vesc.COMM_SET_CURRENT_BRAKE]
    assert brakes, "no brake on shutdown"
    assert not [t for t, c, _ in after if c == vesc.COMM_SET_RPM and t > brakes[-1]]
    servo_after = [v for t, c, v in after if c == vesc.COMM_SET_SERVO_POS and t >= brakes[-1]]
    assert servo_after and servo_after[-1] == pytest.approx(round(CAR1.steering_angle_to_servo_offset, 3))
    emu.disconnect()
    for p in (cmd, state.sub, odom.sub, diags.sub):
        p.unregister()


@pytest.mark.parametrize("mode", ["duty", "current"])
def test_vesc_driver_duty_and_current_modes_clamp_brake_and_time_out(mode, ros, rospy_node, ros_procs, tmp_path):
    emu = VescEmulator(tmp_path / "vesc")
    emu.connect()
    ns = f"{mode}test"
    start_vesc_driver(ros, ros_procs, ns, emu.link, control_mode=mode)
    ros.wait_for_topic(f"/{ns}/odom", timeout=60)
    cmd, state, odom, diags = vesc_io(ns)
    kind = vesc.COMM_SET_DUTY if mode == "duty" else vesc.COMM_SET_CURRENT
    per_mps = (round(CAR1.speed_to_erpm_gain / CAR1.erpm_per_duty, 5) if mode == "duty"
               else CAR1.speed_to_current_gain)
    limit = CAR1.max_duty if mode == "duty" else CAR1.max_current

    def sent(since, what=kind):
        return [v for _, _, v in emu.commands(since, what)]

    t0 = time.monotonic()
    drive_for(cmd, 1.0, 0.2, 1.0)
    assert set(sent(t0 + 0.5)) == {per_mps} and not sent(t0, vesc.COMM_SET_RPM)
    servo = CAR1.steering_angle_to_servo_gain * 0.2 + CAR1.steering_angle_to_servo_offset
    assert {round(v, 3) for v in sent(t0 + 0.5, vesc.COMM_SET_SERVO_POS)} == {round(servo, 3)}
    erpm = per_mps * (emu.erpm_per_duty if mode == "duty" else emu.erpm_per_amp)
    assert state.msgs[-1].speed == pytest.approx(erpm, abs=1.0) and state.msgs[-1].firmware == "6.02"
    # beyond the limits: clamped, both ways (car1 may reverse)
    t1 = time.monotonic()
    drive_for(cmd, 9.0, 0.0, 0.6)
    assert set(sent(t1 + 0.3)) == {limit}
    t1 = time.monotonic()
    drive_for(cmd, -9.0, 0.0, 0.6)
    assert set(sent(t1 + 0.3)) == {-limit}
    # a zero command brakes, as the speed mode's zero ERPM does
    t2 = time.monotonic()
    drive_for(cmd, 0.0, 0.0, 0.6)
    assert not sent(t2 + 0.3) and set(sent(t2 + 0.3, vesc.COMM_SET_CURRENT_BRAKE)) == {CAR1.brake_current}
    # command timeout: brake with a centred servo within 0.25 s of the last command, nothing drives after
    t_last = drive_for(cmd, 1.0, 0.2, 0.5)
    wait_until(lambda: sent(t_last, vesc.COMM_SET_CURRENT_BRAKE), 2.0, "the timeout brake")
    t_brake = emu.commands(t_last, vesc.COMM_SET_CURRENT_BRAKE)[0][0]
    print(f"{mode} mode: timeout brake {t_brake - t_last:.3f} s after the last command")
    assert t_brake - t_last <= 0.25, f"brake {t_brake - t_last:.3f} s after the last command"
    time.sleep(0.3)
    assert not sent(t_brake) and sent(t_brake, vesc.COMM_SET_SERVO_POS)[0] == pytest.approx(
        round(CAR1.steering_angle_to_servo_offset, 3))
    wait_until(lambda: vesc_diagnostics(diags)[2].get("control mode") == mode, 5.0, "the mode in the diagnostics")
    emu.disconnect()
    for p in (cmd, state.sub, odom.sub, diags.sub):
        p.unregister()


def test_vesc_driver_reports_unknown_firmware_and_reads_each_layout_after_a_reconnect(ros, rospy_node, ros_procs,
                                                                                       tmp_path):
    """A firmware no layout covers, then a VESC that never answers COMM_FW_VERSION: ERROR diagnostics naming
    it, no telemetry or odometry, commands and the timeout brake as always; then a 2.18 VESC (six MOSFET
    sensors, no motor temperature) is decoded by the pre-3.33 layout; then 2.x replies from a VESC that says
    6.02 are dropped and counted, the node serving on."""
    emu = VescEmulator(tmp_path / "vesc", firmware=(7, 1))
    emu.connect()
    ros_procs.launch("tests/launch/hardware_io.launch", ns="fwtest", vesc_port=str(emu.link))
    ros.wait_for_topic("/fwtest/odom", timeout=60)
    cmd, state, odom, diags = vesc_io("fwtest")

    def commands_safely():
        t0 = time.monotonic()
        t_last = drive_for(cmd, 1.0, 0.0, 1.0)
        assert {v for _, _, v in emu.commands(t0 + 0.5, vesc.COMM_SET_RPM)} == {round(CAR1.speed_to_erpm_gain)}
        wait_until(lambda: emu.commands(t_last, vesc.COMM_SET_CURRENT_BRAKE), 2.0, "the timeout brake")
        assert emu.commands(t_last, vesc.COMM_SET_CURRENT_BRAKE)[0][0] - t_last <= 0.25

    wait_until(lambda: "firmware 7.01" in vesc_diagnostics(diags)[1], 10.0, "the unknown firmware reported")
    level, message, values = vesc_diagnostics(diags)
    assert level == DiagnosticStatus.ERROR and "no known COMM_GET_VALUES layout" in message, message
    assert (values["firmware"], values["layout"]) == ("7.01", "none")
    commands_safely()
    assert not emu.commands(0.0, vesc.COMM_GET_VALUES) and state.total == 0 and odom.total == 0
    # a VESC that does not answer the version request
    emu.disconnect()
    emu.firmware = None
    emu.connect()
    t1 = time.monotonic()
    wait_until(lambda: "no COMM_FW_VERSION reply" in vesc_diagnostics(diags)[1], 10.0, "the silent firmware reported")
    assert vesc_diagnostics(diags)[0] == DiagnosticStatus.ERROR and emu.commands(t1, vesc.COMM_FW_VERSION)
    commands_safely()
    assert not emu.commands(0.0, vesc.COMM_GET_VALUES) and state.total == 0 and odom.total == 0
    # firmware 2.18: the pre-3.33 layout
    emu.disconnect()
    emu.firmware = (2, 18)
    emu.telemetry["temperature_mos"] = (30.1, 30.2, 30.3, 30.4, 30.5, 30.6)
    emu.connect()
    wait_until(lambda: drive_for(cmd, 0.5, 0.0, 0.1) and state.total > 5, 10.0, "telemetry of the 2.18 VESC")
    s = state.msgs[-1]
    assert (s.firmware, s.voltage_input, s.temperature_pcb, s.current_motor, s.displacement) == (
        "2.18", 12.3, 31.5, 3.5, -1951)
    assert s.speed == pytest.approx(round(0.5 * CAR1.speed_to_erpm_gain)) and s.duty_cycle != 0.0
    assert list(s.temperature_mos) == [30.1, 30.2, 30.3, 30.4, 30.5, 30.6]
    assert math.isnan(s.temperature_motor) and math.isnan(s.current_d) and s.controller_id == -1
    assert odom.total > 0 and odom.msgs[-1].twist.twist.linear.x == pytest.approx(0.5, rel=1e-3)
    wait_until(lambda: vesc_diagnostics(diags)[2].get("layout") == "pre-3.33", 5.0, "the 2.18 layout reported")
    wait_until(lambda: drive_for(cmd, 0.5, 0.0, 0.1) and vesc_diagnostics(diags)[0] == DiagnosticStatus.OK, 5.0,
               "the diagnostics to turn OK")
    assert vesc_diagnostics(diags)[2]["firmware"] == "2.18"
    # a VESC that says 6.02 but answers in the 2.x layout: every reply is dropped and counted, never published
    emu.disconnect()
    emu.firmware, emu.reply_layout = (6, 2), vesc.layout_for((2, 18))
    emu.connect()
    wait_until(lambda: drive_for(cmd, 0.5, 0.0, 0.1) and int(vesc_diagnostics(diags)[2].get("bad telemetry", 0)) > 10
               and vesc_diagnostics(diags)[2].get("firmware") == "6.02", 10.0, "the misfit replies counted")
    assert "fits no 6.x layout" in vesc_diagnostics(diags)[2]["last bad telemetry"]
    n_state, n_odom = state.total, odom.total
    commands_safely()
    assert (state.total, odom.total) == (n_state, n_odom)
    emu.disconnect()
    for p in (cmd, state.sub, odom.sub, diags.sub):
        p.unregister()


def test_camera_driver_replays_the_deeppicar_drive_into_the_lane_detector(ros, rospy_node, ros_procs, shared_dir):
    video = shared_dir / "external" / "lane_images" / "deeppicar" / "video01.avi"
    assert video.is_file(), f"{video} missing"
    images = TopicProbe("/camtest/camera/image_raw", Image, keep=50)
    infos = TopicProbe("/camtest/camera/camera_info", CameraInfo, keep=50)
    lines = TopicProbe("/camtest/lane_lines", LaneLines, keep=1000)
    diags = TopicProbe("/diagnostics", DiagnosticArray)
    ros_procs.launch("tests/launch/hardware_io.launch", ns="camtest", camera_device=str(video), width=320,
                     height=240, fps=20, camera_dir=str(TEST_DATA / "deeppicar_camera"), lane_profile="deeppicar")
    lines.wait(1, timeout=60)
    rate = images.rate(4.0)
    assert 14.0 < rate < 23.0, f"replayed at {rate:.1f} Hz, expected about 20"
    n0 = lines.total
    time.sleep(4.0)
    got = lines.msgs[-(lines.total - n0):]
    assert len(got) > 40
    with_line = sum(1 for m in got if m.lines) / len(got)
    with_two = sum(1 for m in got if len(m.lines) >= 2) / len(got)
    mean_conf = sum(m.confidence for m in got) / len(got)
    assert with_line > 0.9 and with_two > 0.6 and mean_conf > 0.4, (with_line, with_two, mean_conf)
    img, info = images.msgs[-1], infos.msgs[-1]
    assert (img.width, img.height, img.encoding, img.header.frame_id) == (320, 240, "bgr8", "camtest/camera_optical")
    assert (info.width, info.height, info.K[0]) == (320, 240, 265.0)
    assert abs(img.header.stamp.to_sec() - time.time()) < 5.0          # stamped at capture, wall clock
    stamps = {m.header.stamp for m in images.msgs}
    assert {m.header.stamp for m in got[-20:]} <= stamps | {m.header.stamp for m in got}   # lines keep the image stamp
    wait_until(lambda: diagnostics_of(diags, "camera") is not None, 5.0, "camera diagnostics")
    values = {kv.key: kv.value for kv in diagnostics_of(diags, "camera").values}
    assert values["device"] == str(video) and int(values["published"]) > 100 and "late frames dropped" in values
    for p in (images, infos, lines, diags):
        p.close()


NATNET_LAUNCH = """<?xml version="1.0"?>
<launch>
  <node pkg="minicity_hardware" type="natnet_client" name="natnet_client" output="screen">
    <rosparam command="load" file="$(find minicity_hardware)/config/natnet_client.yaml"/>
{params}
  </node>
</launch>
"""


def launch_natnet(ros_procs, tmp_path, emu, **params):
    """The natnet_client with its yaml, unicast on 127.0.0.1 to the emulated Motive, ``params`` over that."""
    params = dict(dict(connection="unicast", local_address="127.0.0.1", server_address="127.0.0.1",
                       command_port=emu.command_port, data_port=emu.data_port), **params)
    lines = "\n".join(f'    <param name="{k}" value="{v}"/>' for k, v in params.items())
    path = tmp_path / "natnet_client.launch"
    path.write_text(NATNET_LAUNCH.format(params=lines))
    return ros_procs.launch(str(path))


def natnet_stream(diags):
    """(level, message, {key: value}) of the newest "natnet stream" status, or None."""
    status = diagnostics_of(diags, "natnet stream")
    return None if status is None else (status.level, status.message, {kv.key: kv.value for kv in status.values})


def test_natnet_client_follows_motive_versions_stamps_capture_time_and_reports_a_stopped_body(
        ros, rospy_node, ros_procs, tmp_path):
    # Motive names the rigid bodies (the yaml maps none); its NatNet version changes while the client runs
    emu = MotiveEmulator((3, 0), {"car1": 1, "car2": 2}, data_port=free_port(), latency=0.02)
    poses = {name: TopicProbe(f"/vrpn_client_node/{name}/pose", PoseStamped) for name in ("car1", "car2")}
    diags = TopicProbe("/diagnostics", DiagnosticArray)
    launch_natnet(ros_procs, tmp_path, emu, keepalive_interval=0.2)
    # recorded Motive frames (y-up): car1 on the floor (y=0.05), yawed +0.6 rad about up, at an x of the
    # version streamed; car2 drives along Motive's x, 1 cm a frame
    half = 0.3
    q_car1 = (0.0, math.sin(half), 0.0, math.cos(half))          # rotation about Motive's y (up)
    sent = {}                                                    # car2's frame k -> wall time sent
    k = 0

    def send_both(seconds, x_car1):
        nonlocal k
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            sent[k] = time.time()
            emu.send([RigidBody(1, (x_car1, 0.05, -0.8), q_car1, 0.0004, True),
                      RigidBody(2, (0.01 * k, 0.05, 0.4), (0.0, 0.0, 0.0, 1.0), 0.0004, True),
                      RigidBody(9, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, True)])   # no name: ignored
            k += 1
            time.sleep(1.0 / 120)

    expected_x = {}
    for i, version in enumerate([(3, 0), (3, 1), (4, 0), (4, 1)]):
        emu.version, x = version, 1.0 + i
        expected_x[version] = x
        served = f"{version[0]}.{version[1]} (the server's)"
        def following():
            send_both(0.1, x)
            stream = natnet_stream(diags)
            return (stream is not None and stream[2].get("NatNet version") == served and poses["car1"].total
                    and poses["car1"].msgs[-1].pose.position.x == x)

        wait_until(following, 60.0 if i == 0 else 10.0, f"poses of NatNet {served}")
        n0, k0 = poses["car2"].total, k
        send_both(0.5, x)
        assert poses["car2"].total - n0 >= 0.9 * (k - k0), version           # every frame becomes a pose
        msg = poses["car1"].msgs[-1]
        assert msg.header.frame_id == "world"
        p = msg.pose.position
        assert (p.x, p.y, p.z) == pytest.approx((x, 0.8, 0.05), abs=1e-6)     # z-up world: y = -z_motive
        assert yaw_from_quaternion(msg.pose.orientation) == pytest.approx(0.6, abs=1e-5)
        assert poses["car2"].msgs[-1].pose.position.y == pytest.approx(-0.4, abs=1e-6)
    # no frame was ever published read with another version than its own (4.0 -> 4.1 changed the layout)
    assert {round(m.pose.position.x, 6) for m in poses["car1"].msgs} <= set(expected_x.values())
    assert all(m.pose.position.y == pytest.approx(0.8, abs=1e-6) for m in poses["car1"].msgs)
    # capture time: stamped 20 ms (the emulated camera-to-transmit latency) before receipt
    offsets = [m.header.stamp.to_sec() - sent[round(m.pose.position.x / 0.01)] for m in poses["car2"].msgs[-50:]]
    assert min(offsets) >= -0.02 - 0.002 and sorted(offsets)[len(offsets) // 2] < -0.02 + 0.01, offsets
    level, message, values = natnet_stream(diags)
    assert level == DiagnosticStatus.OK, message
    assert float(values["latency mean ms"]) == pytest.approx(20.0, abs=0.01)
    assert float(values["latency max ms"]) == pytest.approx(20.0, abs=0.01)
    assert values["rigid bodies"] == "car1=1, car2=2" and "9" in values["streamed ids without a name"]
    # car2 stops streaming (e.g. its markers are covered); car1 goes on
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        emu.send([RigidBody(1, (4.0, 0.05, -0.8), q_car1, 0.0004, True)])
        time.sleep(1.0 / 120)
    wait_until(lambda: (diagnostics_of(diags, "natnet car2") or DiagnosticStatus()).level == DiagnosticStatus.ERROR
               and diagnostics_of(diags, "natnet car1").level == DiagnosticStatus.OK, 3.0,
               "the watchdog to flag car2 and keep car1 OK")
    assert "stale" in diagnostics_of(diags, "natnet car2").message
    n_car2 = poses["car2"].total
    # a lost (untracked) body is reported and not published
    for _ in range(60):
        emu.send([RigidBody(1, (4.0, 0.05, -0.8), q_car1, 0.0, True), RigidBody(2, (0, 0, 0), (0, 0, 0, 1), 0, False)])
        time.sleep(1.0 / 120)
    assert poses["car2"].total == n_car2
    emu.close()
    for probe in list(poses.values()) + [diags]:
        probe.close()


def test_natnet_client_refuses_a_configured_version_that_disagrees_with_motive(ros, rospy_node, ros_procs, tmp_path):
    emu = MotiveEmulator((4, 1), {"car1": 1}, data_port=free_port())
    pose = TopicProbe("/vrpn_client_node/car1/pose", PoseStamped)
    diags = TopicProbe("/diagnostics", DiagnosticArray)
    launch_natnet(ros_procs, tmp_path, emu, version="3.1")

    def refused():
        for _ in range(10):
            emu.send([RigidBody(1, (1.0, 0.05, -0.8), (0.0, 0.0, 0.0, 1.0))])
            time.sleep(0.01)
        stream = natnet_stream(diags)
        return stream is not None and stream[0] == DiagnosticStatus.ERROR and "'version'" in stream[1]

    wait_until(refused, 60.0, "the stream diagnostics to refuse the configured version")
    level, message, values = natnet_stream(diags)
    assert "'version' is 3.1" in message and "streams NatNet 4.1" in message and "auto" in message
    assert values["NatNet version"].startswith("none") and int(values["frames held (version unknown)"]) > 0
    assert pose.total == 0                                                   # nothing published
    emu.close()
    pose.close()
    diags.close()


def test_joy_reader_finds_the_joystick_by_name(ros, rospy_node, ros_procs, tmp_path):
    import os
    import threading
    from sensor_msgs.msg import Joy
    from failure_injection.joystick import JS_EVENT_AXIS, JS_EVENT_BUTTON, encode_event
    # a sysfs tree as the kernel shows a pad (js0 + event3 of one input device); js0 is a FIFO of js_events
    sys_dir, dev_dir, dev = tmp_path / "sys", tmp_path / "dev", tmp_path / "devices" / "input5"
    for d in (sys_dir / "js0", sys_dir / "event3", dev_dir, dev):
        d.mkdir(parents=True)
    (dev / "name").write_text("Logitech Gamepad F710\n")
    for entry in ("js0", "event3"):
        (sys_dir / entry / "device").symlink_to(dev)
    os.mkfifo(dev_dir / "js0")
    stop = threading.Event()

    def pad():
        with open(dev_dir / "js0", "wb", buffering=0) as fifo:
            while not stop.is_set():
                fifo.write(encode_event(JS_EVENT_AXIS, 1, -32767) + encode_event(JS_EVENT_BUTTON, 4, 1))
                time.sleep(0.05)
    writer = threading.Thread(target=pad, daemon=True)
    writer.start()
    joy = TopicProbe("/joytest/joy", Joy)
    ros_procs.rosrun("failure_injection", "joy_reader", "__ns:=/joytest", "_device:=Logitech Gamepad F710",
                     f"_sysfs_dir:={sys_dir}", f"_input_dir:={dev_dir}")
    diags = TopicProbe("/diagnostics", DiagnosticArray)
    wait_until(lambda: joy.total and joy.msgs[-1].buttons[4] == 1, 30.0, "Joy from the pad found by name")
    assert joy.msgs[-1].axes[1] == 1.0
    wait_until(lambda: diagnostics_of(diags, "joystick") is not None, 5.0, "joystick diagnostics")
    status = diagnostics_of(diags, "joystick")
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.OK and values["device"] == str(dev_dir / "js0")
    assert float(values["event rate Hz"]) > 5
    diags.close()
    stop.set()
    joy.close()


def test_car_launch_on_the_real_car_starts_the_drivers_with_the_cars_calibration():
    import subprocess
    import yaml
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run(["roslaunch", "--nodes", str(root / "launch" / "car.launch"), "car:=car1", "sim:=false"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    nodes = set(out.stdout.split())
    assert {"/car1/camera_driver", "/car1/vesc_driver", "/car1/lane_detector", "/car1/autonomy",
            "/car1/command_mux"} <= nodes and "/natnet_client" not in nodes
    out = subprocess.run(["roslaunch", "--dump-params", str(root / "launch" / "car.launch"), "car:=car1", "sim:=false"],
                         capture_output=True, text=True)
    params = yaml.safe_load(out.stdout)
    car_dir = CONFIG_DIR / "cars" / "car1"
    assert params["/car1/vesc_driver/speed_to_erpm_gain"] == CAR1.speed_to_erpm_gain
    assert params["/car1/vesc_driver/port"] == "/dev/vesc" and params["/car1/camera_driver/device"] == "/dev/camera"
    same = lambda a, b: Path(a).resolve() == Path(b).resolve()        # catkin_ws/src links to src/
    assert same(params["/car1/camera_driver/intrinsics"], car_dir / "camera_intrinsics.yaml")
    assert same(params["/car1/lane_detector/camera_extrinsics"], car_dir / "camera_mount.yaml")
    out = subprocess.run(["roslaunch", "--nodes", str(root / "launch" / "car.launch"), "sim:=false", "mocap:=natnet"],
                         capture_output=True, text=True)
    assert "/natnet_client" in out.stdout.split()
    out = subprocess.run(["roslaunch", "--nodes", str(root / "launch" / "car.launch")], capture_output=True, text=True)
    assert "/car1/vesc_driver" not in out.stdout.split()                    # sim:=true: no drivers


def test_car_launch_sim_false_drives_the_emulated_vesc_from_the_joystick(ros, rospy_node, ros_procs, shared_dir,
                                                                         tmp_path):
    """The whole car on emulated hardware: camera (a 640x480 video) -> lane detector; Joy -> joy_teleop ->
    command_mux -> hw_motor_topic -> vesc_driver -> serial packets; the deadman released -> brake."""
    import cv2
    from sensor_msgs.msg import Joy
    src = cv2.VideoCapture(str(shared_dir / "external" / "lane_images" / "deeppicar" / "video01.avi"))
    video = tmp_path / "drive640.avi"
    out = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (640, 480))
    while True:
        ok, frame = src.read()
        if not ok:
            break
        out.write(cv2.resize(frame, (640, 480)))
    out.release()
    emu = VescEmulator(tmp_path / "vesc")
    emu.connect()
    ros_procs.launch("launch/car.launch", car="car1", sim="false", joystick="true", camera_device=str(video),
                     vesc_port=str(emu.link))
    ros.wait_for_topic("/car1/vesc/sensors/core", timeout=90)
    lines = TopicProbe("/car1/lane_lines", LaneLines)
    lines.wait(5, timeout=60)                                   # camera driver -> lane detector, 640x480
    joy = rospy.Publisher("/car1/joy", Joy, queue_size=1)
    wait_until(lambda: joy.get_num_connections() > 0, 20, "joy_teleop to subscribe")
    t0 = time.monotonic()
    axes = [0.0, 0.5, 0.0, -0.5, 0.0, 0.0, 0.0, 0.0]
    end = t0 + 2.0
    while time.monotonic() < end:
        joy.publish(Joy(axes=axes, buttons=[0, 0, 0, 0, 1, 0, 0, 0]))
        time.sleep(0.02)
    rpm = {v for _, _, v in emu.commands(t0 + 1.0, vesc.COMM_SET_RPM)}
    servo = {round(v, 3) for _, _, v in emu.commands(t0 + 1.0, vesc.COMM_SET_SERVO_POS)}
    assert rpm == {round(0.4 * CAR1.speed_to_erpm_gain)}, rpm
    assert servo == {round(CAR1.steering_angle_to_servo_gain * -0.21 + CAR1.steering_angle_to_servo_offset, 3)}
    t1 = time.monotonic()
    end = t1 + 1.0
    while time.monotonic() < end:                               # deadman released
        joy.publish(Joy(axes=axes, buttons=[0] * 8))
        time.sleep(0.02)
    assert {v for _, _, v in emu.commands(t1 + 0.5, vesc.COMM_SET_RPM)} <= {0.0}
    # a command that bypasses the mux (another publisher on the driver's topic) is not obeyed
    rogue = rospy.Publisher("/car1/vesc/high_level/ackermann_cmd_mux/input/nav_0", AckermannDriveStamped, queue_size=1)
    wait_until(lambda: rogue.get_num_connections() > 0, 10, "the driver to subscribe the rogue publisher")
    t2 = time.monotonic()
    end = t2 + 1.0
    while time.monotonic() < end:
        rogue.publish(ackermann(rospy.Time.now(), 0.0, 1.5))
        time.sleep(0.02)
    assert {v for _, _, v in emu.commands(t2, vesc.COMM_SET_RPM)} <= {0.0}
    rogue.unregister()
    joy.unregister()
    lines.close()
    emu.disconnect()


def test_lane_detector_node_reads_the_encodings_cameras_publish(ros, rospy_node, ros_procs, shared_dir):
    """One DeepPiCar frame as bgr8, rgb8, bgra8, mono16-free colour (bgr16), yuv422 and yuv422_yuy2 through
    ROS finds the same lines; a depth image (32FC1) and an unknown encoding get an empty detection and
    the node keeps serving."""
    import cv2
    import numpy as np
    from minicity_common.images import cv2_to_imgmsg
    frame = cv2.imread(str(sorted((shared_dir / "external" / "lane_images" / "deeppicar" / "frames_every10th")
                                  .glob("*.png"))[5]))
    assert frame is not None and frame.shape == (240, 320, 3)
    ros_procs.launch("tests/launch/hardware_io.launch", ns="enctest", camera_device="none", lane_profile="deeppicar",
                     camera_dir=str(TEST_DATA / "deeppicar_camera"))
    pub = rospy.Publisher("/enctest/camera/image_raw", Image, queue_size=1)
    lines = TopicProbe("/enctest/lane_lines", LaneLines)
    wait_until(lambda: pub.get_num_connections() > 0, 60, "the lane detector to subscribe")

    def uyvy(bgr, yuy2=False):
        packed = cv2.cvtColor(bgr, cv2.COLOR_BGR2YUV_UYVY)          # H x W x 2: U Y V Y
        if yuy2:
            packed = packed.reshape(bgr.shape[0], -1, 4)[:, :, [1, 0, 3, 2]].reshape(bgr.shape[0], bgr.shape[1], 2)
        return cv2_to_imgmsg(np.ascontiguousarray(packed), "yuv422_yuy2" if yuy2 else "yuv422")

    frames = {
        "bgr8": cv2_to_imgmsg(frame, "bgr8"),
        "rgb8": cv2_to_imgmsg(np.ascontiguousarray(frame[:, :, ::-1]), "rgb8"),
        "bgra8": cv2_to_imgmsg(cv2.cvtColor(frame, cv2.COLOR_BGR2BGRA), "bgra8"),
        "bgr16": cv2_to_imgmsg(frame.astype(np.uint16) * 257, "bgr16"),
        "yuv422": uyvy(frame),
        "yuv422_yuy2": uyvy(frame, yuy2=True),
    }
    found = {}
    for name, msg in frames.items():
        n0 = lines.total
        for _ in range(8):                                       # a few frames: the detector smooths in time
            pub.publish(msg)
            time.sleep(0.1)
        wait_until(lambda: lines.total >= n0 + 6, 10, f"detections of the {name} frames")
        found[name] = lines.msgs[-1]
    reference = found["bgr8"]
    assert len(reference.lines) >= 2 and reference.confidence > 0.4
    for name, det in found.items():
        assert len(det.lines) == len(reference.lines), name
        for a, b in zip(sorted(det.lines, key=lambda ln: ln.x1), sorted(reference.lines, key=lambda ln: ln.x1)):
            assert abs(a.x1 - b.x1) < 6 and abs(a.x2 - b.x2) < 6, (name, a, b)   # px; YUV 4:2:2 loses a little colour
    for bad in (Image(height=240, width=320, encoding="32FC1", step=320 * 4, data=bytes(320 * 240 * 4)),
                Image(height=240, width=320, encoding="jpeg", step=320, data=bytes(320 * 240))):
        n0 = lines.total
        pub.publish(bad)
        wait_until(lambda: lines.total > n0, 10, f"the answer to a {bad.encoding} frame")
        assert lines.msgs[-1].lines == [] and lines.msgs[-1].confidence == 0.0
    n0 = lines.total
    pub.publish(frames["bgr8"])
    wait_until(lambda: lines.total > n0 and lines.msgs[-1].lines, 10, "the node to keep serving")
    pub.unregister()
    lines.close()
