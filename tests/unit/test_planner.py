"""Planner geometry (mid-line, one-line fallback, lane-offset hook), routes, stop line, car ahead."""
import math

import numpy as np
import pytest

from minicity_autonomy.planner import (CAR_AHEAD, LOCALIZATION, PERCEPTION, STOP_LINE, Planner, PlannerParams,
                                       centerline_from_lines, extract_lines, load_planner_params, map_lane_lines,
                                       project_on_polyline)
from minicity_common.map import load_map

LANE_W = 0.36


@pytest.fixture(scope="module")
def city():
    return load_map("minicity")


def straight(y, x0=0.2, x1=1.2, n=11):
    return np.column_stack((np.linspace(x0, x1, n), np.full(n, y)))


def test_midline_of_two_lines():
    c = centerline_from_lines({"center": straight(0.20), "right": straight(-0.16)}, LANE_W)
    assert np.allclose(c[:, 1], 0.02)
    assert c[0, 0] == pytest.approx(0.2) and c[-1, 0] == pytest.approx(1.2)


def test_midline_of_slanted_lines_uses_common_range():
    left = np.column_stack((np.linspace(0.3, 1.5, 13), 0.18 + 0.1 * np.linspace(0.3, 1.5, 13)))
    right = np.column_stack((np.linspace(0.2, 1.0, 9), -0.18 + 0.1 * np.linspace(0.2, 1.0, 9)))
    c = centerline_from_lines({"left": left, "right": right}, LANE_W)
    assert c[0, 0] == pytest.approx(0.3) and c[-1, 0] == pytest.approx(1.0)
    assert np.allclose(c[:, 1], 0.1 * c[:, 0], atol=1e-9)


def test_one_line_fallback_half_lane_width():
    only_right = centerline_from_lines({"right": straight(-0.25)}, LANE_W)
    assert np.allclose(only_right[:, 1], -0.25 + 0.18)
    only_center = centerline_from_lines({"center": straight(0.1)}, LANE_W)
    assert np.allclose(only_center[:, 1], 0.1 - 0.18)
    assert centerline_from_lines({}, LANE_W) is None


def test_extract_lines_from_detector_objects_and_confidence():
    from minicity_autonomy.lane_detection import LaneDetection, LaneLine

    det = LaneDetection(lines=[LaneLine("right", 0, 0, 1, 1, 0.9, points_base_link=straight(-0.18)),
                               LaneLine("center", 0, 0, 1, 1, 0.1, points_base_link=straight(0.18))],
                        confidence=0.8)
    lines = extract_lines(det, min_confidence=0.3)
    assert set(lines) == {"right"}
    det.confidence = 0.2
    assert extract_lines(det, min_confidence=0.3) == {}


def _place(city, lane_id, s, d=0.0):
    return city.pose_at(lane_id, s, d)


def test_path_follows_map_without_detection(city):
    planner = Planner(city, PlannerParams(), np.random.default_rng(0))
    pose = _place(city, "west_to_south", 4.0)
    out = planner.plan(0.0, pose)
    _, lateral = project_on_polyline(out.path, city.lanes["west_to_south"].centerline)
    assert np.max(np.abs(lateral)) < 1e-3
    assert out.desired_speed == pytest.approx(0.3, abs=0.08) and out.lane_id == "west_to_south"


def test_lane_offset_hook_shifts_centreline_by_half(city):
    lane = "west_to_south"
    s_bar = 0.12
    planner = Planner(city, PlannerParams(), np.random.default_rng(0))
    pose = _place(city, lane, 4.0)
    centre = city.lanes[lane].centerline
    nominal = planner.plan(0.0, pose, map_lane_lines(centre, pose, LANE_W, 0.0))
    shifted = planner.plan(0.05, pose, map_lane_lines(centre, pose, LANE_W, s_bar))
    assert nominal.lane_correction == pytest.approx(0.0, abs=2e-3)
    assert shifted.lane_correction == pytest.approx(s_bar / 2, abs=5e-3)
    ahead = (project_on_polyline(shifted.path, centre)[0] > 4.3)
    _, lat = project_on_polyline(shifted.path[ahead][:10], centre)
    assert np.allclose(lat, s_bar / 2, atol=5e-3)


def test_detection_corrects_localization_error(city):
    # the car is really 5 cm left of the map centre but its detected lines say so: path moves with them
    lane = "west_to_south"
    planner = Planner(city, PlannerParams(), np.random.default_rng(0))
    true_pose = _place(city, lane, 4.0, 0.05)
    believed = _place(city, lane, 4.0, 0.0)
    lines_seen = map_lane_lines(city.lanes[lane].centerline, true_pose, LANE_W)
    out = planner.plan(0.0, believed, lines_seen)
    assert out.used_detection and out.lane_correction == pytest.approx(-0.05, abs=5e-3)


def test_stale_or_missing_localization_stops(city):
    planner = Planner(city, PlannerParams(), np.random.default_rng(0))
    pose = _place(city, "west_to_south", 4.0)
    assert planner.plan(1.0, None).stop_reason == LOCALIZATION
    out = planner.plan(1.0, pose, pose_stamp=0.2)  # 0.8 s old > 0.5 s
    assert out.desired_speed == 0.0 and out.stop_reason == LOCALIZATION and out.path is None
    assert planner.plan(1.0, (math.nan, 0.0, 0.0)).desired_speed == 0.0
    assert planner.plan(1.0, pose, pose_stamp=0.9).desired_speed > 0


def _approach_lane(city):
    it = next(iter(city.intersections.values()))
    return it.approaches[0].lane_id


def test_stops_at_stop_line_then_goes_when_clear(city):
    lane = _approach_lane(city)
    params = PlannerParams(stop_dwell=1.0, stop_dwell_jitter=0.0)
    planner = Planner(city, params, np.random.default_rng(0))
    L = city.lanes[lane].length
    # approaching: slower than cruise 0.5 m before the stop point
    far = planner.plan(0.0, _place(city, lane, L - params.stop_line_margin - 0.5))
    assert far.desired_speed == pytest.approx(min(0.3, math.sqrt(2 * params.stop_decel * 0.5)), abs=0.05)
    at_line = _place(city, lane, L - params.stop_line_margin)
    out = planner.plan(1.0, at_line)
    assert out.desired_speed == 0.0 and out.stop_reason == STOP_LINE
    assert planner.plan(1.5, at_line).desired_speed == 0.0  # still dwelling
    # a car inside the box (perceived 1.2 m ahead): keep waiting
    blocked = planner.plan(2.2, at_line, perceived_cars=[(1.0 + params.stop_line_margin, 0.0, 0.0)])
    assert blocked.desired_speed == 0.0 and blocked.stop_reason == "box_occupied"
    go = planner.plan(2.3, at_line, perceived_cars=[])
    assert go.desired_speed > 0.0


def test_an_aged_pose_holds_as_if_the_car_had_driven_on(city):
    """A mocap dropout ages the pose up to the localization timeout; the car has driven on since, so
    the stop-line hold starts where it can be, not where it was seen."""
    lane = _approach_lane(city)
    params = PlannerParams()
    L = city.lanes[lane].length
    pose = _place(city, lane, L - params.stop_line_margin - 0.10)      # 10 cm before the stop point
    fresh = Planner(city, params, np.random.default_rng(0)).plan(1.0, pose, pose_stamp=1.0, measured_speed=0.3)
    aged = Planner(city, params, np.random.default_rng(0)).plan(1.0, pose, pose_stamp=0.6, measured_speed=0.3)
    assert fresh.desired_speed > 0.1                     # still rolling up to the line
    assert aged.desired_speed == 0.0 and aged.stop_reason == STOP_LINE   # 0.4 s x 0.3 m/s = 12 cm: there


def test_a_car_leaving_the_box_occupies_it_until_its_rear_bumper_is_out(city):
    lane = _approach_lane(city)
    params = PlannerParams(stop_dwell=0.0, stop_dwell_jitter=0.0)
    planner = Planner(city, params, np.random.default_rng(0))
    L = city.lanes[lane].length
    at_line = _place(city, lane, L - params.stop_line_margin)
    x, y, yaw = at_line
    # how far straight ahead the box reaches (m, base_link x)
    last_in = max(d for d in np.arange(0.0, 4.0, 0.01)
                  if city.in_intersection(x + d * math.cos(yaw), y + d * math.sin(yaw)))
    held = planner.plan(0.0, at_line, perceived_cars=[(1.0, 0.0, 0.0)])     # a car crossing ahead
    assert held.stop_reason == "box_occupied"
    # it leaves straight ahead and stops with its rear axle just out of the box
    tail_in = planner.plan(1.0, at_line, perceived_cars=[(last_in + 0.04, 0.0, 0.0)])
    assert tail_in.stop_reason == "box_occupied"        # rear axle out, rear bumper (8 cm behind) in
    out = planner.plan(1.1, at_line, perceived_cars=[(last_in + 0.12, 0.0, 0.0)])
    assert out.stop_reason != "box_occupied"


def test_intersection_permission_and_ignore_rules(city):
    lane = _approach_lane(city)
    L = city.lanes[lane].length
    pose = _place(city, lane, L - 0.45)
    held = Planner(city, PlannerParams(), np.random.default_rng(0)).plan(0.0, pose, intersection_permission=False)
    assert held.desired_speed == 0.0 and held.stop_reason == "waiting_permission"
    admitted = Planner(city, PlannerParams(), np.random.default_rng(0)).plan(0.0, pose, intersection_permission=True)
    assert admitted.desired_speed > 0.0
    reckless = Planner(city, PlannerParams(ignore_traffic_rules=True), np.random.default_rng(0))
    assert reckless.plan(0.0, pose, intersection_permission=False).desired_speed > 0.0


def test_slows_and_stops_behind_car_ahead(city):
    lane = "west_to_south"
    pose = _place(city, lane, 4.0)
    planner = Planner(city, PlannerParams(), np.random.default_rng(0))
    free = planner.plan(0.0, pose, perceived_cars=[(3.0, 0.0, 0.0)])  # out of sensor range
    near = planner.plan(0.05, pose, perceived_cars=[(1.1, 0.0, 0.0)])
    close = planner.plan(0.1, pose, perceived_cars=[(0.8, 0.0, 0.0)])
    beside = planner.plan(0.15, pose, perceived_cars=[(1.0, 0.36, math.pi)])  # oncoming lane
    assert near.desired_speed < free.desired_speed
    assert close.desired_speed == 0.0 and close.stop_reason == CAR_AHEAD
    assert beside.desired_speed == pytest.approx(free.desired_speed)
    blind = Planner(city, PlannerParams(collision_avoidance=False), np.random.default_rng(0))
    assert blind.plan(0.0, pose, perceived_cars=[(0.8, 0.0, 0.0)]).desired_speed > 0.2


def test_stale_or_missing_perception_stops_a_careful_car(city):
    pose = _place(city, "west_to_south", 4.0)
    planner = Planner(city, PlannerParams(perception_timeout=0.5), np.random.default_rng(0))
    assert planner.plan(1.0, pose, perceived_cars=[], perception_stamp=0.8).desired_speed > 0.2
    stale = planner.plan(1.0, pose, perceived_cars=[], perception_stamp=0.3)     # 0.7 s old
    assert stale.desired_speed == 0.0 and stale.stop_reason == PERCEPTION
    never = planner.plan(1.0, pose, perceived_cars=[], perception_stamp=-math.inf)
    assert never.desired_speed == 0.0 and never.stop_reason == PERCEPTION
    # a failing car without collision avoidance does not look; timeout 0 turns the check off
    blind = Planner(city, PlannerParams(collision_avoidance=False), np.random.default_rng(0))
    assert blind.plan(1.0, pose, perceived_cars=[], perception_stamp=-math.inf).desired_speed > 0.2
    unchecked = Planner(city, PlannerParams(perception_timeout=0.0), np.random.default_rng(0))
    assert unchecked.plan(1.0, pose, perceived_cars=[], perception_stamp=-math.inf).desired_speed > 0.2


def test_speeding_desired_speed_and_turn_slowdown(city):
    pose = _place(city, "west_to_south", 4.0)
    p = Planner(city, PlannerParams(desired_speed=0.5, ignore_traffic_rules=True), np.random.default_rng(0))
    assert p.plan(0.0, pose).desired_speed == pytest.approx(0.5)
    turn = city.intersections["I0"].approaches[0].turns["right"]
    p2 = Planner(city, PlannerParams(), np.random.default_rng(0), route=[turn])
    kappa = 1.0 / 0.9
    v_turn = p2.plan(0.0, _place(city, turn, 0.5)).desired_speed
    assert v_turn < 0.3 and v_turn == pytest.approx(max(math.sqrt(0.06 * kappa**-1), 0.225), abs=0.02)


def test_scripted_route_takes_all_three_turns(city):
    planner = Planner(city, PlannerParams(route_horizon=30), np.random.default_rng(0))
    planner.plan(0.0, _place(city, "west_to_south", 1.0))
    turns = [city.lanes[l].turn for l in planner.route if city.lanes[l].turn]
    assert set(turns) == {"left", "straight", "right"}
    for a, b in zip(planner.route, planner.route[1:]):
        assert b in city.lanes[a].successors


def test_random_route_is_seeded(city):
    def route(seed):
        p = Planner(city, PlannerParams(route_mode="random", route_horizon=20), np.random.default_rng(seed))
        p.plan(0.0, _place(city, "west_to_south", 1.0))
        return p.route
    assert route(1) == route(1)
    assert any(route(1) != route(s) for s in range(2, 6))


def test_params_yaml_and_errors(tmp_path):
    assert load_planner_params().desired_speed == pytest.approx(0.3)
    bad = tmp_path / "planner.yaml"
    bad.write_text("desired_sped: 0.3\n")
    with pytest.raises(ValueError, match="planner.yaml.*desired_sped"):
        load_planner_params(str(bad))
    with pytest.raises(ValueError, match="route_turns"):
        PlannerParams(route_turns=["uturn"])
