"""The intersection computer per intersection (issue 15): the signal controller step against the
city map's plans, control selection from the map, and the detector's own-box watch radius and
entrance zones (a car near another intersection is neither watched nor warned)."""
import numpy as np
import pytest
import yaml

from intersection_manager.intersection_step import (DetectorStep, ReservationStep, SignalControllerStep,
                                                    check_intersection, controller_for, load_detector_params)
from intersection_manager.reservations import ReservationParams
from minicity_common.map import default_map_path, load_map
from minicity_common.traffic_light import GREEN, RED, YELLOW


@pytest.fixture(scope="module")
def city():
    return load_map("city")


def test_the_light_follows_the_maps_plan_over_a_cycle(city):
    """I2 (offset 10 s, phases west, east, north of 8.5 green + 3 yellow + 9.5 all-red: 63 s)."""
    step = controller_for(city, "I2", ReservationParams(), clearance_speed_mps=0.225)
    assert isinstance(step, SignalControllerStep) and step.control == "signal"
    lane = {arm: city.intersections["I2"].approach_of_arm(arm).lane_id for arm in ("west", "east", "north")}
    # phase k (arm) starts at 10 + 21 k s: green 8.5 s, yellow 3 s, then red until its next start
    for k, arm in enumerate(("west", "east", "north")):
        start = 10.0 + 21.0 * k
        for t, colour, ttc in ((start + 0.5, GREEN, 8.0), (start + 9.0, YELLOW, 2.5),
                               (start + 12.0, RED, 63.0 - 12.0), (start + 63.0 + 8.4, GREEN, 0.1)):
            sig = step.tick(t)
            assert sig.control == "signal" and set(sig.states) == set(lane.values())
            assert sig.states[lane[arm]] == colour, (arm, t)
            assert sig.time_to_change[lane[arm]] == pytest.approx(ttc), (arm, t)
            lights = step.lights(t)
            assert lights[lane[arm]].colour == colour and lights[lane[arm]].stamp == t
    # never two approaches green or yellow at once (one phase per approach, all-red between)
    for t in np.arange(0.0, 63.0, 0.25):
        states = step.tick(float(t)).states
        assert sum(c != RED for c in states.values()) <= 1, (t, states)
    # every colour change is announced: the time to change counts down to it
    t0 = 10.0 + 8.5 - 1.0
    before, after = step.tick(t0).states[lane["west"]], step.tick(t0 + 1.0 + 1e-6).states[lane["west"]]
    assert (before, after) == (GREEN, YELLOW) and step.tick(t0).time_to_change[lane["west"]] == pytest.approx(1.0)


def test_control_selection_and_plan_checks(city, tmp_path):
    figure_eight = load_map("minicity")
    res = controller_for(figure_eight, "I0", ReservationParams(known_vehicles=["a"]))
    assert isinstance(res, ReservationStep) and res.control == "reservation"
    sig = res.tick(0.0)
    assert sig.control == "reservation" and set(sig.states.values()) == {"red"}
    assert all(v == float("inf") for v in sig.time_to_change.values())
    assert {type(controller_for(city, i)) for i in city.intersections} == {SignalControllerStep}
    # a map switching I3 to reservation gets a reservation manager there, lights elsewhere
    doc = yaml.safe_load(default_map_path("city").read_text())
    for node in doc["intersections"]:
        if node["id"] == "I3":
            node["control"] = "reservation"
    path = tmp_path / "city_i3.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    mixed = load_map(str(path))
    assert isinstance(controller_for(mixed, "I3"), ReservationStep)
    assert isinstance(controller_for(mixed, "I1"), SignalControllerStep)
    with pytest.raises(KeyError, match=r"intersection_id='I9' is not an intersection of map 'city'.*I1, I2, I3"):
        controller_for(city, "I9")
    with pytest.raises(KeyError, match=r"~intersection_id='I0' is not an intersection of map 'city'"):
        check_intersection(city, "I0", "~intersection_id")
    # yellow + all-red 12.5 s clears the box at 0.225 m/s (12.0 s), not at 0.2 m/s (13.5 s)
    with pytest.raises(ValueError, match="shorter than the clearance time"):
        controller_for(city, "I1", clearance_speed_mps=0.2)


def test_flags_are_shown_and_expire_under_a_light(city):
    step = SignalControllerStep.from_map(city, "I1", unsafe_horizon_s=10.0)
    assert step.on_estimate("b", True, (0.0, 0.0), 1.0).revoked == []
    assert step.tick(2.0).flagged == ["b"] and step.tick(2.0).holders == []
    assert step.tick(11.5).flagged == []                       # not refreshed for 10 s
    step.on_estimate("b", True, None, 12.0)
    assert step.on_estimate("b", False, None, 13.0).cleared and step.tick(13.0).flagged == []


class StubDetector:
    """'unsafe' (0.9) when the window's newest pose moves faster than 0.4 m/s, else 0.1."""
    name, L, rate_hz, threshold = "stub", 20, 2.0, 0.5

    def predict_proba(self, X):
        X = np.asarray(X)
        speed = np.hypot(*(X[:, -1, :2] - X[:, -2, :2]).T) * self.rate_hz
        return np.where(speed > 0.4, 0.9, 0.1)


def _stream(steps, poses_at, t1=14.0, hz=20.0):
    """Feed every step the poses ``poses_at(t)`` -> {vid: (x, y, yaw)} with now = the stamp; tick
    on a new sample. Returns {intersection: [DetectorOutput]}."""
    from intersection_manager.intersection_step import MocapPose
    outs = {iid: [] for iid in steps}
    for t in np.round(np.arange(0.0, t1 + 1e-9, 1.0 / hz), 9):
        for iid, step in steps.items():
            new = False
            for vid, pose in poses_at(float(t)).items():
                new |= step.add_pose(MocapPose.from_yaw(vid, float(t), *pose), float(t)).new_sample
            if new:
                outs[iid].append(step.tick(float(t)))
    return outs


def test_each_detector_watches_its_own_box_and_warns_its_own_entrance_zones(city):
    """A fast car near I1 (2-3 m before a stop line) and a waiting car in each of I1's and I2's
    entrance zones: I1's detector
    flags the fast car and warns only its own waiting car; I2's never sees the fast car (beyond its
    watch radius) and warns nobody."""
    def zone_pose(iid, arm):
        lane = city.lanes[city.intersections[iid].approach_of_arm(arm).lane_id]
        return city.pose_at(lane.id, lane.length - 0.5)

    w1, w2 = zone_pose("I1", "south"), zone_pose("I2", "east")
    assert city.entrance_zone_of(*w1[:2])[0] == "I1" and city.entrance_zone_of(*w2[:2])[0] == "I2"
    fast_lane = city.lanes[city.intersections["I1"].approach_of_arm("west").lane_id]

    def poses_at(t):
        # back and forth at 0.5 m/s between 3.0 and 1.5 m before I1's west stop line
        along = 1.5 - abs((0.5 * t) % 3.0 - 1.5)
        return {"fast": city.pose_at(fast_lane.id, fast_lane.length - 3.0 + along), "wait1": w1, "wait2": w2}

    steps = {iid: DetectorStep.from_params(StubDetector(), load_detector_params(intersection_id=iid), ["fast", "wait1",
                                                                                                       "wait2"], city)
             for iid in ("I1", "I2")}
    outs = _stream(steps, poses_at)
    i1, i2 = steps["I1"], steps["I2"]
    assert i1.watch_radius_m == 5.0
    assert "fast" in outs["I1"][-1].flagged
    warned1 = {r for o in outs["I1"] for r, w in o.warnings.items() if w.active}
    assert warned1 == {"wait1"}                                  # not wait2: I2's entrance zone
    assert i1.out_of_range.get("wait2", 0) > 0 and "wait2" not in i1.online.vehicles
    assert i2.out_of_range.get("fast", 0) > 0 and "fast" not in i2.online.vehicles
    assert not any(o.warnings for o in outs["I2"]) and not any(o.flagged for o in outs["I2"])
    # the out-of-range poses are neither bad ones nor a car the heartbeat waits for; it waits for
    # wait1 only, standing in I1's zone and not judged before it has stood standing_clear_ticks
    st = i1.status(14.0)
    assert "wait2" not in st.dropped and "wait2" not in st.current
    assert st.windowed == ("fast", "wait1") and st.judged == ("fast",) and not st.ready
    # with no radius, I2's detector sees the fast car too but it is no threat to I2 (3 m of its box)
    wide = {"I2": DetectorStep.from_params(StubDetector(), load_detector_params(intersection_id="I2",
                                                                                   watch_radius_m=0.0),
                                           ["fast", "wait1", "wait2"], city)}
    out = _stream(wide, poses_at)["I2"]
    assert "fast" in out[-1].flagged and not any(w.active for o in out for w in o.warnings.values())


def test_watch_radius_is_checked(city):
    with pytest.raises(ValueError, match="watch_radius_m"):
        load_detector_params(watch_radius_m=-1.0)
    with pytest.raises(ValueError, match="needs the detector's city_map"):
        from intersection_manager.online import OnlineDetector
        DetectorStep(OnlineDetector(StubDetector()), ["a"], watch_radius_m=5.0)
