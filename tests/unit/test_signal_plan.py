"""Fixed-time signal plans (intersection_manager.signal_plan) on hand-made plans and the map's."""
import math

import numpy as np
import pytest
import yaml

from intersection_manager.signal_plan import (GREEN, RED, YELLOW, FixedTimeSignal, clearance_time_s,
                                              conflicting_approaches, validate_plan)
from minicity_common.map import SignalPhase, SignalPlan, load_map

SLOWEST_TURN_SPEED = 0.225     # m/s: the planner's 0.75 x 0.3 m/s
CAR_LENGTH = 0.5               # m


def _plan(offset=3.0, all_red_a=1.0):
    # A: green 5, yellow 2, all-red 1 (t 0-8 of the cycle); B: green 4, yellow 1, all-red 2 (8-15)
    return SignalPlan([SignalPhase(("a",), 5.0, 2.0, all_red_a), SignalPhase(("b",), 4.0, 1.0, 2.0)],
                      offset, source="test plan")


@pytest.fixture(scope="module")
def city():
    return load_map("city")


def test_colours_and_times_to_change_by_hand():
    sig = FixedTimeSignal(_plan(), ["a", "b"], conflicts={frozenset("ab")})
    assert sig.cycle_s == 15.0

    def at(t):
        return {k: (v.colour, round(v.time_to_change_s, 9), v.next_colour) for k, v in sig.state(t).items()}

    assert at(3.0) == {"a": (GREEN, 5.0, YELLOW), "b": (RED, 8.0, GREEN)}
    assert at(8.5) == {"a": (YELLOW, 1.5, RED), "b": (RED, 2.5, GREEN)}
    assert at(10.5) == {"a": (RED, 7.5, GREEN), "b": (RED, 0.5, GREEN)}         # A's all-red
    assert at(11.0) == {"a": (RED, 7.0, GREEN), "b": (GREEN, 4.0, YELLOW)}
    assert at(15.5) == {"a": (RED, 2.5, GREEN), "b": (YELLOW, 0.5, RED)}
    assert at(16.5) == {"a": (RED, 1.5, GREEN), "b": (RED, 9.5, GREEN)}         # B's all-red
    assert sig.phase_at(16.5) == (1, "all_red", pytest.approx(1.5))
    assert sig.phase_at(3.0) == (0, GREEN, 5.0)
    # periodic, before the offset too, and at ROS epoch times
    assert at(3.0 - 15.0) == at(3.0) and at(8.5 + 15.0 * 1e8) == at(8.5)
    with pytest.raises(ValueError, match="finite"):
        sig.state(math.nan)
    with pytest.raises(KeyError, match="'c'"):
        sig.approach_state("c", 0.0)


def test_time_to_change_lands_on_the_next_colour():
    sig = FixedTimeSignal(_plan(offset=-1.25), ["a", "b"], conflicts={frozenset("ab")})
    for t in np.random.default_rng(0).uniform(-100, 100, 300):
        for arm in ("a", "b"):
            now = sig.approach_state(arm, t)
            assert now.time_to_change_s > 0
            assert sig.approach_state(arm, t + now.time_to_change_s - 1e-6).colour == now.colour
            assert sig.approach_state(arm, t + now.time_to_change_s + 1e-6).colour == now.next_colour


@pytest.mark.parametrize("plan, arms, conflicts, message", [
    (SignalPlan([SignalPhase(("a",), 5, 2, 1), SignalPhase(("a", "b"), 4, 1, 2)]), "ab", (), "exactly one phase"),
    (SignalPlan([SignalPhase(("a",), 5, 2, 1)]), "ab", (), r"\['b'\] are in no phase"),
    (SignalPlan([SignalPhase(("a", "x"), 5, 2, 1), SignalPhase(("b",), 4, 1, 2)]), "ab", (), "not approaches"),
    (SignalPlan([SignalPhase(("a",), 0.0, 2, 1), SignalPhase(("b",), 4, 1, 2)]), "ab", (), "green must be"),
    (SignalPlan([SignalPhase(("a",), 5, 2, -1), SignalPhase(("b",), 4, 1, 2)]), "ab", (), "all_red must be"),
    (SignalPlan([SignalPhase(("a",), 5, math.inf, 1), SignalPhase(("b",), 4, 1, 2)]), "ab", (), "yellow must be"),
    (SignalPlan([SignalPhase(("a", "b"), 5, 2, 1)]), "ab", ({"a", "b"},), "conflicting approaches 'a' and 'b'"),
    (_plan(all_red_a=0.0), "ab", ({"a", "b"},), "phase 0 needs all_red > 0"),
    (SignalPlan([]), "ab", (), "no phases"),
])
def test_invalid_plans_are_refused(plan, arms, conflicts, message):
    with pytest.raises(ValueError, match=message):
        validate_plan(plan, list(arms), [frozenset(c) for c in conflicts])


def test_zero_all_red_allowed_between_compatible_phases_and_clearance_checked():
    validate_plan(_plan(all_red_a=0.0), ["a", "b"], conflicts=())
    sig = FixedTimeSignal(_plan(all_red_a=0.0), ["a", "b"])
    assert sig.approach_state("a", 3.0 + 7.0).colour == RED and sig.approach_state("b", 3.0 + 7.0).colour == GREEN
    with pytest.raises(ValueError, match="shorter than the clearance time 4"):
        validate_plan(_plan(), ["a", "b"], [frozenset("ab")], min_clearance_s=4.0)
    validate_plan(_plan(), ["a", "b"], [frozenset("ab")], min_clearance_s=3.0)


def test_single_phase_without_all_red_is_never_red():
    sig = FixedTimeSignal(SignalPlan([SignalPhase(("a",), 5, 2, 0)]), ["a"])
    assert sig.approach_state("a", 6.0) == sig.approach_state("a", 6.0)
    assert sig.approach_state("a", 6.0).next_colour == GREEN
    assert {sig.approach_state("a", t).colour for t in np.arange(0, 7, 0.1)} == {GREEN, YELLOW}


def test_conflicts_from_the_map_geometry(city, tmp_path):
    # every pair of approaches of the 4-way and T boxes crosses or merges
    assert conflicting_approaches(city, "I1") == {frozenset(p) for p in
                                                  [("east", "north"), ("east", "south"), ("east", "west"),
                                                   ("north", "south"), ("north", "west"), ("south", "west")]}
    assert conflicting_approaches(city, "I2") == {frozenset(p) for p in
                                                  [("east", "north"), ("east", "west"), ("north", "west")]}
    # a two-arm box: the two straight paths run 0.36 m apart in opposite directions, no conflict
    doc = {"name": "two_arm", "lane_width": 0.36,
           "intersections": [{"id": "X", "center": [0.0, 0.0], "half_size": 1.1,
                              "arms": {"east": 0.0, "west": 180.0}}],
           "roads": [{"id": "loop", "start": {"intersection": "X", "arm": "east"},
                      "segments": [{"arc": 180.0, "radius": 2.0}, {"straight": 2.2}, {"arc": 180.0, "radius": 2.0}],
                      "end": {"intersection": "X", "arm": "west"},
                      "lanes": {"forward": {"id": "out_east"}, "backward": {"id": "out_west"}}}]}
    path = tmp_path / "two_arm.yaml"
    path.write_text(yaml.safe_dump(doc))
    two = load_map(str(path))
    assert conflicting_approaches(two, "X") == frozenset()
    assert conflicting_approaches(two, "X", min_separation_m=0.4) == {frozenset(("east", "west"))}
    with pytest.raises(KeyError, match="no intersection 'I9'"):
        conflicting_approaches(city, "I9")
    with pytest.raises(ValueError, match="no signal_plan"):
        FixedTimeSignal.from_map(two, "X")


def test_city_plans_never_give_conflicting_approaches_green_or_yellow_together(city):
    for iid, it in city.intersections.items():
        clearance = clearance_time_s(city, iid, SLOWEST_TURN_SPEED, CAR_LENGTH)
        assert clearance == pytest.approx(12.0)      # (2.2 m straight + 0.5 m) / 0.225 m/s
        sig = FixedTimeSignal.from_map(city, iid, min_clearance_s=clearance)
        conflicts = conflicting_approaches(city, iid)
        lane_of = {a.arm: a.lane_id for a in it.approaches}
        dt = 0.05
        times = it.signal_plan.offset_s + np.arange(0.0, 2 * sig.cycle_s, dt)
        green_s = {lid: 0.0 for lid in lane_of.values()}
        for t in times:
            state = sig.state(float(t))
            moving = {lid for lid, s in state.items() if s.colour != RED}
            for pair in conflicts:
                assert not {lane_of[a] for a in pair} <= moving, (iid, t, pair)
            for lid, s in state.items():
                green_s[lid] += dt * (s.colour == GREEN)
        for phase in it.signal_plan.phases:           # every approach gets its green, twice
            for arm in phase.approaches:
                assert green_s[lane_of[arm]] == pytest.approx(2 * phase.green_s, abs=2 * dt)
