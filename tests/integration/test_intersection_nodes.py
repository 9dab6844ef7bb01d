"""Intersection nodes with a real master, fed hand-made mocap streams: warm-up, warnings only to cars
in entrance zones, NaN dropping; reservations through the real service."""
import time
from pathlib import Path

import numpy as np
import pytest
import rospy
from geometry_msgs.msg import PoseStamped

from minicity_msgs.msg import FailureEstimate, IntersectionWarning, SignalState
from minicity_msgs.srv import RequestReservation
from minicity_experiments.ros_session import TopicProbe
from minicity_common.map import load_map
from minicity_common.rosutil import pose_stamped

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def intersection(ros, rospy_node, speed_detector):
    proc = ros.launch("launch/intersection.launch", intersection_id="I0", map="minicity", checkpoint=str(speed_detector),
                      vehicles="[fast,waiting,far]")
    ros.wait_for_topic("/intersection/I0/signal_state", timeout=60)
    rospy.wait_for_service("/intersection/I0/request_reservation", timeout=30)
    yield ros
    ros.stop(proc)


def test_reservations_through_the_service(intersection):
    """Runs before any car is flagged (a flagged car blocks its approach's paths)."""
    city = load_map("minicity")
    a0, a1 = city.intersections["I0"].approaches[:2]
    request = rospy.ServiceProxy("/intersection/I0/request_reservation", RequestReservation)
    now = rospy.Time.now()
    unknown = request(vehicle_id="stranger", entry_lane=a0.lane_id, turn="straight", arrival_time=now, speed=0.3)
    assert not unknown.granted and "unknown" in unknown.reason
    first = request(vehicle_id="waiting", entry_lane=a0.lane_id, turn="straight", arrival_time=now, speed=0.3)
    assert first.granted and first.valid_until > first.valid_from
    # a crossing path at the same time conflicts; the same request much later does not
    crossing = request(vehicle_id="far", entry_lane=a1.lane_id, turn="straight", arrival_time=now, speed=0.3)
    assert not crossing.granted and "conflict" in crossing.reason
    later = request(vehicle_id="far", entry_lane=a1.lane_id, turn="straight",
                    arrival_time=now + rospy.Duration(25.0), speed=0.3)
    assert later.granted
    assert "intersection_id: \"I0\"" in intersection.rostopic_echo("/intersection/I0/signal_state")
    state = TopicProbe("/intersection/I0/signal_state", SignalState).wait(1, timeout=5)
    assert "waiting" in state.holders and len(state.approaches) == len(state.states) == 4
    # the car leaves the box and releases its grant with the real `rostopic pub`; `rostopic echo`
    # shows the release and the signal state drops the holder
    import threading
    echoed = {}
    echo = threading.Thread(target=lambda: echoed.update(out=intersection.rostopic_echo("/intersection/I0/release")))
    echo.start()
    time.sleep(1.5)
    pub = intersection.run(["rostopic", "pub", "-1", "/intersection/I0/release", "minicity_msgs/ReservationRelease",
                            f"{{vehicle_id: waiting, reservation_id: {first.reservation_id}}}"], timeout=30)
    assert pub.returncode == 0, pub.stderr
    echo.join(timeout=30)
    assert "vehicle_id: \"waiting\"" in echoed.get("out", ""), echoed
    deadline = time.time() + 5
    while "waiting" in state.holders and time.time() < deadline:
        state = TopicProbe("/intersection/I0/signal_state", SignalState).wait(1, timeout=5)
    assert "waiting" not in state.holders


def test_warnings_reach_only_cars_in_entrance_zones(intersection):
    city = load_map("minicity")
    approach = city.intersections["I0"].approaches[0]
    lane = city.lanes[approach.lane_id]
    waiting = city.pose_at(lane.id, lane.length - 0.5)           # inside the entrance zone
    far_lane = city.lanes[city.intersections["I0"].approaches[1].lane_id]
    far = city.pose_at(far_lane.id, 0.5)                          # far from the stop line
    assert city.entrance_zone_of(*waiting[:2]) is not None and city.entrance_zone_of(*far[:2]) is None
    pubs = {v: rospy.Publisher(f"/vrpn_client_node/{v}/pose", PoseStamped, queue_size=100)
            for v in ("fast", "waiting", "far")}
    estimates = TopicProbe("/intersection/I0/failure_estimates", FailureEstimate, keep=10000)
    warned = TopicProbe("/waiting/intersection_warning", IntersectionWarning)
    not_warned = TopicProbe("/far/intersection_warning", IntersectionWarning)
    echoes = [(intersection.popen(["rostopic", "echo", "-n", "1", topic], name="echo"), expected) for topic, expected in
              (("/waiting/intersection_warning", "active: True"), ("/intersection/I0/failure_estimates", "window_length: 20"))]
    # the detector discovers new mocap topics every 2 s: start once it (and the probes) are connected
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and not (all(p.get_num_connections() > 0 for p in pubs.values())
                                               and estimates.sub.get_num_connections() > 0):
        time.sleep(0.1)
    assert all(p.get_num_connections() > 0 for p in pubs.values()), "the detector never subscribed to the poses"
    time.sleep(0.5)
    t0 = rospy.get_time()
    first_estimate = None
    for k in range(1400):   # 14 s at 100 Hz, stamped when sent (as a mocap frame), catching up when late
        t = t0 + 0.01 * k
        while rospy.get_time() < t:
            time.sleep(0.002)
        stamp = rospy.Time.from_sec(t)
        pubs["fast"].publish(pose_stamped(stamp, -3.5 + 0.5 * 0.01 * k, -2.0, 0.0))
        pubs["waiting"].publish(pose_stamped(stamp, *waiting))
        y = far[1] if k != 700 else float("nan")                  # one NaN pose: dropped, not fatal
        pubs["far"].publish(pose_stamped(stamp, far[0], y, far[2]))
        if first_estimate is None and estimates.total:
            first_estimate = 0.01 * k
    time.sleep(1.0)
    # no estimate before L = 20 poses at 2 Hz (9.5 s of poses)
    assert first_estimate is not None and first_estimate >= 9.4
    by_vehicle = {}
    for e in estimates.msgs:
        by_vehicle.setdefault(e.vehicle_id, []).append(e)
    assert by_vehicle["fast"][-1].unsafe and by_vehicle["fast"][-1].probability == 1.0
    assert not by_vehicle["waiting"][-1].unsafe and not by_vehicle["far"][-1].unsafe
    assert warned.total >= 1 and warned.msgs[-1].active and warned.msgs[-1].flagged_vehicles == ["fast"]
    assert not_warned.total == 0
    for echo, expected in echoes:                           # what the real rostopic printed
        echo.wait(10)
        assert expected in Path(echo.log_path).read_text()
    for p in pubs.values():
        p.unregister()
