"""Failure profiles: loading, validation, seeded domain randomization, severity scales, ground-truth
flattening."""
import numpy as np
import pytest

from failure_injection.modes import MODES
from failure_injection.profiles import (PARAMETERS, SEVERITY, available_profiles, draw_parameters, flat_parameters,
                                        load_profile)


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


BAD_SEVERITY_PROFILES = [
    ("mode: periodic\nseverity: [0.2, 1.5]\nparameters:\n  steering_amplitude: {subtle: 0.05, gross: 0.3}\n",
     "severity: expected \\[low, high\\] with 0 <= low <= high <= 1"),
    ("mode: periodic\nseverity: [0.6, 0.2]\nparameters:\n  steering_amplitude: {subtle: 0.05, gross: 0.3}\n",
     "severity: expected"),
    ("mode: periodic\nseverity: 0.5\nparameters:\n  steering_amplitude: {subtle: 0.05, gross: 0.3}\n",
     "severity: expected \\[low, high\\]"),
    ("mode: periodic\nseverity: [0.2, 0.8]\nparameters:\n  steering_amplitude: [0.1, 0.2]\n",
     "severity is given but no parameter is severity-scaled"),
    ("mode: periodic\nparameters:\n  steering_amplitude: {subtle: 0.05, big: 0.3}\n",
     "parameter steering_amplitude: a severity scale.*unknown key\\(s\\) \\['big'\\]"),
    ("mode: periodic\nparameters:\n  steering_amplitude: {subtle: 0.05}\n",
     "parameter steering_amplitude: a severity scale.*missing \\['gross'\\]"),
    ("mode: periodic\nparameters:\n  steering_amplitude: {subtle: 0.05, gross: lots}\n",
     "parameter steering_amplitude: a severity scale.*must be numbers"),
    ("mode: periodic\nparameters:\n  steering_amplitude: {subtle: 0.05, gross: 0.9}\n",
     "parameter steering_amplitude: gross 0.9 rad is outside the allowed \\[0.0, 0.42\\]"),
    ("mode: lane_shift\nparameters:\n  lane_offset: {subtle: -0.3, gross: 0.1}\n",
     "parameter lane_offset: subtle -0.3 m is outside"),
    ("mode: periodic\nparameters:\n  speed_noise_low: {subtle: -0.1, gross: 0.2}\n  speed_noise_high: [0.1, 0.3]\n",
     "a <= b"),
    ("mode: periodic\nspeed: 3\n", "unknown key\\(s\\) \\['speed'\\]"),
]


@pytest.mark.parametrize("body, message", [
    ("mode: nominal\nparameters:\n  desired_speed: [0.2, 3.0]\n", "desired_speed.*outside the allowed"),
    ("mode: nominal\nparameters:\n  warp: 1\n", "unknown parameter 'warp'"),
    ("mode: sleepy\n", "mode 'sleepy' is not one of"),
    ("mode: periodic\nparameters:\n  steering_period: [3, 2]\n", "steering_period: low 3.0 > high 2.0"),
    ("mode: periodic\nparameters:\n  speed_noise_low: [0.0, 0.2]\n  speed_noise_high: [0.1, 0.3]\n", "a <= b"),
    ("mode: nominal\ncollision_avoidance: maybe\n", "collision_avoidance must be true or false"),
] + BAD_SEVERITY_PROFILES)
def test_bad_profile_names_file_and_parameter(tmp_path, body, message):
    path = tmp_path / "custom.yaml"
    path.write_text(body)
    with pytest.raises(ValueError, match=message) as exc:
        load_profile(str(path))
    assert str(path) in str(exc.value)


# ---- severity scale ----------------------------------------------------------------------------
SCALED = [n for n in available_profiles() if load_profile(n).scales]


def test_every_failure_profile_has_a_severity_scale():
    assert set(SCALED) >= set(MODES[1:]) | {"steering_bias"}
    assert not load_profile("nominal").scales and load_profile("nominal").severity is None


@pytest.mark.parametrize("name, ranges", [
    # the ranges the validation table (README) was generated with: the default draw keeps them
    ("periodic", {"steering_amplitude": (0.15, 0.25), "speed_noise_low": (-0.12, -0.08),
                  "speed_noise_high": (0.15, 0.22), "steering_period": (3.0, 5.0)}),
    ("lane_shift", {"lane_offset": (0.08, 0.15)}),
    ("speeding", {"desired_speed": (0.47, 0.53)}),
    ("manual", {"reckless_reaction_delay": (0.15, 0.35), "reckless_steering_gain": (1.2, 1.6),
                "reckless_lookahead": (0.6, 0.9), "reckless_steering_jitter": (0.02, 0.06),
                "reckless_burst_amplitude": (0.1, 0.25), "reckless_lift_amplitude": (0.05, 0.2)}),
])
def test_default_draw_spans_the_validation_table_ranges(name, ranges):
    p = load_profile(name)
    draws = [draw_parameters(p, np.random.default_rng(seed)) for seed in range(400)]
    for key, (lo, hi) in ranges.items():
        v = np.array([d[key] for d in draws])
        assert v.min() >= lo - 1e-9 and v.max() <= hi + 1e-9, key
        assert v.min() < lo + 0.05 * (hi - lo) and v.max() > hi - 0.05 * (hi - lo), key   # fills it
    s = np.array([d["severity"] for d in draws])
    assert p.severity[0] <= s.min() and s.max() <= p.severity[1]


def test_speeding_and_lane_shift_default_draws_unchanged_per_seed():
    # U[lo, hi] of the old profiles, drawn at the same rng position as the severity now takes
    for name, key, (lo, hi), position in (("speeding", "desired_speed", (0.47, 0.53), 0),
                                          ("lane_shift", "lane_offset", (0.08, 0.15), 5)):
        for seed in range(20):
            u = np.random.default_rng(seed).uniform(size=position + 1)[position]
            assert draw_parameters(load_profile(name), np.random.default_rng(seed))[key] == \
                pytest.approx(lo + u * (hi - lo), abs=1e-12)


@pytest.mark.parametrize("name", SCALED)
def test_severity_draws_inside_range_and_values_follow_the_scale(name):
    p = load_profile(name)
    for severity, (lo, hi) in ((None, p.severity), ((0.1, 0.3), (0.1, 0.3)), ((0.3, 1.0), (0.3, 1.0))):
        for seed in range(50):
            d = draw_parameters(p, np.random.default_rng(seed), severity=severity)
            assert lo <= d["severity"] <= hi
            for key, (subtle, gross) in p.scales.items():
                assert d[key] == pytest.approx(subtle + d["severity"] * (gross - subtle))


@pytest.mark.parametrize("name", SCALED)
def test_scaled_values_monotonic_in_severity(name):
    p = load_profile(name)
    grid = np.linspace(0.0, 1.0, 11)
    for key, (subtle, gross) in p.scales.items():
        v = np.array([draw_parameters(p, np.random.default_rng(0), severity=float(s))[key] for s in grid])
        assert np.all(np.sign(np.diff(v)) == np.sign(gross - subtle)) and subtle != gross, key
        unit, lo_ok, hi_ok, _ = PARAMETERS[key]
        assert lo_ok <= v.min() and v.max() <= hi_ok


def test_fixed_severity_gives_the_endpoints():
    p = load_profile("periodic")
    subtle = draw_parameters(p, np.random.default_rng(3), severity=0.0)
    gross = draw_parameters(p, np.random.default_rng(3), severity=1.0)
    assert subtle["severity"] == 0.0 and gross["severity"] == 1.0
    assert (subtle["steering_amplitude"], subtle["speed_noise_low"], subtle["speed_noise_high"]) == \
        pytest.approx((0.05, -0.04, 0.08))
    assert (gross["steering_amplitude"], gross["speed_noise_low"], gross["speed_noise_high"]) == \
        pytest.approx((0.30, -0.14, 0.255))
    bias = load_profile("steering_bias")
    assert draw_parameters(bias, np.random.default_rng(0), severity=0.0)["steering_bias"] == pytest.approx(0.02)
    assert draw_parameters(bias, np.random.default_rng(0), severity=1.0)["steering_bias"] == pytest.approx(0.12)


def test_same_seed_other_severity_changes_only_the_scaled_parameters():
    p = load_profile("periodic")
    a = draw_parameters(p, np.random.default_rng(7), severity=0.2)
    b = draw_parameters(p, np.random.default_rng(7), severity=(0.6, 0.9))
    changed = {k for k in a if a[k] != b[k]}
    assert changed == set(p.scales) | {"severity"}


def test_severity_argument_on_a_profile_without_scale_changes_nothing():
    p = load_profile("nominal")
    plain = draw_parameters(p, np.random.default_rng(4))
    assert draw_parameters(p, np.random.default_rng(4), severity=0.9) == plain and "severity" not in plain


@pytest.mark.parametrize("severity", [1.5, -0.1, (0.5, 0.2), (0.2, 1.2), (0.1,), "high", True, float("nan")])
def test_bad_severity_argument_refused(severity):
    with pytest.raises(ValueError, match="severity for profile periodic.*0 <= low <= high <= 1"):
        draw_parameters(load_profile("periodic"), np.random.default_rng(0), severity=severity)


def test_severity_in_flat_parameters():
    drawn = draw_parameters(load_profile("lane_shift"), np.random.default_rng(0), severity=0.25)
    names, values = flat_parameters(drawn)
    assert values[names.index("severity")] == 0.25
    assert values[names.index("lane_offset")] == pytest.approx(0.01 + 0.25 * 0.175)
    assert SEVERITY[0] == "-"
    assert "severity" not in flat_parameters(draw_parameters(load_profile("nominal"), np.random.default_rng(0)))[0]


def test_custom_profile_without_severity_key_uses_the_full_scale(tmp_path):
    path = tmp_path / "custom.yaml"
    path.write_text("mode: periodic\nparameters:\n  steering_amplitude: {subtle: 0.0, gross: 0.4}\n"
                    "  speed_noise_low: {subtle: 0.0, gross: -0.1}\n  speed_noise_high: {subtle: 0.0, gross: 0.1}\n")
    p = load_profile(str(path))
    s = [draw_parameters(p, np.random.default_rng(k))["severity"] for k in range(300)]
    assert p.severity == (0.0, 1.0) and min(s) < 0.05 and max(s) > 0.95
