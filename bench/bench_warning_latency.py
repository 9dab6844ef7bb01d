"""Pose-to-warning latency through ROS on loopback (p50/p99): a real master, the real
failure_detector node, poses published at 100 Hz by this process, warnings received here.

Latency = receipt of a warning - publication of the mocap pose that completed the 2 Hz sample the
warning was computed from. The detector is a speed-threshold baseline (0.4 m/s) so a car driven at
0.5 m/s is flagged and a car parked in an entrance zone is warned every sample.
"""
import bisect
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

SECONDS = float(os.environ.get("BENCH_LATENCY_SECONDS", 40))


def bench():
    from minicity_experiments.ros_session import RosSession
    from intersection_manager.baselines import ThresholdBaseline
    from minicity_common.map import load_map

    tmp = Path(tempfile.mkdtemp(prefix="bench-latency-"))
    det = ThresholdBaseline("speed-threshold")
    det.params = {"reduce": "mean", "threshold": 0.4, "val_accuracy": 1.0}
    det.save(tmp / "speed.json")
    session = RosSession()
    try:
        session.launch("launch/intersection.launch", intersection_id="I0", map="minicity",
                       checkpoint=str(tmp / "speed.json"), vehicles="[fast,waiting]")
        session.wait_for_topic("/intersection/I0/signal_state", timeout=60)
        os.environ.update(ROS_MASTER_URI=session.uri, ROS_HOME=str(session.tmp))
        import rospy
        from geometry_msgs.msg import PoseStamped
        from minicity_msgs.msg import IntersectionWarning
        from minicity_common.rosutil import pose_stamped
        rospy.init_node("bench_latency", anonymous=True, disable_signals=True)
        city = load_map("minicity")
        lane = city.lanes[city.intersections["I0"].approaches[0].lane_id]
        waiting = city.pose_at(lane.id, lane.length - 0.5)
        pubs = {v: rospy.Publisher(f"/vrpn_client_node/{v}/pose", PoseStamped, queue_size=100) for v in ("fast", "waiting")}
        # (pose stamp, wall time of publication), in stamp order: only appended by the publishing loop,
        # searched by the warning callback in its own thread (iterating a dict the loop grows raised
        # there, and with 40 s of poses every time: no warnings were ever measured)
        published = []
        latencies = []

        def on_warning(msg):
            now = time.perf_counter()
            if not msg.active:
                return
            grid = math.floor(msg.header.stamp.to_sec() * 2.0 + 1e-9) / 2.0
            k = bisect.bisect_left(published, grid - 1e-9, key=lambda sw: sw[0])
            if k < len(published):
                latencies.append(now - published[k][1])

        rospy.Subscriber("/waiting/intersection_warning", IntersectionWarning, on_warning, queue_size=100)
        time.sleep(3.0)
        # stamps on the 10 ms grid from now: a t0 floored to the second put every pose up to 1 s in the
        # past, so the pose completing a warning's sample was often not yet published when it came
        t0 = math.floor(rospy.get_time() * 100.0) / 100.0
        start = time.perf_counter()
        k = 0
        while time.perf_counter() - start < SECONDS:
            t = t0 + 0.01 * k
            stamp = rospy.Time.from_sec(t)
            wall = time.perf_counter()
            pubs["fast"].publish(pose_stamped(stamp, -3.0 + 0.005 * k, -2.0, 0.0))
            pubs["waiting"].publish(pose_stamped(stamp, *waiting))
            published.append((round(t, 6), wall))
            k += 1
            time.sleep(max(0.0, start + 0.01 * k - time.perf_counter()))
        time.sleep(1.0)
        rospy.signal_shutdown("bench done")
    finally:
        session.close()
    lat = np.array(latencies) * 1e3
    if len(lat) == 0:
        raise RuntimeError("no warnings received")
    return [
        {"benchmark": "warning latency (ROS loopback)", "metric": "pose-to-warning p50", "value": float(np.percentile(lat, 50)),
         "unit": "ms", "target": ""},
        {"benchmark": "warning latency (ROS loopback)", "metric": "pose-to-warning p99", "value": float(np.percentile(lat, 99)),
         "unit": "ms", "target": "< 20"},
        {"benchmark": "warning latency (ROS loopback)", "metric": "warnings measured", "value": float(len(lat)),
         "unit": "count", "target": ""},
    ]


if __name__ == "__main__":
    for row in bench():
        print(row)
