"""Simulated motion capture: noise statistics, dropouts, sample rate, config errors."""
import math

import numpy as np
import pytest

from minicity_sim.mocap import Mocap, MocapParams, quaternion_to_yaw, yaw_to_quaternion

POSE = np.array([[1.0, -2.0, 0.7], [-0.5, 3.0, -3.1]])


def test_noise_statistics_match_params():
    p = MocapParams(position_noise_std_m=0.001, yaw_noise_std_rad=0.005, dropout_rate_per_s=0.0)
    mocap = Mocap(p, 2, np.random.default_rng(0))
    samples = np.array([mocap.sample(k * 0.01, POSE)[1] for k in range(20000)])   # [K,2,3]
    truth = mocap.body_poses(POSE)
    assert np.allclose(truth[0, :2], [1.0 + 0.165 * math.cos(0.7), -2.0 + 0.165 * math.sin(0.7)])
    err = samples - truth
    err[..., 2] = (err[..., 2] + np.pi) % (2 * np.pi) - np.pi                       # yaw near +-pi
    std = err.reshape(-1, 3).std(axis=0)
    # std of a 40000-sample std estimate is ~0.35 %: 3 % bounds cannot pass by luck
    assert std[:2] == pytest.approx([0.001, 0.001], rel=0.03)
    assert std[2] == pytest.approx(0.005, rel=0.03)
    assert np.abs(err.reshape(-1, 3).mean(axis=0)).max() < 1e-4


def test_dropouts_rate_and_duration():
    p = MocapParams(dropout_rate_per_s=1.0, dropout_duration_s=(0.1, 0.2))
    n_cars = 50
    mocap = Mocap(p, n_cars, np.random.default_rng(1))
    poses = np.zeros((n_cars, 3))
    visible = np.array([mocap.sample(k * 0.01, poses)[0] for k in range(2000)])   # 20 s x 50 cars
    runs = []
    for car in visible.T:
        edges = np.flatnonzero(np.diff(np.concatenate([[1], car.astype(int), [1]])))
        ends, starts = edges[1::2], edges[::2]
        complete = ends < len(car)                               # not cut off by the window end
        runs.extend((ends - starts)[complete].tolist())          # lengths of the dropped runs
    runs = np.array(runs)
    assert runs.min() >= 10 and runs.max() <= 21            # 0.1 .. 0.2 s at 100 Hz
    # renewal process: a dropout starts ~1/s while visible -> 1000 car-s / (1 + 0.15 s) starts
    assert len(runs) == pytest.approx(1000 / 1.15, rel=0.12)
    assert (~visible).mean() == pytest.approx(0.15 / 1.15, rel=0.12)


def test_dropped_samples_are_nan_and_seeded_runs_repeat():
    p = MocapParams(dropout_rate_per_s=5.0)
    a = Mocap(p, 2, np.random.default_rng(7))
    b = Mocap(p, 2, np.random.default_rng(7))
    for k in range(300):
        va, pa = a.sample(k * 0.01, POSE)
        vb, pb = b.sample(k * 0.01, POSE)
        assert np.array_equal(va, vb) and np.array_equal(pa, pb, equal_nan=True)
        assert np.isnan(pa[~va]).all() and np.isfinite(pa[va]).all()


@pytest.mark.parametrize("rate, step", [(100.0, 0.01), (100.0, 0.003), (50.0, 0.01)])
def test_poll_rate(rate, step):
    mocap = Mocap(MocapParams(rate_hz=rate), 1, np.random.default_rng(0))
    stamps = []
    for k in range(int(round(2.0 / step))):
        out = mocap.poll(k * step, POSE[:1])
        if out is not None:
            stamps.append(out[0])
    assert len(stamps) == pytest.approx(2.0 * rate, abs=1)
    assert np.allclose(np.diff(stamps), 1.0 / rate)


def test_quaternion_round_trip():
    yaw = np.array([-3.0, -1.0, 0.0, 0.5, 3.1])
    assert np.allclose(quaternion_to_yaw(*yaw_to_quaternion(yaw)), yaw)


def test_params_yaml_and_errors(tmp_path):
    p = MocapParams.from_yaml()
    assert p.rate_hz == 100.0 and p.topic("car2") == "/vrpn_client_node/car2/pose"
    bad = tmp_path / "mocap.yaml"
    bad.write_text("rate_hz: -5\n")
    with pytest.raises(ValueError, match=r"mocap\.yaml.*rate_hz"):
        MocapParams.from_yaml(bad)
    bad.write_text("dropout_duration_s: [0.3, 0.1]\n")
    with pytest.raises(ValueError, match=r"mocap\.yaml.*dropout_duration_s"):
        MocapParams.from_yaml(bad)
    bad.write_text("noise: 1\n")
    with pytest.raises(ValueError, match=r"mocap\.yaml.*noise"):
        MocapParams.from_yaml(bad)
