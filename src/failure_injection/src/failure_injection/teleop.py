"""Joystick teleop: sensor_msgs/Joy (axes, buttons) -> (steering angle rad, speed m/s) for the mux.

Mapping in config/teleop.yaml, joy_teleop style: ``deadman_buttons`` and ``axis_mappings`` with
``axis``, ``target`` (``drive.speed`` | ``drive.steering_angle``), ``scale`` and ``offset``.
A released deadman gives a zero command (deadman=False, the mux then stops the car); a Joy message
with too few axes/buttons or non-finite values raises :class:`JoyRejected` with the reason, and
the node stops the car.
"""
import math
from dataclasses import dataclass, field
from pathlib import Path

from minicity_common.params import ParameterError, load_params_yaml, params_from_dict

DEFAULT_TELEOP_PATH = Path(__file__).resolve().parents[2] / "config" / "teleop.yaml"
TARGETS = ("drive.speed", "drive.steering_angle")


class JoyRejected(ValueError):
    """A Joy message the teleop cannot use; ``str(exc)`` says why."""


@dataclass
class AxisMapping:
    axis: int
    target: str
    scale: float = 1.0
    offset: float = 0.0


@dataclass
class TeleopConfig:
    deadman_buttons: list = field(default_factory=lambda: [4])
    axis_mappings: list = field(default_factory=lambda: [AxisMapping(1, "drive.speed", 0.8),
                                                         AxisMapping(3, "drive.steering_angle", 0.42)])
    deadzone: float = 0.05

    def validate(self, origin: str):
        buttons = self.deadman_buttons
        if (not isinstance(buttons, list)
                or not all(isinstance(b, int) and not isinstance(b, bool) and b >= 0 for b in buttons)):
            raise ParameterError(f"{origin}: 'deadman_buttons' must be a list of button indices >= 0, got {buttons!r}")
        if not isinstance(self.axis_mappings, list):
            raise ParameterError(f"{origin}: 'axis_mappings' must be a list, got {self.axis_mappings!r}")
        mappings = []
        for i, m in enumerate(self.axis_mappings):
            where = f"{origin}: axis_mappings[{i}]"
            if isinstance(m, AxisMapping):
                m = vars(m)
            if not isinstance(m, dict):
                raise ParameterError(f"{where}: expected keys axis, target, scale, offset; got {m!r}")
            m = params_from_dict(AxisMapping, m, f"{origin}/axis_mappings[{i}]")
            if not isinstance(m.axis, int) or isinstance(m.axis, bool) or m.axis < 0:
                raise ParameterError(f"{where}: axis must be an index >= 0, got {m.axis!r}")
            if m.target not in TARGETS:
                raise ParameterError(f"{where}: target must be one of {TARGETS}, got {m.target!r}")
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                       for v in (m.scale, m.offset)):
                raise ParameterError(f"{where}: scale and offset must be numbers")
            mappings.append(AxisMapping(m.axis, m.target, float(m.scale), float(m.offset)))
        for target in TARGETS:
            if sum(m.target == target for m in mappings) != 1:
                raise ParameterError(f"{origin}: axis_mappings must map exactly one axis to {target}")
        if isinstance(self.deadzone, bool) or not isinstance(self.deadzone, (int, float)) or not 0 <= self.deadzone < 1:
            raise ParameterError(f"{origin}: 'deadzone' must be in [0, 1), got {self.deadzone!r}")
        self.deadman_buttons, self.axis_mappings, self.deadzone = list(buttons), mappings, float(self.deadzone)

    @property
    def min_axes(self) -> int:
        return 1 + max((m.axis for m in self.axis_mappings), default=-1)

    @property
    def min_buttons(self) -> int:
        return 1 + max(self.deadman_buttons, default=-1)


def load_teleop_config(path=None) -> TeleopConfig:
    return load_params_yaml(TeleopConfig, path if path is not None else DEFAULT_TELEOP_PATH, "teleop")


@dataclass
class TeleopCommand:
    steering_angle: float  # rad
    speed: float  # m/s
    deadman: bool  # True while every deadman button is held


def joy_to_command(axes, buttons, config: TeleopConfig = None) -> TeleopCommand:
    """Map one Joy message's ``axes`` and ``buttons`` to a command; JoyRejected if malformed."""
    config = config or TeleopConfig()
    axes, buttons = list(axes), list(buttons)
    if len(axes) < config.min_axes:
        raise JoyRejected(f"Joy message has {len(axes)} axes, the teleop mapping needs at least {config.min_axes}")
    if len(buttons) < config.min_buttons:
        raise JoyRejected(
            f"Joy message has {len(buttons)} buttons, the deadman needs at least {config.min_buttons}")
    deadman = all(buttons[b] for b in config.deadman_buttons)
    if not deadman:
        return TeleopCommand(0.0, 0.0, False)
    out = {}
    for m in config.axis_mappings:
        value = float(axes[m.axis])
        if not math.isfinite(value):
            raise JoyRejected(f"Joy axis {m.axis} ({m.target}) is not finite: {value}")
        if abs(value) < config.deadzone:
            value = 0.0
        out[m.target] = m.scale * value + m.offset
    return TeleopCommand(out["drive.steering_angle"], out["drive.speed"], True)
