import numpy as np
import pytest

from minicity_common.map import load_map
from minicity_sim.trajectory_metrics import drive_metrics, intersection_passages


@pytest.fixture(scope="module")
def city():
    return load_map("minicity")


def lane_trajectory(city, lane_ids, d=0.0, speed=0.3, rate=20.0):
    pts = []
    for lane_id in lane_ids:
        lane = city.lanes[lane_id]
        for s in np.arange(0.0, lane.length, speed / rate):
            pts.append(city.pose_at(lane_id, s, d))
    poses = np.array(pts)
    return np.arange(len(poses)) / rate, poses


def test_passages_and_turns_along_a_scripted_route(city):
    approach = next(iter(city.intersections.values())).approaches[0]
    turns = approach.turns
    route = [approach.lane_id, turns["left"]] + city.lanes[turns["left"]].successors[:1]
    t, poses = lane_trajectory(city, route)
    passages = intersection_passages(city, t, poses)
    assert [p["turn"] for p in passages] == ["left"]
    m = drive_metrics(city, t, poses)
    assert m["passages"] == 1 and m["lateral_offset_p99_m"] < 0.005
    assert m["mean_speed"] == pytest.approx(0.3, rel=0.05)
    assert m["off_road_fraction"] == 0.0


def test_lateral_offset_is_measured(city):
    lane_id = city.intersections[next(iter(city.intersections))].approaches[0].lane_id
    t, poses = lane_trajectory(city, [lane_id], d=0.05)
    m = drive_metrics(city, t, poses)
    assert m["lateral_offset_p50_m"] == pytest.approx(0.05, abs=0.003)
