"""The planner's all-way stop (no intersection computer): one car in the box at a time, first to
stop goes first, ties to the car on the right, a car in or entering the box blocks, a car that
never stops or never takes its turn does not block for ever, a four-way tie is broken.

Every car here is a real Planner on the minicity map; the other cars are given to it as a sensor
would, relative positions (x, y, yaw) in its base_link, tick by tick at 20 Hz.
"""
import math

import numpy as np
import pytest

from minicity_autonomy.planner import BOX_OCCUPIED, YIELD, Planner, PlannerParams
from minicity_common.geometry import to_base_link
from minicity_common.map import load_map

DT = 0.05
PARAMS = dict(stop_dwell=1.0, stop_dwell_jitter=0.0)


@pytest.fixture(scope="module")
def city():
    return load_map("minicity")


@pytest.fixture(scope="module")
def approaches(city):
    """The south approach (heading north) and, relative to it, the approaches on its right, left
    and opposite, found from the lane headings."""
    it = city.intersections["I0"]
    heading = {a.lane_id: float(city.lanes[a.lane_id].headings[-1]) for a in it.approaches}
    me = min(heading, key=lambda lid: abs(math.remainder(heading[lid] - math.pi / 2, 2 * math.pi)))

    def rel(lid):
        return math.remainder(heading[lid] - heading[me], 2 * math.pi)

    others = [lid for lid in heading if lid != me]
    return {"me": me,
            "right": next(lid for lid in others if abs(rel(lid) - math.pi / 2) < 0.2),
            "left": next(lid for lid in others if abs(rel(lid) + math.pi / 2) < 0.2),
            "opposite": next(lid for lid in others if abs(abs(rel(lid)) - math.pi) < 0.2)}


def stop_pose(city, lane_id, before=0.0):
    """World pose of a car standing at the stop point of an approach (``before`` m short of it)."""
    p = PlannerParams()
    return city.pose_at(lane_id, city.lanes[lane_id].length - p.stop_line_margin - before)


def seen_from(pose, others):
    """Other cars' world poses [(x, y, yaw)] as (x, y, yaw) in base_link of ``pose``."""
    if not others:
        return np.zeros((0, 3))
    w = np.asarray(others, float)
    xy = to_base_link(w[:, :2], tuple(pose))
    yaw = (w[:, 2] - pose[2] + math.pi) % (2 * math.pi) - math.pi
    return np.column_stack((xy, yaw))


def drive(planner, pose, t0, t1, others_at):
    """Plan every DT from t0 to t1 at ``pose`` (a pose, or a function of t); ``others_at(t)`` ->
    world poses of the others. Returns [(t, speed, reason)]."""
    out = []
    for t in np.arange(t0, t1 + 1e-9, DT):
        here = pose(float(t)) if callable(pose) else pose
        plan = planner.plan(float(t), here, perceived_cars=seen_from(here, others_at(float(t))))
        out.append((float(t), plan.desired_speed, plan.stop_reason))
    return out


def arriving(city, lane_id, t_arrive):
    """A car 1 m short of its stop point (seen, not yet at its line) until it stands there from
    ``t_arrive`` on."""
    at_line, short = stop_pose(city, lane_id), stop_pose(city, lane_id, before=1.0)
    return lambda t: at_line if t >= t_arrive else short


def first_go(log, after=-math.inf):
    """When the car first planned a speed > 0 at or after ``after`` (its arrival at its line)."""
    return next((t for t, v, _ in log if v > 0 and t >= after - 1e-9), None)


def new_planner(city, seed=0, **kw):
    return Planner(city, PlannerParams(**dict(PARAMS, **kw)), np.random.default_rng(seed))


def test_first_to_stop_goes_first(city, approaches):
    me = stop_pose(city, approaches["me"])
    left = stop_pose(city, approaches["left"])
    # a car on our left stood 2 s before us: it goes first although we would not yield to it in a tie
    planner = new_planner(city)
    log = drive(planner, arriving(city, approaches["me"], 0.0), -2.0, 4.0, lambda t: [left])
    assert first_go(log, after=0.0) is None and log[-1][2] == YIELD
    # it sets off into the box: still not our turn; once it is through we go
    into_box = city.pose_at(approaches["left"], city.lanes[approaches["left"]].length - 0.2)
    log = drive(planner, me, 4.05, 5.0, lambda t: [into_box])
    assert first_go(log) is None and log[-1][2] == BOX_OCCUPIED
    log = drive(planner, me, 5.05, 7.0, lambda t: [])
    go = first_go(log)      # its track is dropped track_timeout after it left its stop line
    assert go is not None and 5.05 <= go <= 5.05 + PlannerParams().track_timeout + DT

    # a car on our right that stopped 1.5 s after us does not hold us: we go after our dwell
    right = stop_pose(city, approaches["right"])
    planner = new_planner(city)
    log = drive(planner, me, 0.0, 3.0, lambda t: [right] if t >= 1.5 else [])
    assert first_go(log) == pytest.approx(1.0 + DT, abs=DT + 1e-9)


def test_tie_goes_to_the_car_on_the_right(city, approaches):
    me, right, left = (stop_pose(city, approaches[k]) for k in ("me", "right", "left"))
    # both stop at t = 0: the car on our right goes first, we wait
    planner = new_planner(city)
    log = drive(planner, me, 0.0, 4.0, lambda t: [right])
    assert first_go(log) is None and log[-1][2] == YIELD
    # and the car on our right, seeing us on its left at the same time, does go
    other = new_planner(city, seed=1)
    log = drive(other, right, 0.0, 4.0, lambda t: [me])
    assert first_go(log) is not None
    # a car on our left in a tie yields to us
    planner = new_planner(city)
    log = drive(planner, me, 0.0, 3.0, lambda t: [left])
    assert first_go(log) == pytest.approx(1.0 + DT, abs=DT + 1e-9)


def test_two_cars_never_both_go(city, approaches):
    """Whatever the order of arrival and however late each sees the other stop (perception up to
    timing_uncertainty late), at most one of two cars on perpendicular approaches goes; and when
    one arrives clearly first (by more than tie_tolerance + timing_uncertainty) it goes."""
    p = PlannerParams()
    for offset in np.arange(-1.5, 1.51, 0.1):        # s, B stops this long after A
        for late_a, late_b in ((0.0, 0.0), (0.2, 0.0), (0.0, 0.2), (0.2, 0.2)):
            a, b = new_planner(city, seed=1), new_planner(city, seed=2)
            a_at, b_at = arriving(city, approaches["me"], 0.0), arriving(city, approaches["right"], offset)
            a_go = b_go = None
            for t in np.arange(min(0.0, offset) - 1.0, 2.5 + max(0.0, offset) + 1e-9, DT):
                t = float(t)
                if a_go is None:   # A sees B where it was (late_a) s ago
                    seen = [b_at(t - late_a)]
                    if a.plan(t, a_at(t), perceived_cars=seen_from(a_at(t), seen)).desired_speed > 0 and t >= 0.0:
                        a_go = t
                if b_go is None:
                    seen = [a_at(t - late_b)]
                    if b.plan(t, b_at(t), perceived_cars=seen_from(b_at(t), seen)).desired_speed > 0 and t >= offset:
                        b_go = t
            case = f"offset {offset:+.1f} s, seen late by {late_a}/{late_b} s: A goes {a_go}, B goes {b_go}"
            assert a_go is None or b_go is None, case
            if offset > p.tie_tolerance + p.timing_uncertainty + max(late_a, late_b):
                assert a_go is not None, case
            if offset < -p.tie_tolerance - max(late_a, late_b):
                assert b_go is not None, case


def test_box_occupied_or_entered_waits(city, approaches):
    me = stop_pose(city, approaches["me"])
    center = city.intersections["I0"].center
    in_box = (float(center[0]), float(center[1]), 0.0)
    planner = new_planner(city)
    log = drive(planner, me, 0.0, 3.0, lambda t: [in_box])
    assert first_go(log) is None and log[-1][2] == BOX_OCCUPIED
    # the same car reported without a heading (x, y only) still blocks
    planner = new_planner(city)
    for t in np.arange(0.0, 3.0, DT):
        plan = planner.plan(float(t), me, perceived_cars=seen_from(me, [in_box])[:, :2])
    assert plan.desired_speed == 0.0 and plan.stop_reason == BOX_OCCUPIED
    # a car on our left rolling from its stop point into the box (its nose crosses the line at
    # once): we wait although it never stood before us
    lane = approaches["left"]
    stop_s = city.lanes[lane].length - PlannerParams().stop_line_margin
    planner = new_planner(city)
    log = drive(planner, me, 0.0, 3.0, lambda t: [city.pose_at(lane, stop_s - 0.2 + 0.1 * t)])
    assert first_go(log) is None and {r for _, _, r in log[25:]} == {BOX_OCCUPIED}


def test_car_that_never_stops_does_not_block_forever(city, approaches):
    me = stop_pose(city, approaches["me"])
    p = PlannerParams(**PARAMS)
    lane = approaches["right"]
    stop_s = city.lanes[lane].length - p.stop_line_margin
    # a car on our right creeping back and forth at its stop line, never entering: while it moves
    # it may be entering (box occupied), while it stands it is first; once it has moved there for
    # stop_max_wait in all its moving no longer holds us
    creeping = lambda t: [city.pose_at(lane, stop_s - 0.1 + 0.08 * math.sin(2.0 * t))]  # noqa: E731
    planner = new_planner(city)
    log = drive(planner, me, 0.0, 3 * p.stop_max_wait, creeping)
    go = first_go(log)
    assert go is not None and p.stop_max_wait <= go <= 2 * p.stop_max_wait
    assert {r for t, _, r in log if 1.0 <= t < go} == {BOX_OCCUPIED, YIELD}
    # a car on our right standing at its line that never takes its turn: after twice stop_max_wait
    # and our random patience (at most stop_max_wait more) it no longer holds us
    right = stop_pose(city, lane)
    for seed in range(3):
        planner = new_planner(city, seed=seed)
        log = drive(planner, me, 0.0, 4 * p.stop_max_wait, lambda t: [right])
        go = first_go(log)
        ready = 1.0   # our dwell ends: from then on the intersection is idle
        assert go is not None and ready + 2 * p.stop_max_wait <= go <= ready + 3 * p.stop_max_wait + DT
        assert {r for t, _, r in log if ready < t < go} == {YIELD}


def test_four_way_tie_is_broken_by_the_arm_order(city, approaches):
    """Four cars stop at the same time, each yielding to the car on its right (a cycle): after
    stop_max_wait exactly one of them goes, the same one seen from every car."""
    p = PlannerParams(**PARAMS)
    lanes = [approaches[k] for k in ("me", "right", "opposite", "left")]
    poses = [stop_pose(city, lid) for lid in lanes]
    planners = [new_planner(city, seed=k) for k in range(4)]
    went = {}
    for t in np.arange(0.0, 1.0 + 1.5 * p.stop_max_wait, DT):
        for k, (pl, pose) in enumerate(zip(planners, poses)):
            if k in went:
                continue
            others = [q for j, q in enumerate(poses) if j != k]
            if pl.plan(float(t), pose, perceived_cars=seen_from(pose, others)).desired_speed > 0:
                went[k] = float(t)
    assert len(went) == 1, went
    (k, t_go), = went.items()
    assert 1.0 + p.stop_max_wait <= t_go <= 1.0 + p.stop_max_wait + 2 * DT
    it = city.intersections["I0"]
    first_arm = min(it.approaches, key=lambda a: it.arms[a.arm] % (2 * math.pi))
    assert lanes[k] == first_arm.lane_id
