"""bagio on real third-party ROS 1 bags, on bags written by BagWriter, and on broken bags."""
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hang_guard import hang_guard
from rosbags.rosbag1 import Reader, Writer

from minicity_learning.bagio import (
    BagReadError, BagWriter, build_typestore, genmsg_definition, read_bag, read_label_timelines,
    read_messages, read_pose_streams)
from minicity_experiments.ros_session import ROOT

BAGS = ROOT.parent / "shared" / "external" / "bags"   # the shared data beside the checkout
needs_bags = pytest.mark.usefixtures("shared_dir")    # a missing ../shared fails, never skips


def index_counts(path):
    with Reader(path) as r:
        return {name: info.msgcount for name, info in r.topics.items()}


def assert_monotonic(stream):
    assert len(stream) > 0
    assert np.all(np.diff(stream.t) > 0)
    assert np.isfinite(stream.poses).all()
    assert np.abs(stream.poses[:, 2]).max() <= math.pi + 1e-12


# ------------------------------------------------------------------ real bags


@needs_bags
def test_posestamped_topics_without_leading_slash():
    bag = BAGS / "ros1_bags_evo_posestamped/ROS_example.bag"
    counts = index_counts(bag)
    streams = read_pose_streams(bag, topics=["/groundtruth", "S-PTAM"])  # with and without slash
    assert set(streams) == {"groundtruth", "S-PTAM"}
    gt = streams["groundtruth"]
    assert len(gt) == gt.n_messages == counts["groundtruth"] == 12765
    assert len(streams["S-PTAM"]) == counts["S-PTAM"] == 5439
    assert gt.frame_id == "groundtruth" and gt.msgtype == "geometry_msgs/msg/PoseStamped"
    for s in streams.values():
        assert_monotonic(s)
    assert 880 < gt.t[-1] - gt.t[0] < 900  # SOURCE.txt: 889 s
    extent = np.ptp(gt.poses[:, :2], axis=0)
    assert 10 < extent.max() < 300  # a ~300 m path in camera axes: planar extent tens of metres
    steps = np.hypot(*np.diff(gt.poses[:, :2], axis=0).T)
    assert steps.max() < 2.0  # no teleports between consecutive poses
    # default selection finds every PoseStamped topic
    assert set(read_pose_streams(bag)) == {"groundtruth", "ORB-SLAM", "S-PTAM"}


@needs_bags
@pytest.mark.parametrize("name,topic,count,frame,duration", [
    ("test1.bag", "/husky_velocity_controller/odom", 3952, "odom", 395),
    ("test2.bag", "/jackal_velocity_controller/odom", 3060, "odom", 61),
])
def test_odometry_from_real_robots(name, topic, count, frame, duration):
    bag = BAGS / "ros1_bags_robot_localization" / name
    streams = read_pose_streams(bag)
    assert list(streams) == [topic]  # Imu / NavSatFix are not pose streams
    s = streams[topic]
    assert len(s) == index_counts(bag)[topic] == count
    assert s.frame_id == frame and s.msgtype == "nav_msgs/msg/Odometry"
    assert_monotonic(s)
    assert abs((s.t[-1] - s.t[0]) - duration) < 3
    speed = np.hypot(*np.diff(s.poses[:, :2], axis=0).T) / np.diff(s.t)
    assert np.median(speed) < 3.0 and speed.max() < 10.0  # ground robots, m/s
    if name == "test2.bag":
        assert abs(s.t[0] - 47.58) < 0.05  # sim-time stamps (SOURCE.txt)


@needs_bags
def test_bz2_lz4_and_plain_copies_give_identical_streams():
    base = BAGS / "ros1_bags_rosbagjs_turtlesim"
    plain = read_pose_streams(base / "example.bag")
    for name in ("example-bz2.bag", "example-lz4.bag"):
        other = read_pose_streams(base / name)
        assert set(other) == set(plain)
        for topic, s in plain.items():
            np.testing.assert_array_equal(other[topic].t, s.t)
            np.testing.assert_array_equal(other[topic].poses, s.poses)
    turtle = plain["/turtle1/pose"]
    assert len(turtle) == index_counts(base / "example.bag")["/turtle1/pose"] == 1344
    assert 0 <= turtle.poses[:, :2].min() and turtle.poses[:, :2].max() <= 11.1  # turtlesim window
    # tf (two publishers on /tf, one child frame each) matches the turtlesim pose topic
    tf = plain["/tf:world->turtle1"]
    assert tf.frame_id == "world" and len(tf) == 1344
    assert np.abs(tf.poses[:, :2] - turtle.poses[:, :2]).max() < 0.05


@needs_bags
def test_unsorted_chunks_are_read_in_time_order():
    bag = BAGS / "ros1_bags_rosbagjs_turtlesim/example-unsorted-chunks.bag"
    msgs = read_messages(bag, "foo")
    assert [m.data for _, m in msgs] == ["1", "2", "3"]
    assert [t for t, _ in msgs] == sorted(t for t, _ in msgs)


@needs_bags
def test_empty_bag_gives_empty_result_with_note():
    streams = read_pose_streams(BAGS / "ros1_bags_rosbagjs_turtlesim/no-messages.bag")
    assert dict(streams) == {}
    assert any("no messages" in n for n in streams.notes)


@needs_bags
def test_two_publishers_on_one_topic_are_merged():
    bag = BAGS / "ros1_bags_rosbag2_bag_v2_edgecases/test_bag_multiple_connections.bag"
    with Reader(bag) as r:
        assert len([c for c in r.connections if c.topic == "/int_test_topic"]) == 2
    msgs = read_messages(bag, "int_test_topic")
    assert [m.data for _, m in msgs] == [100, 150] and msgs[0][0] < msgs[1][0]


@needs_bags
def test_custom_type_defined_only_in_bag():
    bag = BAGS / "ros1_bag_f110_vesc/motor_servo_bag_2018-06-20-13-40-13.bag"
    assert dict(read_pose_streams(bag)) == {}  # nothing pose-like, and no crash
    streams = read_pose_streams(bag, topics=["/sensors/core"])
    assert dict(streams) == {} and any("VescStateStamped" in n for n in streams.notes)
    msgs = read_messages(bag, "/sensors/core")  # decoded with the bag's own definition
    assert len(msgs) == index_counts(bag)["/sensors/core"] == 2244
    volts = np.array([m.state.voltage_input for _, m in msgs])
    assert 9 < volts.min() and volts.max() < 17  # a 3S LiPo


# ------------------------------------------------------------------ BagWriter round trips


def _write_demo(path, compression=None):
    with BagWriter(path, compression=compression) as w:
        w.write_failure_status("/car1/failure_status", 10.0, "car1", "nominal", False, "p.yaml", ["a"], [1.0])
        w.write_failure_status("/car1/failure_status", 12.0, "car1", "periodic", True, "p.yaml", ["a"], [2.0])
        for i in range(500):
            t = 10.0 + i * 0.01
            w.write_pose("/vrpn_client_node/car1/pose", t, 0.5 * i * 0.01, 1.0, 3.1 + 0.001 * i)
            w.write_ackermann("/car1/ackermann_cmd", t, 0.1, 1.0)


@pytest.mark.parametrize("compression", [None, "bz2", "lz4"])
def test_writer_roundtrip(tmp_path, compression):
    path = tmp_path / "demo.bag"
    _write_demo(path, compression)
    contents = read_bag(path)
    s = contents.streams["/vrpn_client_node/car1/pose"]
    assert len(s) == 500 and s.frame_id == "world"
    np.testing.assert_allclose(s.t, 10.0 + np.arange(500) * 0.01, atol=1e-9)
    np.testing.assert_allclose(s.poses[:, 0], 0.5 * np.arange(500) * 0.01, atol=1e-12)
    yaw = 3.1 + 0.001 * np.arange(500)
    np.testing.assert_allclose(np.cos(s.poses[:, 2]), np.cos(yaw), atol=1e-12)
    np.testing.assert_allclose(np.sin(s.poses[:, 2]), np.sin(yaw), atol=1e-12)
    tl = contents.labels["car1"]
    np.testing.assert_allclose(tl.t, [10.0, 12.0])
    np.testing.assert_array_equal(tl.mode_at([9.0, 10.0, 11.9, 12.0, 50.0]), [-1, 0, 0, 1, 1])
    assert tl.changes_between(11.0, 12.5) and not tl.changes_between(12.0, 14.0)
    assert read_label_timelines(path)["car1"].unsafe.tolist() == [False, True]
    cmds = read_messages(path, "/car1/ackermann_cmd")
    assert len(cmds) == 500 and abs(cmds[0][1].drive.speed - 1.0) < 1e-7


def test_writer_md5sums_match_genmsg(tmp_path):
    pytest.importorskip("genmsg")
    path = tmp_path / "demo.bag"
    _write_demo(path)
    with Reader(path) as r:
        conns = {c.msgtype: c for c in r.connections}
    store = build_typestore()
    for msgtype, conn in conns.items():
        text, md5 = genmsg_definition(msgtype)
        assert conn.digest == md5 == store.generate_msgdef(msgtype)[1]
        assert conn.msgdef.data == text  # full text as `rosbag record` would write it
    assert conns["geometry_msgs/msg/PoseStamped"].digest == "d3812c3cbc69362b77dc0b19b345f8f5"


@pytest.mark.parametrize("compression", ["lz4", "bz2"])
def test_ros_rosbag_api_reads_written_bags(tmp_path, compression):
    rosbag = pytest.importorskip("rosbag")
    path = tmp_path / "demo.bag"
    _write_demo(path, compression)
    with rosbag.Bag(str(path)) as bag:
        msgs = list(bag.read_messages(topics=["/car1/failure_status"]))
        assert [m.mode for _, m, _ in msgs] == ["nominal", "periodic"]
        assert bag.get_message_count() == 1002
        poses = [m for _, m, _ in bag.read_messages(topics=["/vrpn_client_node/car1/pose"])]
        assert abs(poses[-1].pose.position.x - 0.5 * 4.99) < 1e-12


def test_rosbag_info_accepts_written_bag(tmp_path):
    if shutil.which("rosbag") is None:
        pytest.skip("rosbag command not installed")
    path = tmp_path / "demo.bag"
    _write_demo(path, "lz4")
    out = subprocess.run(["rosbag", "info", str(path)], capture_output=True, text=True, timeout=hang_guard(60))
    assert out.returncode == 0, out.stderr
    assert "minicity_msgs/FailureStatus" in out.stdout and "500 msgs" in out.stdout


def test_two_publishers_on_one_pose_topic_merged_in_time_order(tmp_path):
    path = tmp_path / "two.bag"
    store = build_typestore()
    writer = BagWriter(tmp_path / "unused.bag")  # only for its PoseStamped packing
    with Writer(path) as w:
        conns = [w.add_connection("/vrpn_client_node/car1/pose", "geometry_msgs/msg/PoseStamped",
                                  typestore=store, callerid=f"/pub{i}") for i in range(2)]
        for k in range(10):  # publisher k % 2 writes t = k
            header = store.types["std_msgs/msg/Header"](
                seq=k, stamp=store.types["builtin_interfaces/msg/Time"](sec=k + 1, nanosec=0), frame_id="world")
            pose = store.types["geometry_msgs/msg/Pose"](
                position=store.types["geometry_msgs/msg/Point"](x=float(k), y=0.0, z=0.0),
                orientation=store.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
            msg = store.types["geometry_msgs/msg/PoseStamped"](header=header, pose=pose)
            w.write(conns[k % 2], (k + 1) * 10**9, store.serialize_ros1(msg, "geometry_msgs/msg/PoseStamped"))
    del writer
    s = read_pose_streams(path)["/vrpn_client_node/car1/pose"]
    np.testing.assert_array_equal(s.poses[:, 0], np.arange(10.0))
    np.testing.assert_array_equal(s.t, np.arange(1.0, 11.0))


# ------------------------------------------------------------------ bad input


def test_nan_and_backwards_poses_dropped_and_counted(tmp_path):
    path = tmp_path / "bad.bag"
    with BagWriter(path) as w:
        topic = "/vrpn_client_node/car1/pose"
        rows = [(1.0, 0.0), (1.1, np.nan), (1.2, 0.2), (1.15, 9.0), (1.2, 9.0), (1.3, 0.3)]
        for k, (t, x) in enumerate(rows):  # receive times increase; header stamps go backwards
            w.write_pose(topic, t, x, 0.0, 0.0, recv_t=2.0 + 0.1 * k)
    streams = read_pose_streams(path)
    s = streams["/vrpn_client_node/car1/pose"]
    np.testing.assert_allclose(s.t, [1.0, 1.2, 1.3])
    np.testing.assert_allclose(s.poses[:, 0], [0.0, 0.2, 0.3])
    assert s.dropped == {"non_finite": 1, "backwards": 1, "duplicate": 1}
    assert s.n_messages == 6
    assert any("non_finite" in n for n in streams.notes)


def test_truncated_bag_raises_naming_file(tmp_path):
    good = tmp_path / "good.bag"
    _write_demo(good)
    data = good.read_bytes()
    cut = tmp_path / "truncated.bag"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagReadError, match="truncated.bag"):
        read_bag(cut)


def test_corrupt_bag_raises_naming_file(tmp_path):
    good = tmp_path / "good.bag"
    _write_demo(good, "bz2")
    data = bytearray(good.read_bytes())
    mid = len(data) // 2
    data[mid: mid + 64] = b"\xff" * 64  # garbage inside the compressed chunk
    bad = tmp_path / "corrupt.bag"
    bad.write_bytes(bytes(data))
    with pytest.raises(BagReadError, match="corrupt.bag"):
        read_bag(bad)
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag at all\n" * 10)
    with pytest.raises(BagReadError, match="junk.bag"):
        read_bag(junk)


def test_unindexed_bag_message_says_reindex(tmp_path):
    good = tmp_path / "rec.bag"
    _write_demo(good)
    data = bytearray(good.read_bytes())
    # bag header record: zero its index_pos field, as a recorder killed before closing leaves it
    pos = data.index(b"index_pos=") + len(b"index_pos=")
    data[pos: pos + 8] = b"\x00" * 8
    active = tmp_path / "rec.bag.active"
    active.write_bytes(bytes(data))
    with pytest.raises(BagReadError, match=r"rec\.bag\.active.*not indexed.*rosbag reindex"):
        read_bag(active)


def test_missing_file(tmp_path):
    with pytest.raises(BagReadError, match="nope.bag"):
        read_bag(tmp_path / "nope.bag")
