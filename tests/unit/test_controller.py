"""Controller tracking and command clamping."""
import math

import numpy as np
import pytest

from minicity_autonomy.controller import Controller, ControllerParams, lookahead_point, load_controller_params
from minicity_autonomy.limits import Limits, clamp_command, load_limits, rate_limit_command


def simulate(path, pose, steps=600, dt=0.05, desired=0.3, wheelbase=0.33):
    """Kinematic bicycle with first-order speed lag; returns the pose history [steps,3] and speeds."""
    ctl = Controller(ControllerParams(wheelbase=wheelbase), Limits())
    x, y, yaw = pose
    v = 0.0
    hist, speeds = [], []
    for k in range(steps):
        out = ctl.step(k * dt, (x, y, yaw), path, desired, v)
        v += (out.speed - v) * (1 - math.exp(-dt / 0.3))
        x += v * math.cos(yaw) * dt
        y += v * math.sin(yaw) * dt
        yaw += v / wheelbase * math.tan(out.steering_angle) * dt
        hist.append((x, y, yaw))
        speeds.append(v)
    return np.array(hist), np.array(speeds)


def test_converges_onto_straight_line():
    path = np.column_stack((np.linspace(-1, 30, 600), np.zeros(600)))
    hist, speeds = simulate(path, (0.0, 0.3, 0.4))  # 0.3 m off, heading 23 deg away
    assert abs(hist[-1, 1]) < 0.01
    assert abs(hist[-1, 2]) < 0.02
    assert abs(speeds[-100:].mean() - 0.3) < 0.01


def test_tracks_circle():
    r = 1.5
    th = np.linspace(0, 4 * math.pi, 2000)
    path = np.column_stack((r * np.sin(th), r - r * np.cos(th)))  # CCW circle through origin heading +x
    hist, _ = simulate(path, (0.0, -0.1, 0.0), steps=800)
    radial = np.hypot(hist[300:, 0], hist[300:, 1] - r)
    # pure pursuit cuts slightly inside a circle; with L=0.25..0.5 m at r=1.5 m that is a few cm
    assert np.max(np.abs(radial - r)) < 0.04


def test_lookahead_point_on_line():
    path = np.column_stack((np.linspace(-1, 5, 61), np.full(61, 0.3)))
    p = lookahead_point(path, 0.5)
    assert p[0] == pytest.approx(0.4, abs=1e-6) and p[1] == pytest.approx(0.3)


def test_steering_sign_and_value():
    # target 1 m ahead, 0.2 m left: curvature = 2*y/ld^2
    ctl = Controller(ControllerParams(lookahead_min=1.0198, lookahead_max=1.0198, lookahead_time=0.0))
    path = np.array([[0.0, 0.2], [1.0, 0.2], [2.0, 0.2]])
    steer, curv, _ = ctl.steering(path, 0.0)
    target_x = math.sqrt(1.0198**2 - 0.04)
    assert curv == pytest.approx(2 * 0.2 / 1.0198**2, rel=1e-3)
    assert steer == pytest.approx(math.atan(0.33 * curv), rel=1e-3) and target_x > 0.99


def test_pi_anti_windup_bounds_integral():
    ctl = Controller(ControllerParams(speed_ki=1.0, speed_integral_limit=0.2), Limits(max_speed=1.5))
    for k in range(400):  # the car never moves: the error persists for 20 s
        out = ctl.speed_command(k * 0.05, 0.3, 0.0)
    assert out == pytest.approx(0.3 + 0.5 * 0.3 + 0.2, abs=1e-6)


def test_zero_desired_speed_stops_and_resets_integral():
    ctl = Controller()
    for k in range(50):
        ctl.speed_command(k * 0.05, 0.3, 0.1)
    assert ctl.speed_command(2.6, 0.0, 0.3) == 0.0
    assert ctl._integral == 0.0


def test_no_path_or_bad_pose_gives_zero_command():
    ctl = Controller()
    assert ctl.step(0.0, (0, 0, 0), None, 0.3).speed == 0.0
    out = ctl.step(0.1, (float("nan"), 0, 0), np.zeros((5, 2)), 0.3)
    assert (out.steering_angle, out.speed) == (0.0, 0.0)


def test_clamp_command():
    lim = Limits()
    assert clamp_command(1.0, 3.0, lim) == (0.42, 1.5)
    assert clamp_command(-1.0, -3.0, lim) == (-0.42, -0.5)
    assert clamp_command(0.1, float("nan"), lim) == (0.1, 0.0)
    assert clamp_command(float("nan"), 0.3, lim) == (0.0, 0.0)
    assert clamp_command(0.1, float("inf"), lim) == (0.1, 0.0)


def test_rate_limit():
    lim = Limits(max_steering_rate=2.0, max_acceleration=1.0, max_deceleration=3.0)
    assert rate_limit_command((0.0, 0.0), (0.4, 1.0), 0.1, lim) == pytest.approx((0.2, 0.1))
    assert rate_limit_command((0.0, 1.0), (0.0, 0.0), 0.1, lim) == pytest.approx((0.0, 0.7))


def test_yaml_configs_load_and_bad_values_named(tmp_path):
    assert load_limits().max_steering_angle == 0.42
    assert load_controller_params().wheelbase > 0
    bad = tmp_path / "limits.yaml"
    bad.write_text("max_speed: -1\n")
    with pytest.raises(ValueError, match="limits.yaml.*max_speed"):
        load_limits(str(bad))
    bad.write_text("max_sped: 1\n")
    with pytest.raises(ValueError, match="limits.yaml: unknown key.*max_sped"):
        load_limits(str(bad))
