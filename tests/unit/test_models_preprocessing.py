"""Preprocessing (part of every model): local frame, yaw unwrapping, features, normalization."""
import math

import numpy as np
import pytest

from intersection_manager.preprocessing import Preprocessor, fft_magnitudes, speeds, to_local_frame
from intersection_manager.windows import wrap_angle


def arc_window(heading0, L=20, rate_hz=2.0, v=0.3, turn_rate=0.2, origin=(1.0, -2.0)):
    """Poses of a car on an arc starting at ``origin`` with heading ``heading0`` (theta wrapped)."""
    t = np.arange(L) / rate_hz
    theta = heading0 + turn_rate * t
    # exact arc: x = x0 + v/w (sin(th) - sin(th0)), y = y0 - v/w (cos(th) - cos(th0))
    x = origin[0] + v / turn_rate * (np.sin(theta) - math.sin(heading0))
    y = origin[1] - v / turn_rate * (np.cos(theta) - math.cos(heading0))
    return np.stack([x, y, wrap_angle(theta)], axis=1)[None]


def test_window_crossing_pi_gives_the_same_features_as_away_from_pi():
    crossing = arc_window(math.pi - 0.8)  # theta goes through +pi -> -pi inside the window
    assert np.abs(np.diff(crossing[0, :, 2])).max() > 5  # the raw yaw really wraps
    away = arc_window(0.3, origin=(-4.0, 3.0))
    for featurizer in ("sequence", "flat", "speed", "fft"):
        pre = Preprocessor(featurizer).fit(np.concatenate([crossing, away, arc_window(1.0)]))
        np.testing.assert_allclose(pre.transform(crossing), pre.transform(away), atol=1e-5, err_msg=featurizer)


def test_local_frame_of_a_straight_drive():
    L = 5
    # driving "north" (theta = pi/2) at 0.5 m per step from (3, 4)
    X = np.array([[[3.0, 4.0 + 0.5 * i, math.pi / 2] for i in range(L)]])
    local = to_local_frame(X, "last")
    np.testing.assert_allclose(local[0, :, 0], [-2.0, -1.5, -1.0, -0.5, 0.0], atol=1e-12)  # behind the car
    np.testing.assert_allclose(local[0, :, 1:], 0.0, atol=1e-12)
    first = to_local_frame(X, "first")
    np.testing.assert_allclose(first[0, :, 0], [0.0, 0.5, 1.0, 1.5, 2.0], atol=1e-12)


def test_speeds_and_fft_by_hand():
    X = np.zeros((1, 4, 3))
    X[0, :, 0] = [0.0, 0.1, 0.3, 0.6]  # 2 Hz: gradient (0.1, 0.15, 0.25, 0.3) m per step -> x2 m/s
    np.testing.assert_allclose(speeds(X, 2.0)[0], [0.2, 0.3, 0.5, 0.6])
    local = np.zeros((1, 4, 3))
    local[0, :, 2] = [1.0, -1.0, 1.0, -1.0]  # pure Nyquist mode: |rfft| = (0, 0, 4)
    np.testing.assert_allclose(fft_magnitudes(local)[0], [0, 0, 0, 0, 0, 4], atol=1e-12)


def test_normalization_fitted_on_train_and_round_trips():
    rng = np.random.default_rng(0)
    X = np.concatenate([arc_window(h, turn_rate=w) for h, w in zip(rng.uniform(-3, 3, 30), rng.uniform(-0.5, 0.5, 30))])
    pre = Preprocessor("flat").fit(X)
    feats = pre.transform(X)
    varying = np.asarray(pre.std) != 1.0
    np.testing.assert_allclose(feats.mean(axis=0), 0.0, atol=1e-4)
    np.testing.assert_allclose(feats.std(axis=0)[varying], 1.0, atol=1e-3)
    again = Preprocessor.from_dict(pre.to_dict())
    np.testing.assert_array_equal(again.transform(X), feats)


def test_bad_input_is_refused():
    pre = Preprocessor("sequence").fit(arc_window(0.0))
    with pytest.raises(ValueError, match="L=20"):
        pre.transform(np.zeros((2, 10, 3)))
    with pytest.raises(ValueError, match="NaN"):
        pre.transform(np.full((1, 20, 3), np.nan))
    with pytest.raises(RuntimeError, match="before fit"):
        Preprocessor("flat").transform(arc_window(0.0))
    with pytest.raises(ValueError, match="statistics"):
        Preprocessor("flat", mean=[0.0] * 3, std=[1.0] * 3)
