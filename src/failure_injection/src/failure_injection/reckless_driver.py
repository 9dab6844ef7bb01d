"""Synthetic reckless human driver for SIL: stands in for a person with a joystick (mode ``manual``).

Model (documented so the data it generates can be interpreted):

* **Steering** - a human looking ``lookahead`` metres down the road (further than the autonomy's
  pure pursuit, so corners are cut) steers with pure-pursuit geometry times an over-large
  ``steering_gain``, saturated at the car's steering limit. Corrections are *jerky*: the stick is
  only moved every ``steering_update_period`` seconds (sample and hold), and *late*: what the car
  receives is the decision from ``reaction_delay`` seconds ago.
* **Throttle** - a base speed ``throttle_base`` plus random bursts: bursts start as a Poisson
  process with rate ``burst_rate`` (1/s), each lasts ``burst_duration`` s and adds
  ``U[0, burst_amplitude]`` m/s; between bursts, occasional lifts (``U[-lift_amplitude, 0]``)
  on each stick update make the speed uneven.

It still roughly follows the road because it steers on the planner's path; it ignores stop lines
and other cars (the failing-driver profile switches those off). Seeded through ``rng``.
"""
import collections
import math
from dataclasses import dataclass, fields

import numpy as np

from minicity_common.geometry import lookahead_point, to_base_link
from minicity_common.params import ParameterError, require_finite


@dataclass
class RecklessDriverParams:
    reaction_delay: float = 0.35  # s
    steering_gain: float = 1.8  # -, multiplies the geometric steering angle
    lookahead: float = 0.7  # m
    steering_update_period: float = 0.35  # s, stick sample-and-hold
    steering_jitter: float = 0.05  # rad, std of the error on each stick update
    wheelbase: float = 0.33  # m
    max_steering_angle: float = 0.42  # rad, saturation (the car's limit)
    throttle_base: float = 0.42  # m/s
    burst_rate: float = 0.3  # 1/s
    burst_duration: float = 1.0  # s
    burst_amplitude: float = 0.35  # m/s
    lift_amplitude: float = 0.15  # m/s

    def __post_init__(self):
        self.validate("reckless driver")

    def validate(self, origin: str):
        require_finite(origin, **{f.name: getattr(self, f.name) for f in fields(self)})
        for f in fields(self):
            if getattr(self, f.name) < 0:
                raise ParameterError(f"{origin}: '{f.name}' must be a finite number >= 0, got {getattr(self, f.name)!r}")
            setattr(self, f.name, float(getattr(self, f.name)))
        if self.lookahead <= 0 or self.wheelbase <= 0 or self.steering_update_period <= 0:
            raise ParameterError(f"{origin}: 'lookahead', 'wheelbase' and 'steering_update_period' must be > 0")


class RecklessDriver:
    """Stateful reckless driver; :meth:`step` returns (steering rad, speed m/s) for one tick."""

    def __init__(self, params: RecklessDriverParams = None, rng: np.random.Generator = None):
        self.params = params or RecklessDriverParams()
        self.rng = rng if rng is not None else np.random.default_rng()
        self._decisions = collections.deque()  # (t, steer) stick decisions, oldest first
        self._next_update = None
        self._stick = 0.0
        self._lift = 0.0
        self._burst_until = -math.inf
        self._burst = 0.0
        self._last_t = None
        self._applied = 0.0  # the decision currently reaching the car

    def _decide_steering(self, pose, path) -> float:
        p = self.params
        if path is None or len(path) == 0:
            return 0.0
        target = lookahead_point(to_base_link(path, pose), p.lookahead)
        ld2 = float(target @ target)
        if ld2 < 1e-12:
            return 0.0
        geometric = math.atan(p.wheelbase * 2.0 * target[1] / ld2)
        steer = p.steering_gain * geometric + float(self.rng.normal(0.0, p.steering_jitter))
        return min(max(steer, -p.max_steering_angle), p.max_steering_angle)

    def step(self, t: float, pose, path) -> tuple:
        p = self.params
        dt = 0.0 if self._last_t is None else max(t - self._last_t, 0.0)
        self._last_t = t
        if self._next_update is None or t >= self._next_update:
            self._stick = self._decide_steering(pose, path)
            self._decisions.append((t, self._stick))
            self._lift = -float(self.rng.uniform(0.0, p.lift_amplitude)) if self.rng.random() < 0.3 else 0.0
            self._next_update = t + p.steering_update_period
        # late: apply the newest decision that is at least reaction_delay old
        while self._decisions and self._decisions[0][0] <= t - p.reaction_delay + 1e-9:
            self._applied = self._decisions.popleft()[1]
        steer = self._applied
        # throttle bursts: Poisson arrivals, probability rate*dt per tick
        if t >= self._burst_until and dt > 0 and self.rng.random() < 1.0 - math.exp(-p.burst_rate * dt):
            self._burst_until = t + p.burst_duration
            self._burst = float(self.rng.uniform(0.0, p.burst_amplitude))
        speed = p.throttle_base + (self._burst if t < self._burst_until else self._lift)
        return float(steer), float(max(speed, 0.0))
