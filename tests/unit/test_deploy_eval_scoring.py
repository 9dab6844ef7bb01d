"""Deployment scoring with several intersection computers (issue 15): per (car, second) the largest
probability of the computers that estimated the car, and only where some computer watches it."""
import numpy as np

from minicity_common.map import load_map
from minicity_experiments.deploy_eval import deployment_accuracy, score_session
from minicity_learning.bagio import BagWriter

T0, T1 = 1.0, 40.0


def _estimate(w, topic, t, vehicle, probability):
    st = w.store.types
    sec, ns = int(t), int(round((t - int(t)) * 1e9))
    msg = st["minicity_msgs/msg/FailureEstimate"](
        header=st["std_msgs/msg/Header"](seq=0, stamp=st["builtin_interfaces/msg/Time"](sec=sec, nanosec=ns),
                                         frame_id="world"),
        vehicle_id=vehicle, probability=np.float32(probability), unsafe=bool(probability >= 0.5),
        threshold=np.float32(0.5), model="test", window_length=20)
    w.write_message(topic, t, msg, "minicity_msgs/msg/FailureEstimate")


def _far_pose(city, radius_m):
    """A lane pose farther than radius_m from every box (on the city's long roads)."""
    for lid in city.road_lane_ids():
        lane = city.lanes[lid]
        for s in np.arange(0.0, lane.length, 0.25):
            pose = city.pose_at(lid, s)
            if not city.near_intersection_many([pose[:2]], radius_m + 0.5)[0]:
                return pose
    raise AssertionError("no lane point outside every watch radius")


def _write_city_bag(path, city):
    """car1 (nominal) standing between I1 and I2 (watched by both computers), car2 (speeding)
    standing where no computer watches it; estimates from I1, I2 and one everywhere-detector."""
    far = _far_pose(city, 5.0)
    near = city.pose_at("I1_to_I2", 2.0)
    with BagWriter(path) as w:
        w.write_failure_status("/car1/failure_status", T0, "car1", "nominal", False)
        w.write_failure_status("/car2/failure_status", T0, "car2", "speeding", True)
        for t in np.arange(T0, T1, 0.01):
            for car, pose in (("car1", near), ("car2", far)):
                w.write_pose(f"/vrpn_client_node/{car}/pose", t, *pose)
                w.write_pose(f"/{car}/ground_truth/pose", t, *pose)
        for t in np.arange(T0 + 10.0, T1 - 1.0, 0.5):
            # I1 says car1 is safe, I2 says unsafe at odd seconds: merged -> unsafe at odd seconds
            _estimate(w, "/intersection/I1/failure_estimates", t, "car1", 0.1)
            _estimate(w, "/intersection/I2/failure_estimates", t, "car1", 0.9 if int(t) % 2 else 0.2)
            _estimate(w, "/intersection/I2/failure_estimates", t, "car1", 0.9 if int(t) % 2 else 0.2)  # a repeat
            for car in ("car1", "car2"):
                _estimate(w, "/intersection/gru/failure_estimates", t, car, 0.1 if car == "car1" else 0.95)
    return near, far


def test_merged_intersections_and_watch_radius(tmp_path):
    city = load_map("city")
    near, far = _write_city_bag(tmp_path / "s.bag", city)
    assert city.near_intersection_many([near[:2]], 5.0)[0] and not city.near_intersection_many([far[:2]], 5.0)[0]
    topics = {"main": ["/intersection/I1/failure_estimates", "/intersection/I2/failure_estimates",
                       "/intersection/I3/failure_estimates"],
              "gru": "/intersection/gru/failure_estimates"}
    s = score_session(tmp_path / "s.bag", city, topics, watch_radius_m=5.0)
    assert s.modes == {"car1": "nominal", "car2": "speeding"}
    main = s.estimates["main"]
    seconds = list(range(int(T0 + 10), int(T1 - 1)))
    assert [e.t for e in main] == [float(k) for k in seconds]          # one per second: merged, repeats too
    assert all(e.vehicle == "car1" and not e.excluded for e in main)
    assert [e.probability for e in main] == [np.float32(0.9) if k % 2 else np.float32(0.2) for k in seconds]
    assert [e.predicted_unsafe for e in main] == [bool(k % 2) for k in seconds]
    # the everywhere-detector's estimates of car2 far from any box are not scored
    gru = s.estimates["gru"]
    assert {e.excluded for e in gru if e.vehicle == "car2"} == {"not watched"}
    assert {e.excluded for e in gru if e.vehicle == "car1"} == {""}
    acc = deployment_accuracy([s], "gru")
    assert acc["n_scored"] == len(seconds) and acc["nominal"] == 100.0 and acc["speeding"] is None
    acc = deployment_accuracy([s], "main")
    assert acc["nominal"] == round(100.0 * sum(1 for k in seconds if k % 2 == 0) / len(seconds), 2)
    # without a watch radius (the figure-eight), everything off the box is scored
    s_all = score_session(tmp_path / "s.bag", city, topics)
    assert {e.excluded for e in s_all.estimates["gru"]} == {""}
