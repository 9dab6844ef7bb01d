"""Lane-relative (Frenet) coordinates of observed poses on the HD map, fast enough for 200 cars.

For each pose the nearest lane-centreline sample with a compatible heading is found with a
KD-tree over every lane's samples (2 cm apart) in (x, y, w cos h, w sin h) space, so a lane of the
opposite direction at the same place is far away (w = ``HEADING_SCALE``); the pose is then described by its signed lateral
offset ``d`` from that centreline (m, + left) and its heading error (rad, wrapped). A car in
lane-shift failure shows d ~ s_bar / 2; a periodic-noise car, oscillating d and heading error;
both are invisible in a window's shape alone.
"""
import functools

import numpy as np
from scipy.spatial import cKDTree

from minicity_sim.map import load_map

HEADING_SCALE = 0.5       # m: a heading difference of 90 deg weighs like 0.7 m of distance


class LaneFrame:
    def __init__(self, city_map):
        pts, headings = [], []
        for lane in city_map.lanes.values():
            pts.append(np.asarray(lane.centerline, float))
            headings.append(np.asarray(lane.headings, float))
        self.points = np.vstack(pts)
        self.headings = np.concatenate(headings)
        self.tree = cKDTree(self._embed(self.points, self.headings))
        self.map_name = city_map.name

    @staticmethod
    def _embed(xy, yaw):
        return np.column_stack([xy, HEADING_SCALE * np.cos(yaw), HEADING_SCALE * np.sin(yaw)])

    def project(self, xy, yaw):
        """(d [M], heading_error [M]) of poses xy [M,2], yaw [M] (world frame)."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        yaw = np.asarray(yaw, float).reshape(-1)
        _, j = self.tree.query(self._embed(xy, yaw))
        h = self.headings[j]
        rel = xy - self.points[j]
        d = -rel[:, 0] * np.sin(h) + rel[:, 1] * np.cos(h)
        return d, np.angle(np.exp(1j * (yaw - h)))


@functools.lru_cache(maxsize=4)
def lane_frame_for(map_name: str) -> LaneFrame:
    return LaneFrame(load_map(map_name))
