"""Simulated motion capture: noisy pose samples of every car at a fixed rate, with the artefacts of a
real optical system: short dropouts, longer marker occlusions (more in the map's occlusion zones),
single-frame outliers, short rigid-body identity swaps between nearby cars, and delivery latency.

:meth:`Mocap.poll` captures on the grid ``k / rate_hz`` and hands back the frames whose delivery time
(capture stamp + latency) has come; callers stamp poses with the capture stamp, as Motive/VRPN do.
"""
from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from minicity_common.params import load_params_yaml
from minicity_common.geometry import quaternion_from_yaw as yaw_to_quaternion, yaw_from_quaternion as quaternion_to_yaw

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"
_RANGES = ("dropout_duration_s", "occlusion_duration_s", "outlier_jump_m", "swap_duration_s", "latency_s")


@dataclass
class MocapParams:
    rate_hz: float = 100.0
    position_noise_std_m: float = 0.001
    yaw_noise_std_rad: float = 0.005
    dropout_rate_per_s: float = 0.05
    dropout_duration_s: tuple = (0.05, 0.3)
    occlusion_rate_per_s: float = 0.01
    occlusion_duration_s: tuple = (0.3, 2.0)
    outlier_rate_per_s: float = 0.01
    outlier_jump_m: tuple = (0.2, 1.0)
    swap_rate_per_s: float = 0.05
    swap_distance_m: float = 0.5
    swap_duration_s: tuple = (0.05, 0.3)
    latency_s: tuple = (0.005, 0.010)
    body_offset_x_m: float = 0.165
    topic_template: str = "/vrpn_client_node/{car}/pose"
    frame_id: str = "world"

    def __post_init__(self):
        self.validate()

    def validate(self, source="MocapParams"):
        for name in ("rate_hz", "position_noise_std_m", "yaw_noise_std_rad", "dropout_rate_per_s",
                     "occlusion_rate_per_s", "outlier_rate_per_s", "swap_rate_per_s", "swap_distance_m",
                     "body_offset_x_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{source}: {name} must be a finite number, got {v!r}")
            if v < 0 and name != "body_offset_x_m":
                raise ValueError(f"{source}: {name} must be >= 0, got {v!r}")
            setattr(self, name, float(v))
        if self.rate_hz <= 0:
            raise ValueError(f"{source}: rate_hz must be > 0, got {self.rate_hz!r}")
        for name in _RANGES:
            d = getattr(self, name)
            if (not isinstance(d, (list, tuple)) or len(d) != 2
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                               for x in d)
                    or not 0 <= d[0] <= d[1]):
                raise ValueError(f"{source}: {name} must be [min, max] with 0 <= min <= max, got {d!r}")
            setattr(self, name, (float(d[0]), float(d[1])))
        if "{car}" not in str(self.topic_template):
            raise ValueError(f"{source}: topic_template must contain {{car}}, got {self.topic_template!r}")

    @classmethod
    def from_yaml(cls, path=None) -> "MocapParams":
        return load_params_yaml(cls, path if path is not None else CONFIG_DIR / "mocap.yaml", "mocap params")

    def topic(self, car: str) -> str:
        return self.topic_template.format(car=car)


class MocapSample(NamedTuple):
    """One frame: capture grid time (the pose's stamp), delivery time, visible bool[N], poses [N,3]."""

    stamp: float
    delivery: float
    visible: np.ndarray
    poses: np.ndarray


class Mocap:
    """Samples N cars' poses at rate_hz with noise and artefacts (seeded rng).

    ``occlusion_zones``: objects with ``contains(xy [N,2]) -> bool[N]`` and ``rate_multiplier``
    (e.g. :attr:`minicity_common.map.CityMap.mocap_occlusion_zones`); a car's occlusion rate is
    multiplied by the largest multiplier of the zones its rigid body is in. ``counts`` counts the
    artefacts started (dropouts, occlusions, outliers, swaps: one per pair).
    """

    def __init__(self, params: MocapParams | None = None, n_cars: int = 1, rng=None, occlusion_zones=()):
        self.params = params or MocapParams.from_yaml()
        self.n = int(n_cars)
        self.rng = rng if rng is not None else np.random.default_rng()
        self.period = 1.0 / self.params.rate_hz
        self.next_time = 0.0
        self.dropout_until = np.full(self.n, -np.inf)
        self.occluded_until = np.full(self.n, -np.inf)
        self.swap_until = np.full(self.n, -np.inf)
        self.swap_partner = np.arange(self.n)
        self._identity = np.arange(self.n)
        self._was_visible = np.ones(self.n, bool)
        self._was_unoccluded = np.ones(self.n, bool)
        self._noise_std = np.array([self.params.position_noise_std_m, self.params.position_noise_std_m,
                                    self.params.yaw_noise_std_rad])
        self.occlusion_zones = list(occlusion_zones or ())
        for z in self.occlusion_zones:
            m = getattr(z, "rate_multiplier", None)
            if not callable(getattr(z, "contains", None)) or not isinstance(m, (int, float)) or not m >= 0:
                raise ValueError(f"Mocap: occlusion zone {z!r} needs contains(xy) and a rate_multiplier >= 0")
        self._max_multiplier = max([1.0] + [float(z.rate_multiplier) for z in self.occlusion_zones])
        self._pair_i, self._pair_j = np.triu_indices(self.n, 1)
        self._swapping = False
        self._pending: deque = deque()
        self._last_delivery = -np.inf
        self.counts: Counter = Counter()

    def body_poses(self, rear_axle_poses) -> np.ndarray:
        """[N,3] rigid-body poses from rear-axle poses [N,3] (x, y, yaw)."""
        p = np.asarray(rear_axle_poses, float)
        off = self.params.body_offset_x_m
        return np.column_stack([p[:, 0] + off * np.cos(p[:, 2]), p[:, 1] + off * np.sin(p[:, 2]),
                                p[:, 2]])

    def occlusion_rates(self, body_xy) -> np.ndarray:
        """Occlusion starts per second [M] of rigid bodies at positions [M,2]."""
        body_xy = np.asarray(body_xy, float).reshape(-1, 2)
        mult = np.ones(len(body_xy))
        for z in self.occlusion_zones:
            inside = np.asarray(z.contains(body_xy), bool)
            mult[inside] = np.maximum(mult[inside], float(z.rate_multiplier))
        return self.params.occlusion_rate_per_s * mult

    def sample(self, t: float, rear_axle_poses):
        """One sample at time t: (visible bool[N], noisy body poses [N,3]); hidden cars are NaN.

        Rows are what the system reports under each car's name: during a swap, the partner's pose.
        """
        p = self.params
        start = self.rng.random(self.n) < p.dropout_rate_per_s * self.period
        visible = t >= self.dropout_until
        start &= self._was_visible
        start &= visible                   # one sample visible between dropouts
        k = int(np.count_nonzero(start))  # (count_nonzero: a cheaper any() on bool[N])
        if k:
            lo, hi = p.dropout_duration_s
            self.dropout_until[start] = t + self.rng.uniform(lo, hi, k)
            self.counts["dropouts"] += k
            visible = t >= self.dropout_until
        self._was_visible = visible
        # body pose + noise, the same arithmetic as body_poses(...) + noise in fewer numpy calls
        rear = np.asarray(rear_axle_poses, float)
        yaw = rear[:, 2]
        poses = self.rng.standard_normal((self.n, 3))   # the same draws as normal(size=...)
        poses *= self._noise_std
        off = p.body_offset_x_m
        body_x = rear[:, 0] + off * np.cos(yaw)
        body_y = rear[:, 1] + off * np.sin(yaw)
        poses[:, 0] += body_x
        poses[:, 1] += body_y
        poses[:, 2] += yaw
        poses[:, 2] += np.pi
        poses[:, 2] %= 2 * np.pi
        poses[:, 2] -= np.pi
        # the new artefacts draw from the rng only when enabled: all off, the stream is as before
        if p.occlusion_rate_per_s > 0:
            u = self.rng.random(self.n)
            # the zones are looked at only for a draw below the highest rate (rarely: cheap per frame)
            start = u < p.occlusion_rate_per_s * self._max_multiplier * self.period
            unoccluded = t >= self.occluded_until
            start &= self._was_unoccluded
            start &= unoccluded            # seen once between occlusions
            if np.count_nonzero(start):
                k = start.nonzero()[0]
                start[k] = u[k] < self.occlusion_rates(np.column_stack([body_x[k], body_y[k]])) * self.period
                n_start = int(np.count_nonzero(start))
                if n_start:
                    lo, hi = p.occlusion_duration_s
                    self.occluded_until[start] = t + self.rng.uniform(lo, hi, n_start)
                    self.counts["occlusions"] += n_start
                    unoccluded = t >= self.occluded_until
            self._was_unoccluded = unoccluded
            visible = visible & unoccluded
        if p.outlier_rate_per_s > 0:
            hit = (self.rng.random(self.n) < p.outlier_rate_per_s * self.period).nonzero()[0]
            if len(hit):
                jump = self.rng.uniform(*p.outlier_jump_m, len(hit))
                angle = self.rng.uniform(-np.pi, np.pi, len(hit))
                poses[hit, 0] += jump * np.cos(angle)
                poses[hit, 1] += jump * np.sin(angle)
                self.counts["outliers"] += len(hit)
        if np.count_nonzero(visible) < self.n:
            poses[~visible] = np.nan
        if p.swap_rate_per_s > 0 and self.n > 1:
            visible, poses = self._swap(t, body_x, body_y, visible, poses)
        return visible, poses

    def _swap(self, t, body_x, body_y, visible, poses):
        """Each pair of cars within swap_distance_m starts a swap at swap_rate_per_s, unless one of
        them is swapping (or ended a swap this frame). One draw per pair per frame: the distance is
        computed only for the rare pair whose draw fires."""
        p = self.params
        busy = set()
        changed = self._swapping
        if self._swapping:
            ended = ((self.swap_until <= t) & (self.swap_partner != self._identity)).nonzero()[0]
            busy.update(ended.tolist())              # one frame right between two swaps
            self.swap_partner[ended] = ended
        go = (self.rng.random(len(self._pair_i)) < p.swap_rate_per_s * self.period).nonzero()[0]
        if len(go):
            for a, b in zip(self._pair_i[go].tolist(), self._pair_j[go].tolist()):
                if (a in busy or b in busy or self.swap_partner[a] != a or self.swap_partner[b] != b
                        or math.hypot(body_x[a] - body_x[b], body_y[a] - body_y[b]) > p.swap_distance_m):
                    continue
                self.swap_partner[a], self.swap_partner[b] = b, a
                self.swap_until[a] = self.swap_until[b] = t + self.rng.uniform(*p.swap_duration_s)
                self.counts["swaps"] += 1
                changed = True
        perm = self.swap_partner
        if changed:
            self._swapping = bool(np.count_nonzero(perm != self._identity))
        if self._swapping:
            visible, poses = visible[perm], poses[perm]
        return visible, poses

    def poll(self, t: float, rear_axle_poses) -> list:
        """Capture the frame due at time t (s), if any; return the frames delivered by t, oldest first.

        Frames are captured on the grid k / rate_hz from the poses given (call at least once per
        period, e.g. every world step; grid points missed by a late call are skipped) and delivered
        latency_s later, in capture order: a list of :class:`MocapSample` (empty when none is
        delivered). Stamp poses with ``sample.stamp``.
        """
        if t + 1e-9 >= self.next_time:
            stamp = self.next_time
            if stamp + self.period <= t + 1e-9:     # caller fell behind: the frame of the grid point at t
                stamp = math.floor(t / self.period + 1e-9) * self.period
            self.next_time = stamp + self.period
            visible, poses = self.sample(stamp, rear_axle_poses)
            lo, hi = self.params.latency_s
            latency = lo if hi == lo else float(self.rng.uniform(lo, hi))
            delivery = max(stamp + latency, self._last_delivery)    # a frame never overtakes another
            self._last_delivery = delivery
            self._pending.append(MocapSample(stamp, delivery, visible, poses))
        out = []
        while self._pending and self._pending[0].delivery <= t + 1e-9:
            out.append(self._pending.popleft())
        return out
