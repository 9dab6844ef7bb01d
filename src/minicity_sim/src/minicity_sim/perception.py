"""What a car's own sensors see of the other cars (the lidar stand-in of the SIL).

Only cars within ``range_m`` and inside the ``fov_rad`` cone ahead are returned, in the observer's
base_link frame; the planner gets nothing else about other cars (no global shortcut).
"""
import numpy as np


def perceived_cars(poses: np.ndarray, range_m: float, fov_rad: float) -> list:
    """For each car i of ``poses`` [N,3] (x, y, yaw world), an [M_i,3] array of the cars it sees,
    as (x, y, yaw) relative to car i (base_link: x forward, y left)."""
    poses = np.asarray(poses, float)
    n = len(poses)
    dx = poses[None, :, 0] - poses[:, None, 0]
    dy = poses[None, :, 1] - poses[:, None, 1]
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    fx, fy = c * dx + s * dy, -s * dx + c * dy
    dyaw = (poses[None, :, 2] - poses[:, None, 2] + np.pi) % (2 * np.pi) - np.pi
    dist = np.hypot(fx, fy)
    seen = (dist <= range_m) & (np.abs(np.arctan2(fy, fx)) <= fov_rad / 2) & ~np.eye(n, dtype=bool)
    return [np.column_stack([fx[i, seen[i]], fy[i, seen[i]], dyaw[i, seen[i]]]) for i in range(n)]
