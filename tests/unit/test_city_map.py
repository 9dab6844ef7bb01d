"""The city map (config/maps/city.yaml): signalized intersections, a roundabout, connectivity, and
the lane frame and the SIL world running on it; loader errors for the city's keys."""
import math

import numpy as np
import pytest
import yaml

from intersection_manager.lane_frame import LaneFrame
from minicity_common.map import default_map_path, load_map, points_in_polygon
from minicity_sim.world import World

MIN_CAR_RADIUS = 0.33 / math.tan(0.42)     # m: wheelbase / tan(max steer), config/vehicle.yaml


@pytest.fixture(scope="module")
def city():
    return load_map("city")


@pytest.fixture(scope="module")
def figure_eight():
    return load_map("minicity")


def _length(city_map, kinds=None):
    return sum(lane.length for lane in city_map.lanes.values() if kinds is None or lane.kind in kinds)


def test_signalized_intersections_include_a_t_junction(city):
    signalized = {iid: it for iid, it in city.intersections.items() if it.signalized}
    assert len(signalized) >= 3
    assert all(it.control == "signal" for it in signalized.values())
    t_junctions = [iid for iid, it in signalized.items() if len(it.arms) == 3]
    assert t_junctions, "no signalized T-junction"
    for iid in t_junctions:
        it = city.intersections[iid]
        assert len(it.approaches) == 3
        assert all(len(ap.turns) == 2 for ap in it.approaches)      # no U-turns: two ways on at a T


def test_lane_length_is_three_times_the_figure_eight(city, figure_eight):
    assert _length(figure_eight) == pytest.approx(71.644, abs=1e-3)        # unchanged figure-eight
    assert _length(figure_eight, ("road",)) == pytest.approx(49.019, abs=1e-3)
    assert _length(city) >= 3 * _length(figure_eight)
    assert _length(city, ("road",)) >= 3 * _length(figure_eight, ("road",))


def test_two_lane_roads(city):
    roads = {}
    for lane in city.lanes.values():
        if lane.kind == "road":
            roads.setdefault(lane.road_id, []).append(lane)
    for rid, lanes in roads.items():
        assert len(lanes) == 2, rid
        fwd, back = lanes
        # the opposite lane runs one lane width to the left, the other way
        mid = len(fwd.s) // 2
        x, y, h = city.pose_at(fwd.id, fwd.s[mid], city.lane_width)
        lid, _, d = city.nearest_lane(x, y, heading=h + math.pi)
        assert lid == back.id and abs(d) < 0.01, rid


def test_lane_graph_is_strongly_connected(city):
    def reachable(start, succ):
        seen, todo = {start}, [start]
        while todo:
            for nxt in succ(todo.pop()):
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return seen

    start = next(iter(city.lanes))
    assert reachable(start, lambda lid: city.lanes[lid].successors) == set(city.lanes)
    assert reachable(start, lambda lid: city.lanes[lid].predecessors) == set(city.lanes)
    for lid, lane in city.lanes.items():
        for nxt in lane.successors:
            assert np.linalg.norm(lane.centerline[-1] - city.lanes[nxt].centerline[0]) < 0.03, (lid, nxt)


def test_every_approach_has_a_stop_line_and_an_entrance_zone(city):
    for iid, it in city.intersections.items():
        assert {ap.arm for ap in it.approaches} == set(it.arms), iid
        for ap in it.approaches:
            lane = city.lanes[ap.lane_id]
            assert np.linalg.norm(ap.stop_line[1] - ap.stop_line[0]) == pytest.approx(city.lane_width)
            centre = ap.stop_line.mean(axis=0)
            assert np.abs(centre - it.center).max() == pytest.approx(it.half_size, abs=1e-6)
            assert np.linalg.norm(centre - lane.centerline[-1]) < 1e-9
            for before in (0.1, it.entrance_length - 0.1):
                x, y, _ = city.pose_at(ap.lane_id, lane.length - before)
                assert city.entrance_zone_of(x, y) == (iid, ap.lane_id)
            x, y, _ = city.pose_at(ap.lane_id, lane.length - it.entrance_length - 0.1)
            assert city.entrance_zone_of(x, y) is None
            assert city.distance_to_stop_line(ap.lane_id, lane.length - 0.5) == pytest.approx(0.5)
        assert {m.kind for m in city.markings}.issuperset({"stop", "white", "yellow"})


def test_roundabout_ring_entries_and_exits(city):
    assert len(city.roundabouts) == 1
    rb = next(iter(city.roundabouts.values()))
    assert {e.arm for e in rb.entries} == {x.arm for x in rb.exits} == set(rb.arms) and len(rb.arms) >= 3
    # the ring lanes chain counter-clockwise into one loop of circumference 2 pi r
    ring = set(rb.ring_lanes)
    lid, loop = rb.ring_lanes[0], []
    while not loop or lid != rb.ring_lanes[0]:
        loop.append(lid)
        lid = next(q for q in city.lanes[lid].successors if q in ring)
    assert set(loop) == ring
    assert sum(city.lanes[q].length for q in loop) == pytest.approx(2 * math.pi * rb.radius, rel=1e-3)
    for q in ring:
        lane = city.lanes[q]
        assert np.hypot(*(lane.centerline - rb.center).T) == pytest.approx(rb.radius, abs=1e-6)
        turn = np.diff(np.unwrap(lane.headings))
        assert np.all(turn > 0), q                                       # counter-clockwise
    for e in rb.entries:
        entry = city.lanes[e.entry_lane]
        assert city.lanes[e.lane_id].successors == [e.entry_lane] and entry.successors == [e.merge_lane]
        assert entry.kind == "entry" and e.merge_lane in ring and set(e.yield_to) <= ring
        assert e.merge_lane not in e.yield_to
        assert np.linalg.norm(e.yield_line.mean(axis=0) - city.lanes[e.lane_id].centerline[-1]) < 1e-9
        x, y, _ = city.pose_at(e.lane_id, city.lanes[e.lane_id].length - 0.5)
        assert points_in_polygon([[x, y]], e.entrance_zone)[0]
    for x in rb.exits:
        assert city.lanes[x.ring_lane].successors[0] == x.exit_lane
        assert city.lanes[x.exit_lane].successors == [x.road_lane]
    # every roundabout lane is drivable: curvature radius above the car's tightest turn
    for lid, lane in city.lanes.items():
        if lane.roundabout_id is None:
            continue
        curvature = np.abs(np.diff(np.unwrap(lane.headings)) / np.diff(lane.s))
        assert 1 / curvature.max() > 1.2 * MIN_CAR_RADIUS, lid
    # from every entry, every exit (its own too: a U-turn) within one lap of the ring
    for e in rb.entries:
        for x in rb.exits:
            lid, lap = e.merge_lane, [e.entry_lane]
            while lid != x.ring_lane:
                lap.append(lid)
                lid = next(q for q in city.lanes[lid].successors if q in ring)
                assert len(lap) <= len(ring) + 1, (e.arm, x.arm)
            assert x.exit_lane in city.lanes[lid].successors


def test_roundabout_area_and_drivable_surface(city):
    rb = next(iter(city.roundabouts.values()))
    c = rb.center
    assert city.in_roundabout(*c) is None and not city.on_road(*c)            # the island
    assert city.in_roundabout(c[0] + rb.radius, c[1]) == rb.id
    assert city.on_road(c[0], c[1] - rb.radius - 0.15) and not city.on_road(c[0] + 1.0, c[1] + 1.0)
    entry = city.lanes[rb.entries[0].entry_lane]
    assert city.in_roundabout(*entry.centerline[len(entry.s) // 2]) == rb.id
    assert city.in_roundabout(0.0, 5.0) is None
    assert city.in_intersection(*c) is None


def test_lane_frame_projection_on_the_city(city):
    frame = LaneFrame(city)
    rng = np.random.default_rng(4)
    lanes = [lane for lane in city.lanes.values() if lane.kind == "road" or lane.length > 1.0 and lane.kind == "ring"]
    poses, expected = [], []
    for lane in lanes:
        s = lane.length * rng.uniform(0.3, 0.7)
        d, err = rng.uniform(-0.08, 0.08), rng.uniform(-0.2, 0.2)
        x, y, h = city.pose_at(lane.id, s, d)
        poses.append((x, y, h + err))
        expected.append((d, err))
    poses, expected = np.array(poses), np.array(expected)
    d, err = frame.project(poses[:, :2], poses[:, 2])
    np.testing.assert_allclose(d, expected[:, 0], atol=3e-3)
    # on the tight arcs (r 1.1-1.4 m) the match slides along the lane towards the pose's heading
    # (the frame's heading term), which takes up to 20 % of a heading error off
    np.testing.assert_allclose(err, expected[:, 1], atol=0.2 * 0.2 + 0.005)
    straight = np.array([np.ptp(city.lanes[lane.id].headings) < 1e-6 for lane in lanes])
    assert straight.sum() >= 7
    np.testing.assert_allclose(err[straight], expected[straight, 1], atol=1e-6)


def test_world_spawns_and_drives_cars_on_the_city(city):
    world = World(city, 12, rng=np.random.default_rng(1))
    xy = world.poses[:, :2]
    assert city.on_road_many(xy).all() and not city.in_intersection_many(xy).any()
    assert all(city.in_roundabout(x, y) is None for x, y in xy)
    yaw = world.poses[:, 2].copy()
    world.set_commands(np.zeros(12), np.full(12, 0.2))
    world.run(2.0)
    assert np.isfinite(world.state).all()
    moved = world.poses[:, :2] - xy
    along = moved[:, 0] * np.cos(yaw) + moved[:, 1] * np.sin(yaw)
    # all start at rest and run the same command: the same distance straight ahead (< 2 s x 0.2 m/s)
    assert along == pytest.approx(np.full(12, along[0]), abs=1e-9) and 0.25 < along[0] < 0.4
    assert np.linalg.norm(moved, axis=1) == pytest.approx(along, abs=1e-9)

    # a full lap of the roundabout's ring at constant steer stays on the ring, and a straight stays on its lane
    rb = next(iter(city.roundabouts.values()))
    one = World(city, 2, rng=np.random.default_rng(0), spawn=False)
    one.place(0, rb.center[0] + rb.radius, rb.center[1], math.pi / 2, speed=0.2)
    one.fleet.steer[0] = math.atan(one.params.wheelbase / rb.radius)
    one.place(1, 1.5, -0.18, 0.0, speed=0.3)                     # I1_to_I2, 6.4 m of straight ahead
    one.set_commands([math.atan(one.params.wheelbase / rb.radius), 0.0], [0.2, 0.3])
    radii = []
    one.add_driver(lambda w: radii.append(math.hypot(*(w.poses[0, :2] - rb.center))), period_s=0.5)
    events = one.run(2 * math.pi * rb.radius / 0.2)
    assert events == [] and not one.off_road.any()
    # the command delay starts at zero steer, which shifts the lap's circle by ~1.5 cm; the rear
    # axle stays well inside the 0.36 m lane (body half width 0.125 m)
    assert max(abs(r - rb.radius) for r in radii) < 0.045
    assert one.poses[1] == pytest.approx((1.5 + 0.3 * one.t, -0.18, 0.0), abs=1e-6)


def _pure_pursuit_along(city, route, speed=0.3, lookahead=0.35):
    """Drive one car from 1 m before the end of route[0] along the lanes of route to 1 m into the
    last one, steering by pure pursuit on their centre lines: (events, max deviation m, final lane)."""
    path = np.vstack([city.lanes[q].centerline for q in route])
    world = World(city, 1, rng=np.random.default_rng(0), spawn=False)
    world.place(0, *city.pose_at(route[0], city.lanes[route[0]].length - 1.0), speed=speed)
    deviation = []

    def steer(w):
        x, y, yaw = w.poses[0]
        dist = np.hypot(path[:, 0] - x, path[:, 1] - y)
        nearest = int(np.argmin(dist))
        deviation.append(float(dist[nearest]))
        ahead = nearest + np.flatnonzero(dist[nearest:] >= lookahead)
        tx, ty = path[ahead[0]] if len(ahead) else path[-1]
        alpha = math.atan2(ty - y, tx - x) - yaw
        return [math.atan(2 * w.params.wheelbase * math.sin(alpha) / lookahead)], [speed]

    world.add_driver(steer, period_s=0.05)
    events = world.run((1.0 + sum(city.lanes[q].length for q in route[1:-1]) + 1.0) / speed)
    return events, max(deviation), city.nearest_lane(*world.poses[0])[0]


def test_a_pure_pursuit_car_drives_every_roundabout_u_turn_on_the_paved_ring(city):
    """From each entry once round to its own exit (every entry, ring lane and exit on the way)."""
    rb = next(iter(city.roundabouts.values()))
    ring = set(rb.ring_lanes)
    for entry in rb.entries:
        exit_ = next(x for x in rb.exits if x.arm == entry.arm)
        route, lid = [entry.lane_id, entry.entry_lane], entry.merge_lane
        while lid != exit_.ring_lane:
            route.append(lid)
            lid = next(q for q in city.lanes[lid].successors if q in ring)
        route += [lid, exit_.exit_lane, exit_.road_lane]
        events, deviation, final = _pure_pursuit_along(city, route)
        assert events == [] and deviation < 0.03 and final == exit_.road_lane, (entry.arm, events, deviation)


def test_a_pure_pursuit_car_drives_every_turn_of_every_box(city):
    movements = 0
    for iid, it in city.intersections.items():
        for ap in it.approaches:
            for turn, turn_lane in ap.turns.items():
                route = [ap.lane_id, turn_lane, ap.exit_lanes[turn]]
                events, deviation, final = _pure_pursuit_along(city, route, speed=0.25)
                assert events == [] and deviation < 0.03 and final == route[-1], (turn_lane, events, deviation)
                movements += 1
    assert movements == 12 + 6 + 6


# ---- loader: the city's keys ----------------------------------------------------------------------
def _load(tmp_path, doc, name="bad.yaml"):
    """The map ``doc`` (a yaml mapping), written to tmp_path / name and loaded from there."""
    (tmp_path / name).write_text(yaml.safe_dump(doc))
    return load_map(str(tmp_path / name))


@pytest.fixture
def doc():
    """The city's yaml mapping, to break."""
    return yaml.safe_load(default_map_path("city").read_text())


@pytest.mark.parametrize("where, misspelt", [
    (lambda d: d["roundabouts"][0], "entry_radious"),
    (lambda d: d["intersections"][0]["signal_plan"], "ofset"),
    (lambda d: d["intersections"][0]["signal_plan"]["phases"][0], "all_redd"),
    (lambda d: d["roads"][2]["end"], "arms"),
])
def test_unknown_city_keys_are_refused_naming_file_and_key(tmp_path, doc, where, misspelt):
    where(doc)[misspelt] = 1.0
    with pytest.raises(ValueError, match=rf"bad\.yaml.*unknown key.*{misspelt}"):
        _load(tmp_path, doc)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["intersections"][0].update(control="lights"), r"I1.*control must be one of"),
    (lambda d: d["intersections"][0].pop("signal_plan"), r"I1.*control 'signal' needs a signal_plan"),
    (lambda d: d["intersections"][0]["signal_plan"]["phases"].pop(), r"I1.*\['south'\] are in no phase"),
    (lambda d: d["intersections"][1]["signal_plan"]["phases"][0].update(green=0.0), r"I2.*'green' must be > 0"),
    (lambda d: d["intersections"][1]["signal_plan"]["phases"][0].update(all_red=-1.0), r"I2.*'all_red' must be >= 0"),
    (lambda d: d["intersections"][2]["signal_plan"]["phases"][0].update(approaches=["north"]),
     r"I3.*\['north'\] are not approaches"),
    (lambda d: d["roundabouts"][0].update(arm_distance=1.5), r"R1.*arm_distance 1.5 m.*>= 1.737"),
    (lambda d: d["roundabouts"][0].update(radius=0.3), r"R1.*radius 0.3 m must exceed"),
    (lambda d: d["roundabouts"][0]["arms"].update(north=30.0), r"R1.*arms .* deg apart"),
    (lambda d: d["roads"][2]["end"].update(roundabout="I2"), r"i2_r1.*unknown roundabout arm I2/south"),
    (lambda d: d["roads"][2]["end"].update(intersection="I2"), r"i2_r1' end.*not both"),
    (lambda d: d["intersections"][0]["signal_plan"].update(phases="east"), r"I1' signal_plan.*'phases' must be list"),
    (lambda d: d["roads"][2]["lanes"]["forward"].update(id="R1.ring.west"), r"R1.*'R1.ring.west' is already"),
    (lambda d: d["roads"][2]["lanes"].pop("backward"), r"R1.*arm 'south' needs one two-way road"),
])
def test_bad_city_values_are_named(tmp_path, doc, edit, message):
    edit(doc)
    with pytest.raises(ValueError, match=rf"bad\.yaml.*{message}"):
        _load(tmp_path, doc)


def test_signal_plan_in_its_own_yaml_file(tmp_path, doc):
    plan = doc["intersections"][1].pop("signal_plan")
    doc["intersections"][1]["signal_plan"] = "plans/I2.yaml"
    (tmp_path / "plans").mkdir()
    (tmp_path / "plans" / "I2.yaml").write_text(yaml.safe_dump(plan))
    city = _load(tmp_path, doc, "city_files.yaml")
    it = city.intersections["I2"]
    assert it.signal_plan.offset_s == 10.0 and [p.approaches for p in it.signal_plan.phases] == \
        [("west",), ("east",), ("north",)]
    assert "I2.yaml" in it.signal_plan.source
    plan["phases"][0]["greeen"] = 3.0
    (tmp_path / "plans" / "I2.yaml").write_text(yaml.safe_dump(plan))
    with pytest.raises(ValueError, match=r"plans/I2\.yaml.*phases\[0\].*unknown key.*greeen"):
        load_map(str(tmp_path / "city_files.yaml"))
    doc["intersections"][1]["signal_plan"] = "plans/none.yaml"
    with pytest.raises(ValueError, match=r"bad\.yaml.*I2.*signal_plan file not found.*none\.yaml"):
        _load(tmp_path, doc)


def test_reservation_control_keeps_its_plan_on_standby(tmp_path, doc):
    doc["intersections"][0]["control"] = "reservation"
    city = _load(tmp_path, doc)
    assert city.intersections["I1"].control == "reservation" and city.intersections["I1"].signalized
    figure_eight = load_map("minicity")
    assert figure_eight.intersections["I0"].control == "reservation"
    assert figure_eight.intersections["I0"].signal_plan is None and figure_eight.roundabouts == {}
