"""The other cars a car's own sensors reported, motion-compensated to the planning time.

A sensor report (``perceived_cars``: positions in base_link at the report's stamp) is placed in
the world with the car's pose at that stamp, then expressed in the car's CURRENT base_link when
the planner runs. Without this, a report that is 0.2 s old at 0.3 m/s would show the car ahead
6 cm farther away than it is (the relative offset does not shrink while we keep driving). The
planner stops when :attr:`PerceivedCars.stamp` is older than its ``perception_timeout``.
"""
import math

import numpy as np


class PerceivedCars:
    def __init__(self):
        self.stamp = None           # s, sensing time of the last usable report
        self._world = np.zeros((0, 3))
        self.dropped = 0            # reports that could not be placed (no pose at their stamp, NaN)

    def update(self, stamp: float, cars_bl, sensor_pose) -> bool:
        """One report: ``cars_bl`` [M, 2 or 3] (x, y[, yaw]) in base_link at ``stamp``, seen from
        ``sensor_pose`` (x, y, yaw world of base_link at ``stamp``, None if unknown)."""
        cars = np.zeros((len(cars_bl), 3))
        if len(cars_bl):
            given = np.asarray(cars_bl, float)
            cars[:, :given.shape[1]] = given
        if sensor_pose is None or not math.isfinite(stamp) or not np.isfinite(cars).all():
            self.dropped += 1
            return False
        if self.stamp is not None and stamp < self.stamp:
            self.dropped += 1              # out of order: keep the newer report
            return False
        x, y, yaw = (float(v) for v in sensor_pose[:3])
        c, s = math.cos(yaw), math.sin(yaw)
        world = np.empty((len(cars), 3))
        world[:, 0] = x + c * cars[:, 0] - s * cars[:, 1]
        world[:, 1] = y + s * cars[:, 0] + c * cars[:, 1]
        world[:, 2] = yaw + cars[:, 2]
        self._world = world
        self.stamp = float(stamp)
        return True

    def in_base_link(self, pose) -> np.ndarray:
        """[M, 3] the last reported cars relative to ``pose`` (x, y, yaw world of base_link now)."""
        if pose is None or len(self._world) == 0:
            return np.zeros((0, 3))
        x, y, yaw = (float(v) for v in pose[:3])
        c, s = math.cos(yaw), math.sin(yaw)
        world = self._world
        dx, dy = world[:, 0] - x, world[:, 1] - y
        out = np.empty((len(world), 3))
        out[:, 0] = c * dx + s * dy
        out[:, 1] = -s * dx + c * dy
        out[:, 2] = (world[:, 2] - yaw + math.pi) % (2 * math.pi) - math.pi
        return out
