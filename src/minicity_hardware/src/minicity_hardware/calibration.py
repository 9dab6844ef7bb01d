"""Per-car drive-train calibration from motion-capture tracks (pure library; ``minicity calibrate`` runs it).

Each value comes from one short drive at a constant command, recorded with the mocap pose topic:

- steering offset: command straight ahead (angle 0, servo = the current offset); the track's curvature
  k gives the wheel angle actually driven, atan(k L); the servo that drives straight is
  ``offset - gain * atan(k L)``.
- speed gain: command speed v; the measured speed u (path length / time over the steady part)
  means the VESC's ERPM per m/s is ``gain * v / u`` (the ERPM sent stays the same, only its meaning changes).
- steering gain: command angle a (servo = gain * a + offset); the circle's diameter D gives the
  angle driven, atan(2 L / D) (sign of the turn); the servo units per rad are ``gain * a / driven``.

Steady part: the samples where the speed is within ``tolerance`` of the median moving speed, after
cutting ``trim`` s at both ends (start-up and braking). Curvature = total heading change / path length
over it (for a circle, 1/radius), on steps of at least 0.1 s. Units: s, m, rad, m/s.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class CalibrationError(ValueError):
    """A recording that cannot give the value (too short, not moving, not steady, implausible)."""


@dataclass
class TrackStats:
    speed: float          # m/s, mean over the steady part
    curvature: float      # 1/m, heading change per metre (+ = left)
    length: float         # m, path length of the steady part
    duration: float       # s
    samples: int


def steady_track(t, x, y, yaw, trim: float = 0.5, tolerance: float = 0.25, min_length: float = 0.5) -> TrackStats:
    t, x, y, yaw = (np.asarray(a, dtype=float) for a in (t, x, y, yaw))
    if len(t) < 10:
        raise CalibrationError(f"only {len(t)} poses; record at least a few seconds of driving")
    keep = (t >= t[0] + trim) & (t <= t[-1] - trim)
    t, x, y, yaw = t[keep], x[keep], y[keep], yaw[keep]
    if len(t) < 10 or t[-1] - t[0] < 1.0:
        raise CalibrationError("the recording is shorter than the trimmed start and end plus 1 s")
    # steps of >= 0.1 s: mocap noise (~1 mm) stays small against each step, so lengths are not inflated
    stride = max(1, int(round(0.1 / max(float(np.median(np.diff(t))), 1e-6))))
    t, x, y, yaw = t[::stride], x[::stride], y[::stride], yaw[::stride]
    dt = np.diff(t)
    step = np.hypot(np.diff(x), np.diff(y))
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.where(dt > 0, step / dt, np.nan)
    moving = speed[np.isfinite(speed) & (speed > 0.05)]
    if moving.size < 5:
        raise CalibrationError("the car hardly moves in the recording (speed <= 0.05 m/s)")
    median = float(np.median(moving))
    steady = np.isfinite(speed) & (np.abs(speed - median) <= tolerance * median)
    if steady.sum() < 0.5 * len(speed):
        raise CalibrationError(f"speed is not steady: only {steady.sum()} of {len(speed)} steps within "
                               f"{tolerance:.0%} of {median:.2f} m/s")
    length = float(step[steady].sum())
    duration = float(dt[steady].sum())
    if length < min_length:
        raise CalibrationError(f"steady path of {length:.2f} m is too short (need >= {min_length} m)")
    heading = np.unwrap(yaw)
    turn = float(np.diff(heading)[steady].sum())
    return TrackStats(length / duration, turn / length, length, duration, int(steady.sum()))


def steering_offset(track: TrackStats, gain: float, offset: float, wheelbase: float) -> float:
    """The servo position that drives straight, from a drive commanded straight at ``offset``."""
    driven = math.atan(track.curvature * wheelbase)
    return offset - gain * driven


def speed_gain(track: TrackStats, commanded_speed: float, gain: float) -> float:
    if commanded_speed == 0:
        raise CalibrationError("the commanded speed must be non-zero")
    if track.speed <= 0:
        raise CalibrationError("the measured speed is zero")
    return gain * abs(commanded_speed) / track.speed


def steering_gain(track: TrackStats, commanded_angle: float, gain: float, wheelbase: float) -> float:
    if abs(commanded_angle) < 0.05:
        raise CalibrationError(f"command a clear turn (|steering angle| >= 0.05 rad), got {commanded_angle}")
    driven = math.atan(track.curvature * wheelbase)
    if abs(driven) < 0.01 or math.copysign(1, driven) != math.copysign(1, commanded_angle):
        raise CalibrationError(f"the car turned {'left' if driven > 0 else 'right'} by {driven:+.3f} rad for a "
                               f"{commanded_angle:+.3f} rad command: servo reversed or offset wrong; calibrate the "
                               "steering offset first, and check the sign of steering_angle_to_servo_gain")
    return gain * commanded_angle / driven


def circle_diameter(track: TrackStats) -> float:
    return math.inf if track.curvature == 0 else 2.0 / abs(track.curvature)


def update_yaml_values(path, values: dict) -> str:
    """Set ``key: value`` lines of a yaml file, keeping its comments; returns the new text (and writes it)."""
    path = Path(path)
    text = path.read_text()
    for key, value in values.items():
        pattern = re.compile(rf"^({re.escape(key)}:\s*)([^#\n]*?)(\s*#.*)?$", re.MULTILINE)
        if not pattern.search(text):
            raise CalibrationError(f"{path}: no '{key}:' line to update")
        text = pattern.sub(lambda m: f"{m.group(1)}{value:.6g}{m.group(3) or ''}", text, count=1)
    path.write_text(text)
    return text
