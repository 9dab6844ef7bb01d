"""HD map: loader, derived geometry and queries at hand-checked points (minicity_common.map)."""
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from minicity_common.map import default_map_path, load_map

# minicity.yaml by hand: lane width 0.36, box half size 1.1 around (0, 0), right-hand traffic.
# east_to_north leaves the box at (1.1, -0.18) heading east; west_to_south reaches the south stop
# line at (0.18, -1.1) heading north.
LW, HALF = 0.36, 1.1


@pytest.fixture(scope="module")
def city():
    return load_map("minicity")


def test_bare_name_and_path_load_the_same_map(city):
    assert city.name == "minicity"
    assert city.lane_width == pytest.approx(LW)
    by_path = load_map(str(default_map_path("minicity")))
    assert set(by_path.lanes) == set(city.lanes)


def test_frenet_on_straight_lane(city):
    s, d = city.frenet("east_to_north", 2.0, -0.10)
    assert s == pytest.approx(0.9, abs=1e-9)
    assert d == pytest.approx(0.08, abs=1e-9)          # 0.08 m left of the lane at y = -0.18


def test_pose_at_inverts_frenet(city):
    x, y, h = city.pose_at("east_to_north", 0.9, 0.08)
    assert (x, y, h) == pytest.approx((2.0, -0.10, 0.0), abs=1e-9)
    lane = city.lanes["north_to_east"]
    for s in (0.3, lane.length / 2, lane.length - 0.2):
        x, y, _ = city.pose_at("north_to_east", s, -0.05)
        s2, d2 = city.frenet("north_to_east", x, y)
        assert (s2, d2) == pytest.approx((s, -0.05), abs=2e-3)


def test_nearest_lane_picks_direction_side_and_heading(city):
    assert city.nearest_lane(2.0, -0.10)[0] == "east_to_north"
    lid, _, d = city.nearest_lane(2.0, 0.10)
    assert lid == "north_to_east" and d == pytest.approx(0.08, abs=1e-9)   # westbound: left = south
    # in the box, heading disambiguates the overlapping turn paths
    assert city.nearest_lane(0.18, -0.5, heading=math.pi / 2)[0] in ("I0.south.straight",)
    assert city.nearest_lane(-0.18, 0.5, heading=-math.pi / 2)[0] == "I0.north.straight"


def test_in_intersection_hand_points(city):
    assert city.in_intersection(0.0, 0.0) == "I0"
    assert city.in_intersection(0.5, 0.5) == "I0"       # 0.85 m from the corner centre (1.1, 1.1) > 0.74
    assert city.in_intersection(1.0, 1.0) is None       # inside the rounded kerb corner
    assert city.in_intersection(2.0, 0.0) is None
    xy = np.array([[0, 0], [0.5, 0.5], [1.0, 1.0], [2.0, 0.0], [1.05, 0.3]])
    assert city.in_intersection_many(xy).tolist() == [True, True, False, False, True]


def test_near_intersection_margin(city):
    xy = np.array([[1.5, 0.0], [1.7, 0.0], [0.0, -1.55], [0.0, 0.0], [3.0, 3.0]])
    assert city.near_intersection_many(xy, 0.5).tolist() == [True, False, True, True, False]
    assert np.array_equal(city.near_intersection_many(xy, 0.0), city.in_intersection_many(xy))


def test_entrance_zone_and_stop_line_distance(city):
    assert city.entrance_zone_of(0.18, -2.0) == ("I0", "west_to_south")
    assert city.entrance_zone_of(0.18, -2.7) is None     # 1.6 m before the stop line
    assert city.entrance_zone_of(-0.18, -2.0) is None    # the opposite, outgoing lane
    s, _ = city.frenet("west_to_south", 0.18, -2.0)
    assert city.distance_to_stop_line("west_to_south", s) == pytest.approx(0.9, abs=1e-6)
    assert math.isinf(city.distance_to_stop_line("I0.south.left", 0.5))
    ap = city.intersections["I0"].approach("west_to_south")
    assert np.allclose(sorted(ap.stop_line[:, 0]), [0.0, LW]) and np.allclose(ap.stop_line[:, 1], -HALF)


def test_every_approach_turns_three_ways_with_drivable_radii(city):
    it = city.intersections["I0"]
    assert len(it.approaches) == 4
    for ap in it.approaches:
        assert set(ap.turns) == {"left", "straight", "right"}
        assert city.lanes[ap.lane_id].successors == [ap.turns[t] for t in ("left", "straight", "right")]
    # right turn is a quarter circle of radius 1.1 - 0.18, left of radius 1.1 + 0.18
    assert city.lanes["I0.south.right"].length == pytest.approx(math.pi / 2 * (HALF - LW / 2), rel=2e-3)
    assert city.lanes["I0.south.left"].length == pytest.approx(math.pi / 2 * (HALF + LW / 2), rel=2e-3)
    assert city.lanes["I0.south.straight"].length == pytest.approx(2 * HALF, rel=1e-6)
    right = city.lanes["I0.south.right"]
    assert city.lanes["I0.south.right"].turn == "right" and right.intersection_id == "I0"
    assert right.successors == ["east_to_north"]


def test_lanes_sampled_connected_and_consistent(city):
    for lid, lane in city.lanes.items():
        step = np.diff(lane.s)
        assert step.max() <= 0.0205 and step.min() > 0.015, lid
        seg = np.diff(lane.centerline, axis=0)
        assert np.allclose(np.linalg.norm(seg, axis=1), step, rtol=1e-2)
        chord_heading = np.arctan2(seg[:, 1], seg[:, 0])
        err = (chord_heading - lane.headings[:-1] + np.pi) % (2 * np.pi) - np.pi
        assert np.abs(err).max() < 0.03, lid
        for nxt in lane.successors:
            assert np.linalg.norm(lane.centerline[-1] - city.lanes[nxt].centerline[0]) < 0.03
            assert lid in city.lanes[nxt].predecessors


def test_route_graph_is_strongly_connected(city):
    for start in city.lanes:
        seen, todo = {start}, [start]
        while todo:
            for nxt in city.lanes[todo.pop()].successors:
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        assert seen == set(city.lanes), start


def test_markings(city):
    kinds = [m.kind for m in city.markings]
    assert kinds.count("stop") == 4 and kinds.count("yellow") == 2
    assert kinds.count("white") >= 4
    stop = [m for m in city.markings if m.kind == "stop"]
    assert all(np.linalg.norm(m.points[1] - m.points[0]) == pytest.approx(LW) for m in stop)
    # white outer lines lie a full lane width from the yellow centre line
    yellow = next(m for m in city.markings if m.kind == "yellow")
    i = len(yellow.points) // 3
    dists = [np.min(np.linalg.norm(m.points - yellow.points[i], axis=1))
             for m in city.markings if m.kind == "white"]
    assert min(dists) == pytest.approx(LW, abs=0.01)


def test_on_road(city):
    assert city.on_road(2.0, 0.30) and city.on_road(2.0, -0.30)
    assert not city.on_road(2.0, 0.40) and not city.on_road(2.0, -0.40)
    assert city.on_road(0.2, 0.2) and not city.on_road(0.9, 0.9)
    assert city.on_road(2.0, 0.40, margin_m=0.05)


def test_random_route_and_spawn(city):
    rng = np.random.default_rng(3)
    route = city.random_route(rng, "east_to_north", 9)
    assert len(route) == 9 and route[0] == "east_to_north"
    assert all(b in city.lanes[a].successors for a, b in zip(route, route[1:]))
    turns = {city.lanes[l].turn for l in city.random_route(rng, "east_to_north", 200)} - {None}
    assert turns == {"left", "straight", "right"}
    poses = city.spawn_poses(16, np.random.default_rng(0))
    assert len(poses) == 16
    xy = np.array([city.pose_at(l, s)[:2] for l, s in poses])
    assert city.on_road_many(xy).all() and not city.in_intersection_many(xy).any()
    gaps = np.linalg.norm(xy[:, None] - xy[None], axis=2) + np.eye(16) * 9
    assert gaps.min() > 0.3


def test_second_map_loads_without_code_changes():
    small = load_map("minicity_small")
    assert small.name == "minicity_small" and small.lane_width == pytest.approx(0.38)
    assert small.in_intersection(1.0, -0.5) == "X1" and small.in_intersection(0.0, 0.0) is None
    assert small.lanes["nw_in"].successors == ["nw_in_2"]
    # distance to the stop line follows the single successor chain
    s = 1.0
    expected = small.lanes["nw_in"].length - s + small.lanes["nw_in_2"].length
    assert small.distance_to_stop_line("nw_in", s) == pytest.approx(expected)
    assert small.lanes["south_to_east"].speed_limit == pytest.approx(0.4)


# ---- bad input ----------------------------------------------------------------------------------
def _write(tmp_path, doc, name="bad.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.fixture
def doc():
    return yaml.safe_load(default_map_path("minicity").read_text())


def test_unknown_map_names_the_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="nosuchmap.yaml"):
        load_map("nosuchmap")
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "x.yaml")):
        load_map(str(tmp_path / "x.yaml"))


def test_missing_successor_is_named(tmp_path, doc):
    doc["roads"][0]["lanes"]["forward"]["successors"] = ["ghost_lane"]
    path = _write(tmp_path, doc)
    with pytest.raises(ValueError, match=r"bad\.yaml.*east_to_north.*ghost_lane.*does not exist"):
        load_map(str(path))


def test_disconnected_successor_is_named(tmp_path, doc):
    doc["roads"][0]["lanes"]["forward"]["successors"] = ["south_to_west"]
    path = _write(tmp_path, doc)
    with pytest.raises(ValueError, match=r"bad\.yaml.*east_to_north.*does not meet.*south_to_west"):
        load_map(str(path))


def test_road_not_reaching_its_arm_is_named(tmp_path, doc):
    doc["roads"][1]["segments"][-1]["straight"] = 1.6
    path = _write(tmp_path, doc)
    with pytest.raises(ValueError, match=r"bad\.yaml.*sw_block.*south"):
        load_map(str(path))


def test_missing_key_and_wrong_type_are_named(tmp_path, doc):
    broken = dict(doc)
    del broken["lane_width"]
    with pytest.raises(ValueError, match=r"bad\.yaml.*missing key 'lane_width'"):
        load_map(str(_write(tmp_path, broken)))
    doc["intersections"][0]["half_size"] = "wide"
    with pytest.raises(ValueError, match=r"bad\.yaml.*I0.*half_size"):
        load_map(str(_write(tmp_path, doc)))


def test_missing_segment_key_and_dead_end(tmp_path, doc):
    del doc["roads"][0]["segments"]
    with pytest.raises(ValueError, match=r"ne_block.*missing key 'segments'"):
        load_map(str(_write(tmp_path, doc)))
    doc2 = yaml.safe_load(default_map_path("minicity").read_text())
    del doc2["roads"][0]["end"]
    with pytest.raises(ValueError, match=r"east_to_north.*dead end"):
        load_map(str(_write(tmp_path, doc2)))


def test_not_yaml(tmp_path):
    path = tmp_path / "junk.yaml"
    path.write_text("roads: [unclosed\n")
    with pytest.raises(ValueError, match="junk.yaml"):
        load_map(str(path))


@pytest.mark.parametrize("where, misspelt", [
    (lambda d: d["intersections"][0], "entrance_lenght"),
    (lambda d: d, "lane_widht"),
    (lambda d: d["roads"][0], "speed_limt"),
    (lambda d: d["roads"][0]["segments"][0], "radious"),
    (lambda d: d["roads"][0]["lanes"]["forward"], "sucessors"),
    (lambda d: d["roads"][0]["start"], "intersecton"),
])
def test_unknown_map_key_is_refused_naming_file_and_key(tmp_path, doc, where, misspelt):
    """Issue 14 hole 6: a misspelt key (``entrance_lenght``) used to keep the default silently."""
    where(doc)[misspelt] = 1.0
    path = _write(tmp_path, doc)
    with pytest.raises(ValueError, match=rf"bad\.yaml.*unknown key.*{misspelt}"):
        load_map(str(path))
