"""Physical limits of a MiniCity car and the clamps every outgoing command goes through."""
import math
import os
from dataclasses import dataclass, fields

import yaml

DEFAULT_LIMITS_PATH = os.path.join(os.path.dirname(__file__), "..", "..", "config", "limits.yaml")


@dataclass(frozen=True)
class Limits:
    """Actuator limits (REP-103 units). Defaults mirror config/limits.yaml."""

    max_steering_angle: float = 0.42  # rad
    max_steering_rate: float = 3.2  # rad/s
    max_speed: float = 1.5  # m/s
    min_speed: float = -0.5  # m/s
    max_acceleration: float = 2.0  # m/s^2
    max_deceleration: float = 3.0  # m/s^2

    def __post_init__(self):
        for name in ("max_steering_angle", "max_steering_rate", "max_speed", "max_acceleration", "max_deceleration"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"limits: {name} must be a positive finite number, got {value!r}")
        if not (math.isfinite(self.min_speed) and self.min_speed <= 0):
            raise ValueError(f"limits: min_speed must be <= 0 (reverse limit), got {self.min_speed!r}")


def limits_from_dict(values: dict, source: str = "<dict>") -> Limits:
    """Build :class:`Limits` from a mapping; unknown keys or bad values raise ValueError naming ``source``."""
    known = {f.name for f in fields(Limits)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"{source}: unknown limit parameter(s) {unknown}; known: {sorted(known)}")
    try:
        return Limits(**{k: float(v) for k, v in values.items()})
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: {exc}") from None


def load_limits(path: str = None) -> Limits:
    """Load limits from a yaml file (default: the package's config/limits.yaml)."""
    path = os.path.abspath(path or DEFAULT_LIMITS_PATH)
    with open(path) as f:
        values = yaml.safe_load(f) or {}
    if not isinstance(values, dict):
        raise ValueError(f"{path}: expected a mapping of limit parameters")
    return limits_from_dict(values, source=path)


def clamp_command(steer: float, speed: float, limits: Limits) -> tuple:
    """Clamp (steering angle rad, speed m/s) to the car's limits.

    A non-finite speed becomes 0 (stop); a non-finite steering angle becomes 0 *and* stops the car,
    since a command with an unknown steering angle cannot be driven safely.
    """
    steer = float(steer)
    speed = float(speed)
    if not math.isfinite(steer):
        return 0.0, 0.0
    if not math.isfinite(speed):
        speed = 0.0
    steer = min(max(steer, -limits.max_steering_angle), limits.max_steering_angle)
    speed = min(max(speed, limits.min_speed), limits.max_speed)
    return steer, speed


def rate_limit_command(previous: tuple, command: tuple, dt: float, limits: Limits) -> tuple:
    """Limit the change from ``previous`` (steer, speed) to ``command`` over ``dt`` seconds.

    Steering moves at most ``max_steering_rate * dt``; speed magnitude grows at most
    ``max_acceleration * dt`` and shrinks at most ``max_deceleration * dt``.
    """
    prev_steer, prev_speed = previous
    steer, speed = command
    if dt <= 0:
        return float(prev_steer), float(prev_speed)
    max_dsteer = limits.max_steering_rate * dt
    steer = prev_steer + min(max(steer - prev_steer, -max_dsteer), max_dsteer)
    speeding_up = abs(speed) > abs(prev_speed) and speed * prev_speed >= 0
    max_dspeed = (limits.max_acceleration if speeding_up else limits.max_deceleration) * dt
    speed = prev_speed + min(max(speed - prev_speed, -max_dspeed), max_dspeed)
    return float(steer), float(speed)
