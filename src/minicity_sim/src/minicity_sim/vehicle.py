"""Vectorised kinematic bicycle model of N 1/10-scale cars with command delay and actuator lag.

State per car (arrays [N]): x, y (rear-axle centre, world, m), yaw (rad), speed (m/s), steer
(actual front-wheel angle, rad). Commands (steer, speed) pass a transport delay, then first-order
lags with rate limits, then the bicycle kinematics, integrated at ``integration_dt``.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from minicity_common.params import load_params_yaml

log = logging.getLogger(__name__)


def wrap(a):
    """Wrap angles to [-pi, pi)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"


@dataclass
class VehicleParams:
    wheelbase: float = 0.33
    max_steer: float = 0.42
    max_steer_rate: float = 3.2
    max_speed: float = 1.5
    max_reverse_speed: float = 0.5
    max_accel: float = 2.0
    max_decel: float = 3.0
    command_delay: float = 0.15
    speed_tau: float = 0.3
    steer_tau: float = 0.12
    integration_dt: float = 0.01
    length: float = 0.50
    width: float = 0.25
    rear_overhang: float = 0.085

    def __post_init__(self):
        self.validate()

    def validate(self, source="VehicleParams"):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{source}: {f.name} must be a finite number, got {v!r}")
            setattr(self, f.name, float(v))
            if f.name in ("command_delay", "rear_overhang", "max_reverse_speed"):
                if v < 0:
                    raise ValueError(f"{source}: {f.name} must be >= 0, got {v!r}")
            elif v <= 0:
                raise ValueError(f"{source}: {f.name} must be > 0, got {v!r}")
        if self.integration_dt > 0.01:
            raise ValueError(f"{source}: integration_dt must be <= 0.01 s (100 Hz), got "
                             f"{self.integration_dt}")

    @property
    def min_turn_radius(self) -> float:
        return self.wheelbase / math.tan(self.max_steer)

    @classmethod
    def from_yaml(cls, path=None) -> "VehicleParams":
        """Load params from a yaml (default config/vehicle.yaml); unknown keys are errors."""
        return load_params_yaml(cls, path if path is not None else CONFIG_DIR / "vehicle.yaml", "vehicle params")


class Fleet:
    """N cars stepped together. All state lives in numpy arrays of length N.

    ``x, y, yaw, speed, steer`` and the last accepted commands ``cmd_steer, cmd_speed`` are views
    into stacked arrays (so the inner loop runs few, larger numpy operations); assign to them
    in place (``fleet.speed[i] = 0``).
    """

    def __init__(self, params: VehicleParams | None = None, n: int = 1):
        self.params = params or VehicleParams.from_yaml()
        self.n = int(n)
        p = self.params
        self.delay_steps = int(round(p.command_delay / p.integration_dt))
        self._pose = np.zeros((3, n))          # x, y, yaw
        self._act = np.zeros((2, n))           # actual speed, steer
        self._cmd = np.zeros((2, n))           # last accepted (safe) command: speed, steer
        # ring buffer of commands, one slot per integration step of the delay
        self._buf = np.zeros((self.delay_steps + 1, 2, n))
        self._head = 0
        self.rejected = np.zeros(n, dtype=np.int64)   # count of rejected commands per car
        self._target_lo = np.array([[-p.max_reverse_speed], [-p.max_steer]])
        self._target_hi = np.array([[p.max_speed], [p.max_steer]])
        self._set_substep(p.integration_dt)

    def _set_substep(self, h):
        p = self.params
        self._h = h
        self._alpha = np.array([[1.0 - math.exp(-h / p.speed_tau)],
                                [1.0 - math.exp(-h / p.steer_tau)]])
        self._rate_lo = np.array([[-p.max_decel * h], [-p.max_steer_rate * h]])
        self._rate_hi = np.array([[p.max_accel * h], [p.max_steer_rate * h]])

    x = property(lambda self: self._pose[0])
    y = property(lambda self: self._pose[1])
    yaw = property(lambda self: self._pose[2])
    speed = property(lambda self: self._act[0])
    steer = property(lambda self: self._act[1])
    cmd_speed = property(lambda self: self._cmd[0])
    cmd_steer = property(lambda self: self._cmd[1])

    # ---- state --------------------------------------------------------------------------------
    def reset(self, x, y, yaw, speed=0.0, idx=None):
        """Place cars (all, or those in idx) at a pose and speed; clears their command history."""
        idx = slice(None) if idx is None else np.atleast_1d(idx)
        self._pose[0, idx], self._pose[1, idx] = x, y
        self._pose[2, idx] = wrap(np.asarray(yaw, float))
        self._act[0, idx], self._act[1, idx] = speed, 0.0
        self._cmd[0, idx], self._cmd[1, idx] = speed, 0.0
        self._buf[:, 0, idx] = np.asarray(speed, float)
        self._buf[:, 1, idx] = 0.0

    @property
    def state(self) -> np.ndarray:
        """[N,5] columns x, y, yaw, speed, steer."""
        return np.concatenate((self._pose, self._act)).T.copy()

    @property
    def poses(self) -> np.ndarray:
        """[N,3] columns x, y, yaw."""
        return self._pose.T.copy()

    # ---- commands -----------------------------------------------------------------------------
    def set_commands(self, steer, speed, idx=None) -> np.ndarray:
        """Set (steer rad, speed m/s) commands for all cars (or idx). Returns bool accepted mask.

        Non-finite commands are rejected and logged; the car keeps its last safe command.
        """
        idx = np.arange(self.n) if idx is None else np.atleast_1d(idx)
        steer = np.broadcast_to(np.asarray(steer, dtype=float), idx.shape)
        speed = np.broadcast_to(np.asarray(speed, dtype=float), idx.shape)
        ok = np.isfinite(steer) & np.isfinite(speed)
        if np.count_nonzero(ok) == len(ok):
            self._cmd[0, idx] = speed
            self._cmd[1, idx] = steer
            return ok
        bad = idx[~ok]
        self.rejected[bad] += 1
        log.warning("rejected non-finite command for car index(es) %s (steer=%s, speed=%s); "
                    "keeping the last safe command", bad.tolist(), steer[~ok].tolist(),
                    speed[~ok].tolist())
        self._cmd[0, idx[ok]] = speed[ok]
        self._cmd[1, idx[ok]] = steer[ok]
        return ok

    # ---- integration --------------------------------------------------------------------------
    def step(self, dt: float):
        """Advance all cars by dt (s) in equal substeps of at most integration_dt.

        The delay counts substeps, so keep dt a multiple of integration_dt for an exact delay.
        """
        n_sub = max(1, int(math.ceil(dt / self.params.integration_dt - 1e-9)))
        h = dt / n_sub
        if abs(h - self._h) > 1e-12:
            self._set_substep(h)
        for _ in range(n_sub):
            self._substep()
        yaw = self._pose[2]
        if np.count_nonzero(np.abs(yaw) > np.pi):
            yaw[:] = wrap(yaw)

    def _substep(self):
        h, act, pose = self._h, self._act, self._pose
        # transport delay: write the current command, read the one delay_steps ago
        self._buf[self._head] = self._cmd
        self._head = (self._head + 1) % (self.delay_steps + 1)
        target = np.minimum(np.maximum(self._buf[self._head], self._target_lo), self._target_hi)
        # first-order lags (exact discretisation) with accel/steering-rate limits; a lag never
        # overshoots its (already clipped) target, so the steering stays within max_steer
        change = np.minimum(np.maximum(self._alpha * (target - act), self._rate_lo), self._rate_hi)
        v = act[0] + 0.5 * change[0]                 # mean speed over the substep
        act += change
        yaw_rate = v * np.tan(act[1]) / self.params.wheelbase
        mid = pose[2] + (0.5 * h) * yaw_rate
        vh = v * h
        pose[0] += vh * np.cos(mid)
        pose[1] += vh * np.sin(mid)
        pose[2] += h * yaw_rate

    # ---- footprint ----------------------------------------------------------------------------
    def footprints(self) -> np.ndarray:
        """[N,4,2] world corners of each car's rectangle (counter-clockwise)."""
        p = self.params
        back, front, half = -p.rear_overhang, p.length - p.rear_overhang, p.width / 2
        lx = np.array([back, front, front, back])
        ly = np.array([-half, -half, half, half])
        c, s = np.cos(self._pose[2])[:, None], np.sin(self._pose[2])[:, None]
        out = np.empty((self.n, 4, 2))
        out[..., 0] = self._pose[0][:, None] + c * lx - s * ly
        out[..., 1] = self._pose[1][:, None] + s * lx + c * ly
        return out


def rectangles_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Separating-axis test for convex quads a, b [P,4,2] (pairwise rows): bool[P] overlapping."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    edges = np.concatenate([a[:, [1, 2]] - a[:, [0, 1]], b[:, [1, 2]] - b[:, [0, 1]]], axis=1)
    axes = np.stack([-edges[..., 1], edges[..., 0]], -1)                 # [P,4,2] edge normals
    pa = np.einsum("pkj,paj->pka", axes, a)                              # [P,4 axes,4 corners]
    pb = np.einsum("pkj,pbj->pkb", axes, b)
    separated = (pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1))
    return ~np.any(separated, axis=1)


_PAIRS: dict = {}    # n -> np.triu_indices(n, 1)


def colliding_pairs(corners: np.ndarray) -> list:
    """All (i, j), i < j, whose footprints [N,4,2] overlap; a circle broad phase keeps it cheap."""
    n = len(corners)
    if n < 2:
        return []
    centre = corners.mean(axis=1)
    radius = np.max(np.linalg.norm(corners - centre[:, None], axis=2), axis=1)
    pairs = _PAIRS.get(n)
    if pairs is None:
        pairs = _PAIRS[n] = np.triu_indices(n, 1)
    i, j = pairs
    near = np.linalg.norm(centre[i] - centre[j], axis=1) <= radius[i] + radius[j]
    i, j = i[near], j[near]
    if len(i) == 0:
        return []
    hit = rectangles_overlap(corners[i], corners[j])
    return list(zip(i[hit].tolist(), j[hit].tolist()))
