"""The city remembers: two real intersection computers (I1 and I2 of the city, intersection.launch)
on one real master run a streaming model. A car driven past I1 (mocap poses published on its
topic) is flagged there after its alarm's evidence builds up; I1 publishes its state on the
latched /intersection/handover/car1; the car then appears near I2 after 3 s unseen, and I2's very
first estimate of it is already flagged (without the state I2 would start, as I1 did, unflagged).
"""
import math
import time

import numpy as np
import pytest
import rospy
import torch
from geometry_msgs.msg import PoseStamped

from intersection_manager.checkpoint import save_stream_checkpoint
from intersection_manager.streaming import CusumRule, StepFeatures, build_stream_model
from minicity_common.map import distance_to_polyline, load_map
from minicity_common.rosutil import pose_stamped
from minicity_experiments.ros_session import TopicProbe
from minicity_msgs.msg import DetectorHandover, FailureEstimate

pytestmark = pytest.mark.ros

SPEED = 0.3      # m/s


@pytest.fixture(scope="module")
def always_failing(tmp_path_factory):
    """A streaming checkpoint whose logit is about +5 at every step, with an alarm at S >= 30:
    a car is flagged after about 6 samples (3 s) from a zero state."""
    torch.manual_seed(0)
    model = build_stream_model("stream-gru", hidden_size=8)
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(0.01)
        model.readout[-1].bias.fill_(5.0)
    feats = StepFeatures("city", 2.0, [0.3, 0.0, 0.0, 0.0, 0.3], [0.2, 0.5, 0.05, 0.2, 0.45])
    path = tmp_path_factory.mktemp("handover") / "stream-gru.safetensors"
    return save_stream_checkpoint(path, model, "stream-gru", {"hidden_size": 8}, feats,
                                  CusumRule(0.0, 30.0, 2.0), "test-data")


def stretch_near(city, iid, other, seconds):
    """Poses at 100 Hz along a lane, within 4 m of box ``iid`` and more than 6 m from ``other``."""
    box, far = np.asarray(city.intersections[iid].box), np.asarray(city.intersections[other].box)
    for lane in city.lanes.values():
        pts, hd = np.asarray(lane.centerline, float), np.asarray(lane.headings, float)
        ok = (distance_to_polyline(pts, box) < 4.0) & (distance_to_polyline(pts, far) > 6.0)
        if ok.sum() < 10:
            continue
        idx = np.flatnonzero(ok)
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts[idx], axis=0).T))])
        n = int(seconds * 100)
        d = np.minimum(np.arange(n) / 100.0 * SPEED, s[-1])
        x, y = np.interp(d, s, pts[idx, 0]), np.interp(d, s, pts[idx, 1])
        yaw = np.interp(d, s, np.unwrap(hd[idx]))
        return list(zip(x, y, yaw))
    raise AssertionError(f"no lane stretch near {iid} and away from {other}")


def test_a_flagged_car_is_already_flagged_at_the_next_intersection(ros, rospy_node, always_failing):
    city = load_map("city")
    procs = [ros.launch("launch/intersection.launch", intersection_id=iid, checkpoint=str(always_failing),
                        vehicles="[car1]") for iid in ("I1", "I2")]
    try:
        for iid in ("I1", "I2"):
            ros.wait_for_topic(f"/intersection/{iid}/detector_status", timeout=90)
        est = {iid: TopicProbe(f"/intersection/{iid}/failure_estimates", FailureEstimate, keep=1000)
               for iid in ("I1", "I2")}
        handover = TopicProbe("/intersection/handover/car1", DetectorHandover, keep=1000)
        pub = rospy.Publisher("/vrpn_client_node/car1/pose", PoseStamped, queue_size=100)
        time.sleep(2.0)                                   # the detectors' subscribers connect
        rate = rospy.Rate(100)
        for x, y, yaw in stretch_near(city, "I1", "I2", 8.0):
            pub.publish(pose_stamped(rospy.Time.now(), x, y, yaw))
            rate.sleep()
        time.sleep(3.0)                                   # unseen between the two computers
        for x, y, yaw in stretch_near(city, "I2", "I1", 2.0):
            pub.publish(pose_stamped(rospy.Time.now(), x, y, yaw))
            rate.sleep()
        time.sleep(1.0)
        ros.check_alive()
        first = {iid: [m for m in p.msgs if m.vehicle_id == "car1"] for iid, p in est.items()}
        assert first["I1"] and first["I2"], (len(first["I1"]), len(first["I2"]), ros.log_tail())
        assert all(m.window_length == 0 for m in first["I1"] + first["I2"])      # a streaming model
        assert not first["I1"][0].unsafe and first["I1"][-1].unsafe   # I1 built its evidence from zero
        from_i1 = [m for m in handover.msgs if m.intersection_id == "I1"]
        assert from_i1 and from_i1[-1].alarmed and from_i1[-1].cusum >= 30.0
        assert len(from_i1[-1].state) == 8 and all(math.isfinite(v) for v in from_i1[-1].state)
        assert first["I2"][0].unsafe, [(m.header.stamp.to_sec(), m.unsafe) for m in first["I2"][:5]]
    finally:
        for p in procs:
            ros.stop(p)
