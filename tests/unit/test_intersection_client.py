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


def test_without_any_heartbeat_the_all_way_stop_applies_as_before():
    c = IntersectionClient()
    req = c.step(1.0, plan(1.0), 0.3)
    c.on_unavailable()
    assert req is not None and c.permission(100.0) is None and c.take_log() == []


def test_heartbeat_loss_holds_at_the_line_then_all_way_stop_once_gone_for_good():
    c = IntersectionClient(ClientParams(heartbeat_timeout=1.5, manager_gone_s=30.0))
    for t in (0.0, 0.5, 1.0):
        c.on_heartbeat(t, "reservations")
        c.on_heartbeat(t, "detector")
    req = c.step(1.0, plan(1.0), 0.3)
    c.on_reply(req, True, 3, valid_until=20.0)
    assert c.permission(2.0) is True
    c.on_heartbeat(2.0, "reservations")                # the detector fell silent at 1.0 s
    assert c.permission(2.4) is True                     # 1.4 s of silence: not yet
    assert c.permission(2.6) is False and c.grant is None  # lost: the grant is dropped, hold at the line
    assert c.step(3.0, plan(0.9), 0.3) is None           # nobody to ask while lost
    log = c.take_log()
    assert len(log) == 1 and "detector" in log[0] and "holding" in log[0]
    assert c.permission(30.9) is False                   # still within manager_gone_s of the loss
    assert c.permission(31.1) is None                    # gone for good: all-way stop
    assert "all-way-stop" in c.take_log()[0]


def test_a_restarted_detector_counts_only_once_ready_and_a_car_inside_drives_on():
    c = IntersectionClient(ClientParams(heartbeat_timeout=1.5))
    c.on_heartbeat(0.0, "detector")                      # sim clock not started: no evidence
    assert c.intersection_state(0.5) == "never_heard"
    c.on_heartbeat(0.1, "detector", ready=False)         # first start: warming up is fine
    c.on_heartbeat(0.1, "reservations")
    assert c.intersection_state(0.5) == "ok"
    c.on_heartbeat(0.5, "detector", ready=True)
    c.on_heartbeat(0.5, "reservations")
    assert c.intersection_state(2.1) == "lost"
    c.on_heartbeat(5.0, "detector", ready=False)         # respawned, windows refilling
    c.on_heartbeat(5.0, "reservations")
    assert c.intersection_state(5.1) == "lost" and c.permission(5.1) is False
    c.on_heartbeat(6.0, "detector", ready=True)
    c.on_heartbeat(6.0, "reservations")
    assert c.intersection_state(6.1) == "ok"
    assert "back" in c.take_log()[-1]
    c.on_heartbeat(6.5, "detector", ready=False)         # later, one car's window refills: no hold
    c.on_heartbeat(6.5, "reservations")
    assert c.intersection_state(6.6) == "ok"
    c.step(7.0, plan(0.0, inside="I0"), 0.3)
    assert not c.safety_stop(9.0, plan(0.0, inside="I0"))  # never stop inside the box


def test_a_warned_car_stays_stopped_when_the_intersection_is_lost():
    c = IntersectionClient(ClientParams(warning_timeout=1.5, heartbeat_timeout=1.5, manager_gone_s=30.0))
    c.on_heartbeat(10.0, "reservations")
    c.on_heartbeat(10.0, "detector")
    c.on_warning(10.0, True)
    assert c.safety_stop(11.0, plan(0.8))
    # the detector dies at 10.0 s: no refresh, no "cleared"; today the warning would time out at 11.5 s
    c.on_heartbeat(11.0, "reservations")
    c.on_heartbeat(12.0, "reservations")
    assert c.safety_stop(12.0, plan(0.8)) and c.safety_stop(25.0, plan(0.8))
    assert not c.safety_stop(41.0, plan(0.8))            # gone for good: the all-way stop takes over
    # a warning that had long timed out before a loss does not stop a car later
    d = IntersectionClient(ClientParams(warning_timeout=1.5, heartbeat_timeout=1.5))
    d.on_heartbeat(0.0, "reservations")
    d.on_warning(0.0, True)
    for t in range(1, 10):
        d.on_heartbeat(float(t), "reservations")
    assert not d.safety_stop(12.0, plan(0.8)) and d.intersection_state(12.0) == "lost"


def test_a_warning_does_not_lapse_before_a_dying_detector_is_declared_lost():
    c = IntersectionClient(ClientParams(warning_timeout=1.5, heartbeat_timeout=1.5))
    for t in (9.0, 9.5, 10.0):
        c.on_heartbeat(t, "reservations")
        c.on_heartbeat(t, "detector")
    c.on_warning(10.0, True)                              # the last warning ...
    c.on_heartbeat(10.4, "detector")                      # ... and the detector's last beat
    for t in (10.5, 11.0, 11.5):
        c.on_heartbeat(t, "reservations")
    assert c.safety_stop(11.7, plan(0.8))                 # warning timed out, detector not yet lost
    assert c.intersection_state(11.95) == "lost" and c.safety_stop(11.95, plan(0.8))
    # a detector that goes on beating without refreshing the warning: the "cleared" was lost
    d = IntersectionClient(ClientParams(warning_timeout=1.5, heartbeat_timeout=1.5))
    d.on_warning(10.0, True)
    for t in (10.0, 10.5, 11.0, 11.5, 12.0):
        d.on_heartbeat(t, "detector")
    assert not d.safety_stop(12.1, plan(0.8))


# ---- one computer per intersection (issue 15) ------------------------------------------------
def _light(colour, ttc, stamp):
    from minicity_common.traffic_light import ApproachLight
    return ApproachLight(colour, ttc, stamp)


def test_requests_and_releases_go_to_the_intersection_the_route_approaches():
    c = IntersectionClient(ClientParams(request_distance=1.5, retry_period=0.5))
    c.on_signal(1.0, "I1", "signal", {"a1": _light("red", 5.0, 1.0)})
    c.on_signal(1.0, "I2", "reservation", {})
    assert c.step(1.0, plan(1.0, lane="a1"), 0.3, "I1", "a1") is None      # under a light: nothing to ask
    assert c.permission(1.0) is None                                      # the light decides
    req = c.step(1.0, plan(1.0, lane="before_a2"), 0.3, "I2", "a2")
    assert req.intersection_id == "I2" and req.entry_lane == "a2"        # the approach lane, not the lane before
    c.on_reply(req, True, 7, valid_until=20.0)
    assert c.permission(1.0) is True and c.grant_intersection == "I2"
    c.step(2.0, plan(0.0, inside="I2"), 0.3, "I2")
    c.step(4.0, plan(30.0, inside=None), 0.3, "I1", "a1")                 # out of I2's box, on to I1
    assert (c.to_release, c.to_release_intersection) == (7, "I2") and c.grant is None
    # a grant of an intersection the route no longer approaches is released before entering
    d = IntersectionClient()
    req = d.step(0.0, plan(1.0), 0.3, "I2", "a2")
    d.on_reply(req, True, 3, valid_until=20.0)
    d.step(0.5, plan(1.0), 0.3, "I1", "a1")
    assert (d.to_release, d.to_release_intersection) == (3, "I2") and d.permission(0.5) is None


def test_heartbeats_are_tracked_per_intersection():
    c = IntersectionClient(ClientParams(heartbeat_timeout=1.5, manager_gone_s=30.0))
    for t in (1.0, 2.0, 3.0):
        c.on_signal(t, "I1", "reservation", {})
        c.on_heartbeat(t, "detector", True, "I1")
    for t in (1.0, 2.0, 3.0, 4.0, 5.0):                  # I2 keeps beating, I1 dies at 3.0 s
        c.on_signal(t, "I2", "reservation", {})
        c.on_heartbeat(t, "detector", True, "I2")
    c.step(5.0, plan(3.0), 0.3, "I2", "a2")
    assert c.intersection_state(5.0) == "ok" and c.intersection_state(5.0, "I1") == "lost"
    assert c.step(5.0, plan(1.0), 0.3, "I2", "a2") is not None           # I2 is asked
    assert c.step(5.0, plan(1.0), 0.3, "I1", "a1") is None and c.permission(5.0) is False   # I1 holds
    assert any(line.startswith("I1: no heartbeat") for line in c.take_log())
    c.on_warning(5.0, True, "I2")
    assert c.safety_stop(5.5, plan(1.0))
    # a warning is its intersection's: kept when that one is lost while another beats on
    e = IntersectionClient(ClientParams(warning_timeout=1.5, heartbeat_timeout=1.5))
    e.on_signal(10.0, "I1", "signal", {})
    e.on_heartbeat(10.0, "detector", True, "I1")
    e.on_warning(10.0, True, "I1")
    e.on_signal(10.0, "I2", "signal", {})
    assert e.safety_stop(11.0, plan(0.8))
    for t in (11.0, 12.0, 13.0):                          # I1's computer dies, I2 beats on
        e.on_signal(t, "I2", "signal", {})
    e.step(13.0, plan(0.8), 0.3, "I2", "a2")
    assert e.safety_stop(13.0, plan(0.8))                 # warned by I1 before its loss: stays stopped


def test_only_a_fresh_light_reaches_the_planner():
    p = ClientParams(heartbeat_timeout=1.5)
    c = IntersectionClient(p)
    assert c.light(1.0, "a1", "I1") is None                              # never heard
    c.on_signal(1.0, "I1", "signal", {"a1": _light("green", 4.0, 1.0), "b1": _light("red", 4.0, 1.0)})
    c.on_heartbeat(1.0, "detector", True, "I1")
    c.step(1.0, plan(2.0), 0.3, "I1", "a1")
    light = c.light(1.2, "a1")
    assert light.colour == "green" and light.time_to_change_at(1.2) == pytest.approx(3.8)
    assert c.light(1.2, "b1").colour == "red" and c.light(1.2, "zz") is None
    assert c.light(2.6, "a1") is None                                     # 1.6 s without signal_state: dead
    c.on_heartbeat(2.6, "detector", True, "I1")
    c.on_signal(2.6, "I1", "signal", {"a1": _light("green", 4.0, 0.5)})   # received now, stamped 2.1 s ago
    assert c.light(2.6, "a1") is None
    c.on_signal(3.0, "I1", "signal", {"a1": _light("yellow", 2.0, 3.0)})
    assert c.light(3.0, "a1").colour == "yellow"
    assert c.light(4.8, "a1") is None and c.intersection_state(4.8) == "lost"   # detector silent too
    c.on_signal(5.0, "I1", "reservation", {})
    c.on_heartbeat(5.0, "detector", True, "I1")
    assert c.light(5.0, "a1") is None                                     # reservations: no light
    with pytest.raises(ValueError, match="control"):
        c.on_signal(6.0, "I1", "roundabout", {})
