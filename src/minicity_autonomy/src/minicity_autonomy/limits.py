"""Physical limits of a MiniCity car and the clamps every outgoing command goes through."""
import math
from dataclasses import dataclass

from minicity_autonomy.package_paths import CONFIG_DIR
from minicity_common.params import ParameterError, load_params_yaml, require_finite

DEFAULT_LIMITS_PATH = CONFIG_DIR / "limits.yaml"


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
        self.validate("limits")

    def validate(self, origin: str):
        require_finite(origin, **{f: getattr(self, f) for f in self.__dataclass_fields__})
        for name in ("max_steering_angle", "max_steering_rate", "max_speed", "max_acceleration", "max_deceleration"):
            if not getattr(self, name) > 0:
                raise ParameterError(f"{origin}: '{name}' must be a positive finite number, got {getattr(self, name)!r}")
        if not self.min_speed <= 0:
            raise ParameterError(f"{origin}: 'min_speed' must be <= 0 (reverse limit), got {self.min_speed!r}")
        for name in self.__dataclass_fields__:
            object.__setattr__(self, name, float(getattr(self, name)))


def load_limits(path=None) -> Limits:
    """Load limits from a yaml file (default: the package's config/limits.yaml)."""
    return load_params_yaml(Limits, path if path is not None else DEFAULT_LIMITS_PATH, "limits")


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
