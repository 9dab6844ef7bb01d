"""The car's localization from motion capture (the MiniCity's simulated GPS).

The mocap rigid body sits ``body_offset_x`` ahead of base_link (the rear axle centre); the speed is
estimated from the pose ``speed_window`` seconds ago, long enough that 1 mm of mocap noise does
not swamp it. A stale or missing pose makes :meth:`pose` return None, so the planner stops.
"""
import collections
import math


class MocapLocalization:
    def __init__(self, body_offset_x: float = 0.165, speed_window: float = 0.1, timeout: float = 0.5):
        if not speed_window > 0 or not timeout > 0:
            raise ValueError("localization: speed_window and timeout must be > 0 s")
        self.body_offset_x, self.speed_window, self.timeout = float(body_offset_x), float(speed_window), float(timeout)
        self._history = collections.deque()
        self.speed = None
        self.rejected = 0

    def update(self, t: float, x: float, y: float, yaw: float) -> bool:
        """Feed one mocap body pose (s, m, m, rad); non-finite or out-of-order poses are rejected."""
        if not all(map(math.isfinite, (t, x, y, yaw))) or (self._history and t <= self._history[-1][0]):
            self.rejected += 1
            return False
        bx, by = x - self.body_offset_x * math.cos(yaw), y - self.body_offset_x * math.sin(yaw)
        self._history.append((t, bx, by, yaw))
        while len(self._history) > 2 and self._history[1][0] <= t - self.speed_window:
            self._history.popleft()
        t0, x0, y0, _ = self._history[0]
        if t - t0 >= 0.5 * self.speed_window:
            d = (bx - x0) * math.cos(yaw) + (by - y0) * math.sin(yaw)   # signed: reverse is negative
            self.speed = d / (t - t0)
        return True

    def pose(self, now: float):
        """(x, y, yaw) of base_link in world, or None when there is no pose newer than the timeout."""
        if not self._history or now - self._history[-1][0] > self.timeout:
            return None
        _, x, y, yaw = self._history[-1]
        return x, y, yaw

    @property
    def stamp(self):
        return self._history[-1][0] if self._history else None
