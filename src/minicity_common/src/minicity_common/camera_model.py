"""Forward camera model of a MiniCity car: pinhole model and ground-plane homography.

Frames (REP-103): ``base_link`` x forward, y left, z up, origin on the ground under the car; the
camera *body* frame has the same axes, its pose in base_link given by the mounting extrinsics
(x, y, z, roll, pitch, yaw; positive pitch looks down). The optical frame is z forward, x right,
y down, as in sensor_msgs/CameraInfo.

Intrinsics use the ROS ``camera_calibration`` / camera_info yaml (the file a real calibration
writes), so a calibrated car and the simulator share one file format.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from minicity_common.params import read_yaml_mapping

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config" / "camera"
DEFAULT_INTRINSICS = CONFIG_DIR / "front_camera.yaml"        # the MiniCity car's default calibration
DEFAULT_EXTRINSICS = CONFIG_DIR / "front_camera_mount.yaml"

# optical (x right, y down, z forward) <- body (x forward, y left, z up)
_OPTICAL_FROM_BODY = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll): camera body axes expressed in base_link."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def load_calibration_yaml(path) -> dict:
    """The mapping of a calibration yaml; every error is a ValueError naming the file."""
    try:
        data = read_yaml_mapping(path, "camera calibration")
    except FileNotFoundError as exc:
        raise ValueError(str(exc)) from None
    if not data:
        raise ValueError(f"camera calibration {path}: empty file")
    return data


def _matrix(data: dict, key: str, shape: tuple, path, required: bool = True):
    if key not in data:
        if required:
            raise ValueError(f"camera calibration {path}: missing key '{key}'")
        return None
    entry = data[key]
    values = entry.get("data") if isinstance(entry, dict) else entry
    try:
        arr = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ValueError(f"camera calibration {path}: '{key}' is not numeric") from None
    if isinstance(entry, dict) and "rows" in entry and "cols" in entry and shape[0] != 1:
        if (int(entry["rows"]), int(entry["cols"])) != shape:
            raise ValueError(f"camera calibration {path}: '{key}' is {entry['rows']}x{entry['cols']}, expected "
                             f"{shape[0]}x{shape[1]}")
    if shape[0] == 1:  # distortion: any length 0,4,5,8,12,14
        if arr.size not in (0, 4, 5, 8, 12, 14):
            raise ValueError(f"camera calibration {path}: '{key}' has {arr.size} values, expected 4, 5, 8, 12 or 14")
        return arr
    if arr.size != shape[0] * shape[1] or not np.all(np.isfinite(arr)):
        raise ValueError(f"camera calibration {path}: '{key}' must be {shape[0]}x{shape[1]} finite numbers, "
                         f"got {arr.size} values")
    return arr.reshape(shape)


class CameraModel:
    """Pinhole camera mounted on a car, with the ground-plane (z=0 in base_link) homography."""

    def __init__(self, width: int, height: int, camera_matrix, distortion=(), mount=(0.25, 0.0, 0.18, 0.0, 0.42, 0.0),
                 rectification=None, projection=None, distortion_model: str = "plumb_bob",
                 camera_name: str = "front_camera", source: str = "<arguments>"):
        self.source = source
        if int(width) <= 0 or int(height) <= 0:
            raise ValueError(f"camera calibration {source}: image_width/image_height must be positive, got {width}x{height}")
        self.width, self.height = int(width), int(height)
        self.K = np.asarray(camera_matrix, dtype=float).reshape(3, 3)
        if self.K[0, 0] <= 0 or self.K[1, 1] <= 0:
            raise ValueError(f"camera calibration {source}: 'camera_matrix' focal lengths must be positive, got "
                             f"fx={self.K[0, 0]}, fy={self.K[1, 1]}")
        self.D = np.asarray(distortion, dtype=float).ravel()
        self.R_rect = np.eye(3) if rectification is None else np.asarray(rectification, dtype=float).reshape(3, 3)
        self.P = (np.hstack([self.K, np.zeros((3, 1))]) if projection is None
                  else np.asarray(projection, dtype=float).reshape(3, 4))
        self.distortion_model = distortion_model
        self.camera_name = camera_name
        self.mount = tuple(float(v) for v in mount)
        x, y, z, roll, pitch, yaw = self.mount
        if not np.all(np.isfinite(self.mount)):
            raise ValueError(f"camera mount {source}: x, y, z, roll, pitch, yaw must be finite, got {self.mount}")
        if z <= 0:
            raise ValueError(f"camera mount {source}: 'z' must be above the ground (> 0 m), got {z}")
        self.R_base_cam = _rpy_matrix(roll, pitch, yaw)
        self.t_base_cam = np.array([x, y, z])
        rot = _OPTICAL_FROM_BODY @ self.R_base_cam.T          # optical <- base_link
        trans = -rot @ self.t_base_cam
        self._rot, self._trans = rot, trans
        self.homography = self.K @ np.column_stack([rot[:, 0], rot[:, 1], trans])   # ground (x, y, 1) -> image
        self.homography_inv = np.linalg.inv(self.homography)
        self._has_distortion = self.D.size > 0 and np.any(self.D != 0)
        # the ground must be visible: the bottom-centre pixel must look down at the ground ahead
        bottom = self.pixel_to_ground(np.array([[self.width / 2.0, self.height - 1.0]]))[0]
        if not np.all(np.isfinite(bottom)) or bottom[0] <= 0:
            raise ValueError(f"camera mount {source}: 'pitch'={pitch} rad makes the camera look above the horizon; "
                             "the ground ahead is not visible (positive pitch looks down)")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_yaml(cls, intrinsics_path=DEFAULT_INTRINSICS, extrinsics_path=DEFAULT_EXTRINSICS) -> "CameraModel":
        """Load a camera_info-format intrinsics yaml plus a mount yaml (x, y, z, roll, pitch, yaw)."""
        intr = load_calibration_yaml(intrinsics_path)
        for key in ("image_width", "image_height"):
            if key not in intr:
                raise ValueError(f"camera calibration {intrinsics_path}: missing key '{key}'")
            if not isinstance(intr[key], int) or intr[key] <= 0:
                raise ValueError(f"camera calibration {intrinsics_path}: '{key}' must be a positive integer, got {intr[key]!r}")
        K = _matrix(intr, "camera_matrix", (3, 3), intrinsics_path)
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError(f"camera calibration {intrinsics_path}: 'camera_matrix' focal lengths must be positive, "
                             f"got fx={K[0, 0]}, fy={K[1, 1]}")
        D = _matrix(intr, "distortion_coefficients", (1, 5), intrinsics_path, required=False)
        R = _matrix(intr, "rectification_matrix", (3, 3), intrinsics_path, required=False)
        P = _matrix(intr, "projection_matrix", (3, 4), intrinsics_path, required=False)
        extr = load_calibration_yaml(extrinsics_path)
        mount = []
        for key in ("x", "y", "z", "roll", "pitch", "yaw"):
            if key not in extr:
                raise ValueError(f"camera mount {extrinsics_path}: missing key '{key}'")
            try:
                mount.append(float(extr[key]))
            except (TypeError, ValueError):
                raise ValueError(f"camera mount {extrinsics_path}: '{key}' must be a number, got {extr[key]!r}") from None
        return cls(intr["image_width"], intr["image_height"], K, () if D is None else D, mount, R, P,
                   intr.get("distortion_model", "plumb_bob"), intr.get("camera_name", "front_camera"),
                   source=f"{intrinsics_path} + {extrinsics_path}")

    @classmethod
    def default(cls) -> "CameraModel":
        return cls.from_yaml(DEFAULT_INTRINSICS, DEFAULT_EXTRINSICS)

    # ------------------------------------------------------------------ projection
    def ground_to_pixel(self, xy) -> np.ndarray:
        """Ground points [N,2] in base_link (m) -> pixels [N,2]; NaN for points behind the camera."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        pts = np.column_stack([xy, np.ones(len(xy))]) @ self.homography.T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = pts[:, :2] / pts[:, 2:3]
        uv[pts[:, 2] <= 1e-9] = np.nan
        if self._has_distortion:
            good = np.isfinite(uv[:, 0])
            if good.any():
                cam = np.column_stack([xy[good], np.zeros(good.sum())]) @ self._rot.T + self._trans
                out, _ = cv2.projectPoints(cam.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K, self.D)
                uv[good] = out.reshape(-1, 2)
        return uv

    def pixel_to_ground(self, uv) -> np.ndarray:
        """Pixels [N,2] -> ground points [N,2] in base_link (m); NaN above the horizon."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        if self._has_distortion and len(uv):
            uv = cv2.undistortPoints(uv.reshape(-1, 1, 2), self.K, self.D, P=self.K).reshape(-1, 2)
        pts = np.column_stack([uv, np.ones(len(uv))]) @ self.homography_inv.T
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = pts[:, :2] / pts[:, 2:3]
        # a pixel ray hits the ground in front of the camera only if w has the sign of a visible point
        xy[~(pts[:, 2] > 1e-12)] = np.nan
        return xy

    def horizon_row(self, u: float | None = None) -> float:
        """Image row (may be negative) of the horizon at column u (default: image centre)."""
        u = self.width / 2.0 if u is None else u
        # vanishing points of ground directions: H @ (dx, dy, 0); the horizon is the line through two of them
        v1, v2 = self.homography[:, 0], self.homography[:, 0] + 0.3 * self.homography[:, 1]
        line = np.cross(v1, v2)  # a*u + b*v + c = 0
        return float(-(line[0] * u + line[2]) / line[1]) if abs(line[1]) > 1e-12 else float("-inf")

    def camera_info_dict(self, frame_id: str = "camera_optical") -> dict:
        """Fields of a sensor_msgs/CameraInfo (header frame_id, height, width, distortion_model, D, K, R, P)."""
        return {
            "frame_id": frame_id,
            "height": self.height,
            "width": self.width,
            "distortion_model": self.distortion_model,
            "D": [float(v) for v in self.D],
            "K": [float(v) for v in self.K.ravel()],
            "R": [float(v) for v in self.R_rect.ravel()],
            "P": [float(v) for v in self.P.ravel()],
        }

    def __repr__(self):
        return (f"CameraModel({self.width}x{self.height}, fx={self.K[0, 0]:.1f}, fy={self.K[1, 1]:.1f}, "
                f"mount={self.mount})")
