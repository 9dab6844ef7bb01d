"""Intersection computer: online detector tick time for 1/10/100/200 vehicles on ONE core, pose
push cost, and reservation request time.

The detector is FailureNet-LSTM (and FailureNet-CfC if ncps is installed) from
intersection_manager.models with untrained weights (timing does not depend on the weights), or
a stub if torch/models are not importable. A tick = gather every vehicle's window, one batched
predict_proba, build the estimates; each timed tick follows 0.5 s of new poses, as deployed. Run: PYTHONPATH=... python bench/bench_detector.py
"""
from __future__ import annotations

import time

import numpy as np

from intersection_manager.online import OnlineDetector
from minicity_common.map import load_map

L, RATE = 20, 2.0
VEHICLES = (1, 10, 100, 200)
TICK_REPEATS = 60
PUSHES = 100_000


class _StubDetector:
    name, L, rate_hz, threshold = "stub", L, RATE, 0.5

    def predict_proba(self, X):
        return np.full(len(X), 0.1)


def _detectors() -> list:
    try:
        import torch

        from intersection_manager.checkpoint import NetworkDetector
        from intersection_manager.models import build_model
        from intersection_manager.preprocessing import Preprocessor
    except ImportError:
        return [_StubDetector()]
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    pre = Preprocessor("sequence", L, RATE).fit(rng.normal(size=(256, L, 3)))
    out = []
    from intersection_manager.checkpoint import load_detector
    for kind in ("lstm", "cfc"):
        try:   # the shipped model with its real preprocessing (lane frame on the HD map)
            out.append(load_detector(kind))
            continue
        except (OSError, ValueError):
            pass
        torch.manual_seed(0)
        try:
            out.append(NetworkDetector(build_model(kind, L), pre, kind))
        except ImportError:       # ncps missing: CfC skipped
            continue
    return out


_CITY = load_map("minicity")
_ROADS = sorted(lid for lid, lane in _CITY.lanes.items() if lane.kind == "road")


def _pose(i: int, t: float) -> tuple:
    """Vehicle i at 0.3 m/s along a road lane of the map, weaving +-3 cm (so the lane-frame
    features are those of real driving, not of poses far off every lane)."""
    lane = _CITY.lanes[_ROADS[i % len(_ROADS)]]
    s = (0.3 * t + 0.53 * i) % lane.length
    return _CITY.pose_at(lane.id, s, 0.03 * np.sin(0.8 * t + i))


def _filled(detector, n: int) -> tuple[OnlineDetector, float]:
    """An OnlineDetector with n vehicles that all have full windows; returns it and the time."""
    det = OnlineDetector(detector, L, RATE, max_gap_s=0.5)
    t = np.round(np.arange(0.05, 10.5 + 1e-9, 0.05), 6)
    for i in range(n):
        for tk in t:
            det.push(f"car{i}", float(tk), *_pose(i, float(tk)))
    return det, float(t[-1])


def _tick_times_ms(det: OnlineDetector, t: float, n: int) -> np.ndarray:
    """Tick times as deployed: between two ticks every vehicle gets 0.5 s of new 20 Hz poses
    (one new 2 Hz sample), pushed outside the timed region."""
    assert len(det.tick(t)) == n   # warm-up call, and check everyone is ready
    times = np.empty(TICK_REPEATS)
    for k in range(TICK_REPEATS):
        for tk in np.round(t + np.arange(1, 11) * 0.05, 6):
            for i in range(n):
                det.push(f"car{i}", float(tk), *_pose(i, float(tk)))
        t = float(np.round(t + 0.5, 6))
        t0 = time.perf_counter()
        estimates = det.tick(t)
        times[k] = time.perf_counter() - t0
        assert len(estimates) == n
    return 1000 * times


def _push_us() -> float:
    det = OnlineDetector(_StubDetector(), L, RATE, max_gap_s=0.5)
    n_vehicles = 200
    ids = [f"car{i}" for i in range(n_vehicles)]
    steps = PUSHES // n_vehicles
    t0 = time.perf_counter()
    for k in range(steps):
        t = 0.01 * (k + 1)                     # 100 Hz mocap
        for i, vid in enumerate(ids):
            det.push(vid, t, 0.3 * t, 0.01 * i, 0.0)
    return 1e6 * (time.perf_counter() - t0) / (steps * n_vehicles)


def _request_us() -> float:
    from minicity_common.map import load_map
    from intersection_manager.reservations import ReservationManager

    city = load_map("minicity")
    cars = [f"car{i}" for i in range(20)]
    rm = ReservationManager(city, "I0", known_vehicles=cars)
    paths = [(a.lane_id, turn) for a in rm.intersection.approaches for turn in a.turns]
    rng = np.random.default_rng(0)
    rm.tick(0.0)
    times = []
    for k in range(1000):
        lane, turn = paths[rng.integers(len(paths))]
        t0 = time.perf_counter()
        rm.request(cars[k % len(cars)], lane, turn, float(rng.uniform(1.0, 40.0)),
                   float(rng.uniform(0.2, 0.6)))
        times.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(times))


def bench() -> list[dict]:
    rows = []
    for detector in _detectors():
        label = f"detector/{detector.name}"
        for n in VEHICLES:
            det, t = _filled(detector, n)
            ms = _tick_times_ms(det, t, n)
            target = "< 10" if n == 200 else ""
            rows.append({"benchmark": label, "metric": f"tick {n} vehicles p50 (1 thread)",
                         "value": float(np.median(ms)), "unit": "ms", "target": target})
            rows.append({"benchmark": label, "metric": f"tick {n} vehicles p99 (1 thread)",
                         "value": float(np.percentile(ms, 99)), "unit": "ms", "target": target})
            # the minimum shows the cost without interference from other processes on the machine
            rows.append({"benchmark": label, "metric": f"tick {n} vehicles min (1 thread)",
                         "value": float(np.min(ms)), "unit": "ms", "target": ""})
    rows.append({"benchmark": "detector/push", "metric": "push per raw pose (200 vehicles, 100 Hz)",
                 "value": _push_us(), "unit": "us", "target": ""})
    rows.append({"benchmark": "reservations", "metric": "request (random path/arrival) p50",
                 "value": _request_us(), "unit": "us", "target": "< 1000"})
    return rows


if __name__ == "__main__":
    for r in bench():
        print(f"{r['benchmark']:28s} {r['metric']:44s} {r['value']:10.3f} {r['unit']:3s} {r['target']}")
