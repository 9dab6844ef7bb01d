"""Plane geometry shared by every layer (REP-103: rad, counter-clockwise yaw about z).

The one home of angle wrapping, yaw <-> quaternion and world <-> base_link conversions; every
function works on scalars and numpy arrays unless it says otherwise.
"""
import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_angle(angle):
    """Wrap angles (scalar or array, rad) to [-pi, pi)."""
    return (np.asarray(angle) + math.pi) % TWO_PI - math.pi


def wrap_angle_scalar(angle: float) -> float:
    """:func:`wrap_angle` for one Python float (no numpy overhead in per-sample loops)."""
    return (angle + math.pi) % TWO_PI - math.pi


def yaw_from_quaternion(qx, qy, qz, qw):
    """Yaw (rad, rotation about z) of a quaternion given by its components."""
    return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def quaternion_from_yaw(yaw):
    """(x, y, z, w) of a rotation by ``yaw`` about z."""
    yaw = np.asarray(yaw, float)
    return np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)


def to_base_link(points, pose) -> np.ndarray:
    """World points [N,2] -> base_link of a car at pose (x, y, yaw)."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    k = np.array((x, y, c, c, s, -s))   # one conversion for the three row constants
    d = np.asarray(points, dtype=float) - k[0:2]
    # column-wise (c dx + s dy, c dy - s dx): the same products and sums, two array operations
    out = d * k[2:4]
    out += d[:, ::-1] * k[4:6]
    return out


def lookahead_point(path_bl: np.ndarray, lookahead: float) -> np.ndarray:
    """Point on a base_link polyline ``lookahead`` metres from the origin, ahead of the car.

    Starts from the path point closest to the car and walks forward to the first segment crossing
    the lookahead circle; past the path's end it extrapolates the last segment.
    """
    if len(path_bl) == 1:
        return path_bl[0]
    dist_arr = np.hypot(path_bl[:, 0], path_bl[:, 1])
    start = int(dist_arr.argmin())
    dist = dist_arr.tolist()    # the walk compares single values: Python floats are cheaper to index
    for i in range(start, len(path_bl) - 1):
        if dist[i + 1] >= lookahead:
            p, q = path_bl[i], path_bl[i + 1]
            if dist[i] >= lookahead:
                return p
            # solve |p + u (q - p)| = lookahead for u in [0, 1]
            d = q - p
            a, b, c = d @ d, 2 * p @ d, p @ p - lookahead**2
            u = (-b + math.sqrt(max(b * b - 4 * a * c, 0.0))) / (2 * a) if a > 0 else 0.0
            return p + min(max(u, 0.0), 1.0) * d
    p, q = path_bl[-2], path_bl[-1]
    d = q - p
    norm = float(np.hypot(*d))
    if norm < 1e-9:
        return q
    # extend the last segment until it reaches the lookahead circle
    b, c = 2 * q @ d / norm, q @ q - lookahead**2
    u = (-b + math.sqrt(max(b * b - 4 * c, 0.0))) / 2
    return q + max(u, 0.0) * d / norm


def clamped_segment_residuals(px, py, ax, ay, abx, aby, u, lo=0.0, hi=1.0):
    """Squared distances of points (px, py) to ``a + u ab`` on segments, after clamping the
    projection parameters ``u`` to [lo, hi] in place (arrays broadcast; ``lo``/``hi`` scalars or
    arrays of u's shape). Written out in place: on tiny arrays numpy's call overhead is the cost."""
    np.maximum(u, lo, out=u)
    np.minimum(u, hi, out=u)
    dx = u * abx
    dx += ax
    np.subtract(px, dx, out=dx)
    dy = u * aby
    dy += ay
    np.subtract(py, dy, out=dy)
    dx *= dx
    dy *= dy
    dx += dy
    return dx
