"""Vehicle model: bicycle kinematics, delay/lag responses, limits, footprints, NaN rejection."""
import math

import numpy as np
import pytest

from minicity_sim.vehicle import Fleet, VehicleParams, colliding_pairs, rectangles_overlap

DT = 0.01


def _fit_circle(xy):
    """Algebraic least-squares circle fit: (cx, cy, r)."""
    a = np.column_stack([2 * xy[:, 0], 2 * xy[:, 1], np.ones(len(xy))])
    b = np.sum(xy ** 2, axis=1)
    cx, cy, c = np.linalg.lstsq(a, b, rcond=None)[0]
    return cx, cy, math.sqrt(c + cx ** 2 + cy ** 2)


@pytest.mark.parametrize("steer", [0.15, 0.3, -0.4])
def test_constant_steering_circle_radius(steer):
    fleet = Fleet(VehicleParams(), 1)
    fleet.set_commands([steer], [0.4])
    for _ in range(400):                                # settle delay and lags
        fleet.step(DT)
    xy = []
    for _ in range(2500):
        fleet.step(DT)
        xy.append((fleet.x[0], fleet.y[0]))
    _, _, r = _fit_circle(np.array(xy))
    assert r == pytest.approx(0.33 / math.tan(abs(steer)), rel=2e-3)
    assert fleet.steer[0] == pytest.approx(steer, abs=1e-6)


def test_vectorised_cars_match_single_cars():
    cmds = [(0.1, 0.3), (-0.25, 0.5), (0.4, 0.2)]
    many = Fleet(VehicleParams(), 3)
    many.reset([0.0, 1.0, 2.0], [0.0, 0.5, -1.0], [0.0, 1.0, -2.0])
    many.set_commands([c[0] for c in cmds], [c[1] for c in cmds])
    singles = []
    for i, (d, v) in enumerate(cmds):
        f = Fleet(VehicleParams(), 1)
        f.reset(many.x[i], many.y[i], many.yaw[i])
        f.set_commands([d], [v])
        singles.append(f)
    for _ in range(300):
        many.step(DT)
        for f in singles:
            f.step(DT)
    assert np.allclose(many.state, np.vstack([f.state for f in singles]), atol=1e-12)


def _step_response(params, steer, speed, t_end):
    fleet = Fleet(params, 1)
    fleet.set_commands([steer], [speed])
    t, ts, vs, ds = 0.0, [], [], []
    while t < t_end - 1e-9:
        fleet.step(DT)
        t += DT
        ts.append(t), vs.append(fleet.speed[0]), ds.append(fleet.steer[0])
    return np.array(ts), np.array(vs), np.array(ds)


def test_speed_delay_and_lag_match_parameters():
    p = VehicleParams()
    t, v, _ = _step_response(p, 0.0, 0.4, 3.0)
    assert np.all(v[t < p.command_delay - 1e-9] == 0.0)          # nothing before the delay
    v_tau = np.interp(p.command_delay + p.speed_tau, t, v)
    assert v_tau == pytest.approx(0.4 * (1 - math.exp(-1)), rel=0.02)   # 63 % at tau after delay
    assert v[-1] == pytest.approx(0.4, rel=1e-3)


def test_steering_delay_and_lag_match_parameters():
    p = VehicleParams()
    t, _, d = _step_response(p, 0.2, 0.0, 1.0)
    assert np.all(d[t < p.command_delay - 1e-9] == 0.0)
    d_tau = np.interp(p.command_delay + p.steer_tau, t, d)
    assert d_tau == pytest.approx(0.2 * (1 - math.exp(-1)), rel=0.02)


def test_other_delay_and_tau_values_are_honoured():
    p = VehicleParams(command_delay=0.05, speed_tau=0.5)
    t, v, _ = _step_response(p, 0.0, 0.3, 3.0)
    assert np.all(v[t < 0.05 - 1e-9] == 0.0) and v[t > 0.06][0] > 0
    assert np.interp(0.55, t, v) == pytest.approx(0.3 * (1 - math.exp(-1)), rel=0.02)


def test_steering_rate_and_angle_limits():
    p = VehicleParams(steer_tau=0.005, integration_dt=0.005)    # lag negligible: rate limit shows
    t, _, d = _step_response(p, 1.0, 0.0, 0.6)                  # 1 rad command, clipped to 0.42
    ramp = (t > p.command_delay + 0.01) & (t < p.command_delay + 0.1)
    assert np.allclose(np.diff(d[ramp]) / DT, p.max_steer_rate, rtol=1e-6)
    assert d.max() == pytest.approx(p.max_steer)


def test_speed_and_accel_limits():
    p = VehicleParams(speed_tau=0.01)
    t, v, _ = _step_response(p, 0.0, 9.0, 2.0)
    ramp = (t > p.command_delay + 0.02) & (v < 1.0)
    assert np.allclose(np.diff(v[ramp]) / DT, p.max_accel, rtol=1e-6)
    assert v.max() == pytest.approx(p.max_speed)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_command_rejected_and_last_safe_kept(bad, caplog):
    fleet = Fleet(VehicleParams(), 2)
    assert fleet.set_commands([0.1, 0.1], [0.3, 0.3]).all()
    ok = fleet.set_commands([bad, 0.2], [0.3, bad])
    assert ok.tolist() == [False, False]
    ok = fleet.set_commands([0.05, bad], [0.25, 0.3])
    assert ok.tolist() == [True, False]
    assert fleet.cmd_steer.tolist() == [0.05, 0.1] and fleet.cmd_speed.tolist() == [0.25, 0.3]
    for _ in range(100):
        fleet.step(DT)
    assert np.isfinite(fleet.state).all()
    assert fleet.rejected.tolist() == [1, 2]
    assert "rejected non-finite command" in caplog.text


def test_params_from_yaml_and_bad_params(tmp_path):
    p = VehicleParams.from_yaml()
    assert p.wheelbase == pytest.approx(0.33) and p.max_steer == pytest.approx(0.42)
    assert p.integration_dt <= 0.01
    bad = tmp_path / "veh.yaml"
    bad.write_text("wheelbase: 0.33\nwheel_base: 0.3\n")
    with pytest.raises(ValueError, match=r"veh\.yaml.*wheel_base"):
        VehicleParams.from_yaml(bad)
    bad.write_text("steer_tau: -0.1\n")
    with pytest.raises(ValueError, match=r"veh\.yaml.*steer_tau"):
        VehicleParams.from_yaml(bad)
    with pytest.raises(ValueError, match="integration_dt"):
        VehicleParams(integration_dt=0.05)
    with pytest.raises(FileNotFoundError, match="nope.yaml"):
        VehicleParams.from_yaml(tmp_path / "nope.yaml")


# ---- the speeding failure: same controller, more oscillation and overshoot at 0.5 m/s ---------
def _reference_path():
    """3 m straight east, a left quarter circle of radius 1 m about (0, 1), 3 m straight north."""
    a = np.column_stack([np.linspace(-3, 0, 301), np.zeros(301)])
    th = np.linspace(-np.pi / 2, 0, 158)[1:]
    b = np.column_stack([np.cos(th), 1.0 + np.sin(th)])
    c = np.column_stack([np.ones(300), 1.0 + np.linspace(0, 3, 301)[1:]])
    return np.vstack([a, b, c])


def _drive_pure_pursuit(speed, lookahead=0.3, y0=0.1, rate_hz=20.0):
    """Pure pursuit (fixed lookahead, tuned for 0.3 m/s) from 0.1 m left of the path."""
    path = _reference_path()
    fleet = Fleet(VehicleParams(), 1)
    fleet.reset(-3.0, y0, 0.0, speed=speed)
    xy, steer, t, next_cmd = [], [], 0.0, 0.0
    while fleet.y[0] < 3.5 and t < 40:
        if t >= next_cmd - 1e-9:
            d = np.hypot(path[:, 0] - fleet.x[0], path[:, 1] - fleet.y[0])
            ahead = np.flatnonzero((d >= lookahead) & (np.arange(len(path)) > np.argmin(d)))
            tx, ty = path[ahead[0]] if len(ahead) else path[-1]
            alpha = math.atan2(ty - fleet.y[0], tx - fleet.x[0]) - fleet.yaw[0]
            fleet.set_commands([math.atan2(2 * 0.33 * math.sin(alpha), lookahead)], [speed])
            next_cmd += 1.0 / rate_hz
        fleet.step(DT)
        t += DT
        xy.append((fleet.x[0], fleet.y[0]))
        steer.append(fleet.steer[0])
    xy, steer = np.array(xy), np.array(steer)
    straight = xy[:, 0] < -0.3
    crossing = -xy[straight, 1].min()                 # overshoot past the line after the offset
    arc = (xy[:, 0] >= 0) & (xy[:, 1] <= 1)
    wide = max((np.hypot(xy[arc, 0], xy[arc, 1] - 1) - 1).max(), (xy[xy[:, 1] > 1, 0] - 1).max())
    steer_travel = np.abs(np.diff(steer)).sum()       # total steering motion, rad
    return crossing, wide, steer_travel


def test_speeding_oscillates_and_overshoots_more():
    slow = _drive_pure_pursuit(0.3)
    fast = _drive_pure_pursuit(0.5)
    assert fast[0] > 2.5 * slow[0] and fast[0] > 0.02     # lateral overshoot after the offset
    assert fast[1] > 2.5 * slow[1] and fast[1] > 0.01     # goes wide out of the 1 m turn
    assert fast[2] > 1.8 * slow[2]                        # steering works much harder


# ---- footprints and collisions ----------------------------------------------------------------
def test_footprint_corners():
    fleet = Fleet(VehicleParams(), 1)
    fleet.reset(1.0, 2.0, math.pi / 2)
    c = fleet.footprints()[0]
    # length 0.5 along +y from 0.085 behind the rear axle, width 0.25 along x
    assert np.allclose(c, [[1.125, 1.915], [1.125, 2.415], [0.875, 2.415], [0.875, 1.915]])


def test_rectangles_overlap_hand_cases():
    fleet = Fleet(VehicleParams(), 2)
    fleet.reset([0.0, 0.0], [0.0, 0.30], [0.0, 0.0])          # side by side, 0.05 m gap
    assert colliding_pairs(fleet.footprints()) == []
    fleet.reset([0.0, 0.0], [0.0, 0.20], [0.0, 0.0])          # 0.05 m overlap
    assert colliding_pairs(fleet.footprints()) == [(0, 1)]
    # a car rotated 45 deg whose corner points at the other's corner: circles overlap, SAT separates
    fleet.reset([0.0, 0.62], [0.0, 0.30], [0.0, math.pi / 4])
    assert colliding_pairs(fleet.footprints()) == []
    fleet.reset([0.0, 0.30], [0.0, 0.10], [0.0, math.pi / 2])  # T-bone
    assert colliding_pairs(fleet.footprints()) == [(0, 1)]
    sq = np.array([[[0, 0], [1, 0], [1, 1], [0, 1]]], float)
    assert rectangles_overlap(sq, sq + [0.99, 0.99]).tolist() == [True]
    assert rectangles_overlap(sq, sq + [1.01, 0.0]).tolist() == [False]
