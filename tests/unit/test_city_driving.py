"""How a nominal car drives in the city (issue 15): traffic lights, roundabout gap acceptance, queues
and the room beyond a box, closed loop on the city map (tests/unit/city_drive.py: World dynamics, the
car's Planner and Controller, perception through the obstacle-sensor model only)."""
import math

import numpy as np
import pytest

from city_drive import CityDrive
from minicity_autonomy import planner as pl
from minicity_common.map import load_map
from minicity_common.traffic_light import GREEN, RED, YELLOW, ApproachLight


@pytest.fixture(scope="module")
def city():
    return load_map("city")


EAST_APPROACH = "I2_to_I1"          # westwards into I1's east arm
STRAIGHT = ["I2_to_I1", "I1.east.straight", "I1_to_I3_west"]


def approach(city, lane_id="I2_to_I1"):
    return next(a for it in city.intersections.values() for a in it.approaches if a.lane_id == lane_id)


def line_distances(drive, ap, i=0):
    return np.array([drive.before_line(ap, drive.front(i, k)) for k in range(len(drive.t))])


# ---- traffic lights -------------------------------------------------------------------------------
def test_red_holds_before_the_line_and_green_releases(city):
    ap = approach(city)
    drive = CityDrive(city, [{"lane": EAST_APPROACH, "s": 3.0, "route": STRAIGHT}],
                      light=lambda t, iid, arm: ApproachLight(RED if t < 25.0 else GREEN, 1.0, t))
    drive.run(40.0)
    t, before = np.array(drive.t), line_distances(drive, ap)
    waiting = (t > 18.0) & (t < 25.0)
    assert np.all(np.array(drive.speeds)[waiting, 0] < 0.01)
    assert np.all((before[t < 25.0] >= 0.0)), "crossed the stop line on red"
    assert 0.0 <= before[waiting].min() <= 0.1            # stopped at the line, not short of it
    assert {p[0].stop_reason for p, tt in zip(drive.plans, t) if 18.0 < tt < 25.0} == {pl.RED_LIGHT}
    assert before[-1] < -2.0                              # drove through on green
    assert drive.red_crossings(0) == []



def test_a_car_held_at_the_line_on_green_obeys_the_red_that_follows(city):
    """Green at the line, but something else holds the car there (a warning: the mux stops it) until
    the light is red: the green did not commit it, so it waits for the next green."""
    drive = CityDrive(city, [{"lane": EAST_APPROACH, "s": 3.0, "route": STRAIGHT}],
                      light=lambda t, iid, arm: ApproachLight(RED, 1.0, t))
    drive.run(25.0)                                   # stopped at the line on red
    at_line = tuple(float(v) for v in drive.poses[-1][0])
    planner = pl.Planner(city, drive.planners[0].params, np.random.default_rng(0), route=list(STRAIGHT))
    for k in range(20):                               # 1 s standing at the line on green (held)
        plan = planner.plan(30.0 + 0.05 * k, at_line, measured_speed=0.0, light=ApproachLight(GREEN, 5.0, 30.0))
        assert plan.desired_speed > 0.0               # the planner would go
    plan = planner.plan(31.0, at_line, measured_speed=0.0, light=ApproachLight(RED, 30.0, 31.0))
    assert plan.desired_speed == 0.0 and plan.stop_reason == pl.RED_LIGHT
    # once it rolls over the line on green it is committed: a yellow then does not stop it in the box
    moving = CityDrive(city, [{"lane": EAST_APPROACH, "s": 3.0, "route": STRAIGHT}],
                       light=lambda t, iid, arm: ApproachLight(GREEN, 5.0, t))
    moving.run(60.0)
    assert moving.red_crossings(0) == [] and line_distances(moving, approach(city))[-1] < -2.0

def _yellow_at(front_before_line_m, city):
    """Green until the car's front is ``front_before_line_m`` before the line, then yellow 3 s, red."""
    ap = approach(city)
    switch = {}

    def light(t, iid, arm):
        if "t" not in switch and drive.poses and drive.before_line(ap, drive.front(0)) <= front_before_line_m:
            switch["t"] = t
        if "t" not in switch:
            return ApproachLight(GREEN, 5.0, t)
        into = t - switch["t"]
        return ApproachLight(YELLOW, 3.0 - into, t) if into < 3.0 else ApproachLight(RED, 30.0, t)

    drive = CityDrive(city, [{"lane": EAST_APPROACH, "s": 3.0, "route": STRAIGHT}], light=light)
    drive.run(30.0)
    return drive, switch["t"], ap


def test_yellow_far_enough_to_stop_comfortably_stops(city):
    drive, t_yellow, ap = _yellow_at(0.8, city)
    before, speeds = line_distances(drive, ap), np.array(drive.speeds)[:, 0]
    assert before.min() >= 0.0 and before[-1] < 0.12        # stopped at the line
    assert speeds[-1] < 0.01
    decel = -np.diff(speeds) / np.diff(drive.t)
    assert decel.max() < 1.0                                 # comfortable, no emergency stop
    assert drive.red_crossings(0) == []


def test_yellow_too_close_to_stop_drives_on(city):
    drive, t_yellow, ap = _yellow_at(0.12, city)
    t, before, speeds = np.array(drive.t), line_distances(drive, ap), np.array(drive.speeds)[:, 0]
    crossed = t[np.argmax(before < 0.0)]
    assert before.min() < 0.0 and crossed < t_yellow + 3.0  # crossed while still yellow
    assert speeds[(t > t_yellow) & (t < crossed + 2.0)].min() > 0.25   # no braking at all
    assert before[-1] < -3.0


def test_planner_yellow_decision_uses_comfortable_deceleration_and_lag(city):
    planner = pl.Planner(city, pl.PlannerParams())
    p = planner.params
    v = 0.3
    needed = v * p.stop_lag + v * v / (2 * p.yellow_decel) - p.stop_tolerance
    assert planner._can_stop(needed + 0.01, v) and not planner._can_stop(needed - 0.01, v)


def test_dead_light_holds_at_the_line(city):
    ap = approach(city)
    drive = CityDrive(city, [{"lane": EAST_APPROACH, "s": 3.0, "route": STRAIGHT}], light=lambda t, iid, arm: None)
    drive.run(40.0)
    before = line_distances(drive, ap)
    assert before.min() >= 0.0 and before[-1] < 0.12 and drive.speeds[-1][0] < 0.01
    assert drive.plans[-1][0].stop_reason == pl.NO_LIGHT


@pytest.mark.parametrize("permission", [True, False])
def test_signalized_box_run_by_reservations_obeys_the_permission(city, permission):
    ap = approach(city)
    drive = CityDrive(city, [{"lane": EAST_APPROACH, "s": 3.0, "route": STRAIGHT, "permission": permission}],
                      light=lambda t, iid, arm: None)
    drive.run(25.0)
    crossed = line_distances(drive, ap).min() < -1.0
    assert crossed == permission
    if not permission:
        assert drive.plans[-1][0].stop_reason == pl.WAITING_PERMISSION


def test_light_dying_while_the_car_is_in_the_box_does_not_stop_it(city):
    ap = approach(city)
    state = {}

    def light(t, iid, arm):
        if drive.poses and drive.before_line(ap, drive.front(0)) < -0.1:
            state["dead"] = True
        return None if state.get("dead") else ApproachLight(GREEN, 10.0, t)

    drive = CityDrive(city, [{"lane": EAST_APPROACH, "s": 3.0, "route": STRAIGHT}], light=light)
    drive.run(30.0)
    assert state.get("dead") and line_distances(drive, ap)[-1] < -3.0


def test_failing_car_ignoring_traffic_rules_runs_the_red_light(city):
    drive = CityDrive(city, [{"lane": EAST_APPROACH, "s": 3.0, "route": STRAIGHT,
                              "params": {"ignore_traffic_rules": True}}],
                      light=lambda t, iid, arm: ApproachLight(RED, 60.0, t))
    drive.run(25.0)
    assert len(drive.red_crossings(0)) == 1


# ---- queues and the room beyond the box ---------------------------------------------------------------
def bumper_gap(drive, i, j, k=-1):
    """Bumper-to-bumper distance (m) from car j's front to car i's rear (j behind i) at record k."""
    x, y, yaw = drive.poses[k][i]
    rear = np.array([x, y]) - drive.world.params.rear_overhang * np.array([math.cos(yaw), math.sin(yaw)])
    return float(np.hypot(*(rear - drive.front(j, k))))


def test_queue_at_a_red_light_keeps_a_safe_gap_and_drains_on_green(city):
    ap = approach(city)
    cars = [{"lane": EAST_APPROACH, "s": s, "route": STRAIGHT} for s in (4.0, 2.8, 1.6)]
    drive = CityDrive(city, cars, light=lambda t, iid, arm: ApproachLight(RED if t < 40.0 else GREEN, 1.0, t))
    drive.run(38.0)
    assert max(drive.speeds[-1]) < 0.01
    assert 0.0 <= drive.before_line(ap, drive.front(0)) <= 0.12
    p = drive.planners[0].params
    for i, j in ((0, 1), (1, 2)):
        gap = bumper_gap(drive, i, j)
        assert p.min_gap - 0.1 <= gap <= p.min_gap + 0.3, (i, j, gap)
    drive.run(50.0)
    assert all(drive.before_line(ap, drive.front(i)) < -1.0 for i in range(3))
    assert drive.collisions == [] and all(drive.red_crossings(i) == [] for i in range(3))


def test_follows_a_car_standing_on_a_curve(city):
    # the south hook's first 90 deg arc (r = 1.2 m) runs from s = 2.5 to 4.4 m
    route = ["I1_to_I2_south", "I2.east.straight", "I2_to_I1"]
    drive = CityDrive(city, [{"lane": "I1_to_I2_south", "s": 4.0, "route": route, "hold": True},
                             {"lane": "I1_to_I2_south", "s": 0.3, "route": route}])
    drive.run(25.0)
    gap = bumper_gap(drive, 0, 1)
    assert drive.speeds[-1][1] < 0.01 and drive.collisions == []
    assert 0.25 <= gap <= 0.7, gap
    assert drive.plans[-1][1].stop_reason == pl.CAR_AHEAD
    drive.release(0)
    drive.run(20.0)
    assert drive.speeds[-1][1] > 0.2                    # follows the leader away


def test_no_entry_into_the_box_without_room_on_the_exit_lane(city):
    ap = approach(city)
    exit_route = ["I1_to_I3_west", "I3.west.straight", "I3_to_R1"]
    drive = CityDrive(city, [{"lane": "I1_to_I3_west", "s": 0.35, "route": exit_route, "hold": True},
                             {"lane": EAST_APPROACH, "s": 3.5, "route": STRAIGHT}],
                      light=lambda t, iid, arm: ApproachLight(GREEN, 60.0, t))
    drive.run(30.0)
    before = line_distances(drive, ap, 1)
    assert before.min() >= 0.0 and drive.speeds[-1][1] < 0.01, "entered the box with no room beyond it"
    assert drive.plans[-1][1].stop_reason == pl.EXIT_BLOCKED
    drive.release(0)
    drive.run(25.0)
    assert drive.before_line(ap, drive.front(1)) < -2.0 and drive.collisions == []


@pytest.mark.parametrize("permission", [None, True], ids=["all_way_stop", "reservation_granted"])
def test_figure_eight_box_is_not_entered_without_room_beyond_it(permission):
    eight = load_map("minicity")
    ap = eight.intersections["I0"].approach("south_to_west")
    route = ["south_to_west", "I0.west.straight", "east_to_north"]
    drive = CityDrive(eight, [{"lane": "east_to_north", "s": 0.35, "route": ["east_to_north"], "hold": True},
                              {"lane": "south_to_west", "s": 8.0, "route": route, "permission": permission}])
    drive.run(30.0)
    assert line_distances(drive, ap, 1).min() >= 0.0 and drive.speeds[-1][1] < 0.01
    assert drive.plans[-1][1].stop_reason == pl.EXIT_BLOCKED
    drive.release(0)
    drive.run(25.0)
    assert drive.before_line(ap, drive.front(1)) < -2.0 and drive.collisions == []


def test_a_platoon_crosses_on_green_without_stopping(city):
    ap = approach(city)
    cars = [{"lane": EAST_APPROACH, "s": s, "route": STRAIGHT, "speed": 0.3} for s in (3.0, 1.85)]
    drive = CityDrive(city, cars, light=lambda t, iid, arm: ApproachLight(GREEN, 60.0, t))
    drive.run(30.0)
    t, speeds = np.array(drive.t), np.array(drive.speeds)
    assert all(drive.before_line(ap, drive.front(i)) < -2.0 for i in range(2))
    assert speeds[t > 3.0, 1].min() > 0.1                # the follower never stopped for the box
    assert drive.collisions == []


# ---- roundabout ----------------------------------------------------------------------------------------
WEST_ENTRY = ["I3_to_R1", "R1.west.entry", "R1.ring.west.south", "R1.south.exit", "R1_to_I2"]
CIRCULATING = ["R1.ring.north.west", "R1.ring.west", "R1.ring.west.south", "R1.ring.south", "R1.ring.south.east",
               "R1.east.exit", "R1_block_ccw"]


def test_entry_yields_to_a_circulating_car_and_the_ring_car_never_brakes(city):
    ring = {"lane": "R1.ring.north", "s": 0.0, "route": ["R1.ring.north"] + CIRCULATING, "speed": 0.25}
    entering = {"lane": "I3_to_R1", "s": 5.4, "route": WEST_ENTRY}
    drive = CityDrive(city, [ring, entering])
    drive.run(45.0)
    t, speeds = np.array(drive.t), np.array(drive.speeds)
    reasons = [p[1].stop_reason for p in drive.plans]
    assert pl.ROUNDABOUT_YIELD in reasons
    yielded = t[[r == pl.ROUNDABOUT_YIELD for r in reasons]]
    assert speeds[(t > yielded[0]) & (t < yielded[-1]), 1].min() < 0.02     # it stood at the yield line
    assert speeds[t > 2.0, 0].min() > 0.18                                  # the ring car kept its speed
    assert drive.collisions == [] and drive.min_gap(0, 1) > 0.6
    assert drive.planners[1].route[0] in ("R1_to_I2", "R1.south.exit")     # then entered and left by its exit


def test_entry_with_a_free_ring_does_not_stop(city):
    drive = CityDrive(city, [{"lane": "I3_to_R1", "s": 5.0, "route": WEST_ENTRY}])
    drive.run(25.0)
    t, speeds = np.array(drive.t), np.array(drive.speeds)
    assert speeds[t > 3.0, 0].min() > 0.15
    assert drive.planners[0].route[0] == "R1_to_I2"


def _three_quarters(city, arm):
    """Route from an arm's incoming road lane three quarters round R1 to its exit."""
    rb = city.roundabouts["R1"]
    entry = next(e for e in rb.entries if e.arm == arm)
    order = sorted(rb.arms, key=lambda a: rb.arms[a] % (2 * math.pi))
    route = [entry.lane_id, entry.entry_lane, entry.merge_lane]
    k = order.index(arm)
    for step in range(1, 3):
        passing = order[(k + step) % 4]
        route += [f"R1.ring.{passing}", f"R1.ring.{passing}.{order[(k + step + 1) % 4]}"]
    out = order[(k + 3) % 4]
    ex = next(x for x in rb.exits if x.arm == out)
    return route + [ex.exit_lane, ex.road_lane]


def test_cars_at_every_entry_never_deadlock(city):
    rb = city.roundabouts["R1"]
    cars = []
    for e in rb.entries:        # one car per entry, all reaching their yield lines together
        lane = city.lanes[e.lane_id]
        cars.append({"lane": e.lane_id, "s": lane.length - 2.0, "route": _three_quarters(city, e.arm)})
    cars.append({"lane": "R1.ring.north", "s": 0.0, "route": ["R1.ring.north"] + CIRCULATING, "speed": 0.25})
    drive = CityDrive(city, cars)
    drive.run(90.0, until=lambda d: all(p.route[0] == r["route"][-1] for p, r in zip(d.planners[:4], cars)))
    assert drive.collisions == []
    done = [p.route[0] == car["route"][-1] for p, car in zip(drive.planners[:4], cars)]
    assert all(done), [p.route[0] for p in drive.planners]
    assert any(plans[i].stop_reason == pl.ROUNDABOUT_YIELD for plans in drive.plans for i in range(4))
    assert [e for e in drive.world.events if e.kind == "road_departure"] == []


# ---- a city with traffic ------------------------------------------------------------------------------
def test_six_cars_with_missions_and_fixed_time_lights(city):
    from city_drive import mission

    spawns = city.spawn_poses(6, np.random.default_rng(3))
    cars = [{"lane": lane, "s": s, "mission": mission(city, seed=10 + i)} for i, (lane, s) in enumerate(spawns)]
    drive = CityDrive(city, cars)
    drive.run(300.0)
    assert drive.collisions == []
    assert [e for e in drive.world.events if e.kind == "road_departure"] == []
    assert all(drive.red_crossings(i) == [] for i in range(6))
    reached = [len(c["mission"].reached) for c in cars]
    assert min(reached) >= 1 and sum(reached) >= 8, reached     # legs of ~10-30 m at 0.3 m/s, lights
    # no deadlock: every car moved in the last minute
    p = np.array(drive.poses)
    t = np.array(drive.t)
    last = t > t[-1] - 60.0
    moved = [np.hypot(*np.ptp(p[last, i, :2], axis=0)) for i in range(6)]
    assert min(moved) > 1.0, moved
