"""Pure-pursuit steering + PI speed control for a MiniCity car (pure Python, no ROS).

The controller tracks a path given as points in the world frame (pass the car's world pose) or in
base_link (pass ``pose=(0, 0, 0)``). Output: (steering angle rad, speed m/s), clamped to the limits.
"""
import math
from dataclasses import dataclass, fields

import numpy as np

from minicity_autonomy.limits import Limits, clamp_command
from minicity_autonomy.package_paths import CONFIG_DIR
from minicity_common.geometry import lookahead_point, to_base_link  # noqa: F401 (used below and re-exported to tests)
from minicity_common.params import ParameterError, load_params_yaml, require_finite

DEFAULT_CONTROLLER_PATH = CONFIG_DIR / "controller.yaml"


@dataclass
class ControllerParams:
    """Controller gains; defaults mirror config/controller.yaml."""

    wheelbase: float = 0.33
    lookahead_min: float = 0.25
    lookahead_max: float = 0.8
    lookahead_time: float = 0.8
    steering_gain: float = 1.0
    speed_kp: float = 0.5
    speed_ki: float = 0.3
    speed_integral_limit: float = 0.3
    speed_ramp: float = 1.0

    def __post_init__(self):
        self.validate("controller")

    def validate(self, origin: str):
        require_finite(origin, **{f.name: getattr(self, f.name) for f in fields(self)})
        for f in fields(self):
            if getattr(self, f.name) < 0:
                raise ParameterError(f"{origin}: '{f.name}' must be >= 0, got {getattr(self, f.name)!r}")
            setattr(self, f.name, float(getattr(self, f.name)))
        if self.wheelbase <= 0 or self.lookahead_min <= 0:
            raise ParameterError(f"{origin}: 'wheelbase' and 'lookahead_min' must be > 0")
        if self.lookahead_max < self.lookahead_min:
            raise ParameterError(f"{origin}: 'lookahead_max' must be >= lookahead_min")


def load_controller_params(path=None) -> ControllerParams:
    return load_params_yaml(ControllerParams, path if path is not None else DEFAULT_CONTROLLER_PATH, "controller")


@dataclass
class ControlOutput:
    steering_angle: float  # rad
    speed: float  # m/s
    lookahead_point: tuple = None  # base_link (x, y) of the pure-pursuit target, for debugging
    curvature: float = 0.0  # 1/m, commanded path curvature


class Controller:
    """Pure pursuit + PI speed controller for one car. Call :meth:`step` at the control rate."""

    def __init__(self, params: ControllerParams = None, limits: Limits = None):
        self.params = params or ControllerParams()
        self.limits = limits or Limits()
        self.reset()

    def reset(self):
        self._integral = 0.0
        self._setpoint = 0.0
        self._last_t = None

    def steering(self, path_bl: np.ndarray, speed: float) -> tuple:
        """Pure-pursuit steering angle for a base_link path: delta = atan(2 L sin(alpha) / l_d)."""
        p = self.params
        lookahead = min(max(p.lookahead_min + p.lookahead_time * abs(speed), p.lookahead_min), p.lookahead_max)
        target = lookahead_point(path_bl, lookahead)
        ld = float(np.hypot(*target))
        if ld < 1e-6:
            return 0.0, 0.0, tuple(target)
        curvature = 2.0 * target[1] / (ld * ld)  # = 2 sin(alpha) / l_d
        return p.steering_gain * math.atan(p.wheelbase * curvature), curvature, tuple(target)

    def speed_command(self, t: float, desired_speed: float, measured_speed: float = None) -> float:
        """PI speed control with set-point ramp and anti-windup (integral clamped, frozen on saturation)."""
        p, lim = self.params, self.limits
        dt = 0.0 if self._last_t is None else max(t - self._last_t, 0.0)
        self._last_t = t
        desired_speed = float(desired_speed)
        if desired_speed > self._setpoint:
            self._setpoint = min(desired_speed, self._setpoint + p.speed_ramp * dt) if dt > 0 else self._setpoint
        else:
            self._setpoint = desired_speed
        if abs(desired_speed) < 1e-6:
            self._integral = 0.0  # a stop command stops: no leftover integral pushing the car on
            return 0.0
        if measured_speed is None or not math.isfinite(measured_speed):
            return self._setpoint
        error = self._setpoint - measured_speed
        unsaturated = self._setpoint + p.speed_kp * error + p.speed_ki * self._integral
        saturated = unsaturated >= lim.max_speed and error > 0 or unsaturated <= lim.min_speed and error < 0
        if not saturated and p.speed_ki > 0:
            bound = p.speed_integral_limit / p.speed_ki
            self._integral = min(max(self._integral + error * dt, -bound), bound)
        return self._setpoint + p.speed_kp * error + p.speed_ki * self._integral

    def step(self, t: float, pose, path, desired_speed: float, measured_speed: float = None) -> ControlOutput:
        """One control step. ``path``: [N,2] points (world frame with the car's world ``pose``, or base_link
        with ``pose=(0,0,0)``). Missing/empty path or a non-finite pose -> zero command."""
        if path is None or len(path) == 0 or pose is None or not all(map(math.isfinite, pose)):
            self.speed_command(t, 0.0, measured_speed)
            return ControlOutput(0.0, 0.0)
        path_bl = to_base_link(path, pose)
        v_for_lookahead = measured_speed if measured_speed is not None and math.isfinite(measured_speed) else desired_speed
        steer, curvature, target = self.steering(path_bl, v_for_lookahead)
        speed = self.speed_command(t, desired_speed, measured_speed)
        steer, speed = clamp_command(steer, speed, self.limits)
        return ControlOutput(steer, speed, target, curvature)
