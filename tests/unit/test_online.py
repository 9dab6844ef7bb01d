"""Online detector core: per-vehicle buffering, one batched inference per tick, warnings.

Poses are streamed as the mocap would (20-100 Hz); windows are L = 20 poses at 2 Hz, so a vehicle
whose first pose is at t = 0.01 s has its 20th grid sample at t = 10.0 s (grid 0.5, 1.0, ..., 10.0).
The stub detector says "unsafe" (0.9) when the newest pose of a window has y > 50 m, else 0.1:
test cars that should be flagged drive along y = 100.
"""
import math

import numpy as np
import pytest

from minicity_common.map import load_map
from intersection_manager.online import OnlineDetector, OnlineDetectorParams, WarningMessage
from intersection_manager.windows import resample, sliding_windows

L, RATE = 20, 2.0


class StubDetector:
    name = "stub"
    L = 20
    rate_hz = 2.0
    threshold = 0.5

    def __init__(self):
        self.batch_sizes = []

    def predict_proba(self, X):
        X = np.asarray(X)
        assert X.ndim == 3 and X.shape[1:] == (self.L, 3) and np.isfinite(X).all()
        self.batch_sizes.append(len(X))
        return np.where(X[:, -1, 1] > 50.0, 0.9, 0.1)


@pytest.fixture(scope="module")
def city():
    return load_map("minicity")


def drive(det, vid, t0, t1, hz=20.0, y=0.0, speed=0.3):
    """Push a straight drive along +x from time t0 to t1 (inclusive) at hz."""
    for t in np.round(np.arange(t0, t1 + 1e-9, 1.0 / hz), 9):
        det.push(vid, float(t), speed * float(t), y, 0.0)


def run(det, t_start, t_end, feeds, hz=20.0):
    """Alternate pushing each vehicle's poses and ticking at 2 Hz; returns {tick t: estimates}."""
    out = {}
    t_tick = t_start
    while t_tick <= t_end + 1e-9:
        for vid, y in feeds.items():
            drive(det, vid, t_tick - 0.5 + 1.0 / hz, t_tick, hz, y)
        out[round(t_tick, 3)] = det.tick(t_tick)
        t_tick += 0.5
    return out


# ---- buffering -------------------------------------------------------------------------------
def test_warm_up_nothing_until_L_poses_at_2hz():
    stub = StubDetector()
    det = OnlineDetector(stub, L, RATE, max_gap_s=0.5)
    for t in np.arange(0.01, 9.99, 0.01):                  # 100 Hz from 0.01 s to 9.99 s
        det.push("car1", float(t), 0.3 * t, 0.0, 0.0)
        if abs(t * 2 - round(t * 2)) < 1e-6:
            assert det.tick(float(t)) == []
    assert det.tick(9.99) == [] and stub.batch_sizes == []  # 19 samples: 0.5 ... 9.5
    det.push("car1", 10.0, 3.0, 0.0, 0.0)
    (est,) = det.tick(10.0)
    assert est.vehicle_id == "car1" and est.window_end_t == pytest.approx(10.0)
    assert est.window.shape == (L, 3) and est.probability == pytest.approx(0.1) and not est.unsafe
    np.testing.assert_allclose(est.window[:, 0], 0.3 * np.arange(0.5, 10.01, 0.5), atol=1e-9)


def test_dropout_resets_only_that_vehicle():
    stub = StubDetector()
    det = OnlineDetector(stub, L, RATE, max_gap_s=0.5)
    run(det, 0.5, 10.0, {"ok": 0.0, "drop": 0.0})
    assert {e.vehicle_id for e in det.tick(10.0)} == {"ok", "drop"}
    # "drop" is silent 10.0 -> 10.6 s (> max_gap_s), "ok" keeps streaming
    drive(det, "ok", 10.05, 10.6)
    drive(det, "drop", 10.6, 10.6)
    assert det.buffer("drop").gaps == 1
    est = run(det, 11.0, 20.5, {"ok": 0.0, "drop": 0.0})
    assert all([e.vehicle_id for e in est[t]] == ["ok"] for t in est if t < 20.5)
    # after the reset: first grid sample 11.0 s, the 20th at 20.5 s
    assert sorted(e.vehicle_id for e in est[20.5]) == ["drop", "ok"]
    assert det.buffer("ok").gaps == 0


def test_nan_out_of_order_and_garbage_dropped_and_counted_per_vehicle():
    stub = StubDetector()
    det = OnlineDetector(stub, L, RATE, max_gap_s=0.5)
    n_nan = 0
    for t in np.arange(0.05, 10.01, 0.05):
        t = round(float(t), 3)
        det.push("clean", t, 0.3 * t, 0.0, 0.0)
        det.push("noisy", t, 0.3 * t, 1.0, 0.0)
        if int(round(t * 20)) % 7 == 0:
            assert det.push("noisy", t + 0.01, float("nan"), 1.0, 0.0) is False
            n_nan += 1
        if int(round(t * 20)) % 11 == 0:
            assert det.push("noisy", t - 0.2, 0.0, 1.0, 0.0) is False       # out of order
    assert det.push("noisy", None, 0.0, 0.0, 0.0) is False                   # garbage
    stats = det.stats()
    assert stats["noisy"]["dropped"]["non_finite"] == n_nan and n_nan > 0
    assert stats["noisy"]["dropped"]["out_of_order"] == 18                   # t*20 = 11, 22, ..., 198
    assert stats["noisy"]["dropped"]["invalid"] == 1
    assert stats["clean"]["dropped"] == {}
    est = {e.vehicle_id: e for e in det.tick(10.0)}
    assert set(est) == {"clean", "noisy"}                  # the bad poses never cost a window
    np.testing.assert_allclose(est["noisy"].window[:, 0], est["clean"].window[:, 0])
    assert det.dropped_total()["non_finite"] == n_nan


def test_many_vehicles_one_batched_call_per_tick():
    stub = StubDetector()
    det = OnlineDetector(stub, L, RATE, max_gap_s=0.5)
    feeds = {f"car{i:03d}": (100.0 if i % 10 == 0 else i / 10.0) for i in range(200)}
    est = run(det, 0.5, 12.0, feeds, hz=10.0)
    ready_ticks = [t for t in est if t >= 10.0]
    assert all(est[t] == [] for t in est if t < 10.0)
    assert stub.batch_sizes == [200] * len(ready_ticks)    # one call per tick, all 200 vehicles
    last = {e.vehicle_id: e for e in est[12.0]}
    assert len(last) == 200
    assert {v for v, e in last.items() if e.unsafe} == {f"car{i:03d}" for i in range(0, 200, 10)}


def test_silent_vehicle_goes_stale_then_is_forgotten():
    stub = StubDetector()
    det = OnlineDetector(stub, L, RATE, max_gap_s=0.5, stale_s=1.0, forget_s=5.0)
    run(det, 0.5, 10.0, {"a": 0.0, "b": 0.0})
    drive(det, "a", 10.05, 11.0)
    assert {e.vehicle_id for e in det.tick(11.0)} == {"a", "b"}      # b silent for 1.0 s: still ok
    drive(det, "a", 11.05, 11.5)
    assert {e.vehicle_id for e in det.tick(11.5)} == {"a"}
    det.tick(15.1)
    assert det.vehicles == ["a"]                                      # b silent > 5 s: forgotten
    det.tick(20.6)
    assert det.vehicles == []


def test_parameter_mismatch_with_the_detector_is_refused():
    with pytest.raises(ValueError, match="expects L=20, configured L=10"):
        OnlineDetector(StubDetector(), 10, RATE)
    with pytest.raises(ValueError, match="expects 2.0 Hz"):
        OnlineDetector(StubDetector(), L, 5.0)
    det = OnlineDetector(StubDetector())                               # defaults from the detector
    assert (det.L, det.rate_hz, det.threshold) == (20, 2.0, 0.5)


def test_params_yaml_defaults_and_errors(tmp_path):
    from intersection_manager.intersection_step import load_detector_params

    p = load_detector_params()
    assert isinstance(p, OnlineDetectorParams)
    assert (p.L, p.rate_hz, p.threshold, p.intersection_id, p.map_name) == (20, 2.0, 0.5, "I1", "city")
    assert (p.bridge_gap_s, p.frame_id) == (1.0, "world")
    bad = tmp_path / "fd.yaml"
    bad.write_text("threshold: 1.5\n")
    with pytest.raises(ValueError, match=r"fd.yaml.*threshold"):
        load_detector_params(bad)
    bad.write_text("clear_after_tick: 3\n")
    with pytest.raises(ValueError, match=r"fd.yaml.*unknown key.*clear_after_tick"):
        load_detector_params(bad)


# ---- warnings --------------------------------------------------------------------------------
def positions_on(city):
    """(inside the west entrance zone, on the road outside every zone) of I0."""
    lane = city.lanes["south_to_west"]
    ent = city.intersections["I0"].entrance_length
    x_in, y_in, _ = city.pose_at("south_to_west", lane.length - 0.5)
    x_out, y_out, _ = city.pose_at("south_to_west", lane.length - ent - 0.5)
    assert city.entrance_zone_of(x_in, y_in) == ("I0", "south_to_west")
    assert city.entrance_zone_of(x_out, y_out) is None and city.on_road(x_out, y_out)
    return (x_in, y_in), (x_out, y_out)


def test_warnings_only_to_others_in_entrance_zones(city):
    det = OnlineDetector(StubDetector(), L, RATE, city_map=city, intersection_id="I0")
    inside, outside = positions_on(city)
    est = run(det, 0.5, 10.0, {"bad": 100.0, "good": 0.0})[10.0]
    assert {e.vehicle_id: e.unsafe for e in est} == {"bad": True, "good": False}
    positions = {"bad": inside, "good": outside, "waiting": inside, "far": (outside[0] - 3, outside[1])}
    w = det.warnings(est, positions)
    assert w == {"waiting": WarningMessage(True, ("bad",), (pytest.approx(0.9),))}
    # the flagged car itself never gets its own warning, even inside a zone
    assert "bad" not in w


def test_no_flag_no_warning_and_one_clear_message_after_the_flag_drops(city):
    det = OnlineDetector(StubDetector(), L, RATE, city_map=city, intersection_id="I0",
                         clear_after_ticks=3)
    inside, _ = positions_on(city)
    positions = {"car": inside, "waiting": inside}
    est = run(det, 0.5, 10.0, {"car": 0.0})[10.0]
    assert det.warnings(est, positions) == {}
    est = run(det, 10.5, 10.5, {"car": 100.0})[10.5]              # newest pose now says unsafe
    assert det.warnings(est, positions)["waiting"].active
    assert det.flagged == {"car": pytest.approx(0.9)}
    # two ticks below Z_bar: hysteresis keeps the warning; the third clears it, once
    for t, active in [(11.0, True), (11.5, True)]:
        est = run(det, t, t, {"car": 0.0})[t]
        assert det.warnings(est, positions)["waiting"].active is active
    est = run(det, 12.0, 12.0, {"car": 0.0})[12.0]
    assert det.warnings(est, positions) == {"waiting": WarningMessage(False)}
    est = run(det, 12.5, 12.5, {"car": 0.0})[12.5]
    assert det.warnings(est, positions) == {}
    assert det.flagged == {}


def test_warned_car_leaving_the_zone_gets_cleared_and_absent_flag_is_held(city):
    det = OnlineDetector(StubDetector(), L, RATE, city_map=city, intersection_id="I0",
                         absent_hold_ticks=2)
    inside, outside = positions_on(city)
    est = run(det, 0.5, 10.0, {"bad": 100.0})[10.0]
    assert det.warnings(est, {"w": inside})["w"].active
    assert det.warnings(est, {"w": outside}) == {"w": WarningMessage(False)}
    # the flagged car loses mocap: no estimates, its flag is held for absent_hold_ticks ticks
    assert det.warnings([], {"w": inside})["w"].active
    assert det.warnings([], {"w": inside})["w"].active
    assert det.warnings([], {"w": inside}) == {"w": WarningMessage(False)}


def test_default_positions_are_the_latest_mocap_poses(city):
    # threat_distance_m=0: warn whatever the flagged car's distance ("bad" drives far away at y=100)
    det = OnlineDetector(StubDetector(), L, RATE, city_map=city, intersection_id="I0", threat_distance_m=0.0)
    inside, _ = positions_on(city)
    est = run(det, 0.5, 10.0, {"bad": 100.0})[10.0]
    det.push("waiting", 10.2, inside[0], inside[1], 0.0)
    assert det.latest_poses()["waiting"] == (inside[0], inside[1], 0.0)
    assert det.warnings(est)["waiting"].active
    with pytest.raises(ValueError, match="city_map"):
        OnlineDetector(StubDetector()).warnings(est, {"w": inside})


# ---- the real detector, if present: online windows/probabilities == offline ------------------
def test_real_network_online_equals_offline_windows():
    torch = pytest.importorskip("torch")
    checkpoint = pytest.importorskip("intersection_manager.checkpoint")
    from intersection_manager.models import build_model
    from intersection_manager.preprocessing import Preprocessor

    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    pre = Preprocessor("sequence", L, RATE).fit(rng.normal(size=(64, L, 3)))
    network = checkpoint.NetworkDetector(build_model("lstm", L), pre, "lstm")
    det = OnlineDetector(network, max_gap_s=0.5)
    t = np.arange(0.013, 15.0, 0.01)
    streams = {f"car{i}": np.column_stack([0.3 * t * math.cos(i), 0.3 * t * math.sin(i) + i,
                                           np.full_like(t, i)]) for i in range(3)}
    for k, tk in enumerate(t):
        for vid, poses in streams.items():
            det.push(vid, float(tk), *poses[k])
    est = {e.vehicle_id: e for e in det.tick(float(t[-1]))}
    assert set(est) == set(streams)
    for vid, poses in streams.items():
        (seg,) = resample(t, poses, RATE, 0.5)
        offline = sliding_windows(seg[1], L)[-1]
        np.testing.assert_allclose(est[vid].window, offline, atol=1e-9)
        assert est[vid].window_end_t == pytest.approx(seg[0][-1])
        assert est[vid].probability == pytest.approx(float(network.predict_proba(offline[None])[0]), abs=1e-6)


class AlwaysUnsafe(StubDetector):
    def predict_proba(self, X):
        return np.ones(len(X))


def test_standing_still_neither_raises_nor_clears_a_flag():
    det = OnlineDetector(AlwaysUnsafe(), min_travel_m=0.5, hold_near_box_m=0.0)
    for t in np.round(np.arange(0.0, 15.0, 0.05), 9):      # parked far from any intersection
        det.push("parked", float(t), 50.0, 50.0, 0.0)
        det.push("moving", float(t), 50.0 + 0.3 * float(t), 60.0, 0.0)
        if abs(t * 2 - round(t * 2)) < 1e-9:
            det._update_flags(det.tick(float(t)))
    assert "moving" in det.flagged and "parked" not in det.flagged


def test_near_the_box_a_flag_is_held_not_cleared(city):
    class FallsNearBox(StubDetector):
        def predict_proba(self, X):   # unsafe far out, "safe" once the window ends near the box
            return np.where(np.hypot(X[:, -1, 0], X[:, -1, 1]) > 1.5, 0.9, 0.1)
    det = OnlineDetector(FallsNearBox(), city_map=city, clear_after_ticks=1, hold_near_box_m=0.5)
    approach = city.intersections["I0"].approaches[0]
    lane = city.lanes[approach.lane_id]
    held = 0
    for k, t in enumerate(np.round(np.arange(0.0, 45.0, 0.05), 9)):
        s = min(0.3 * float(t), lane.length - 0.05)
        x, y, yaw = city.pose_at(lane.id, s)
        det.push("car", float(t), x, y, yaw)
        if abs(t * 2 - round(t * 2)) < 1e-9:
            est = det.tick(float(t))
            det._update_flags(est)
            if est and est[0].probability < 0.5:
                assert city.near_intersection_many(np.array([[x, y]]), 0.5)[0]
                assert "car" in det.flagged          # held despite the "safe" estimate near the box
                held += 1
    assert held >= 3 and "car" in det.flagged


def test_warnings_only_while_the_flagged_car_is_near_the_intersection(city):
    det = OnlineDetector(StubDetector(), city_map=city, threat_distance_m=3.0)
    lane = city.lanes[city.intersections["I0"].approaches[0].lane_id]
    waiting = city.pose_at(lane.id, lane.length - 0.5)
    det._flags["failing"] = __import__("intersection_manager.online", fromlist=["_Flag"])._Flag(0.9)
    far = {"failing": (40.0, 40.0, 0.0), "waiting": waiting}
    other = city.lanes[city.intersections["I0"].approaches[1].lane_id]
    near = {"failing": city.pose_at(other.id, other.length - 1.0), "waiting": waiting}
    assert det.warnings([], far) == {}
    w = det.warnings([], near)
    assert w["waiting"].active and w["waiting"].flagged == ("failing",)
    assert det.warnings([], far)["waiting"].active is False           # cleared when the threat drives away


def test_a_flag_expires_after_standing_still_for_a_while():
    class UnsafeWhileMoving(StubDetector):
        def predict_proba(self, X):
            return np.where(np.hypot(*(X[:, -1, :2] - X[:, 0, :2]).T) > 0.5, 0.9, 0.1)

    def run(standing_clear_ticks, stopped_travel_m=0.1):
        det = OnlineDetector(UnsafeWhileMoving(), min_travel_m=0.5, hold_near_box_m=0.0,
                             standing_clear_ticks=standing_clear_ticks, stopped_travel_m=stopped_travel_m)
        history = []
        for t in np.round(np.arange(0.0, 60.0, 0.05), 9):   # drives 15 s, then waits (e.g. at a line)
            det.push("car", float(t), 50.0 + 0.3 * min(float(t), 15.0), 60.0, 0.0)
            if abs(t * 2 - round(t * 2)) < 1e-9:
                det._update_flags(det.tick(float(t)))
                history.append((float(t), "car" in det.flagged))
        return history

    expiring = run(20)
    assert any(f for t, f in expiring if t <= 15.0)            # flagged while driving
    cleared_at = min(t for t, f in expiring if t > 15.0 and not f)
    # standing is seen 2 s after stopping (< 0.1 m in the last 2 s), then 20 ticks = 10 s
    assert 26.0 <= cleared_at <= 28.5
    # with only the whole-window rule: ~8 s after stopping (< 0.5 m in 10 s), then 10 s
    late = min(t for t, f in run(20, stopped_travel_m=0.0) if t > 15.0 and not f)
    assert 30.0 <= late <= 36.0
    assert all(f for t, f in run(0) if t > 15.0)               # 0: held for ever


def test_the_configured_detector_drops_implausible_jumps_per_vehicle():
    from intersection_manager.intersection_step import load_detector_params

    params = load_detector_params()
    assert params.max_plausible_speed_mps == 3.0
    det = OnlineDetector.from_params(StubDetector(), params)
    for k in range(100):
        t = 0.01 * (k + 1)
        assert det.push("car1", t, 0.3 * t + (0.8 if k == 50 else 0.0), 0.0, 0.0) == (k != 50)   # an outlier
        assert det.push("car2", t, 0.3 * t, 5.0, 0.0)
    assert det.buffer("car1").dropped == {"implausible_jump": 1} and not det.buffer("car2").dropped
    assert det.push("car2", 3.0, 40.0, 5.0, 0.0)                # seen again far away after a 2 s gap: kept
    assert det.buffer("car2").gaps == 1
    # the constructor's own default keeps every pose (no gate), as before
    assert OnlineDetector(StubDetector()).track("car1").buffer.max_plausible_speed_mps == math.inf
