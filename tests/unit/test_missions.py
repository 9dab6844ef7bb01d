"""Missions (minicity_autonomy.missions): shortest routes through the city's lane graph and a car
that drives a seeded mission through intersections and the roundabout, replanning at each destination."""
from dataclasses import replace

import numpy as np
import pytest

from city_drive import CityDrive, mission
from minicity_autonomy import planner as pl
from minicity_autonomy.missions import LaneRouter, Mission
from minicity_common.map import load_map
from minicity_common.params import ParameterError


@pytest.fixture(scope="module")
def city():
    return load_map("city")


@pytest.fixture(scope="module")
def router(city):
    return LaneRouter(city)


def _is_chain(city, lanes):
    return all(b in city.lanes[a].successors for a, b in zip(lanes, lanes[1:]))


def test_every_lane_reaches_every_other_by_a_shortest_chain(city, router):
    ids = list(city.lanes)
    assert np.all(np.isfinite(router.dist))
    rng = np.random.default_rng(0)
    for _ in range(60):
        a, b = rng.choice(ids, 2, replace=False)
        lanes = router.route(a, 0.0, b, 0.0)
        assert lanes[0] == a and lanes[-1] == b and _is_chain(city, lanes)
        driven = router.length(lanes, city.lanes[a].length, city.lanes[b].length)   # the lanes after a
        assert driven == pytest.approx(router.dist[router.index[a], router.index[b]])


def test_shortest_route_is_shorter_than_any_other_chain(city, router):
    # every simple chain of up to 9 lanes between two lanes (the shortest has 5)
    a, b = "I2_to_I1", "I3_to_R1"
    best = router.length(router.route(a, 0.0, b, 0.0), 0.0, 0.0)
    stack, found = [[a]], []
    while stack:
        chain = stack.pop()
        if chain[-1] == b:
            found.append(router.length(chain, 0.0, 0.0))
            continue
        if len(chain) < 9:
            stack += [chain + [n] for n in city.lanes[chain[-1]].successors if n not in chain]
    assert found and min(found) == pytest.approx(best)


def test_a_destination_behind_the_car_is_reached_round_a_loop(city, router):
    lanes = router.route("I1_to_I2", 5.0, "I1_to_I2", 2.0)
    assert lanes[0] == lanes[-1] == "I1_to_I2" and len(lanes) > 2 and _is_chain(city, lanes)
    assert router.route("I1_to_I2", 2.0, "I1_to_I2", 5.0) == ["I1_to_I2"]


def test_seeded_missions_repeat_and_keep_off_the_lane_ends(city):
    a = Mission(city, "sequence", 5, np.random.default_rng(7))
    b = Mission(city, "sequence", 5, np.random.default_rng(7))
    assert a.destinations == b.destinations and len(a.destinations) == 5
    for d in a.destinations:
        lane = city.lanes[d.lane_id]
        assert lane.kind == "road" and 0.8 <= d.s <= lane.length - 0.8
    assert all(x.lane_id != y.lane_id for x, y in zip(a.destinations, a.destinations[1:]))
    endless = Mission(city, "endless", 1, np.random.default_rng(7))
    for k in range(20):
        assert endless._destination(k) is not None


def test_mission_lanes_follow_the_legs_and_replan_off_route(city):
    m = Mission(city, destinations=[("R1_block_ccw", 8.0), ("I3_to_I1", 4.0)])
    m.replan("I2_to_I1", 1.0)
    lanes, lane = ["I2_to_I1"], "I2_to_I1"
    while (lane := m.next_lane(lane)) is not None:
        lanes.append(lane)
    assert _is_chain(city, lanes) and lanes[-1] == "I3_to_I1" and "R1_block_ccw" in lanes
    assert any(city.lanes[x].kind == "ring" for x in lanes) and any(city.lanes[x].kind == "turn" for x in lanes)
    # a lane the mission did not plan (the car was carried elsewhere): plan again from there
    assert m.next_lane("I1_to_I2_south") in city.lanes["I1_to_I2_south"].successors


def test_planner_params_for_missions_are_checked(city):
    base = pl.load_planner_params()
    assert base.route_mode == "scripted"        # the figure-eight's default behaviour is unchanged
    with pytest.raises(ParameterError, match="mission_kind"):
        replace(base, mission_kind="forever").validate("planner")
    with pytest.raises(ParameterError, match="route_mode"):
        replace(base, route_mode="teleport").validate("planner")
    p = replace(base, route_mode="mission", mission_kind="sequence", mission_destinations=2, mission_seed=5)
    one, two = pl.Planner(city, p), pl.Planner(city, p)
    assert one.mission.destinations == two.mission.destinations and len(one.mission.destinations) == 2
    other = pl.Planner(city, replace(p, mission_seed=0), np.random.default_rng(1))
    assert other.mission.destinations != one.mission.destinations


def test_a_car_drives_its_mission_through_boxes_and_the_roundabout_then_parks(city):
    # I2 (left), the roundabout, the north-east block, the roundabout again, I3 (left); ~45 m
    dests = [("R1_block_ccw", 8.0), ("I3_to_I1", 4.0)]
    m = mission(city, destinations=dests)
    drive = CityDrive(city, [{"lane": "I1_to_I2", "s": 1.0, "mission": m}])
    drive.run(400.0, until=lambda d: m.done and d.speeds[-1][0] < 0.01)
    assert [(d.lane_id, d.s) for _, d in m.reached] == dests
    times = [t for t, _ in m.reached]
    assert times == sorted(times)
    visited = {p[0].lane_id for p in drive.plans}
    assert {"I1_to_I2", "I2_to_R1", "R1_block_ccw", "R1_to_I3", "I3_to_I1"} <= visited
    assert any(city.lanes[x].kind == "ring" for x in visited) and any(city.lanes[x].kind == "turn" for x in visited)
    # parked at the last destination
    last = drive.plans[-1][0]
    assert last.lane_id == "I3_to_I1" and abs(last.s - 4.0) < 0.15 and last.stop_reason == pl.MISSION_COMPLETE
    assert last.destinations_reached == 2 and last.destination is None
    assert drive.red_crossings(0) == [] and drive.collisions == []


def test_endless_mission_keeps_drawing_destinations(city):
    p = {"route_mode": "mission", "mission_kind": "endless", "mission_seed": 3}
    drive = CityDrive(city, [{"lane": "I3_to_R1", "s": 1.0, "params": p}])
    m = drive.planners[0].mission
    drive.run(600.0, until=lambda d: len(m.reached) >= 3)
    assert len(m.reached) >= 3 and not m.done
    assert [d for _, d in m.reached] == m.destinations[:len(m.reached)]
    assert drive.plans[-1][0].destination == (m.current.lane_id, m.current.s)
    # a stop without localization still reports the mission's progress (a latched counter that
    # dropped to 0 during each such stop read as a car that never reached anything)
    blind = drive.planners[0].plan(drive.t if hasattr(drive, "t") else 600.0, None)
    assert blind.stop_reason == pl.LOCALIZATION and blind.destinations_reached == len(m.reached)
