"""Joystick teleop: sensor_msgs/Joy (axes, buttons) -> (steering angle rad, speed m/s) for the mux.

Mapping in config/teleop.yaml, joy_teleop style: ``deadman_buttons`` and ``axis_mappings`` with
``axis``, ``target`` (``drive.speed`` | ``drive.steering_angle``), ``scale`` and ``offset``.
A released deadman gives a zero command (deadman=False, the mux then stops the car); a Joy message
with too few axes/buttons or non-finite values raises :class:`JoyRejected` with the reason, and
the node stops the car.
"""
import math
import os
from dataclasses import dataclass, field

import yaml

DEFAULT_TELEOP_PATH = os.path.join(os.path.dirname(__file__), "..", "..", "config", "teleop.yaml")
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

    @property
    def min_axes(self) -> int:
        return 1 + max((m.axis for m in self.axis_mappings), default=-1)

    @property
    def min_buttons(self) -> int:
        return 1 + max(self.deadman_buttons, default=-1)


def teleop_config_from_dict(values: dict, source: str = "<dict>") -> TeleopConfig:
    known = {"deadman_buttons", "axis_mappings", "deadzone"}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"{source}: unknown teleop parameter(s) {unknown}; known: {sorted(known)}")
    buttons = values.get("deadman_buttons", [4])
    if not isinstance(buttons, list) or not all(isinstance(b, int) and b >= 0 for b in buttons):
        raise ValueError(f"{source}: deadman_buttons must be a list of button indices >= 0, got {buttons!r}")
    mappings = []
    for i, m in enumerate(values.get("axis_mappings", [])):
        where = f"{source}: axis_mappings[{i}]"
        if not isinstance(m, dict) or set(m) - {"axis", "target", "scale", "offset"}:
            raise ValueError(f"{where}: expected keys axis, target, scale, offset; got {m!r}")
        if not isinstance(m.get("axis"), int) or m["axis"] < 0:
            raise ValueError(f"{where}: axis must be an index >= 0, got {m.get('axis')!r}")
        if m.get("target") not in TARGETS:
            raise ValueError(f"{where}: target must be one of {TARGETS}, got {m.get('target')!r}")
        try:
            mappings.append(AxisMapping(m["axis"], m["target"], float(m.get("scale", 1.0)), float(m.get("offset", 0.0))))
        except (TypeError, ValueError):
            raise ValueError(f"{where}: scale and offset must be numbers") from None
    for target in TARGETS:
        if sum(m.target == target for m in mappings) != 1:
            raise ValueError(f"{source}: axis_mappings must map exactly one axis to {target}")
    deadzone = values.get("deadzone", 0.05)
    if not isinstance(deadzone, (int, float)) or not 0 <= deadzone < 1:
        raise ValueError(f"{source}: deadzone must be in [0, 1), got {deadzone!r}")
    return TeleopConfig(list(buttons), mappings, float(deadzone))


def load_teleop_config(path: str = None) -> TeleopConfig:
    path = os.path.abspath(path or DEFAULT_TELEOP_PATH)
    with open(path) as f:
        return teleop_config_from_dict(yaml.safe_load(f) or {}, source=path)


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
