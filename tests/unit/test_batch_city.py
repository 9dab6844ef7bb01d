"""Headless batch city: warnings reach the car in the entrance zone, the warned car stops before the
stop line, reservations are requested/granted/released in a nominal crossing."""
import math

import numpy as np
import pytest

from minicity_experiments.batch_city import (BatchCity, CrossingScenario, distance_before_stop_line,
                                             footprint_distance, front_bumper)

SHORT = CrossingScenario(time_to_box_s=(8.0, 9.0), offset_range_s=(0.0, 1.0))
STUB_L = 4   # 2 s of history at 2 Hz instead of 10 s: keeps the sessions short


class FlagOneCar:
    """Stub detector: probability 1.0 for the window whose newest pose is car ``name``'s, else 0.0."""

    L, rate_hz, name = STUB_L, 2.0, "stub"

    def __init__(self, name):
        self.target = name
        self.world = None
        self.calls = 0

    def predict_proba(self, X):
        self.calls += 1
        i = self.world.names.index(self.target)
        # mocap body pose of the car (0.165 m ahead of the rear axle): the nearest window end is it
        x, y, yaw = self.world.poses[i]
        body = np.array([x + 0.165 * math.cos(yaw), y + 0.165 * math.sin(yaw)])
        d = np.hypot(*(np.asarray(X)[:, -1, :2] - body).T)
        out = np.zeros(len(X))
        out[int(np.argmin(d))] = 1.0 if d.min() < 0.5 else 0.0
        return out


def _city(modes, detector, seed, **kw):
    city = BatchCity([("carA", modes[0]), ("carB", modes[1])], detector, seed=seed, scenario=SHORT,
                     detector_params={"L": STUB_L}, **kw)
    if detector is not None:
        detector.world = city.world
    return city


def test_footprint_distance_hand_checked():
    sq = np.array([[0, 0], [0.1, 0], [0.1, 0.1], [0, 0.1]], float)
    assert footprint_distance(sq, sq + [0.4, 0.0]) == pytest.approx(0.3)
    assert footprint_distance(sq, sq + [0.2, 0.2]) == pytest.approx(math.sqrt(2) * 0.1)
    assert footprint_distance(sq, sq + [0.05, 0.05]) == 0.0


@pytest.fixture(scope="module")
def warned_run():
    det = FlagOneCar("carB")
    city = _city(("nominal", "speeding"), det, seed=3)
    return city, city.run(30.0, stop_when="unsafe_passed", settle_s=1.0), det


def test_flagged_car_warns_nominal_car_in_entrance_zone(warned_run):
    city, res, det = warned_run
    assert det.calls > 0
    assert res.first_flag_t.get("carB") is not None and "carA" not in res.first_flag_t
    active = [w for w in res.warnings if w["active"]]
    assert active and {w["recipient"] for w in active} == {"carA"}
    assert all(w["flagged"] == ["carB"] for w in active)
    # every active warning went to a car that was inside an entrance zone at that time
    for w in active:
        k = int(np.argmin(np.abs(res.t - w["t"])))
        x, y, yaw = res.poses[k, 0]
        body = (x + 0.165 * math.cos(yaw), y + 0.165 * math.sin(yaw))
        assert city.map.entrance_zone_of(*body) is not None
    # the reservation manager refused the flagged car
    assert any(q["vehicle"] == "carB" and q["reason"] == "flagged_unsafe" for q in res.requests)
    assert not any(q["vehicle"] == "carB" and q["granted"] for q in res.requests)


def test_warned_car_stops_before_the_stop_line(warned_run):
    city, res, _ = warned_run
    a = res.index("carA")
    warned = res.warned[:, a]
    assert warned.sum() > 20                       # warned for over a second
    approach = res.scenario["approaches"][a]
    margins = np.array([distance_before_stop_line(city.map, approach, front_bumper(p, city.world.params))
                        for p in res.poses[warned, a]])
    assert margins.min() >= 0.0                    # front bumper never past the line while warned
    assert not res.in_box[warned, a].any()
    assert res.speeds[warned, a][-10:].max() < 0.02     # and it came to a stop
    assert res.safety_stop[warned, a][5:].all()      # through the mux's safety input
    # the failing car crossed meanwhile, and no collision happened
    assert res.passages["carB"] and res.passages["carB"][0][1] is not None
    assert not [e for e in res.events if e["kind"] == "collision"]


def test_warnings_off_delivers_nothing_but_detector_still_runs():
    det = FlagOneCar("carB")
    city = _city(("nominal", "speeding"), det, seed=3, warnings=False)
    res = city.run(8.0, stop_when=None)
    assert res.first_flag_t.get("carB") is not None
    assert res.warnings == [] and not res.warned.any()
    assert not city.manager.unsafe


@pytest.fixture(scope="module")
def nominal_run():
    city = _city(("nominal", "nominal"), None, seed=1)
    return city, city.run(45.0, stop_when="all_passed")


def test_nominal_crossing_reserves_and_releases_without_collision(nominal_run):
    city, res = nominal_run
    assert res.stopped_because == "all_passed"
    first = min(("carA", "carB"), key=lambda nm: res.passages[nm][0][0])
    second = "carB" if first == "carA" else "carA"
    grants = [q for q in res.requests if q["vehicle"] == first and q["granted"]]
    assert grants, f"{first} never got a grant"
    enter, exit_t = res.passages[first][0]
    assert grants[-1]["t"] < enter                  # admitted before entering the box
    rel = [r for r in res.releases if r["vehicle"] == first]
    assert rel and rel[0]["id"] == grants[-1]["id"] and rel[0]["freed"] == 1
    assert rel[0]["t"] >= exit_t - 0.5              # released when leaving
    # the crossing car's grant kept the other one out: its requests were refused for the conflict
    refused = [q for q in res.requests if q["vehicle"] == second and not q["granted"]]
    assert refused and all(q["reason"] == "conflict" for q in refused)
    assert not city.manager.reservations
    assert not [e for e in res.events if e["kind"] == "collision"]
    pair = res.min_distance.get("carA|carB")
    assert pair is None or pair["d"] > 0.0


def test_refused_car_waits_at_the_stop_line(nominal_run):
    city, res = nominal_run
    for name in ("carA", "carB"):
        enter = res.passages[name][0][0]
        grants = [q for q in res.requests if q["vehicle"] == name and q["granted"] and q["t"] <= enter]
        assert grants, f"{name} entered the box at {enter} s without a grant"


def test_same_seed_same_session():
    a = _city(("nominal", "periodic"), None, seed=5).run(6.0, stop_when=None)
    b = _city(("nominal", "periodic"), None, seed=5).run(6.0, stop_when=None)
    c = _city(("nominal", "periodic"), None, seed=6).run(6.0, stop_when=None)
    assert np.array_equal(a.poses, b.poses)
    assert a.scenario == b.scenario and a.scenario != c.scenario


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="unique"):
        BatchCity([("x", "nominal"), ("x", "nominal")], None)
    with pytest.raises(KeyError, match="I9"):
        BatchCity([("a", "nominal"), ("b", "nominal")], None, intersection_id="I9")
