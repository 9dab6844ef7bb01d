"""One car's active failure: the drawn profile parameters turned into what each part of the stack
applies. Nodes build it from the ``failure_status`` message; the batch SIL from the profile
directly, so a live car and a generated run inject a mode the same way.
"""
from dataclasses import dataclass, field

import numpy as np

from failure_injection.modes import is_unsafe, mode_index
from failure_injection.noisy_driver import NoisyDriver, NoisyDriverParams
from failure_injection.profiles import draw_parameters, flat_parameters, load_profile
from failure_injection.reckless_driver import RecklessDriver, RecklessDriverParams
from minicity_common.params import params_from_dict

CONTROLLER_KEYS = ("steering_gain", "lookahead_time", "speed_kp", "speed_ki")
NOISE_KEYS = ("steering_amplitude", "steering_period", "speed_noise_low", "speed_noise_high", "speed_hold",
              "steering_noise_std", "speed_noise_std", "steering_bias")
RECKLESS_PREFIX = "reckless_"


@dataclass
class ActiveFailure:
    vehicle_id: str
    mode: str
    profile: str
    params: dict = field(default_factory=dict)  # drawn values; flags as 1.0/0.0 or bool

    def __post_init__(self):
        mode_index(self.mode)  # ValueError naming an unknown mode

    @classmethod
    def draw(cls, vehicle_id: str, profile_name: str, rng: np.random.Generator, severity=None) -> "ActiveFailure":
        """A run of ``profile_name``; ``severity`` as in :func:`failure_injection.profiles.draw_parameters`."""
        profile = load_profile(profile_name)
        return cls(vehicle_id, profile.mode, profile.name, draw_parameters(profile, rng, severity))

    @classmethod
    def from_status(cls, msg) -> "ActiveFailure":
        """From a minicity_msgs/FailureStatus (or anything with the same fields)."""
        if len(msg.param_names) != len(msg.param_values):
            raise ValueError(f"failure_status of {msg.vehicle_id!r}: {len(msg.param_names)} names but "
                             f"{len(msg.param_values)} values")
        return cls(msg.vehicle_id, msg.mode, msg.profile, dict(zip(msg.param_names, msg.param_values)))

    @property
    def unsafe(self) -> bool:
        return is_unsafe(self.mode)

    def flat(self) -> tuple:
        """(names, values) for the FailureStatus message."""
        return flat_parameters(self.params)

    def _flag(self, name: str, default: bool) -> bool:
        return bool(self.params.get(name, default))

    @property
    def collision_avoidance(self) -> bool:
        return self._flag("collision_avoidance", not self.unsafe)

    @property
    def ignore_traffic_rules(self) -> bool:
        return self._flag("ignore_traffic_rules", self.unsafe)

    @property
    def desired_speed(self):
        """Planner desired speed (m/s) of this run, or None to keep the planner's default."""
        return self.params.get("desired_speed")

    @property
    def lane_offset_m(self) -> float:
        """s_bar: lateral shift of each detected outer lane line (0 unless lane_shift)."""
        return float(self.params.get("lane_offset", 0.0)) if self.mode == "lane_shift" else 0.0

    def controller_overrides(self) -> dict:
        return {k: float(self.params[k]) for k in CONTROLLER_KEYS if k in self.params}

    def make_noisy_driver(self, rng: np.random.Generator, base: NoisyDriverParams = None):
        """The noise wrapper of the controller output, or None when this run adds no noise.
        ``base``: the noise parameters the profile does not set (default: the library defaults)."""
        values = {k: float(self.params[k]) for k in NOISE_KEYS if k in self.params}
        if self.mode != "periodic":
            values = {k: v for k, v in values.items() if k in ("steering_noise_std", "speed_noise_std")}
            if not any(values.values()):
                return None
            values.update(steering_amplitude=0.0, speed_noise_low=0.0, speed_noise_high=0.0, steering_bias=0.0)
        defaults = {k: v for k, v in vars(base or NoisyDriverParams()).items() if k not in values}
        return NoisyDriver(params_from_dict(NoisyDriverParams, {**defaults, **values}, f"profile {self.profile}"), rng)

    def make_reckless_driver(self, rng: np.random.Generator, wheelbase: float, max_steering_angle: float):
        """The synthetic reckless human of the manual mode (SIL), or None for other modes."""
        if self.mode != "manual":
            return None
        values = {k[len(RECKLESS_PREFIX):]: float(v) for k, v in self.params.items() if k.startswith(RECKLESS_PREFIX)}
        values.update(wheelbase=wheelbase, max_steering_angle=max_steering_angle)
        return RecklessDriver(params_from_dict(RecklessDriverParams, values, f"profile {self.profile}"), rng)


def status_rejection(callerid: str, expected_publisher: str, allow_injection: bool) -> str:
    """Why a car node must ignore a ``failure_status`` message, or "" to apply it.

    ROS 1 has no authentication, so a car applies a failure status only when failure injection is
    enabled on it (``allow_failure_injection``: the SIL, or explicitly on a real car) and only from
    its own failure_manager (``expected_publisher``, the resolved node name), identified by the
    message's caller id.
    """
    if not allow_injection:
        return "failure injection is disabled on this car (allow_failure_injection false)"
    if callerid != expected_publisher:
        return f"published by {callerid or 'an unknown node'!s}, not by this car's {expected_publisher}"
    return ""


class StatusGate:
    """The car nodes' filter of received ``failure_status`` messages (:func:`status_rejection`).

    ``warn(text)`` reports a rejection (the nodes pass a throttled rospy warning); ``node`` names the
    receiving node in it. The caller id is read from the message's rospy connection header.
    """

    def __init__(self, node: str, expected_publisher: str, allow_injection: bool, warn):
        self.node, self.expected_publisher, self.allow_injection, self.warn = node, expected_publisher, allow_injection, warn

    def accepts(self, msg) -> bool:
        callerid = (getattr(msg, "_connection_header", None) or {}).get("callerid", "")
        why = status_rejection(callerid, self.expected_publisher, self.allow_injection)
        if why:
            self.warn(f"{self.node}: ignored failure_status (mode {getattr(msg, 'mode', '?')!r}): {why}")
        return not why

    def apply(self, msg, configure, error) -> bool:
        """Hand an accepted message to ``configure(ActiveFailure)``; True when it was applied. A rejected
        one is warned about and changes nothing; one that does not decode (ValueError, from the message
        or ``configure``) is reported with ``error(text)``, which decides what the node falls back to."""
        if not self.accepts(msg):
            return False
        try:
            configure(ActiveFailure.from_status(msg))
        except ValueError as exc:
            error(f"{self.node}: bad failure_status: {exc}")
            return False
        return True
