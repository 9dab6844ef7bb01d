"""One intersection computer per intersection (issue 15): two real intersection.launch instances of
the city on one real master, each in its own /intersection/<id>/ namespace. I1 runs its fixed-time
light (control signal, the map's plan), I2 reservations (a copy of the city map with I2's control
switched to reservation); each publishes its own latched signal_state at its steady rate, and a real
car (car.launch's autonomy node, standing before I2's stop line) sends its reservation request to
I2's service, not I1's. An intersection id the map does not have stops the node with an error
naming the parameter and the map."""
import math
import time

import pytest
import rospy
import yaml
from geometry_msgs.msg import PoseStamped

from intersection_manager.signal_plan import FixedTimeSignal
from minicity_common.map import default_map_path, load_map
from minicity_common.rosutil import pose_stamped
from minicity_experiments.ros_session import TopicProbe
from minicity_msgs.msg import SignalState

pytestmark = pytest.mark.ros

CODES = {"red": SignalState.RED, "yellow": SignalState.YELLOW, "green": SignalState.GREEN}


@pytest.fixture(scope="module")
def city_map_file(tmp_path_factory):
    doc = yaml.safe_load(default_map_path("city").read_text())
    for node in doc["intersections"]:
        if node["id"] == "I2":
            node["control"] = "reservation"
    path = tmp_path_factory.mktemp("map") / "city_i2_reservations.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def computers(ros, rospy_node, speed_detector, city_map_file):
    procs = [ros.launch("launch/intersection.launch", intersection_id=iid, map=str(city_map_file),
                        checkpoint=str(speed_detector), vehicles="[car1]") for iid in ("I1", "I2")]
    for iid in ("I1", "I2"):
        ros.wait_for_topic(f"/intersection/{iid}/signal_state", timeout=90)
        ros.wait_for_topic(f"/intersection/{iid}/detector_status", timeout=90)
    yield ros
    for p in procs:
        ros.stop(p)


def test_each_computer_publishes_its_own_signal_state(computers, city_map_file):
    city = load_map(str(city_map_file))
    probes = {iid: TopicProbe(f"/intersection/{iid}/signal_state", SignalState, keep=100) for iid in ("I1", "I2")}
    for p in probes.values():
        p.wait(1, timeout=30)       # latched: one on connect, and connecting takes seconds on a loaded machine
    rates = {iid: p.rate(4.0) for iid, p in probes.items()}
    for iid, rate in rates.items():
        assert 1.5 <= rate <= 2.5, rates                    # signal_rate 2 Hz, steady
    light = FixedTimeSignal.from_map(city, "I1")
    for msg in probes["I1"].msgs:
        assert msg.intersection_id == "I1" and msg.control == SignalState.CONTROL_SIGNAL
        assert set(msg.approaches) == {a.lane_id for a in city.intersections["I1"].approaches}
        expected = light.state(msg.header.stamp.to_sec())
        for lane, code, ttc in zip(msg.approaches, msg.states, msg.time_to_change):
            assert code == CODES[expected[lane].colour], (lane, code, expected[lane])
            assert ttc == pytest.approx(expected[lane].time_to_change_s, abs=1e-3)
    assert sum(c == SignalState.GREEN for c in probes["I1"].msgs[-1].states) <= 1   # one phase per approach
    for msg in probes["I2"].msgs:
        assert msg.intersection_id == "I2" and msg.control == SignalState.CONTROL_RESERVATION
        assert set(msg.approaches) == {a.lane_id for a in city.intersections["I2"].approaches}
    services = computers.run(["rosservice", "list"]).stdout.split()
    assert "/intersection/I2/request_reservation" in services
    assert "/intersection/I1/request_reservation" not in services   # a light takes no reservations
    for p in probes.values():
        p.close()


def test_a_car_asks_the_intersection_its_route_approaches(computers, city_map_file, ros_procs):
    city = load_map(str(city_map_file))
    approach = city.intersections["I2"].approach_of_arm("west")
    lane = city.lanes[approach.lane_id]
    x, y, yaw = city.pose_at(lane.id, lane.length - 1.2)    # rear axle 1.2 m before I2's stop line
    ros_procs.launch("launch/car.launch", car="car1", map=str(city_map_file), perception_timeout=0)
    computers.wait_for_topic("/car1/plan/status", timeout=90)
    pose_pub = rospy.Publisher("/vrpn_client_node/car1/pose", PoseStamped, queue_size=10)
    i1 = TopicProbe("/intersection/I1/signal_state", SignalState, keep=50)
    i2 = TopicProbe("/intersection/I2/signal_state", SignalState, keep=50)
    body = 0.165                                            # autonomy.yaml localization/body_offset_x
    deadline = time.time() + 30
    held = False
    while time.time() < deadline and not held:
        pose_pub.publish(pose_stamped(rospy.Time.now(), x + body * math.cos(yaw), y + body * math.sin(yaw), yaw))
        held = bool(i2.msgs) and "car1" in i2.msgs[-1].holders
        time.sleep(0.05)
    computers.check_alive()
    assert held, computers.log_tail()                        # I2 granted car1's request
    assert all("car1" not in m.holders for m in i1.msgs)     # nothing went to I1
    pose_pub.unregister()
    i1.close()
    i2.close()


def test_an_unknown_intersection_id_is_refused_naming_parameter_and_map(computers):
    out = computers.run(["rosrun", "intersection_manager", "reservation_manager", "__name:=bad_controller",
                         "_map:=city", "_intersection_id:=I9"], timeout=60)
    assert out.returncode != 0
    text = out.stdout + out.stderr
    assert "intersection_id" in text and "'I9'" in text and "'city'" in text, text
