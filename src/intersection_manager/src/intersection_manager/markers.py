"""RViz markers of the intersection computer (as in the paper's deployment figure).

Per vehicle: a sphere at its latest pose (red = unsafe, green = safe, grey = warming up, no
estimate yet), a LINE_STRIP of the pose window the detector saw (its trail) and a text label
with the probability. Per approach: a cube on the stop line coloured by the signal state (green,
red, amber = warning). :func:`marker_specs` builds plain data (testable without ROS);
:func:`build_marker_array` turns it into a ``visualization_msgs/MarkerArray``.
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field

import numpy as np

# visualization_msgs/Marker type constants
CUBE, SPHERE, LINE_STRIP, TEXT_VIEW_FACING = 1, 2, 4, 9
ADD = 0

RED = (0.9, 0.1, 0.1, 1.0)
GREEN = (0.1, 0.8, 0.2, 1.0)
GREY = (0.6, 0.6, 0.6, 1.0)
AMBER = (1.0, 0.65, 0.0, 1.0)
WHITE = (1.0, 1.0, 1.0, 1.0)
SIGNAL_COLORS = {"green": GREEN, "red": RED, "warning": AMBER}

SPHERE_DIAMETER_M = 0.2
TRAIL_WIDTH_M = 0.02
TEXT_HEIGHT_M = 0.12
Z_M = 0.1                       # height of spheres and trails above the floor


@dataclass
class MarkerSpec:
    """The fields of one visualization_msgs/Marker, as plain data."""

    ns: str
    id: int
    type: int
    position: tuple                           # (x, y, z) m
    yaw: float = 0.0                          # rad
    scale: tuple = (0.1, 0.1, 0.1)            # m (LINE_STRIP: x = width; TEXT: z = height)
    color: tuple = WHITE                      # (r, g, b, a) in [0, 1]
    points: list = field(default_factory=list)   # [(x, y, z)] for LINE_STRIP
    text: str = ""
    lifetime_s: float = 0.0


def stable_id(key: str) -> int:
    """A marker id that stays the same for a vehicle / lane across calls and processes."""
    return zlib.crc32(str(key).encode()) & 0x7FFFFFFF


def marker_specs(estimates, latest_poses: dict, signal_state=None, flagged=None,
                 lifetime_s: float = 1.5) -> list[MarkerSpec]:
    """Plain marker data for the vehicles and the signals.

    Args:
        estimates: :class:`~intersection_manager.online.Estimate` list of this tick.
        latest_poses: vehicle id -> (x, y[, theta]) world m / rad, every vehicle to draw.
        signal_state: lane id -> :class:`~intersection_manager.reservations.SignalState` (or None).
        flagged: optional ids drawn red regardless of this tick's estimate (warning hysteresis).
        lifetime_s: markers vanish this long after the last update (s), so gone cars disappear.
    """
    by_id = {e.vehicle_id: e for e in estimates}
    flagged = set(flagged or ())
    out = []
    for vid in sorted(set(latest_poses) | set(by_id)):
        est = by_id.get(vid)
        pose = latest_poses.get(vid)
        if pose is None:
            pose = tuple(est.window[-1])
        x, y = float(pose[0]), float(pose[1])
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        if est is None and vid not in flagged:
            color, label = GREY, f"{vid} warm-up"
        else:
            unsafe = vid in flagged or (est is not None and est.unsafe)
            color = RED if unsafe else GREEN
            label = f"{vid} {est.probability:.2f}" if est is not None else f"{vid} flagged"
        mid = stable_id(vid)
        yaw = float(pose[2]) if len(pose) > 2 and math.isfinite(float(pose[2])) else 0.0
        d = SPHERE_DIAMETER_M
        out.append(MarkerSpec("vehicles", mid, SPHERE, (x, y, Z_M), yaw, (d, d, d), color,
                              lifetime_s=lifetime_s))
        out.append(MarkerSpec("labels", mid, TEXT_VIEW_FACING, (x, y, Z_M + d), 0.0,
                              (0.0, 0.0, TEXT_HEIGHT_M), WHITE, text=label, lifetime_s=lifetime_s))
        if est is not None and est.window is not None:
            w = np.asarray(est.window, dtype=float)
            pts = [(float(px), float(py), Z_M) for px, py in w[:, :2]]
            out.append(MarkerSpec("trails", mid, LINE_STRIP, (0.0, 0.0, 0.0), 0.0,
                                  (TRAIL_WIDTH_M, 0.0, 0.0), color[:3] + (0.8,), points=pts,
                                  lifetime_s=lifetime_s))
    for lane_id, sig in sorted((signal_state or {}).items()):
        line = np.asarray(sig.stop_line, dtype=float)
        cx, cy = line.mean(axis=0)
        width = float(np.linalg.norm(line[1] - line[0]))
        out.append(MarkerSpec("signals", stable_id(lane_id), CUBE, (float(cx), float(cy), 0.03),
                              float(sig.heading), (0.06, width, 0.06),
                              SIGNAL_COLORS.get(sig.state, WHITE), text=sig.state,
                              lifetime_s=lifetime_s))
    return out


def build_marker_array(estimates, latest_poses: dict, signal_state=None, frame_id: str = "world",
                       stamp=None, flagged=None, lifetime_s: float = 1.5):
    """A ``visualization_msgs/MarkerArray`` of :func:`marker_specs` (imports ROS messages lazily).

    ``stamp``: a rospy/genpy Time, or None for time 0 (RViz uses the latest transform).
    """
    import genpy
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker, MarkerArray

    array = MarkerArray()
    for spec in marker_specs(estimates, latest_poses, signal_state, flagged, lifetime_s):
        m = Marker()
        m.header.frame_id = frame_id
        m.header.stamp = stamp if stamp is not None else genpy.Time(0)
        m.ns, m.id, m.type, m.action = spec.ns, spec.id, spec.type, ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = spec.position
        m.pose.orientation.z = math.sin(spec.yaw / 2)
        m.pose.orientation.w = math.cos(spec.yaw / 2)
        m.scale.x, m.scale.y, m.scale.z = spec.scale
        m.color.r, m.color.g, m.color.b, m.color.a = spec.color
        m.points = [Point(*p) for p in spec.points]
        m.text = spec.text if spec.type == TEXT_VIEW_FACING else ""
        m.lifetime = genpy.Duration.from_sec(spec.lifetime_s)
        array.markers.append(m)
    return array
