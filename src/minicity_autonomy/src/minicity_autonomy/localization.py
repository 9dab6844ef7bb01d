"""The car's localization from motion capture (the MiniCity's simulated GPS).

The mocap rigid body sits ``body_offset_x`` ahead of base_link (the rear axle centre); the speed is
estimated from the pose ``speed_window`` seconds ago, long enough that 1 mm of mocap noise does
not swamp it. A stale or missing pose makes :meth:`pose` return None, so the planner stops.
:meth:`pose_at` looks up where the car was up to ``history_s`` ago (to place what a sensor saw
then, see :mod:`minicity_autonomy.perceived`).
"""
import collections
import math

from minicity_common.pose_gate import IMPLAUSIBLE, RESET, gap_rule


class MocapLocalization:
    def __init__(self, body_offset_x: float = 0.165, speed_window: float = 0.1, timeout: float = 0.5,
                 history_s: float = 1.0, max_plausible_speed_mps: float = math.inf):
        if not speed_window > 0 or not timeout > 0 or not history_s > 0:
            raise ValueError("localization: speed_window, timeout and history_s must be > 0 s")
        if not max_plausible_speed_mps > 0:
            raise ValueError(f"localization: max_plausible_speed_mps must be > 0 m/s, got {max_plausible_speed_mps!r}")
        self.max_plausible_speed_mps = float(max_plausible_speed_mps)
        self.implausible = 0
        self.body_offset_x, self.speed_window, self.timeout = float(body_offset_x), float(speed_window), float(timeout)
        self.history_s = float(history_s)
        self._history = collections.deque()
        self._past = collections.deque()       # (t, x, y, yaw) of base_link over the last history_s
        self.speed = None
        self.rejected = 0

    def update(self, t: float, x: float, y: float, yaw: float) -> bool:
        """Feed one mocap body pose (s, m, m, rad); non-finite or out-of-order poses are rejected."""
        history = self._history
        isfinite = math.isfinite
        if not (isfinite(t) and isfinite(x) and isfinite(y) and isfinite(yaw)) or (history and t <= history[-1][0]):
            self.rejected += 1
            return False
        c, s = math.cos(yaw), math.sin(yaw)
        bx, by = x - self.body_offset_x * c, y - self.body_offset_x * s
        if history:
            # a mocap outlier or identity swap; after a gap longer than the timeout the car may be
            # anywhere (carried), so the pose starts afresh
            t_last, x_last, y_last, _ = history[-1]
            verdict = gap_rule(t - t_last, math.hypot(bx - x_last, by - y_last), self.timeout, self.timeout,
                               self.max_plausible_speed_mps)
            if verdict == IMPLAUSIBLE:
                self.rejected += 1
                self.implausible += 1
                return False
            if verdict == RESET:      # no speed across the gap
                history.clear()
                self.speed = None
        sample = (t, bx, by, yaw)
        history.append(sample)
        past = self._past
        past.append(sample)
        oldest = t - self.history_s
        while len(past) > 1 and past[0][0] < oldest:
            past.popleft()
        window_start = t - self.speed_window
        while len(history) > 2 and history[1][0] <= window_start:
            history.popleft()
        t0, x0, y0, _ = history[0]
        if t - t0 >= 0.5 * self.speed_window:
            d = (bx - x0) * c + (by - y0) * s   # signed: reverse is negative
            self.speed = d / (t - t0)
        return True

    def pose(self, now: float):
        """(x, y, yaw) of base_link in world, or None when there is no pose newer than the timeout."""
        if not self._history or now - self._history[-1][0] > self.timeout:
            return None
        _, x, y, yaw = self._history[-1]
        return x, y, yaw

    def pose_at(self, t: float):
        """(x, y, yaw) of base_link at time ``t`` (the latest pose not newer than t), or None if t is
        outside the remembered history (older than ``history_s``, or newer than timeout after the
        last pose)."""
        if not self._past or t < self._past[0][0] or t - self._past[-1][0] > self.timeout:
            return None
        for tk, x, y, yaw in reversed(self._past):
            if tk <= t:
                return x, y, yaw
        return None

    @property
    def stamp(self):
        return self._history[-1][0] if self._history else None
