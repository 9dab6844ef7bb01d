"""SIL forward camera: a fast renderer of the map's markings as a car's camera sees them.

The camera model (pinhole, ground homography, calibration files) is :mod:`minicity_common.camera_model`,
shared with the car's lane detector.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np

from minicity_common.camera_model import DEFAULT_EXTRINSICS, DEFAULT_INTRINSICS, CameraModel  # noqa: F401
from minicity_common.params import ParameterError, load_params_yaml, params_from_dict

DEFAULT_RENDER = Path(__file__).resolve().parents[2] / "config" / "camera" / "render.yaml"


# ====================================================================== renderer
@dataclass
class RenderParams:
    """Renderer parameters (units and defaults documented in config/camera/render.yaml)."""

    texture_resolution_m: float = 0.005   # m per texture pixel of the pre-rendered top-down floor
    texture_margin_m: float = 1.0         # m of floor around the markings' bounding box
    floor_bgr: list = field(default_factory=lambda: [88, 90, 92])   # floor colour
    floor_texture_std: float = 6.0        # std dev (grey levels) of the static floor grain
    white_bgr: list = field(default_factory=lambda: [235, 235, 235])
    yellow_bgr: list = field(default_factory=lambda: [30, 200, 235])
    stop_bgr: list = field(default_factory=lambda: [235, 235, 235])
    background_bgr: list = field(default_factory=lambda: [150, 140, 130])   # above the horizon / beyond max_range_m
    max_range_m: float = 6.0              # m, ground farther than this is drawn as background
    dash_length_m: float = 0.10           # m, painted dash of a dashed marking
    dash_gap_m: float = 0.10              # m, gap between dashes
    gain_range: list = field(default_factory=lambda: [0.8, 1.2])        # multiplicative lighting, per frame
    offset_range: list = field(default_factory=lambda: [-15.0, 15.0])   # grey levels added, per frame
    blur_sigma_range: list = field(default_factory=lambda: [0.0, 1.0])  # px, Gaussian blur sigma per frame
    noise_std: float = 3.0                # grey levels, per-pixel Gaussian noise
    noise_bank: int = 4                   # pre-generated noise frames (rendering speed)
    reference_width: int = 640            # px, camera width blur_sigma_range and noise_std are given at
    seed: int = 0                         # rng seed of the per-frame variation

    def validate(self, origin: str = "CameraRenderer") -> None:
        if not (isinstance(self.texture_resolution_m, (int, float)) and self.texture_resolution_m > 0):
            raise ParameterError(f"{origin}: texture_resolution_m must be > 0, got {self.texture_resolution_m}")
        if isinstance(self.reference_width, bool) or not isinstance(self.reference_width, int) or self.reference_width < 1:
            raise ParameterError(f"{origin}: reference_width must be an integer >= 1 px, got {self.reference_width!r}")


def load_render_params(path=DEFAULT_RENDER) -> dict:
    """Renderer parameters from yaml as the dict :class:`CameraRenderer` takes (defaults filled in;
    unknown keys are an error naming the file and key)."""
    return asdict(load_params_yaml(RenderParams, path, "render config"))


class CameraRenderer:
    """Renders the ground seen by a car's camera from the map's painted markings (bgr8).

    A top-down floor texture of the whole map is drawn once; each frame is one warpPerspective of
    it through (texture px -> world -> base_link -> image) plus lighting, blur and noise.
    ``markings``: objects with ``kind`` ("white"|"yellow"|"stop"), ``points`` [N,2] world m,
    ``width_m`` and ``dashed`` (e.g. ``CityMap.markings``).
    """

    def __init__(self, camera_model: CameraModel, markings, params: dict | None = None):
        self.camera = camera_model
        self.params = p = asdict(params_from_dict(RenderParams, params, "CameraRenderer"))
        self.rng = np.random.default_rng(p["seed"])
        markings = list(markings)
        res = float(p["texture_resolution_m"])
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
        # only rows with visible ground are warped: the rows near and above the horizon map to huge,
        # cache-hostile texture areas and are background anyway (the warp is 3x faster cropped)
        ground_rows = np.flatnonzero(self._ground_mask.any(axis=1))
        self._rows = (int(ground_rows[0]), int(ground_rows[-1]) + 1) if len(ground_rows) else (0, 0)
        self._crop_from_image = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -self._rows[0]], [0.0, 0.0, 1.0]])
        self._background = np.empty((cam.height, cam.width, 3), np.uint8)
        self._background[:] = np.asarray(p["background_bgr"], np.uint8)
        # blur and noise are given in pixels of a reference_width camera: a binned camera (the SIL's
        # 320x240) gets them scaled, so its frames look like the reference frames downscaled
        self._pixel_scale = cam.width / p["reference_width"]
        self._noise = []
        if p["noise_std"] > 0:
            for _ in range(max(1, int(p["noise_bank"]))):
                n = self.rng.normal(0.0, p["noise_std"] * self._pixel_scale, (cam.height, cam.width, 3))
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
        img = self._background.copy()
        r0, r1 = self._rows
        if r1 > r0:
            H = self._crop_from_image @ self.image_from_texture(x, y, yaw)
            ground = cv2.warpPerspective(self.texture, H, (cam.width, r1 - r0), flags=cv2.INTER_LINEAR,
                                         borderMode=cv2.BORDER_CONSTANT,
                                         borderValue=tuple(int(v) for v in p["floor_bgr"]))
            cv2.copyTo(ground, self._ground_mask[r0:r1], img[r0:r1])
        if not variation:
            return img
        gain = self.rng.uniform(*p["gain_range"])
        offset = self.rng.uniform(*p["offset_range"])
        img = cv2.convertScaleAbs(img, alpha=gain, beta=offset)
        sigma = self.rng.uniform(*p["blur_sigma_range"]) * self._pixel_scale
        if sigma > 0.3 * self._pixel_scale:     # below 0.3 reference px a blur changes nothing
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
