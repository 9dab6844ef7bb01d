"""Periodic control failure: wraps the controller's (steering, speed) output with the paper's noise.

    steering_t = steering_cmd_t + bias + A_delta * sin(2 pi t / T_delta + phase)
    speed_t    = speed_cmd_t + A_v,   A_v ~ U[a, b] held for T_v, redrawn every T_v

``t`` is measured from the first command the wrapper sees. Seeded: the same rng seed gives the same
noise. Optional white noise (``steering_noise_std``, ``speed_noise_std``) lets nominal runs carry
a little actuation jitter too; a constant ``steering_bias`` (0 by default) is the steering_bias
profile's unseen control failure. Config: config/noisy_driver.yaml.
"""
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from minicity_common.params import ParameterError, load_params_yaml, require_finite

DEFAULT_NOISY_DRIVER_PATH = Path(__file__).resolve().parents[2] / "config" / "noisy_driver.yaml"


@dataclass
class NoisyDriverParams:
    steering_amplitude: float = 0.2  # rad, A_delta
    steering_period: float = 3.0  # s, T_delta
    steering_phase: float = None  # rad; None -> drawn from the rng
    speed_noise_low: float = -0.1  # m/s, a
    speed_noise_high: float = 0.2  # m/s, b
    speed_hold: float = 2.0  # s, T_v
    steering_noise_std: float = 0.0  # rad
    speed_noise_std: float = 0.0  # m/s
    steering_bias: float = 0.0  # rad, constant steering offset (+ left)

    def __post_init__(self):
        self.validate("noisy driver")

    def validate(self, origin: str):
        names = [f for f in self.__dataclass_fields__ if f != "steering_phase"]
        require_finite(origin, **{f: getattr(self, f) for f in names})
        if self.steering_phase is not None:
            require_finite(origin, steering_phase=self.steering_phase)
            self.steering_phase = float(self.steering_phase)
        for f in names:
            setattr(self, f, float(getattr(self, f)))
        if self.steering_period <= 0 or self.speed_hold <= 0:
            raise ParameterError(f"{origin}: 'steering_period' and 'speed_hold' must be > 0 s")
        if self.speed_noise_low > self.speed_noise_high:
            raise ParameterError(f"{origin}: 'speed_noise_low' ({self.speed_noise_low}) > 'speed_noise_high' "
                                 f"({self.speed_noise_high})")
        if self.steering_amplitude < 0 or self.steering_noise_std < 0 or self.speed_noise_std < 0:
            raise ParameterError(f"{origin}: amplitudes and noise std must be >= 0")


@dataclass
class NoisyDriverNodeParams:
    """The noisy_driver node's parameters (config/noisy_driver.yaml)."""

    seed: int = 0
    allow_failure_injection: bool = True
    failure_manager: str = "failure_manager"
    noise: NoisyDriverParams = field(default_factory=NoisyDriverParams)


def load_noisy_driver_params(path=None) -> NoisyDriverParams:
    """The default noise (``noise:`` section of config/noisy_driver.yaml)."""
    return load_params_yaml(NoisyDriverParams, path if path is not None else DEFAULT_NOISY_DRIVER_PATH,
                            "noisy driver", section="noise")


class NoisyDriver:
    """Stateful noise wrapper; call :meth:`apply` with each controller command in time order."""

    def __init__(self, params: NoisyDriverParams = None, rng: np.random.Generator = None):
        self.params = params or NoisyDriverParams()
        self.rng = rng if rng is not None else np.random.default_rng()
        self.phase = (self.params.steering_phase if self.params.steering_phase is not None
                      else float(self.rng.uniform(0.0, 2.0 * math.pi)))
        self._t0 = None
        self._hold_index = None
        self.speed_offset = 0.0  # current A_v (m/s)

    def steering_noise(self, t_rel: float) -> float:
        p = self.params
        return p.steering_amplitude * math.sin(2.0 * math.pi * t_rel / p.steering_period + self.phase)

    def apply(self, t: float, steer: float, speed: float) -> tuple:
        """Noisy (steering rad, speed m/s) for the controller command at time ``t`` (s)."""
        p = self.params
        if self._t0 is None:
            self._t0 = t
        t_rel = t - self._t0
        hold_index = int(math.floor(t_rel / p.speed_hold))
        if hold_index != self._hold_index:
            self._hold_index = hold_index
            self.speed_offset = float(self.rng.uniform(p.speed_noise_low, p.speed_noise_high))
        noisy_steer = steer + p.steering_bias + self.steering_noise(t_rel)
        noisy_speed = speed + self.speed_offset
        if p.steering_noise_std > 0:
            noisy_steer += float(self.rng.normal(0.0, p.steering_noise_std))
        if p.speed_noise_std > 0:
            noisy_speed += float(self.rng.normal(0.0, p.speed_noise_std))
        if speed == 0.0:
            # an explicit stop (stale localization, stop line, mux stop) stays a stop: no creeping
            return float(noisy_steer), 0.0
        if speed > 0.0:
            noisy_speed = max(noisy_speed, 0.0)  # speed noise never turns a forward command into reverse
        return float(noisy_steer), float(noisy_speed)
