from types import SimpleNamespace

import pytest

from minicity_autonomy.intersection_client import ClientParams, IntersectionClient


def plan(dist, inside=None, turn="left", lane="south_to_west"):
    return SimpleNamespace(distance_to_stop_line=dist, intersection_id=inside, next_turn=turn, lane_id=lane)


def test_requests_near_the_line_retries_and_releases_after_the_box():
    c = IntersectionClient(ClientParams(request_distance=1.5, retry_period=0.5))
    assert c.step(0.0, plan(3.0), 0.3) is None                 # too far
    assert c.permission(0.0) is None                            # no manager heard yet: all-way stop
    req = c.step(1.0, plan(1.2), 0.3)
    assert req.entry_lane == "south_to_west" and req.turn == "left"
    assert req.arrival_time == pytest.approx(1.0 + 1.2 / 0.3)
    c.on_reply(req, granted=False)
    assert c.permission(1.0) is False                          # hold at the line
    assert c.step(1.2, plan(1.1), 0.3) is None                 # waits for the retry period
    req = c.step(1.6, plan(1.0), 0.3)
    c.on_reply(req, granted=True, reservation_id=7, valid_until=20.0)
    assert c.permission(1.6) is True and c.step(2.0, plan(0.8), 0.3) is None
    c.step(3.0, plan(0.0, inside="I0"), 0.3)
    assert c.to_release is None
    c.step(8.0, plan(30.0, inside=None, turn=None), 0.3)       # left the box
    assert c.to_release == 7 and c.grant is None


def test_expired_grant_is_dropped_and_asked_again():
    c = IntersectionClient()
    req = c.step(0.0, plan(1.0), 0.3)
    c.on_reply(req, True, 1, valid_until=2.0)
    assert c.step(2.5, plan(0.5), 0.3) is not None and c.permission(2.5) is False


def test_warning_stops_before_but_not_inside_the_box_and_times_out():
    c = IntersectionClient(ClientParams(warning_timeout=1.5))
    c.on_warning(10.0, True)
    assert c.safety_stop(10.5, plan(1.0))
    assert not c.safety_stop(10.5, plan(0.0, inside="I0"))     # never stop in the middle of the box
    assert not c.safety_stop(12.0, plan(1.0))                  # not refreshed: cleared
    c.on_warning(12.0, True)
    c.on_warning(12.2, False)
    assert not c.safety_stop(12.3, plan(1.0))
