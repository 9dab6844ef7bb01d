"""Failure profiles: loading, validation, seeded domain randomization, ground-truth flattening."""
import numpy as np
import pytest

from failure_injection.modes import MODES
from failure_injection.profiles import available_profiles, draw_parameters, flat_parameters, load_profile


def test_one_profile_per_mode():
    assert set(available_profiles()) >= set(MODES)
    for mode in MODES:
        assert load_profile(mode).mode == mode


def test_failing_profiles_switch_off_avoidance_and_rules():
    assert load_profile("nominal").collision_avoidance and not load_profile("nominal").ignore_traffic_rules
    for mode in MODES[1:]:
        p = load_profile(mode)
        assert not p.collision_avoidance and p.ignore_traffic_rules and p.unsafe


def test_draws_within_ranges_seeded_and_varied():
    p = load_profile("nominal")
    a = draw_parameters(p, np.random.default_rng(1))
    b = draw_parameters(p, np.random.default_rng(1))
    c = draw_parameters(p, np.random.default_rng(2))
    assert a == b and a != c
    assert 0.27 <= a["desired_speed"] <= 0.33
    for name, (lo, hi) in p.parameters.items():
        assert lo <= a[name] <= hi


def test_mode_specific_values():
    rng = np.random.default_rng(0)
    assert 0.47 <= draw_parameters(load_profile("speeding"), rng)["desired_speed"] <= 0.53
    assert 0.08 <= draw_parameters(load_profile("lane_shift"), rng)["lane_offset"] <= 0.15
    per = draw_parameters(load_profile("periodic"), rng)
    assert 0.15 <= per["steering_amplitude"] <= 0.25 and per["speed_noise_low"] < per["speed_noise_high"]


def test_flat_parameters():
    names, values = flat_parameters({"b": 0.5, "a": True, "c": 2})
    assert names == ["a", "b", "c"] and values == [1.0, 0.5, 2.0]


def test_unknown_profile_lists_available():
    with pytest.raises(ValueError, match="unknown failure profile 'sleepy'.*nominal"):
        load_profile("sleepy")
    with pytest.raises(FileNotFoundError):
        load_profile("/nonexistent/x.yaml")


@pytest.mark.parametrize("body, message", [
    ("mode: nominal\nparameters:\n  desired_speed: [0.2, 3.0]\n", "desired_speed.*outside the allowed"),
    ("mode: nominal\nparameters:\n  warp: 1\n", "unknown parameter 'warp'"),
    ("mode: sleepy\n", "mode 'sleepy' is not one of"),
    ("mode: periodic\nparameters:\n  steering_period: [3, 2]\n", "steering_period: low 3.0 > high 2.0"),
    ("mode: periodic\nparameters:\n  speed_noise_low: [0.0, 0.2]\n  speed_noise_high: [0.1, 0.3]\n", "a <= b"),
    ("mode: nominal\ncollision_avoidance: maybe\n", "collision_avoidance must be true or false"),
])
def test_bad_profile_names_file_and_parameter(tmp_path, body, message):
    path = tmp_path / "custom.yaml"
    path.write_text(body)
    with pytest.raises(ValueError, match=message) as exc:
        load_profile(str(path))
    assert str(path) in str(exc.value)
