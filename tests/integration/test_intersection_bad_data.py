"""Issue 14 holes 1 and 5 against the real intersection nodes on a real master: a +3600 s stamp on one
car, an all-zero quaternion, a wrong frame, a 0.5 s NaN burst on a flagged car, an unlisted
'intruder'; and intersection.launch without a vehicle list."""
import ast
import math
import time

import pytest
import rospy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped

from minicity_common.rosutil import pose_stamped
from minicity_experiments.ros_session import ROOT, TopicProbe
from minicity_msgs.msg import FailureEstimate

pytestmark = pytest.mark.ros

CARS = ("fast", "future", "skewed")


@pytest.fixture(scope="module")
def streamed(ros, rospy_node, speed_detector):
    """14 s of 100 Hz poses stamped with the clock: 'fast' (0.5 m/s, flagged by a 0.4 m/s speed
    threshold) has a 0.5 s NaN burst at 11 s; 'future' gets one pose stamped +3600 s at 2 s;
    'skewed' gets all-zero quaternions and a wrong frame; 'intruder' is not in the list."""
    proc = ros.launch("launch/intersection.launch", intersection_id="I0", map="minicity", checkpoint=str(speed_detector),
                      vehicles="[" + ",".join(CARS) + "]")
    ros.wait_for_topic("/intersection/I0/detector_status", timeout=60)
    pubs = {v: rospy.Publisher(f"/vrpn_client_node/{v}/pose", PoseStamped, queue_size=100)
            for v in CARS + ("intruder",)}
    estimates = TopicProbe("/intersection/I0/failure_estimates", FailureEstimate, keep=100000)
    status = TopicProbe("/intersection/I0/detector_status", DiagnosticStatus, keep=100)
    time.sleep(2.0)     # subscriptions connect
    t0 = rospy.get_time()
    for k in range(1400):
        t = rospy.get_time()
        stamp = rospy.Time.from_sec(t)
        fast_x = float("nan") if 11.0 <= 0.01 * k < 11.5 else -3.5 + 0.5 * (t - t0)
        pubs["fast"].publish(pose_stamped(stamp, fast_x, -2.0, 0.0))
        future = pose_stamped(rospy.Time.from_sec(t + 3600.0) if k == 200 else stamp, 3.0, 3.0, 0.0)
        pubs["future"].publish(future)
        skewed = pose_stamped(stamp, -3.0, 3.0, 0.0)
        if k % 50 == 10:
            skewed.pose.orientation.w = 0.0                       # all-zero quaternion
        elif k % 50 == 30:
            skewed.header.frame_id = "map"
        pubs["skewed"].publish(skewed)
        pubs["intruder"].publish(pose_stamped(stamp, 2.0, -3.0, 0.0))
        time.sleep(max(0.0, t0 + 0.01 * (k + 1) - rospy.get_time()))
    time.sleep(1.5)
    ros.check_alive()
    yield estimates, status, t0
    for p in pubs.values():
        p.unregister()
    estimates.close()
    status.close()
    ros.stop(proc)


def by_vehicle(estimates):
    out = {}
    for e in estimates.msgs:
        out.setdefault(e.vehicle_id, []).append(e)
    return out


def test_a_future_stamp_on_one_car_does_not_stop_estimates(streamed):
    estimates, status, _ = streamed
    est = by_vehicle(estimates)
    # every car still gets estimates after warm-up, the one with the future stamp included
    for car in CARS:
        assert len(est.get(car, [])) >= 6, (car, {k: len(v) for k, v in est.items()})
    dropped = ast.literal_eval(next(v.value for v in status.msgs[-1].values if v.key == "dropped"))
    assert dropped["future"] == {"future_stamp": 1}


def test_zero_quaternion_and_wrong_frame_are_dropped_and_counted(streamed):
    estimates, status, _ = streamed
    dropped = ast.literal_eval(next(v.value for v in status.msgs[-1].values if v.key == "dropped"))
    # 28 of each were sent; ROS may lose a message or two of a 100 Hz stream under load
    assert 25 <= dropped["skewed"]["bad_quaternion"] <= 28 and 25 <= dropped["skewed"]["wrong_frame"] <= 28
    assert not any(e.unsafe for e in by_vehicle(estimates)["skewed"])   # heading 0 never read as a turn
    assert "intruder" not in by_vehicle(estimates)                      # never watched
    assert "intruder" not in next(v.value for v in status.msgs[-1].values if v.key == "watched")


def test_a_nan_burst_neither_resets_the_window_nor_unflags(streamed):
    estimates, status, t0 = streamed
    fast = by_vehicle(estimates)["fast"]
    first_flag = next(i for i, e in enumerate(fast) if e.unsafe)
    assert all(e.unsafe for e in fast[first_flag:]), [(round(e.header.stamp.to_sec() - t0, 1), e.unsafe) for e in fast]
    ends = [e.header.stamp.to_sec() for e in fast]
    assert max(b - a for a, b in zip(ends, ends[1:])) <= 1.0 + 1e-6      # a reset would leave ~10 s
    assert ends[-1] - t0 > 13.0                                          # estimates went on after the burst
    dropped = ast.literal_eval(next(v.value for v in status.msgs[-1].values if v.key == "dropped"))
    assert 45 <= dropped["fast"]["non_finite"] <= 50


def test_intersection_launch_without_vehicles_or_intersection_id_refuses_to_start(ros):
    out = ros.run(["roslaunch", str(ROOT / "launch" / "intersection.launch"), "intersection_id:=I1"], timeout=60)
    assert out.returncode != 0
    assert "vehicles" in out.stdout + out.stderr
    out = ros.run(["roslaunch", str(ROOT / "launch" / "intersection.launch"), "vehicles:=[car1]"], timeout=60)
    assert out.returncode != 0
    assert "intersection_id" in out.stdout + out.stderr
