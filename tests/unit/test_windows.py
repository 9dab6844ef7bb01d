"""Resampling, windowing and the online buffer on hand-made pose streams."""
import math
from collections import Counter

import numpy as np
import pytest

from intersection_manager.windows import (
    PoseWindowBuffer, gap_rule, gate_stream, resample, sliding_windows, window_end_indices, wrap_angle)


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


# ---- gaps and outliers: one rule (gap_rule) for resample and the online buffer -------------------
class RecordingBuffer(PoseWindowBuffer):
    """The buffer with every grid sample it makes recorded as (segment = resets so far, t, x, y, yaw)."""

    def __init__(self, *args, **kw):
        self.samples = []
        super().__init__(*args, **kw)

    def _emit(self, g, x, y, yaw):
        super()._emit(g, x, y, yaw)
        self.samples.append((self.gaps, g, *self._ring[(self._head - 1) % self.L]))


def gappy_stream():
    """100 Hz poses with a 0.8 s and a 2 s gap (the car carried 4 m away in it), two single-frame
    outliers and a three-frame identity swap (0.4 m off)."""
    t, poses = _raw_stream(seed=3, n=4000)                      # t from ~1000.1 to ~1040.1
    keep = ~(((t > 1010.0) & (t < 1010.8)) | ((t > 1020.0) & (t < 1022.0)))
    t, poses = t[keep], poses[keep].copy()
    poses[t > 1021.0, 0] += 4.0                                  # relocated during the long gap
    i = np.searchsorted(t, [1005.0, 1015.0, 1030.0])
    poses[i[0], 0] += 0.6
    poses[i[1], 1] -= 0.9
    poses[i[2]:i[2] + 3, 0] += 0.4
    return t, poses


def test_resample_and_the_online_buffer_bridge_and_gate_alike():
    t, poses = gappy_stream()
    counts = Counter()
    segs = resample(t, poses, 2.0, max_gap_s=0.5, bridge_gap_s=1.0, max_plausible_speed_mps=3.0, counts=counts)
    buf = RecordingBuffer(L=3, rate_hz=2.0, max_gap_s=0.5, bridge_gap_s=1.0, max_plausible_speed_mps=3.0)
    accepted = [buf.push(tt, *p) for tt, p in zip(t, poses)]
    assert len(segs) == 2                                        # split at the 2 s gap only
    assert any(1010.0 < g < 1010.8 for g in segs[0][0])          # the 0.8 s gap was interpolated across
    online = np.array(buf.samples)
    assert np.array_equal(online[:, 0], np.concatenate([np.full(len(s[0]), k) for k, s in enumerate(segs)]))
    np.testing.assert_allclose(online[:, 1], np.concatenate([s[0] for s in segs]), rtol=0, atol=1e-9)
    diff = online[:, 2:] - np.concatenate([s[1] for s in segs])
    diff[:, 2] = wrap_angle(diff[:, 2])
    assert np.abs(diff).max() < 1e-9
    assert counts == Counter(implausible_jump=5, bridged=1, gaps=1)
    assert (buf.dropped["implausible_jump"], buf.bridged, buf.gaps) == (5, 1, 1)
    assert accepted.count(False) == 5
    # no grid sample carries an outlier: the path is smooth apart from the relocation
    assert (np.hypot(*np.diff(segs[0][1][:, :2], axis=0).T) < 0.5 * 1.5).all()
    assert segs[1][1][0, 0] - np.interp(segs[1][0][0], t, poses[:, 0]) == pytest.approx(0, abs=1e-9)


def test_gate_off_and_bridge_off_are_the_split_at_every_dropout_of_before():
    t, poses = gappy_stream()
    counts = Counter()
    segs = resample(t, poses, 2.0, 0.5, counts=counts)
    assert len(segs) == 3 and counts == Counter(gaps=2)          # the 0.8 s gap splits too; outliers kept
    buf = RecordingBuffer(L=3, rate_hz=2.0, max_gap_s=0.5)
    assert all(buf.push(tt, *p) for tt, p in zip(t, poses))
    np.testing.assert_allclose(np.array(buf.samples)[:, 1], np.concatenate([s[0] for s in segs]), atol=1e-9)


def test_a_jump_without_a_gap_is_refused_until_it_is_plausible_or_the_gap_resets():
    # the mocap starts reporting the car 2 m away and stays there: refused while 2 m / dt > 3 m/s
    t = np.round(np.arange(0, 3.0, 0.01), 6)
    x = np.where(t < 1.0, 0.0, 2.0)
    poses = np.column_stack([x, np.zeros_like(t), np.zeros_like(t)])
    buf = PoseWindowBuffer(L=2, rate_hz=2.0, max_gap_s=0.5, bridge_gap_s=1.0, max_plausible_speed_mps=3.0)
    ok = np.array([buf.push(tt, *p) for tt, p in zip(t, poses)])
    first = t[(t >= 1.0) & ok][0]
    assert first == pytest.approx(0.99 + 2.0 / 3.0, abs=0.011)  # 2 m from the pose at 0.99 s at 3 m/s
    assert buf.dropped["implausible_jump"] == int(round((first - 1.0) / 0.01)) and buf.gaps == 0
    keep = gate_stream(t, poses[:, :2], 0.5, 1.0, 3.0)
    assert np.array_equal(keep, ok)
    # with a gap longer than bridge_gap_s before it the same jump starts a new segment at once
    buf = PoseWindowBuffer(L=2, rate_hz=2.0, max_gap_s=0.5, bridge_gap_s=1.0, max_plausible_speed_mps=3.0)
    assert buf.push(0.0, 0, 0, 0) and buf.push(1.2, 20.0, 0, 0) and buf.gaps == 1


def test_gap_parameters_are_checked():
    with pytest.raises(ValueError, match="bridge_gap_s"):
        resample([0.0], np.zeros((1, 3)), 2.0, 0.5, bridge_gap_s=0.2)
    with pytest.raises(ValueError, match="max_plausible_speed_mps"):
        PoseWindowBuffer(2, 2.0, 0.5, 1.0, max_plausible_speed_mps=0.0)
    with pytest.raises(ValueError, match="max_plausible_speed_mps"):
        PoseWindowBuffer(2, 2.0, 0.5, 1.0, max_plausible_speed_mps=float("nan"))
    assert gap_rule(1.5, 100.0, 0.5, 1.0, 3.0) == "reset"       # a long gap is never an outlier
    assert gap_rule(0.8, 1.0, 0.5, 1.0, 3.0) == "bridge"
    assert gap_rule(0.8, 2.5, 0.5, 1.0, 3.0) == "implausible_jump"
    assert gap_rule(0.01, 0.02, 0.5, 1.0, 3.0) == "accept"
