"""Driving metrics of a car's ground-truth trajectory on the HD map (laps, turns, lane keeping).

Used by the closed-loop evaluations (``minicity drive-eval``, tests) on poses read from bags.
"""
from collections import Counter

import numpy as np


def intersection_passages(city_map, t, poses) -> list:
    """Each passage through an intersection box: dicts with t_enter, t_exit, intersection, turn.

    The turn is the turn lane the car was closest to (by position and heading) while inside.
    """
    t, poses = np.asarray(t, float), np.asarray(poses, float)
    inside = city_map.in_intersection_many(poses[:, :2])
    edges = np.flatnonzero(np.diff(inside.astype(np.int8)))
    starts = list(edges[inside[edges + 1]] + 1) if len(edges) else []
    if inside[0]:
        starts = [0] + starts
    passages = []
    for a in starts:
        b = a
        while b + 1 < len(inside) and inside[b + 1]:
            b += 1
        if b + 1 >= len(inside):      # still inside when the recording ends: not a full passage
            break
        votes = Counter()
        for k in range(a, b + 1, max(1, (b - a) // 10)):
            lane_id, _, _ = city_map.nearest_lane(poses[k, 0], poses[k, 1], heading=poses[k, 2])
            lane = city_map.lanes[lane_id]
            if lane.kind == "turn":
                votes[lane.turn] += 1
        passages.append({"t_enter": float(t[a]), "t_exit": float(t[b]),
                         "intersection": city_map.in_intersection(poses[a, 0], poses[a, 1]),
                         "turn": votes.most_common(1)[0][0] if votes else None})
    return passages


def lateral_offsets(city_map, poses, stride: int = 5) -> np.ndarray:
    """|d| (m) from the nearest lane centre (heading-aware) for poses outside intersection boxes."""
    poses = np.asarray(poses, float)[::stride]
    outside = ~city_map.in_intersection_many(poses[:, :2])
    return np.array([abs(city_map.nearest_lane(x, y, heading=yaw)[2]) for x, y, yaw in poses[outside]])


def drive_metrics(city_map, t, poses) -> dict:
    """Summary of one car's drive: passages and turns, lane keeping p50/p99, speed, road departures."""
    t, poses = np.asarray(t, float), np.asarray(poses, float)
    passages = intersection_passages(city_map, t, poses)
    d = lateral_offsets(city_map, poses)
    step = np.hypot(np.diff(poses[:, 0]), np.diff(poses[:, 1]))
    off_road = ~city_map.on_road_many(poses[:, :2])
    return {
        "duration_s": float(t[-1] - t[0]) if len(t) > 1 else 0.0,
        "distance_m": float(step.sum()),
        "mean_speed": float(step.sum() / (t[-1] - t[0])) if len(t) > 1 and t[-1] > t[0] else 0.0,
        "passages": len(passages),
        "turns": dict(Counter(p["turn"] for p in passages)),
        "lateral_offset_p50_m": float(np.percentile(d, 50)) if len(d) else float("nan"),
        "lateral_offset_p99_m": float(np.percentile(d, 99)) if len(d) else float("nan"),
        "off_road_fraction": float(off_road.mean()) if len(off_road) else 0.0,
    }
