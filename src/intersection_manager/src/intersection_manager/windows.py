"""Pose windows: the one home of "L previous poses sampled at 2 Hz".

Both the offline dataset builder (:func:`resample` + :func:`sliding_windows`) and the online
detector (:class:`PoseWindowBuffer`, one per vehicle) use this module, so a window the model sees
at deployment is built exactly as the windows it was trained on.

Sampling convention (shared by both paths): samples are taken on the ABSOLUTE time grid
``k / rate_hz`` (integer k), so the phase does not depend on where a recording starts. A sample
at grid time g is the linear interpolation of the two raw poses around g (x, y, and yaw on the
unwrapped angle, re-wrapped to [-pi, pi)). A gap between consecutive raw poses longer than
``max_gap_s`` is a dropout: it is never interpolated across, the stream is split there.
Poses are (x m, y m, theta rad) in the world frame; windows are ordered oldest first.
"""
from __future__ import annotations

import math
from collections import Counter

import numpy as np
from minicity_common.geometry import wrap_angle, wrap_angle_scalar as _wrap_scalar

def _check_params(rate_hz: float, max_gap_s: float) -> None:
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be a positive number of Hz, got {rate_hz!r}")
    if not (math.isfinite(max_gap_s) and max_gap_s > 0):
        raise ValueError(f"max_gap_s must be a positive number of seconds, got {max_gap_s!r}")


def _first_grid_index(t0: float, rate_hz: float) -> int:
    return math.ceil(t0 * rate_hz)


def split_at_gaps(t: np.ndarray, max_gap_s: float) -> list[slice]:
    """Slices of ``t`` (sorted) between which no step exceeds ``max_gap_s``."""
    if len(t) == 0:
        return []
    cuts = np.flatnonzero(np.diff(t) > max_gap_s) + 1
    bounds = [0, *cuts.tolist(), len(t)]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


def resample(t, poses, rate_hz: float = 2.0, max_gap_s: float = 0.5):
    """Resample a raw pose stream onto the grid ``k / rate_hz``.

    Args:
        t: [N] strictly increasing timestamps (s), all finite.
        poses: [N, 3] (x m, y m, theta rad), all finite.
        rate_hz: output rate (Hz).
        max_gap_s: a step between raw poses longer than this splits the stream (s).

    Returns:
        list of segments ``(t2 [M], poses2 [M, 3])``; segments without a grid point are omitted.
    """
    _check_params(rate_hz, max_gap_s)
    t = np.asarray(t, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    if t.ndim != 1 or poses.shape != (len(t), 3):
        raise ValueError(f"resample: expected t [N] and poses [N,3], got {t.shape} and {poses.shape}")
    if not (np.isfinite(t).all() and np.isfinite(poses).all()):
        raise ValueError("resample: t and poses must be finite (drop NaN/inf poses first)")
    if len(t) > 1 and not (np.diff(t) > 0).all():
        raise ValueError("resample: timestamps must be strictly increasing (drop backwards/duplicate stamps first)")
    segments = []
    for sl in split_at_gaps(t, max_gap_s):
        ts, ps = t[sl], poses[sl]
        k0 = _first_grid_index(ts[0], rate_hz)
        k1 = math.floor(ts[-1] * rate_hz) + 1
        ks = np.arange(k0, max(k0, k1) + 1, dtype=np.float64)
        grid = ks / rate_hz
        grid = grid[grid <= ts[-1]]  # same inclusion test as PoseWindowBuffer.push
        if len(grid) == 0:
            continue
        yaw = np.unwrap(ps[:, 2])
        out = np.empty((len(grid), 3))
        out[:, 0] = np.interp(grid, ts, ps[:, 0])
        out[:, 1] = np.interp(grid, ts, ps[:, 1])
        out[:, 2] = wrap_angle(np.interp(grid, ts, yaw))
        segments.append((grid, out))
    return segments


def sliding_windows(poses, L: int = 20, stride: int = 1) -> np.ndarray:
    """All windows of ``L`` consecutive rows of ``poses`` [M, 3], every ``stride`` rows.

    Returns a new array [K, L, 3] with K = (M - L) // stride + 1 (0 if M < L); window i covers
    rows ``i*stride .. i*stride + L - 1`` (oldest first).
    """
    if int(L) != L or L < 1:
        raise ValueError(f"window length L must be a positive integer, got {L!r}")
    if int(stride) != stride or stride < 1:
        raise ValueError(f"stride must be a positive integer, got {stride!r}")
    poses = np.asarray(poses)
    if poses.ndim != 2:
        raise ValueError(f"sliding_windows: expected poses [M, D], got shape {poses.shape}")
    if len(poses) < L:
        return np.empty((0, L, poses.shape[1]), dtype=poses.dtype)
    view = np.lib.stride_tricks.sliding_window_view(poses, (L, poses.shape[1]))[::stride, 0]
    return np.ascontiguousarray(view)


def window_end_indices(n_samples: int, L: int = 20, stride: int = 1) -> np.ndarray:
    """Index of the last (newest) sample of each window :func:`sliding_windows` returns."""
    if n_samples < L:
        return np.empty(0, dtype=np.int64)
    return np.arange(L - 1, n_samples, stride, dtype=np.int64)


class PoseWindowBuffer:
    """Online per-vehicle window of the last ``L`` poses sampled as :func:`resample` does.

    Feed raw (e.g. 100 Hz mocap) poses with :meth:`push`; read the window with :meth:`window`.
    ``push`` is O(1) amortized (scalar math and one row write into a preallocated ring).

    Attributes:
        dropped: Counter of rejected raw poses by reason ("non_finite", "out_of_order", "duplicate").
        gaps: number of resets caused by a step longer than ``max_gap_s`` (or ``bridge_gap_s``).
        bridged: number of short dropouts (a step longer than ``max_gap_s`` but at most
            ``bridge_gap_s``) interpolated across instead of resetting the window.
        n_samples: number of grid samples produced so far (monotonic; compare to see new samples).
        last_sample_time: grid time (s) of the newest sample, or None.
    """

    def __init__(self, L: int = 20, rate_hz: float = 2.0, max_gap_s: float = 0.5, bridge_gap_s: float | None = None):
        if int(L) != L or L < 1:
            raise ValueError(f"window length L must be a positive integer, got {L!r}")
        _check_params(rate_hz, max_gap_s)
        bridge_gap_s = max_gap_s if bridge_gap_s is None else bridge_gap_s
        if not (math.isfinite(bridge_gap_s) and bridge_gap_s >= max_gap_s):
            raise ValueError(f"bridge_gap_s must be a number of seconds >= max_gap_s ({max_gap_s}), got {bridge_gap_s!r}")
        self.L = int(L)
        self.rate_hz = float(rate_hz)
        self.max_gap_s = float(max_gap_s)
        self.bridge_gap_s = float(bridge_gap_s)
        self._ring = np.empty((self.L, 3))
        self.dropped: Counter = Counter()
        self.gaps = 0
        self.bridged = 0
        self.n_samples = 0
        self.reset()

    def reset(self) -> None:
        """Forget the current segment (the window becomes None until L new samples)."""
        self._count = 0  # samples in the current segment, capped at L for the window
        self._head = 0  # ring index the next sample goes to
        self._prev = None  # last accepted raw (t, x, y, unwrapped yaw)
        self._next_k = 0
        self.last_sample_time = None

    def _emit(self, g: float, x: float, y: float, yaw: float) -> None:
        row = self._ring[self._head]
        row[0] = x
        row[1] = y
        row[2] = _wrap_scalar(yaw)
        self._head = (self._head + 1) % self.L
        if self._count < self.L:
            self._count += 1
        self.n_samples += 1
        self.last_sample_time = g

    def push(self, t: float, x: float, y: float, theta: float) -> bool:
        """Add one raw pose; returns False (and counts the reason) if it was rejected."""
        t, x, y, theta = float(t), float(x), float(y), float(theta)
        if not (math.isfinite(t) and math.isfinite(x) and math.isfinite(y) and math.isfinite(theta)):
            self.dropped["non_finite"] += 1
            return False
        prev = self._prev
        if prev is not None:
            t_prev = prev[0]
            if t < t_prev:
                self.dropped["out_of_order"] += 1
                return False
            if t == t_prev:
                self.dropped["duplicate"] += 1
                return False
            if t - t_prev > self.bridge_gap_s:
                self.gaps += 1
                self.reset()
                prev = None
            elif t - t_prev > self.max_gap_s:
                self.bridged += 1    # a short dropout: interpolated across, the window stays
        rate = self.rate_hz
        if prev is None:
            self._next_k = _first_grid_index(t, rate)
            g = self._next_k / rate
            if g <= t:  # t is itself a grid point
                self._emit(g, x, y, theta)
                self._next_k += 1
            self._prev = (t, x, y, theta)
            return True
        t_prev, x_prev, y_prev, yaw_prev = prev
        yaw = yaw_prev + _wrap_scalar(theta - yaw_prev)  # incremental unwrap, as np.unwrap
        g = self._next_k / rate
        if g <= t:
            dt = t - t_prev
            while g <= t:
                s = (g - t_prev) / dt
                self._emit(g, x_prev + s * (x - x_prev), y_prev + s * (y - y_prev),
                           yaw_prev + s * (yaw - yaw_prev))
                self._next_k += 1
                g = self._next_k / rate
        self._prev = (t, x, y, yaw)
        return True

    @property
    def ready(self) -> bool:
        """True once the current segment has at least L samples."""
        return self._count >= self.L

    def window(self) -> np.ndarray | None:
        """The last L samples [L, 3] (oldest first, a copy), or None until there are L."""
        if self._count < self.L:
            return None
        if self._head == 0:
            return self._ring.copy()
        return np.concatenate((self._ring[self._head:], self._ring[:self._head]))
