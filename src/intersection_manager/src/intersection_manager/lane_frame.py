"""Lane-relative (Frenet) coordinates of observed poses on the HD map, fast enough for 200 cars.

For each pose the nearest lane-centreline sample with a compatible heading is found with a
KD-tree over every lane's samples (2 cm apart) in (x, y, w cos h, w sin h) space, so a lane of the
opposite direction at the same place is far away (w = ``HEADING_SCALE``); the pose is then described by its signed lateral
offset ``d`` from that centreline (m, + left) and its heading error (rad, wrapped). A car in
lane-shift failure shows d ~ s_bar / 2; a periodic-noise car, oscillating d and heading error;
both are invisible in a window's shape alone.

Projections are memoized (:class:`ProjectionMemo`): a pose appears in L consecutive windows, so
the online detector projects each vehicle's newest sample once instead of its whole window every
tick, and the dataset builder each pose once instead of L times.
"""
import functools
import threading

import numpy as np
from scipy.spatial import cKDTree

from minicity_common.map import load_map

HEADING_SCALE = 0.5       # m: a heading difference of 90 deg weighs like 0.7 m of distance
MEMO_CAPACITY = 1 << 14   # poses remembered (200 vehicles x L = 20 is 4,000)
_HASH = np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9], dtype=np.uint64)


class ProjectionMemo:
    """Exact memo of a pure per-pose function f(poses [M, 3]) -> values [M, K].

    Keys are the poses' exact float64 bits (a hit is verified bit for bit, so a hash collision
    can never return another pose's value). When full, the oldest half is forgotten.
    """

    def __init__(self, fn, n_values: int, capacity: int = MEMO_CAPACITY):
        self.fn, self.capacity = fn, int(capacity)
        self._keys = np.zeros(0, np.uint64)            # sorted hashes
        self._poses = np.zeros((0, 3))
        self._values = np.zeros((0, n_values))
        self._age = np.zeros(0, np.int64)               # insertion generation, for eviction
        self._generation = 0
        self._lock = threading.Lock()
        self.hits = self.misses = 0

    @staticmethod
    def _hash(poses: np.ndarray) -> np.ndarray:
        bits = np.ascontiguousarray(poses, np.float64).view(np.uint64).reshape(-1, 3)
        return np.bitwise_xor.reduce(bits * _HASH, axis=1)

    def __call__(self, poses) -> np.ndarray:
        poses = np.ascontiguousarray(poses, np.float64).reshape(-1, 3)
        h = self._hash(poses)
        with self._lock:
            idx = np.minimum(np.searchsorted(self._keys, h), max(len(self._keys) - 1, 0))
            hit = np.zeros(len(poses), bool)
            if len(self._keys):
                hit = (self._keys[idx] == h) & (self._poses[idx] == poses).all(axis=1)
            out = np.empty((len(poses), self._values.shape[1]))
            out[hit] = self._values[idx[hit]]
            miss = np.flatnonzero(~hit)
            self.hits += int(hit.sum())
            self.misses += len(miss)
            if len(miss):
                new_poses, inverse = np.unique(poses[miss], axis=0, return_inverse=True)
                new_values = np.asarray(self.fn(new_poses), float).reshape(len(new_poses), -1)
                out[miss] = new_values[inverse.reshape(-1)]
                self._insert(self._hash(new_poses), new_poses, new_values)
        return out

    def _insert(self, h, poses, values) -> None:
        # a hash already stored or shared within the batch (a collision) is simply not cached
        order = np.argsort(h, kind="stable")
        h, poses, values = h[order], poses[order], values[order]
        unique = np.ones(len(h), bool)
        unique[1:] = h[1:] != h[:-1]
        unique[:-1] &= h[:-1] != h[1:]
        pos = np.searchsorted(self._keys, h)
        stored = (pos < len(self._keys)) & (self._keys[np.minimum(pos, len(self._keys) - 1)] == h) \
            if len(self._keys) else np.zeros(len(h), bool)
        fresh = unique & ~stored
        if not fresh.any():
            return
        self._generation += 1
        pos = pos[fresh]
        self._keys = np.insert(self._keys, pos, h[fresh])
        self._poses = np.insert(self._poses, pos, poses[fresh], axis=0)
        self._values = np.insert(self._values, pos, values[fresh], axis=0)
        self._age = np.insert(self._age, pos, self._generation)
        if len(self._keys) > self.capacity:          # forget the oldest half (rare, amortized)
            keep = np.sort(np.argsort(self._age, kind="stable")[len(self._keys) - self.capacity // 2:])
            self._keys, self._poses = self._keys[keep], self._poses[keep]
            self._values, self._age = self._values[keep], self._age[keep]


class LaneFrame:
    def __init__(self, city_map):
        pts, headings = [], []
        for lane in city_map.lanes.values():
            pts.append(np.asarray(lane.centerline, float))
            headings.append(np.asarray(lane.headings, float))
        self.points = np.vstack(pts)
        self.headings = np.concatenate(headings)
        self.tree = cKDTree(self._embed(self.points, self.headings))
        self.map_name = city_map.name
        self.memo = ProjectionMemo(lambda poses: np.column_stack(self._project(poses[:, :2], poses[:, 2])), 2)

    @staticmethod
    def _embed(xy, yaw):
        return np.column_stack([xy, HEADING_SCALE * np.cos(yaw), HEADING_SCALE * np.sin(yaw)])

    def project(self, xy, yaw):
        """(d [M], heading_error [M]) of poses xy [M,2], yaw [M] (world frame); memoized."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        yaw = np.asarray(yaw, float).reshape(-1)
        values = self.memo(np.column_stack([xy, yaw]))
        return values[:, 0], values[:, 1]

    def _project(self, xy, yaw):
        _, j = self.tree.query(self._embed(xy, yaw))
        h = self.headings[j]
        rel = xy - self.points[j]
        d = -rel[:, 0] * np.sin(h) + rel[:, 1] * np.cos(h)
        return d, np.angle(np.exp(1j * (yaw - h)))


@functools.lru_cache(maxsize=4)
def lane_frame_for(map_name: str) -> LaneFrame:
    return LaneFrame(load_map(map_name))
