"""The intersection computer's step (shared by the nodes and the batch SIL): the clock is the
caller's now, bad stamps / quaternions / frames are dropped per car, short gaps are bridged,
only listed vehicles are watched, flags reach the reservation manager; parameters through the one
loader (unknown keys refused naming the file and key)."""
import math

import numpy as np
import pytest

from intersection_manager.intersection_step import (
    DETECTOR_CONFIG, RESERVATION_CONFIG, DetectorStep, FailureDetectorNodeParams, IntersectionStep, MocapPose,
    ReservationNodeParams, ReservationStep, load_detector_params)
from intersection_manager.reservations import ReservationManager, ReservationParams
from minicity_common.map import load_map
from minicity_common.params import ParameterError, load_params_yaml, params_from_dict


class StubDetector:
    """'unsafe' (0.9) when the window's newest pose has y > 50 m, else 0.1."""
    name, L, rate_hz, threshold = "stub", 20, 2.0, 0.5

    def predict_proba(self, X):
        X = np.asarray(X)
        assert np.isfinite(X).all()
        return np.where(X[:, -1, 1] > 50.0, 0.9, 0.1)


@pytest.fixture(scope="module")
def city():
    return load_map("minicity")


CITY = load_map("minicity")


def make_step(vehicles=("a", "b"), city_map=CITY, **overrides):
    # the stub's "unsafe" cars drive at y > 50 m, far from the box: no watch radius unless a test sets one
    params = load_detector_params(**{"absent_hold_ticks": 20, "watch_radius_m": 0.0, "intersection_id": "I0",
                                     "map_name": "minicity", **overrides})
    return DetectorStep.from_params(StubDetector(), params, vehicles, city_map)


def feed(step, t0, t1, ys, hz=20.0, skip=lambda vid, t: False, bad=lambda vid, t: None):
    """Stream poses of each vehicle (driving +x at 0.3 m/s on its y) with now = the stamp; tick on
    each new sample. Returns the list of DetectorOutputs."""
    outs = []
    for t in np.round(np.arange(t0, t1 + 1e-9, 1.0 / hz), 9):
        new = False
        for vid, y in ys.items():
            if skip(vid, t):
                continue
            pose = bad(vid, t) or MocapPose.from_yaw(vid, float(t), 0.3 * float(t), y, 0.0)
            new |= step.add_pose(pose, now=float(t)).new_sample
        if new:
            outs.append(step.tick(float(t)))
    return outs


def estimated(outs, vid):
    return [e for o in outs for e in o.estimates if e.vehicle_id == vid]


def test_a_future_stamp_on_one_car_does_not_stop_the_others():
    step = make_step()
    feed(step, 0.0, 5.0, {"a": 0.0, "b": 0.0})
    v = step.add_pose(MocapPose.from_yaw("a", 5.02 + 3600.0, 1.5, 0.0, 0.0), now=5.02)
    assert not v.accepted and v.reason == "future_stamp"
    v = step.add_pose(MocapPose.from_yaw("b", 5.02 - 30.0, 1.5, 0.0, 0.0), now=5.02)
    assert not v.accepted and v.reason == "too_old"
    outs = feed(step, 5.05, 15.0, {"a": 0.0, "b": 0.0})
    assert estimated(outs, "a") and estimated(outs, "b")           # both still estimated
    assert step.status(15.0).dropped == {"a": {"future_stamp": 1}, "b": {"too_old": 1}}
    assert step.status(15.0).ready


def test_bad_quaternion_wrong_frame_and_non_finite_are_dropped_and_counted(city):
    step = make_step()
    good = MocapPose.from_yaw("a", 1.0, 0.3, 0.0, 0.5)
    assert step.add_pose(good, now=1.0).accepted
    zero = MocapPose("a", 1.05, "world", 0.3, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert step.add_pose(zero, now=1.05).reason == "bad_quaternion"
    assert step.add_pose(MocapPose("a", 1.1, "map", 0.3, 0.0, 0.0, 0.0, 0.0, 1.0), now=1.1).reason == "wrong_frame"
    assert step.add_pose(MocapPose("a", 1.15, "world", math.nan, 0.0, 0.0, 0.0, 0.0, 1.0), 1.15).reason == "non_finite"
    assert step.add_pose(MocapPose.from_yaw("intruder", 1.2, 0.0, 0.0, 0.0), now=1.2).reason == "not_watched"
    assert "intruder" not in step.online.vehicles and step.ignored == {"intruder": 1}
    assert dict(step.online.buffer("a").dropped) == {"bad_quaternion": 1, "wrong_frame": 1, "non_finite": 1}


def test_a_half_second_nan_burst_neither_resets_the_window_nor_unflags():
    step = make_step()
    burst = lambda vid, t: (MocapPose("a", float(t), "world", math.nan, math.nan, 0.0, 0.0, 0.0, 1.0)
                            if vid == "a" and 12.0 < t <= 12.5 else None)
    dropout = lambda vid, t: vid == "a" and 20.0 < t <= 20.5
    outs = feed(step, 0.0, 25.0, {"a": 100.0, "b": 0.0}, bad=burst, skip=dropout)
    assert step.online.buffer("a").gaps == 0 and step.online.buffer("a").bridged == 2
    assert step.online.buffer("a").dropped["non_finite"] == 10
    flagged_from = next(i for i, o in enumerate(outs) if "a" in o.flagged)
    assert all("a" in o.flagged for o in outs[flagged_from:])      # never unflagged
    times = [e.window_end_t for e in estimated(outs, "a")]
    assert times[0] == 9.5 and np.all(np.diff(times) <= 0.5 + 1e-9)   # an estimate every sample
    # a long dropout still resets that car's window
    step2 = make_step()
    feed(step2, 0.0, 12.0, {"a": 0.0}, skip=lambda vid, t: 5.0 < t <= 7.0)
    assert step2.online.buffer("a").gaps == 1


def test_flags_reach_the_reservation_manager(city):
    rm = ReservationManager(city, "I0", ReservationParams(known_vehicles=["a", "b"]))
    both = IntersectionStep(make_step(city_map=city), ReservationStep(rm))
    out = None
    for t in np.round(np.arange(0.0, 12.0, 0.05), 9):
        poses = [MocapPose.from_yaw("a", float(t), -3.5 + 0.3 * float(t), -2.0, 0.0),
                 MocapPose.from_yaw("b", float(t), 0.3 * float(t), 100.0, 0.0)]
        out = both.step(float(t), poses) or out
    assert "b" in out.flagged and rm.unsafe.keys() == {"b"}
    assert not rm.request("b", city.intersections["I0"].approaches[0].lane_id, "straight", 12.0, 0.3, now=12.0).granted


def test_node_parameters_documented_in_the_yaml_and_refused_when_unknown(tmp_path):
    node = load_params_yaml(FailureDetectorNodeParams, DETECTOR_CONFIG, overrides={"vehicles": ["car1"]})
    assert node.vehicles == ["car1"] and node.batch_window == 0.002 and node.heartbeat_rate == 2.0
    with pytest.raises(ValueError, match="failure_detector.yaml: vehicles"):
        load_params_yaml(FailureDetectorNodeParams, DETECTOR_CONFIG)          # the yaml's [] is refused
    with pytest.raises(ParameterError, match=r"/failure_detector/: unknown key.*discover"):
        params_from_dict(FailureDetectorNodeParams, {"vehicles": ["car1"], "discover": True}, "/failure_detector/")
    res = load_params_yaml(ReservationNodeParams, RESERVATION_CONFIG)
    assert (res.intersection_id, res.signal_rate, res.map) == ("I1", 2.0, "city")    # the city's 4-way
    bad = tmp_path / "rm.yaml"
    bad.write_text("signal_rate: 0\n")
    with pytest.raises(ValueError, match=r"rm.yaml.*signal_rate"):
        load_params_yaml(ReservationNodeParams, bad)


@pytest.mark.parametrize("map_name", ["minicity", "city"])
def test_the_per_pose_watch_radius_test_agrees_with_the_box_test(map_name):
    """near_box_point (called for every mocap pose) decides as near_box does, around every box,
    except within the boundary sampling tolerance of near_box itself."""
    from intersection_manager.online import BOX_SAMPLE_M
    from minicity_common.map import points_in_polygon
    city = load_map(map_name)
    rng = np.random.default_rng(0)
    for iid, node in city.intersections.items():
        step = DetectorStep.from_params(StubDetector(), load_detector_params(
            watch_radius_m=2.0, intersection_id=iid, map_name=map_name), ("a",), city)
        centre = node.box.mean(axis=0)
        pts = centre + rng.uniform(-6.0, 6.0, size=(3000, 2))
        fast = np.array([step.online.near_box_point(x, y, 2.0) for x, y in pts])
        exact = step.online.near_box(pts, 2.0)
        ring = np.vstack([node.box, node.box[:1]])
        # true distance to the box (0 inside), to tell the tolerance band
        seg_a, seg_b = ring[:-1], ring[1:]
        ab = seg_b - seg_a
        tt = np.clip(np.einsum("nij,ij->ni", pts[:, None, :] - seg_a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
        dist = np.linalg.norm(pts[:, None, :] - (seg_a + tt[..., None] * ab), axis=2).min(axis=1)
        dist[points_in_polygon(pts, node.box)] = 0.0
        clear = np.abs(dist - 2.0) > BOX_SAMPLE_M
        assert np.array_equal(fast[clear], exact[clear]), iid
        assert np.array_equal(fast[clear], dist[clear] <= 2.0), iid
        assert fast.any() and not fast.all()


def test_a_pose_out_of_the_watch_radius_is_not_bad_data(city):
    step = make_step(watch_radius_m=2.0)
    far = step.add_pose(MocapPose.from_yaw("a", 1.0, 40.0, 40.0, 0.0), now=1.0)
    assert not far.accepted and far.reason == "out_of_range" and not far.bad
    nan = step.add_pose(MocapPose.from_yaw("a", 1.1, float("nan"), 0.0, 0.0), now=1.1)
    assert not nan.accepted and nan.bad
    stranger = step.add_pose(MocapPose.from_yaw("z", 1.0, 0.0, 0.0, 0.0), now=1.0)
    assert not stranger.accepted and not stranger.bad


def test_a_detector_behind_the_mocap_is_not_ready():
    """Every pose of b arrives more than max_age_s late (the detector's computer is overloaded): b is
    seen but has no window, so the heartbeat says not ready instead of 'every current car has a
    window' holding vacuously; once b's poses are on time again and fill its window, it is ready."""
    step = make_step()
    feed(step, 0.0, 11.0, {"a": 0.0})
    assert step.status(11.0).ready and step.status(11.0).current == ("a",)
    for t in np.arange(11.0, 13.0, 0.05):
        step.add_pose(MocapPose.from_yaw("a", float(t), 0.3 * float(t), 0.0, 0.0), now=float(t))
        assert step.add_pose(MocapPose.from_yaw("b", float(t) - 3.0, 0.0, 1.0, 0.0), now=float(t)).reason == "too_old"
    st = step.status(13.0)
    assert not st.ready and "b" in st.current and "b" not in st.windowed
    feed(step, 13.0, 25.0, {"a": 0.0, "b": 1.0})
    assert step.status(25.0).ready


def test_a_restarted_detector_is_not_ready_before_it_has_judged_a_standing_car():
    """A restarted detector has lost its flags. Car b stands still (waiting at a line, as a car the
    lost flag had stopped): its full windows are standing, which neither raise nor clear a flag, so
    they tell nothing of b. The detector is not ready until b has stood for standing_clear_ticks (the
    time a standing flag takes to clear); a driving car a is judged by its first full window."""
    step = make_step(standing_clear_ticks=6)
    t = 0.0
    outs = []
    for t in np.round(np.arange(0.0, 10.0 + 1e-9, 0.05), 9):
        new = step.add_pose(MocapPose.from_yaw("a", float(t), 0.3 * float(t), 0.0, 0.0), now=float(t)).new_sample
        new |= step.add_pose(MocapPose.from_yaw("b", float(t), 5.0, 1.0, 0.0), now=float(t)).new_sample
        if new:
            outs.append(step.tick(float(t)))
    st = step.status(10.0)
    assert st.windowed == ("a", "b") and st.judged == ("a",) and not st.ready
    standing_ticks = 0
    while not step.status(t).ready:
        t = round(t + 0.5, 9)
        for k in range(10):
            tk = round(t - 0.45 + 0.05 * k, 9)
            step.add_pose(MocapPose.from_yaw("a", tk, 0.3 * tk, 0.0, 0.0), now=tk)
            step.add_pose(MocapPose.from_yaw("b", tk, 5.0, 1.0, 0.0), now=tk)
        step.tick(t)
        standing_ticks += 1
        assert standing_ticks < 10
    # judged on b's 6th standing estimate: those of the first 10 s and the ticks after
    assert step.status(t).judged == ("a", "b") and len(estimated(outs, "b")) + standing_ticks == 6
