"""Pose windows: the one home of "L previous poses sampled at 2 Hz".

Both the offline dataset builder (:func:`resample` + :func:`sliding_windows`) and the online
detector (:class:`PoseWindowBuffer`, one per vehicle) use this module, so a window the model sees
at deployment is built exactly as the windows it was trained on.

Sampling convention (shared by both paths): samples are taken on the ABSOLUTE time grid
``k / rate_hz`` (integer k), so the phase does not depend on where a recording starts. A sample
at grid time g is the linear interpolation of the two raw poses around g (x, y, and yaw on the
unwrapped angle, re-wrapped to [-pi, pi)).

Gaps and outliers (:func:`gap_rule`, the one rule of both paths), judged against the last ACCEPTED
raw pose: a step longer than ``bridge_gap_s`` splits the stream (online: resets the window) and the
pose after it starts afresh wherever it is (a car carried elsewhere); otherwise a pose implying a
speed above ``max_plausible_speed_mps`` is dropped ("implausible_jump": a mocap outlier or identity
swap); otherwise a step longer than ``max_gap_s`` is a dropout that is interpolated across
("bridged"). ``bridge_gap_s`` equal to ``max_gap_s`` splits at every dropout.
Poses are (x m, y m, theta rad) in the world frame; windows are ordered oldest first.
"""
from __future__ import annotations

import math
from collections import Counter

import numpy as np
from minicity_common.geometry import wrap_angle, wrap_angle_scalar as _wrap_scalar

from minicity_common.pose_gate import ACCEPT, BRIDGE, IMPLAUSIBLE, RESET, gap_rule  # noqa: F401 (re-exported)


def _check_params(rate_hz: float, max_gap_s: float, bridge_gap_s: float | None = None,
                  max_plausible_speed_mps: float | None = None) -> tuple:
    """Checked (bridge_gap_s, max_plausible_speed_mps); None -> max_gap_s and no speed gate (inf)."""
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be a positive number of Hz, got {rate_hz!r}")
    if not (math.isfinite(max_gap_s) and max_gap_s > 0):
        raise ValueError(f"max_gap_s must be a positive number of seconds, got {max_gap_s!r}")
    bridge_gap_s = max_gap_s if bridge_gap_s is None else bridge_gap_s
    if not (math.isfinite(bridge_gap_s) and bridge_gap_s >= max_gap_s):
        raise ValueError(f"bridge_gap_s must be a number of seconds >= max_gap_s ({max_gap_s}), got {bridge_gap_s!r}")
    vmax = math.inf if max_plausible_speed_mps is None else max_plausible_speed_mps
    if not (isinstance(vmax, (int, float)) and vmax > 0):     # inf allowed: no gate
        raise ValueError(f"max_plausible_speed_mps must be > 0 m/s (.inf: no gate), got {max_plausible_speed_mps!r}")
    return float(bridge_gap_s), float(vmax)


def gate_stream(t: np.ndarray, xy: np.ndarray, max_gap_s: float, bridge_gap_s: float,
                max_plausible_speed_mps: float) -> np.ndarray:
    """bool[N]: the raw poses :func:`gap_rule` keeps, each judged against the last one kept.

    Vectorized except around implausible steps, where the rule is applied pose by pose.
    """
    n = len(t)
    keep = np.ones(n, bool)
    if n < 2 or not math.isfinite(max_plausible_speed_mps):
        return keep
    dt = np.diff(t)
    dist = np.hypot(*np.diff(xy, axis=0).T)
    # poses whose step from the previous pose is implausible; between them every pose is kept
    suspect = np.flatnonzero((dist > max_plausible_speed_mps * dt) & (dt <= bridge_gap_s)) + 1
    last, k = 0, 0
    i = 1
    while i < n:
        if last == i - 1:
            while k < len(suspect) and suspect[k] < i:
                k += 1
            if k == len(suspect):
                break
            i, last = int(suspect[k]), int(suspect[k]) - 1
        verdict = gap_rule(t[i] - t[last], math.hypot(xy[i, 0] - xy[last, 0], xy[i, 1] - xy[last, 1]),
                           max_gap_s, bridge_gap_s, max_plausible_speed_mps)
        if verdict == IMPLAUSIBLE:
            keep[i] = False
        else:
            last = i
        i += 1
    return keep


def _first_grid_index(t0: float, rate_hz: float) -> int:
    return math.ceil(t0 * rate_hz)


def split_at_gaps(t: np.ndarray, max_gap_s: float) -> list[slice]:
    """Slices of ``t`` (sorted) between which no step exceeds ``max_gap_s``."""
    if len(t) == 0:
        return []
    cuts = np.flatnonzero(np.diff(t) > max_gap_s) + 1
    bounds = [0, *cuts.tolist(), len(t)]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


def resample(t, poses, rate_hz: float = 2.0, max_gap_s: float = 0.5, bridge_gap_s: float | None = None,
             max_plausible_speed_mps: float | None = None, counts: Counter | None = None):
    """Resample a raw pose stream onto the grid ``k / rate_hz``, as :class:`PoseWindowBuffer` does.

    Args:
        t: [N] strictly increasing timestamps (s), all finite.
        poses: [N, 3] (x m, y m, theta rad), all finite.
        rate_hz: output rate (Hz).
        max_gap_s, bridge_gap_s, max_plausible_speed_mps: the gap and outlier rule (module doc);
            bridge_gap_s None = max_gap_s (split at every dropout), max_plausible_speed_mps None = no gate.
        counts: if given, incremented as the buffer counts: "implausible_jump" (dropped poses),
            "bridged" (dropouts interpolated across), "gaps" (splits).

    Returns:
        list of segments ``(t2 [M], poses2 [M, 3])``; segments without a grid point are omitted.
    """
    bridge_gap_s, vmax = _check_params(rate_hz, max_gap_s, bridge_gap_s, max_plausible_speed_mps)
    t = np.asarray(t, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    if t.ndim != 1 or poses.shape != (len(t), 3):
        raise ValueError(f"resample: expected t [N] and poses [N,3], got {t.shape} and {poses.shape}")
    if not (np.isfinite(t).all() and np.isfinite(poses).all()):
        raise ValueError("resample: t and poses must be finite (drop NaN/inf poses first)")
    if len(t) > 1 and not (np.diff(t) > 0).all():
        raise ValueError("resample: timestamps must be strictly increasing (drop backwards/duplicate stamps first)")
    keep = gate_stream(t, poses, max_gap_s, bridge_gap_s, vmax)
    if not keep.all():
        t, poses = t[keep], poses[keep]
    if counts is not None:
        steps = np.diff(t)
        counts["implausible_jump"] += int(len(keep) - np.count_nonzero(keep))
        counts["bridged"] += int(np.count_nonzero((steps > max_gap_s) & (steps <= bridge_gap_s)))
        counts["gaps"] += int(np.count_nonzero(steps > bridge_gap_s))
    segments = []
    for sl in split_at_gaps(t, bridge_gap_s):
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

    ``max_gap_s``, ``bridge_gap_s``, ``max_plausible_speed_mps``: the gap and outlier rule of the
    module doc (:func:`gap_rule`); None: bridge_gap_s = max_gap_s, no speed gate.

    Attributes:
        dropped: Counter of rejected raw poses by reason ("non_finite", "out_of_order", "duplicate",
            "implausible_jump").
        gaps: number of resets caused by a step longer than ``max_gap_s`` (or ``bridge_gap_s``).
        bridged: number of short dropouts (a step longer than ``max_gap_s`` but at most
            ``bridge_gap_s``) interpolated across instead of resetting the window.
        n_samples: number of grid samples produced so far (monotonic; compare to see new samples).
        last_sample_time: grid time (s) of the newest sample, or None.
    """

    def __init__(self, L: int = 20, rate_hz: float = 2.0, max_gap_s: float = 0.5, bridge_gap_s: float | None = None,
                 max_plausible_speed_mps: float | None = None):
        if int(L) != L or L < 1:
            raise ValueError(f"window length L must be a positive integer, got {L!r}")
        bridge_gap_s, vmax = _check_params(rate_hz, max_gap_s, bridge_gap_s, max_plausible_speed_mps)
        self.L = int(L)
        self.rate_hz = float(rate_hz)
        self.max_gap_s = float(max_gap_s)
        self.bridge_gap_s = bridge_gap_s
        self.max_plausible_speed_mps = vmax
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
            verdict = gap_rule(t - t_prev, math.hypot(x - prev[1], y - prev[2]), self.max_gap_s,
                               self.bridge_gap_s, self.max_plausible_speed_mps)
            if verdict == IMPLAUSIBLE:
                self.dropped[IMPLAUSIBLE] += 1
                return False
            if verdict == RESET:
                self.gaps += 1
                self.reset()
                prev = None
            elif verdict == BRIDGE:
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

    @property
    def count(self) -> int:
        """Samples of the current segment the ring holds (at most L)."""
        return self._count

    def recent(self, m: int) -> np.ndarray:
        """The last ``min(m, count)`` samples [m', 3], oldest first (a copy)."""
        m = min(int(m), self._count)
        idx = [(self._head - m + i) % self.L for i in range(m)]
        return self._ring[idx].copy()

    def window(self) -> np.ndarray | None:
        """The last L samples [L, 3] (oldest first, a copy), or None until there are L."""
        if self._count < self.L:
            return None
        if self._head == 0:
            return self._ring.copy()
        return np.concatenate((self._ring[self._head:], self._ring[:self._head]))
