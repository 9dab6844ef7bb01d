"""AIM-style reservation manager on the minicity map's intersection I0 (hand-checked geometry).

minicity I0 by hand: box [-1.1, 1.1]^2, lane width 0.36, right-hand traffic. Approach
"south_to_west" comes from the west arm heading east along y = -0.18 (stop line x = -1.1);
"west_to_south" comes from the south arm heading north along x = +0.18 (stop line y = -1.1);
"north_to_east" comes from the east arm heading west along y = +0.18. Straight paths are 2.2 m.
Default footprint 0.50 x 0.25 m + 0.05 m buffer, tiles 0.1 m, slots 0.1 s, temporal buffer 0.5 s.
"""
import math

import numpy as np
import pytest

from minicity_common.map import load_map
from intersection_manager.reservations import (
    BEYOND_HORIZON, CONFLICT, FLAGGED_UNSAFE, GREEN, INVALID_REQUEST, RED, UNKNOWN_VEHICLE,
    UNSAFE_BLOCK, WARNING, ReservationManager, ReservationParams, footprint_tiles)

EAST = "south_to_west"     # eastbound, from the west arm
NORTH = "west_to_south"    # northbound, from the south arm
WEST = "north_to_east"     # westbound, from the east arm
CARS = ["a", "b", "c", "d"]


@pytest.fixture(scope="module")
def city():
    return load_map("minicity")


def manager(city, **params):
    return ReservationManager(city, "I0", ReservationParams(**params), known_vehicles=CARS)


# ---- geometry --------------------------------------------------------------------------------
def test_footprint_tiles_separating_axes_hand_checked():
    # axis-aligned rectangle, half extents 0.25 x 0.125 at the origin, tiles of half side 0.05
    tiles = np.array([[0.29, 0.0], [0.31, 0.0], [0.0, 0.17], [0.0, 0.18]])
    occ = footprint_tiles(np.zeros((1, 2)), np.zeros(1), 0.25, 0.125, tiles, 0.05)
    assert occ[0].tolist() == [True, False, True, False]
    # a 0.2 m square turned 45 deg is a diamond |x| + |y| <= 0.1414: the tile centred at
    # (0.15, 0.15) has its nearest corner at (0.1, 0.1), sum 0.2 -> outside although its bounding
    # boxes overlap; (0.12, 0.12) has the corner (0.07, 0.07), sum 0.14 -> inside
    tiles = np.array([[0.15, 0.15], [0.12, 0.12], [0.19, 0.0], [0.195, 0.0]])
    occ = footprint_tiles(np.zeros((1, 2)), np.array([math.pi / 4]), 0.1, 0.1, tiles, 0.05)
    assert occ[0].tolist() == [False, True, True, False]


def test_occupancy_timing_of_a_straight_crossing(city):
    rm = manager(city)
    # front at the stop line at t = 10 s, 0.5 m/s; with the 0.05 m buffer the footprint enters the
    # box 0.1 s earlier; the rear (+buffer) leaves after 2.2 + 0.5 + 0.05 m = 5.5 s
    slots, mask = rm.occupancy(EAST, "straight", 10.0, 0.5)
    t_from, t_until = slots[0] * 0.1, (slots[-1] + 1) * 0.1
    assert 9.7 <= t_from <= 9.9
    assert 15.5 <= t_until <= 15.7
    # the footprint centre is at x = 0.18 when it has travelled 1.28 + 0.25 m: t = 13.06 s
    d = rm.request("a", EAST, "straight", 10.0, 0.5, now=5.0)
    assert d.granted
    assert rm.occupant(0.18, -0.18, 13.06) == "a"
    assert rm.occupant(0.18, -0.18, 11.0) is None           # the car is still west of x = -0.3
    assert rm.occupant(0.18, +0.18, 13.06) is None          # the other half of the road is free
    assert rm.occupant(-0.5, -0.18, d.reservation.valid_until + 0.05) is None


# ---- conflicts -------------------------------------------------------------------------------
def test_crossing_paths_same_time_second_rejected_fcfs(city):
    rm = manager(city)
    first = rm.request("a", EAST, "straight", 10.0, 0.5, now=5.0)
    second = rm.request("b", NORTH, "straight", 10.0, 0.5)
    assert first.granted and not second.granted
    assert second.reason == CONFLICT and second.conflicts_with == ("a",)
    assert rm.grant_of("b") is None and rm.grant_of("a") is first.reservation


def test_same_paths_well_separated_times_both_granted(city):
    rm = manager(city)
    assert rm.request("a", EAST, "straight", 10.0, 0.5, now=5.0).granted
    assert rm.request("b", NORTH, "straight", 25.0, 0.5).granted   # a left the box at ~15.6 s
    assert rm.request("c", EAST, "straight", 40.0, 0.5).granted    # same lane, much later


def test_temporal_buffer_rejects_a_near_miss(city):
    # car following on one lane at 0.5 m/s: a tile is held for (0.6 m footprint + 0.1 m tile) / 0.5
    # = 1.4 s, plus at most ~0.3 s of sampling/slot rounding. 2.0 s behind is free without a
    # temporal buffer, a near miss with the 0.5 s buffer; 3.0 s behind is clear of both.
    no_buffer = manager(city, temporal_buffer_s=0.0)
    assert no_buffer.request("a", EAST, "straight", 10.0, 0.5, now=5.0).granted
    assert not no_buffer.request("b", EAST, "straight", 11.2, 0.5).granted   # footprints overlap
    assert no_buffer.request("b", EAST, "straight", 12.0, 0.5).granted

    rm = manager(city, temporal_buffer_s=0.5)
    assert rm.request("a", EAST, "straight", 10.0, 0.5, now=5.0).granted
    near = rm.request("b", EAST, "straight", 12.0, 0.5)
    assert not near.granted and near.reason == CONFLICT and near.conflicts_with == ("a",)
    assert rm.request("b", EAST, "straight", 13.0, 0.5).granted


def test_spatial_buffer_rejects_a_near_miss(city):
    # opposite straights at the same time: centre lines 0.36 m apart, cars 0.25 m wide.
    # buffer 0.05: footprints span y in [-0.355, -0.005] and [0.005, 0.355], separated by the tile
    # boundary y = 0 -> both granted. buffer 0.08: they reach +-0.025 into the other tile row.
    rm = manager(city, spatial_buffer_m=0.05)
    assert rm.request("a", EAST, "straight", 10.0, 0.5, now=5.0).granted
    assert rm.request("b", WEST, "straight", 10.0, 0.5).granted
    rm = manager(city, spatial_buffer_m=0.08)
    assert rm.request("a", EAST, "straight", 10.0, 0.5, now=5.0).granted
    d = rm.request("b", WEST, "straight", 10.0, 0.5)
    assert not d.granted and d.conflicts_with == ("a",)


def test_new_grant_replaces_the_vehicles_previous_one(city):
    rm = manager(city)
    old = rm.request("a", EAST, "straight", 10.0, 0.5, now=5.0).reservation
    new = rm.request("a", EAST, "straight", 11.0, 0.5)          # overlaps only its own old grant
    assert new.granted and old.id not in rm.reservations
    assert rm.request("b", NORTH, "straight", 10.0, 0.5).reason == CONFLICT   # a's new cells hold


# ---- release and expiry ----------------------------------------------------------------------
def test_release_frees_the_tiles(city):
    rm = manager(city)
    res = rm.request("a", EAST, "straight", 10.0, 0.5, now=5.0).reservation
    assert not rm.request("b", NORTH, "straight", 10.0, 0.5).granted
    assert [r.id for r in rm.release("a")] == [res.id]
    assert rm.occupant(0.18, -0.18, 13.06) is None
    b = rm.request("b", NORTH, "straight", 10.0, 0.5)
    assert b.granted
    assert [r.vehicle_id for r in rm.release(b.reservation.id)] == ["b"]   # by reservation id
    assert rm.release("b") == [] and rm.reservations == {}


def test_expiry_after_valid_until_plus_margin(city):
    rm = manager(city, expiry_margin_s=2.0)
    res = rm.request("a", EAST, "straight", 10.0, 0.5, now=5.0).reservation
    assert rm.signal_state(12.0)[EAST].state == GREEN
    assert rm.tick(res.valid_until + 1.9) == []
    assert rm.grant_of("a") is res
    expired = rm.tick(res.valid_until + 2.1)
    assert [r.id for r in expired] == [res.id]
    assert rm.grant_of("a") is None and rm.reservations == {}


def test_a_vanished_car_stops_blocking_after_its_grant_ends(city):
    rm = manager(city)
    res = rm.request("a", EAST, "straight", 10.0, 0.5, now=5.0).reservation
    # b may not enter while a's (never released) grant is live ...
    assert not rm.request("b", NORTH, "straight", 12.0, 0.5, now=11.0).granted
    # ... but once it is over (plus the temporal buffer) b gets through, without a release
    rm.tick(res.valid_until + 3.0)
    assert rm.request("b", NORTH, "straight", res.valid_until + 3.5, 0.5).granted


# ---- admission -------------------------------------------------------------------------------
def test_unknown_vehicle_rejected_until_registered(city):
    rm = manager(city)
    d = rm.request("stranger", EAST, "straight", 10.0, 0.5, now=5.0)
    assert not d.granted and d.reason == UNKNOWN_VEHICLE and "stranger" in d.detail
    rm.register_vehicle("stranger")
    assert rm.request("stranger", EAST, "straight", 10.0, 0.5).granted
    rm.unregister_vehicle("stranger")
    assert rm.reservations == {}


def test_invalid_requests_rejected_with_reason(city):
    rm = manager(city)
    rm.tick(100.0)
    for args in [("nowhere", "straight", 110.0, 0.5), (EAST, "u-turn", 110.0, 0.5),
                 (EAST, "straight", 110.0, 0.0), (EAST, "straight", 110.0, float("nan")),
                 (EAST, "straight", 90.0, 0.5)]:
        d = rm.request("a", *args)
        assert not d.granted and d.reason == INVALID_REQUEST, args
    d = rm.request("a", EAST, "straight", 100.0 + 80.0, 0.5)
    assert d.reason == BEYOND_HORIZON


# ---- unsafe vehicles -------------------------------------------------------------------------
def test_flagged_vehicle_gets_no_grant_and_blocks_crossing_paths(city):
    rm = manager(city, unsafe_horizon_s=10.0)
    rm.tick(20.0)
    inside = rm.request("c", WEST, "straight", 20.0, 0.5)        # c already entering the box
    future = rm.request("b", NORTH, "straight", 24.0, 0.5)       # b due later
    own = rm.request("a", EAST, "straight", 30.0, 0.5)           # a's own future grant
    assert inside.granted and future.granted and own.granted
    revoked = rm.flag_unsafe("a", EAST, 20.5)
    assert sorted(r.vehicle_id for r in revoked) == ["a", "b"]
    assert rm.grant_of("c") is inside.reservation                 # already in the box: keeps it

    d = rm.request("a", EAST, "straight", 22.0, 0.5)
    assert not d.granted and d.reason == FLAGGED_UNSAFE
    for lane, turn in [(NORTH, "straight"), (NORTH, "left"), (WEST, "left"), ("east_to_north", "left")]:
        d = rm.request("b", lane, turn, 26.5, 0.5)                 # after c has left (~25.6 s)
        assert not d.granted and d.reason == UNSAFE_BLOCK and d.conflicts_with == ("a",), (lane, turn)
    # after the horizon (20.5 + 10 s, + temporal buffer) the paths are free again
    assert rm.request("b", NORTH, "straight", 31.5, 0.5).granted
    rm.release("b")
    assert rm.clear_unsafe("a") and not rm.clear_unsafe("a")
    assert rm.request("b", NORTH, "straight", 26.5, 0.5).granted
    assert rm.request("a", EAST, "straight", 40.0, 0.5).granted


def test_unrefreshed_flag_expires_refreshed_one_extends(city):
    rm = manager(city, unsafe_horizon_s=5.0)
    rm.flag_unsafe("a", EAST, 10.0)
    rm.tick(14.0)
    rm.flag_unsafe("a", EAST, 14.0)                                # detector still sees it
    rm.tick(18.0)
    assert rm.flagged == {"a"} and rm.unsafe["a"].t_from == 10.0
    rm.tick(19.5)
    assert rm.flagged == set()


def test_flag_with_unknown_approach_is_an_error_and_none_blocks_the_whole_box(city):
    rm = manager(city)
    with pytest.raises(KeyError, match="no approach lane 'nowhere'"):
        rm.flag_unsafe("a", "nowhere", 1.0)
    rm.flag_unsafe("a", None, 1.0)
    for ap in rm.intersection.approaches:
        for turn in ap.turns:
            assert rm.request("b", ap.lane_id, turn, 3.0, 0.5).reason == UNSAFE_BLOCK


def test_closest_approach(city):
    rm = manager(city)
    assert rm.closest_approach(-1.6, -0.18) == EAST       # inside its entrance zone
    assert rm.closest_approach(-0.9, -0.15) == EAST       # in the box, nearest stop line
    assert rm.closest_approach(0.15, -0.9) == NORTH


# ---- signals ---------------------------------------------------------------------------------
def test_signal_state_green_red_warning(city):
    rm = manager(city)
    assert rm.request("a", EAST, "straight", 10.0, 0.5, now=5.0).granted
    assert not rm.request("b", NORTH, "straight", 10.0, 0.5).granted
    sig = rm.signal_state(6.0)
    assert set(sig) == {a.lane_id for a in rm.intersection.approaches}
    assert (sig[EAST].state, sig[EAST].head_vehicle) == (GREEN, "a")
    assert (sig[NORTH].state, sig[NORTH].head_vehicle) == (RED, "b")
    assert sig[WEST].state == RED and sig[WEST].head_vehicle is None
    np.testing.assert_allclose(sig[EAST].stop_line.mean(axis=0), [-1.1, -0.18], atol=1e-9)
    # the node may say who is at the head of each lane
    assert rm.signal_state(6.0, head_vehicles={EAST: "b"})[EAST].state == RED
    rm.flag_unsafe("d", WEST, 6.0)
    assert {s.state for s in rm.signal_state(6.0).values()} == {WARNING}
    rm.release("a")
    assert rm.signal_state(6.0)[EAST].head_vehicle is None


def test_params_from_yaml_and_bad_values(tmp_path):
    from intersection_manager.intersection_step import load_reservation_params

    p = load_reservation_params()
    assert p.tile_size_m == 0.1 and p.temporal_buffer_s == 0.5
    bad = tmp_path / "r.yaml"
    bad.write_text("tile_size_m: -1\n")
    with pytest.raises(ValueError, match=r"r.yaml.*tile_size_m"):
        load_reservation_params(bad)
    bad.write_text("tile_sise_m: 0.1\n")
    with pytest.raises(ValueError, match=r"r.yaml.*unknown key.*tile_sise_m"):
        load_reservation_params(bad)
    with pytest.raises(KeyError, match="no intersection 'I9'"):
        ReservationManager(load_map("minicity"), "I9")
