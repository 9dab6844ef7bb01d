"""Simulated motion capture: noisy pose samples of every car at a fixed rate with short dropouts."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from minicity_common.params import load_params_yaml
from minicity_common.geometry import quaternion_from_yaw as yaw_to_quaternion, yaw_from_quaternion as quaternion_to_yaw

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"


@dataclass
class MocapParams:
    rate_hz: float = 100.0
    position_noise_std_m: float = 0.001
    yaw_noise_std_rad: float = 0.005
    dropout_rate_per_s: float = 0.05
    dropout_duration_s: tuple = (0.05, 0.3)
    body_offset_x_m: float = 0.165
    topic_template: str = "/vrpn_client_node/{car}/pose"
    frame_id: str = "world"

    def __post_init__(self):
        self.validate()

    def validate(self, source="MocapParams"):
        for name in ("rate_hz", "position_noise_std_m", "yaw_noise_std_rad", "dropout_rate_per_s",
                     "body_offset_x_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{source}: {name} must be a finite number, got {v!r}")
            if v < 0 and name != "body_offset_x_m":
                raise ValueError(f"{source}: {name} must be >= 0, got {v!r}")
            setattr(self, name, float(v))
        if self.rate_hz <= 0:
            raise ValueError(f"{source}: rate_hz must be > 0, got {self.rate_hz!r}")
        d = self.dropout_duration_s
        if (not isinstance(d, (list, tuple)) or len(d) != 2
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in d)
                or not 0 <= d[0] <= d[1]):
            raise ValueError(f"{source}: dropout_duration_s must be [min, max] s with 0 <= min <= max, "
                             f"got {d!r}")
        self.dropout_duration_s = (float(d[0]), float(d[1]))
        if "{car}" not in str(self.topic_template):
            raise ValueError(f"{source}: topic_template must contain {{car}}, got {self.topic_template!r}")

    @classmethod
    def from_yaml(cls, path=None) -> "MocapParams":
        return load_params_yaml(cls, path if path is not None else CONFIG_DIR / "mocap.yaml", "mocap params")

    def topic(self, car: str) -> str:
        return self.topic_template.format(car=car)


class Mocap:
    """Samples N cars' poses at rate_hz with noise and dropouts (seeded rng)."""

    def __init__(self, params: MocapParams | None = None, n_cars: int = 1, rng=None):
        self.params = params or MocapParams.from_yaml()
        self.n = int(n_cars)
        self.rng = rng if rng is not None else np.random.default_rng()
        self.period = 1.0 / self.params.rate_hz
        self.next_time = 0.0
        self.dropout_until = np.full(self.n, -np.inf)
        self._was_visible = np.ones(self.n, bool)
        self._noise_std = np.array([self.params.position_noise_std_m, self.params.position_noise_std_m,
                                    self.params.yaw_noise_std_rad])

    def body_poses(self, rear_axle_poses) -> np.ndarray:
        """[N,3] rigid-body poses from rear-axle poses [N,3] (x, y, yaw)."""
        p = np.asarray(rear_axle_poses, float)
        off = self.params.body_offset_x_m
        return np.column_stack([p[:, 0] + off * np.cos(p[:, 2]), p[:, 1] + off * np.sin(p[:, 2]),
                                p[:, 2]])

    def sample(self, t: float, rear_axle_poses):
        """One sample at time t: (visible bool[N], noisy body poses [N,3]); dropped cars are NaN."""
        p = self.params
        start = self.rng.random(self.n) < p.dropout_rate_per_s * self.period
        start &= self._was_visible
        start &= t >= self.dropout_until   # one sample visible between dropouts
        if np.count_nonzero(start):
            lo, hi = p.dropout_duration_s
            self.dropout_until[start] = t + self.rng.uniform(lo, hi, int(start.sum()))
        visible = t >= self.dropout_until
        self._was_visible = visible
        # body pose + noise, the same arithmetic as body_poses(...) + noise in fewer numpy calls
        rear = np.asarray(rear_axle_poses, float)
        yaw = rear[:, 2]
        poses = self.rng.standard_normal((self.n, 3))   # the same draws as normal(size=...)
        poses *= self._noise_std
        off = p.body_offset_x_m
        poses[:, 0] += rear[:, 0] + off * np.cos(yaw)
        poses[:, 1] += rear[:, 1] + off * np.sin(yaw)
        poses[:, 2] += yaw
        poses[:, 2] += np.pi
        poses[:, 2] %= 2 * np.pi
        poses[:, 2] -= np.pi
        if np.count_nonzero(visible) < self.n:
            poses[~visible] = np.nan
        return visible, poses

    def poll(self, t: float, rear_axle_poses):
        """Sample if a sample is due at time t (s): (stamp, visible, poses) or None.

        Samples fall on the grid k / rate_hz; call at least once per period (e.g. every world step).
        """
        if t + 1e-9 < self.next_time:
            return None
        stamp = self.next_time
        self.next_time += self.period
        if self.next_time <= t:                 # caller fell behind: skip to the grid point after t
            self.next_time = (math.floor(t / self.period + 1e-9) + 1) * self.period
        visible, poses = self.sample(stamp, rear_axle_poses)
        return stamp, visible, poses
