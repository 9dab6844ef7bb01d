"""Resampling, windowing and the online buffer on hand-made pose streams."""
import math

import numpy as np
import pytest

from intersection_manager.windows import (
    PoseWindowBuffer, resample, sliding_windows, window_end_indices, wrap_angle)


def test_resample_linear_hand_checked():
    # x = t, y = 2 - t, yaw = 0.1 t, raw at t = 0.2, 0.7, 1.3, 2.1; grid at 2 Hz: 0.5, 1.0, 1.5, 2.0
    t = np.array([0.2, 0.7, 1.3, 2.1])
    poses = np.stack([t, 2 - t, 0.1 * t], axis=1)
    (seg,) = resample(t, poses, rate_hz=2.0, max_gap_s=1.0)
    t2, p2 = seg
    np.testing.assert_allclose(t2, [0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(p2[:, 0], [0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(p2[:, 1], [1.5, 1.0, 0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(p2[:, 2], [0.05, 0.10, 0.15, 0.20])


def test_resample_nonlinear_values_hand_checked():
    # x jumps 0 -> 10 between t=0 and t=1: at 0.5 it is 5; y constant; includes grid point at t=0
    t = np.array([0.0, 1.0, 1.4])
    poses = np.array([[0.0, 3.0, 0.0], [10.0, 3.0, 0.0], [10.0, 7.0, 0.0]])
    (seg,) = resample(t, poses, 2.0, 1.0)
    np.testing.assert_allclose(seg[0], [0.0, 0.5, 1.0])
    np.testing.assert_allclose(seg[1][:, 0], [0.0, 5.0, 10.0])
    np.testing.assert_allclose(seg[1][:, 1], [3.0, 3.0, 3.0])


def test_resample_yaw_across_pi_is_interpolated_on_short_arc():
    # yaw 3.0 rad -> -3.0 rad (i.e. +0.283 rad across pi); midpoint must be near +-pi, not 0
    t = np.array([0.0, 1.0])
    poses = np.array([[0, 0, 3.0], [0, 0, -3.0]])
    (seg,) = resample(t, poses, 2.0, 2.0)
    mid = seg[1][1, 2]
    expected = wrap_angle(3.0 + 0.5 * (2 * math.pi - 6.0))  # = wrap(pi) = -pi
    assert abs(wrap_angle(mid - expected)) < 1e-12
    assert abs(abs(mid) - math.pi) < 1e-12
    assert -math.pi <= seg[1][:, 2].min() and seg[1][:, 2].max() < math.pi


def test_resample_splits_at_gap_and_never_interpolates_across():
    t = np.array([0.0, 0.3, 0.6, 1.0, 3.0, 3.2, 3.6])  # 2 s dropout between 1.0 and 3.0
    poses = np.stack([t, np.zeros_like(t), np.zeros_like(t)], axis=1)
    segs = resample(t, poses, 2.0, max_gap_s=0.5)
    assert len(segs) == 2
    np.testing.assert_allclose(segs[0][0], [0.0, 0.5, 1.0])
    np.testing.assert_allclose(segs[1][0], [3.0, 3.5])
    assert not np.any((segs[0][0] > 1.0) & (segs[0][0] < 3.0))


def test_resample_rejects_bad_streams():
    with pytest.raises(ValueError, match="strictly increasing"):
        resample([0.0, 0.5, 0.4], np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        resample([0.0, 0.5], np.array([[0, 0, 0], [np.nan, 0, 0]]))
    with pytest.raises(ValueError, match="rate_hz"):
        resample([0.0], np.zeros((1, 3)), rate_hz=0)


def test_sliding_windows_hand_checked():
    poses = np.arange(7 * 3, dtype=float).reshape(7, 3)
    w = sliding_windows(poses, L=3, stride=2)
    assert w.shape == (3, 3, 3)  # starts at rows 0, 2, 4
    np.testing.assert_array_equal(w[1], poses[2:5])
    np.testing.assert_array_equal(w[2], poses[4:7])
    np.testing.assert_array_equal(window_end_indices(7, 3, 2), [2, 4, 6])
    assert sliding_windows(poses, L=8).shape == (0, 8, 3)
    w[0, 0, 0] = -1.0  # a copy, not a view into the input
    assert poses[0, 0] == 0.0


def _raw_stream(seed=0, n=3000, hz=100.0):
    rng = np.random.default_rng(seed)
    t = 1000.123 + np.arange(n) / hz + rng.uniform(-2e-3, 2e-3, n)
    yaw = wrap_angle(0.8 * np.sin(0.3 * (t - t[0])) * 5.0)  # wraps through +-pi several times
    x = np.cos(0.2 * t) * 3
    y = np.sin(0.2 * t) * 2
    return t, np.stack([x, y, yaw], axis=1)


def test_online_buffer_equals_offline_windows():
    t, poses = _raw_stream()
    t = np.concatenate([t[:1500], t[1500:] + 2.0])  # one 2 s dropout
    L = 8
    segs = resample(t, poses, 2.0, 0.5)
    offline = [sliding_windows(p, L, 1) for _, p in segs]
    offline_t = [tt[window_end_indices(len(tt), L, 1)] for tt, _ in segs]
    buf = PoseWindowBuffer(L=L, rate_hz=2.0, max_gap_s=0.5)
    online, online_t = [], []
    for row_t, (x, y, th) in zip(t, poses):
        before = buf.n_samples
        assert buf.push(row_t, x, y, th)
        if buf.n_samples != before and buf.window() is not None:
            online.append(buf.window())
            online_t.append(buf.last_sample_time)
    off = np.concatenate(offline)
    assert buf.gaps == 1
    assert len(online) == len(off) > 10
    np.testing.assert_allclose(np.array(online_t), np.concatenate(offline_t))
    diff = np.array(online) - off
    diff[..., 2] = wrap_angle(diff[..., 2])
    assert np.abs(diff).max() < 1e-9


def test_online_buffer_drops_and_counts_bad_poses():
    buf = PoseWindowBuffer(L=2, rate_hz=2.0, max_gap_s=0.5)
    assert buf.push(0.0, 0, 0, 0)
    assert not buf.push(0.1, np.nan, 0, 0)
    assert not buf.push(0.1, 0, 0, np.inf)
    assert buf.push(0.2, 1, 0, 0)
    assert not buf.push(0.1, 1, 0, 0)
    assert not buf.push(0.2, 1, 0, 0)
    assert buf.window() is None  # only the t=0 sample so far
    assert buf.push(0.5, 2.5, 0, 0)  # grid 0.5 -> x = 2.5
    np.testing.assert_allclose(buf.window(), [[0, 0, 0], [2.5, 0, 0]])
    assert dict(buf.dropped) == {"non_finite": 2, "out_of_order": 1, "duplicate": 1}


def test_online_buffer_resets_on_gap():
    buf = PoseWindowBuffer(L=2, rate_hz=2.0, max_gap_s=0.5)
    for tt in (0.0, 0.25, 0.5):
        buf.push(tt, tt, 0, 0)
    assert buf.window() is not None
    buf.push(1.6, 0, 0, 0)  # 1.1 s gap
    assert buf.gaps == 1 and buf.window() is None
    buf.push(2.0, 1, 0, 0)
    buf.push(2.5, 2, 0, 0)
    np.testing.assert_allclose(buf.window()[:, 0], [1, 2])


def test_online_ring_wraps_in_order():
    buf = PoseWindowBuffer(L=3, rate_hz=2.0, max_gap_s=1.0)
    for k in range(10):
        buf.push(k * 0.5, float(k), 0, 0)
    np.testing.assert_allclose(buf.window()[:, 0], [7, 8, 9])
