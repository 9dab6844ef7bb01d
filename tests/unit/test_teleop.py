"""Joystick teleop mapping, deadman, malformed Joy, config validation."""
import pytest

from failure_injection.teleop import JoyRejected, TeleopConfig, joy_to_command, load_teleop_config
from minicity_common.params import params_from_dict


def joy(axes_values=None, deadman=True, n_axes=6, n_buttons=11):
    axes = [0.0] * n_axes
    for i, v in (axes_values or {}).items():
        axes[i] = v
    buttons = [0] * n_buttons
    if deadman:
        buttons[4] = 1
    return axes, buttons


def test_axis_mapping_from_yaml():
    cfg = load_teleop_config()
    cmd = joy_to_command(*joy({1: 0.5, 3: -1.0}), cfg)
    assert cmd.deadman and cmd.speed == pytest.approx(0.4) and cmd.steering_angle == pytest.approx(-0.42)


def test_deadzone_and_offset():
    cfg = params_from_dict(TeleopConfig, {"deadman_buttons": [0], "deadzone": 0.1, "axis_mappings": [
        {"axis": 0, "target": "drive.speed", "scale": 1.0, "offset": 0.05},
        {"axis": 1, "target": "drive.steering_angle", "scale": -0.4}]}, "test")
    cmd = joy_to_command([0.05, 0.5], [1], cfg)
    assert cmd.speed == pytest.approx(0.05) and cmd.steering_angle == pytest.approx(-0.2)


def test_deadman_released_is_zero():
    cmd = joy_to_command(*joy({1: 1.0, 3: 1.0}, deadman=False), TeleopConfig())
    assert (cmd.speed, cmd.steering_angle, cmd.deadman) == (0.0, 0.0, False)


def test_malformed_joy_rejected_with_reason():
    with pytest.raises(JoyRejected, match="2 axes.*at least 4"):
        joy_to_command([0.0, 0.0], [0] * 11)
    with pytest.raises(JoyRejected, match="3 buttons.*at least 5"):
        joy_to_command([0.0] * 6, [0, 0, 0])
    with pytest.raises(JoyRejected, match="not finite"):
        joy_to_command(*joy({1: float("nan")}))


def test_bad_config_named():
    with pytest.raises(ValueError, match=r"teleop.yaml: axis_mappings\[0\]: target"):
        params_from_dict(TeleopConfig, {"axis_mappings": [{"axis": 1, "target": "drive.jump"}]}, "teleop.yaml")
    with pytest.raises(ValueError, match="exactly one axis to drive.steering_angle"):
        params_from_dict(TeleopConfig, {"axis_mappings": [{"axis": 1, "target": "drive.speed"}]}, "teleop.yaml")
    with pytest.raises(ValueError, match=r"teleop.yaml: unknown key.*deadzon\b"):
        params_from_dict(TeleopConfig, {"deadzon": 0.1}, "teleop.yaml")


def test_joystick_silent_stops_car_within_mux_timeout():
    from minicity_autonomy.mux import CommandMux

    mux = CommandMux()
    mux.select(-1.0)                                     # at rest for a second
    cmd = joy_to_command(*joy({1: 0.5}))
    mux.update("teleop", 0.0, cmd.steering_angle, cmd.speed, cmd.deadman)
    assert mux.select(0.1)[2] == pytest.approx(0.4)
    assert mux.select(0.21)[2] == 0.0  # no Joy for more than the 0.2 s timeout
