"""Forward camera of a MiniCity car: pinhole model, ground-plane homography and a fast renderer.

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
import yaml

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config" / "camera"
DEFAULT_INTRINSICS = CONFIG_DIR / "front_camera.yaml"
DEFAULT_EXTRINSICS = CONFIG_DIR / "front_camera_mount.yaml"
DEFAULT_RENDER = CONFIG_DIR / "render.yaml"

# optical (x right, y down, z forward) <- body (x forward, y left, z up)
_OPTICAL_FROM_BODY = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll): camera body axes expressed in base_link."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _load_yaml(path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"camera calibration {path}: file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"camera calibration {path}: not valid yaml ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"camera calibration {path}: expected a mapping at top level")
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
        intr = _load_yaml(intrinsics_path)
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
        extr = _load_yaml(extrinsics_path)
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


# ====================================================================== renderer
_DEFAULT_RENDER = {
    "texture_resolution_m": 0.005,   # m per texture pixel of the pre-rendered top-down floor
    "texture_margin_m": 1.0,         # m of floor around the markings' bounding box
    "floor_bgr": [88, 90, 92],       # floor colour
    "floor_texture_std": 6.0,        # std dev (grey levels) of the static floor grain
    "white_bgr": [235, 235, 235],
    "yellow_bgr": [30, 200, 235],
    "stop_bgr": [235, 235, 235],
    "background_bgr": [150, 140, 130],   # wall/sky above the horizon and beyond max_range_m
    "max_range_m": 6.0,              # m, ground farther than this is drawn as background
    "dash_length_m": 0.10,           # m, painted dash of a dashed marking
    "dash_gap_m": 0.10,              # m, gap between dashes
    "gain_range": [0.8, 1.2],        # multiplicative lighting, sampled per frame
    "offset_range": [-15.0, 15.0],   # grey levels added, sampled per frame
    "blur_sigma_range": [0.0, 1.0],  # px, Gaussian blur sigma sampled per frame (0 = none)
    "noise_std": 3.0,                # grey levels, per-pixel Gaussian noise
    "noise_bank": 4,                 # pre-generated noise frames (rendering speed)
    "seed": 0,                       # rng seed of the per-frame variation
}


def load_render_params(path=DEFAULT_RENDER) -> dict:
    """Renderer parameters from yaml, defaults filled in; unknown keys are an error."""
    data = _load_yaml(path)
    unknown = set(data) - set(_DEFAULT_RENDER)
    if unknown:
        raise ValueError(f"render config {path}: unknown keys {sorted(unknown)}")
    return {**_DEFAULT_RENDER, **data}


class CameraRenderer:
    """Renders the ground seen by a car's camera from the map's painted markings (bgr8).

    A top-down floor texture of the whole map is drawn once; each frame is one warpPerspective of
    it through (texture px -> world -> base_link -> image) plus lighting, blur and noise.
    ``markings``: objects with ``kind`` ("white"|"yellow"|"stop"), ``points`` [N,2] world m,
    ``width_m`` and ``dashed`` (e.g. ``CityMap.markings``).
    """

    def __init__(self, camera_model: CameraModel, markings, params: dict | None = None):
        self.camera = camera_model
        unknown = set(params or {}) - set(_DEFAULT_RENDER)
        if unknown:
            raise ValueError(f"CameraRenderer: unknown params {sorted(unknown)}")
        self.params = p = {**_DEFAULT_RENDER, **(params or {})}
        self.rng = np.random.default_rng(p["seed"])
        markings = list(markings)
        res = float(p["texture_resolution_m"])
        if res <= 0:
            raise ValueError(f"CameraRenderer: texture_resolution_m must be > 0, got {res}")
        if markings:
            allpts = np.vstack([np.asarray(m.points, dtype=float).reshape(-1, 2) for m in markings])
            lo, hi = allpts.min(axis=0) - p["texture_margin_m"], allpts.max(axis=0) + p["texture_margin_m"]
        else:
            lo, hi = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
        self.origin, self.res = lo, res
        w, h = (np.ceil((hi - lo) / res).astype(int) + 1)
        if w * h > 60e6:
            raise ValueError(f"CameraRenderer: floor texture {w}x{h} px too large; raise texture_resolution_m")
        tex_rng = np.random.default_rng(12345)
        tex = np.empty((h, w, 3), np.uint8)
        grain = tex_rng.normal(0.0, p["floor_texture_std"], (h, w)).astype(np.float32)
        for c in range(3):
            tex[:, :, c] = np.clip(p["floor_bgr"][c] + grain, 0, 255).astype(np.uint8)
        for m in markings:
            self._draw_marking(tex, m)
        self.texture = tex
        # world -> texture pixel (row 0 at min y, so the texture is y-down in world y: any affine works)
        self._tex_from_world = np.array([[1 / res, 0, -lo[0] / res], [0, 1 / res, -lo[1] / res], [0, 0, 1]])
        self._world_from_tex = np.linalg.inv(self._tex_from_world)
        self._ground_mask = self._visible_ground_mask()
        cam = self.camera
        self._background = np.empty((cam.height, cam.width, 3), np.uint8)
        self._background[:] = np.asarray(p["background_bgr"], np.uint8)
        self._noise = []
        if p["noise_std"] > 0:
            for _ in range(max(1, int(p["noise_bank"]))):
                n = self.rng.normal(0.0, p["noise_std"], (cam.height, cam.width, 3))
                self._noise.append((np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8)))

    def _draw_marking(self, tex, m):
        p, res, shift = self.params, self.res, 4
        colour = {"white": p["white_bgr"], "yellow": p["yellow_bgr"], "stop": p["stop_bgr"]}.get(m.kind)
        if colour is None:
            raise ValueError(f"CameraRenderer: marking kind {m.kind!r} is not one of white, yellow, stop")
        pts = np.asarray(m.points, dtype=float).reshape(-1, 2)
        thickness = max(1, int(round(float(m.width_m) / res)))
        pieces = [pts]
        if getattr(m, "dashed", False):
            pieces = _dash(pts, p["dash_length_m"], p["dash_gap_m"])
        for piece in pieces:
            px = np.round((piece - self.origin) / res * (1 << shift)).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(tex, [px], False, tuple(int(c) for c in colour), thickness, cv2.LINE_AA, shift)

    def _visible_ground_mask(self) -> np.ndarray:
        cam = self.camera
        u, v = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
        xy = cam.pixel_to_ground(np.column_stack([u.ravel(), v.ravel()]))
        dist = np.hypot(xy[:, 0] - cam.mount[0], xy[:, 1] - cam.mount[1])
        ok = np.isfinite(dist) & (dist <= self.params["max_range_m"])
        return (ok.reshape(cam.height, cam.width) * 255).astype(np.uint8)

    def image_from_texture(self, x: float, y: float, yaw: float) -> np.ndarray:
        """3x3 homography texture px -> image px for the car at world pose (x, y, yaw)."""
        c, s = np.cos(yaw), np.sin(yaw)
        base_from_world = np.array([[c, s, -(c * x + s * y)], [-s, c, s * x - c * y], [0, 0, 1]])
        return self.camera.homography @ base_from_world @ self._world_from_tex

    def render(self, x: float, y: float, yaw: float, variation: bool = True) -> np.ndarray:
        """bgr8 image [H,W,3] of the car camera at world pose (x, y, yaw); variation: lighting/blur/noise."""
        cam, p = self.camera, self.params
        H = self.image_from_texture(x, y, yaw)
        img = cv2.warpPerspective(self.texture, H, (cam.width, cam.height), flags=cv2.INTER_LINEAR,
                                  borderMode=cv2.BORDER_CONSTANT, borderValue=tuple(int(v) for v in p["floor_bgr"]))
        cv2.copyTo(self._background, 255 - self._ground_mask, img)
        if not variation:
            return img
        gain = self.rng.uniform(*p["gain_range"])
        offset = self.rng.uniform(*p["offset_range"])
        img = cv2.convertScaleAbs(img, alpha=gain, beta=offset)
        sigma = self.rng.uniform(*p["blur_sigma_range"])
        if sigma > 0.3:
            img = cv2.GaussianBlur(img, (0, 0), sigma)
        if self._noise:
            plus, minus = self._noise[self.rng.integers(len(self._noise))]
            cv2.add(img, plus, dst=img)
            cv2.subtract(img, minus, dst=img)
        return img


def _dash(points: np.ndarray, dash: float, gap: float) -> list:
    """Split a polyline into dash pieces of length ``dash`` separated by ``gap`` (m)."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0 or dash <= 0:
        return [points]
    pieces, start, period = [], 0.0, dash + max(gap, 0.0)
    while start < s[-1]:
        end = min(start + dash, s[-1])
        ss = np.concatenate([[start], s[(s > start) & (s < end)], [end]])
        pieces.append(np.column_stack([np.interp(ss, s, points[:, 0]), np.interp(ss, s, points[:, 1])]))
        start += period
    return pieces
