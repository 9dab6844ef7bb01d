"""OpenCV lane-line detection for a MiniCity car's forward camera (pure library, no ROS).

Pipeline per frame: validate -> downscale to ``work_width`` -> ROI -> HSV colour masks (one per
paint colour of the profile) -> Canny on each mask -> probabilistic Hough -> segments grouped into
lines -> each line fitted as x = a*y + b (a straight ground line is a straight image line under
the ground homography) -> roles assigned -> temporal smoothing -> optional failure hook.

Roles: ``left``/``right`` are the painted outer lines bounding the ego lane, ``center`` is the
road's centre line (yellow in the MiniCity and Duckietown: the ego lane's left boundary under
right-hand traffic). The lane-offset failure (FailureNet paper, "Lane Detection Offset") shifts
every OUTER line (left/right, not the centre line) laterally by ``lateral_offset_m`` in base_link;
a planner that takes the middle of the centre line and the right outer line then drifts by ~offset/2.

Colour profiles (HSV ranges, ROI, Canny/Hough settings, ...) live in ``config/lane_profiles/*.yaml``.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from minicity_common.params import read_yaml_mapping

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"
PROFILE_DIR = CONFIG_DIR / "lane_profiles"
ROLES = ("left", "right", "center")
_ROLE_BGR = {"left": (255, 80, 0), "right": (0, 0, 255), "center": (0, 200, 255)}

_DEFAULT_PROFILE = {
    "name": "custom",
    "work_width": 320,
    "roi": [[0.0, 1.0], [0.0, 0.3], [1.0, 0.3], [1.0, 1.0]],
    "ego_x_frac": 0.5,
    "max_wrong_lean": 0.3,
    "near_pick_conf_ratio": 0.6,
    "min_lane_width_frac": 0.2,
    "left_boundary": "outer",
    "colours": {},
    "canny": [50, 150],
    "hough": {"threshold": 10, "min_line_length_frac": 0.04, "max_line_gap_frac": 0.04},
    "min_abs_slope": 0.3,
    "max_abs_slope": 50.0,
    "cluster_tol_frac": 0.04,
    "cluster_angle_deg": 15.0,
    "band_refine_frac": 0.06,
    "max_segments": 60,
    "min_support_frac": 0.12,
    "full_support_frac": 0.8,
    "residual_scale_frac": 0.02,
    "min_confidence": 0.2,
    "smoothing": 0.5,
    "smoothing_gate_frac": 0.1,
    "black_v_max": 20,
    "saturated_frac": 0.95,
    "uniform_v_std": 2.0,
    "min_size": [32, 32],
    "max_size": [4096, 4096],
    "expected_size": None,
    "base_link_samples": 8,
}
_COLOUR_KEYS = {"role", "hsv_lo", "hsv_hi", "v_above_median"}


@dataclass
class LaneDetectorNodeParams:
    """Parameters of the lane_detector node (config/lane_detector.yaml)."""
    profile: str = "minicity"          # colour profile name in config/lane_profiles/ or a yaml path
    camera_intrinsics: str = ""        # camera_info yaml; "" = minicity_common's default calibration
    camera_extrinsics: str = ""        # mount yaml; "" = minicity_common's default mount
    lateral_offset_m: float = 0.0      # m, initial lane-offset hook (lane_shift sets it at run time)

    def validate(self, origin: str) -> None:
        if not isinstance(self.profile, str) or not self.profile:
            raise ValueError(f"{origin}: 'profile' must be a profile name or path, got {self.profile!r}")
        for key in ("camera_intrinsics", "camera_extrinsics"):
            if not isinstance(getattr(self, key), str):
                raise ValueError(f"{origin}: '{key}' must be a path string, got {getattr(self, key)!r}")
        if not isinstance(self.lateral_offset_m, (int, float)) or not math.isfinite(self.lateral_offset_m):
            raise ValueError(f"{origin}: 'lateral_offset_m' must be a finite number of metres")


# ====================================================================== profiles
def load_profile(name_or_path: str = "minicity") -> dict:
    """A detector profile: a name in config/lane_profiles/ (``minicity``, ``udacity``, ...) or a yaml path."""
    path = Path(name_or_path)
    if not path.suffix:
        path = PROFILE_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in PROFILE_DIR.glob("*.yaml"))
        raise ValueError(f"lane profile {name_or_path!r}: no file {path} (known profiles: {', '.join(known)})")
    return validate_profile(read_yaml_mapping(path, "lane profile"), source=str(path))


def validate_profile(profile: dict, source: str = "<profile>") -> dict:
    """Defaults filled in and every key checked; ValueError naming the source and key otherwise."""
    if not isinstance(profile, dict):
        raise ValueError(f"lane profile {source}: expected a mapping")
    unknown = set(profile) - set(_DEFAULT_PROFILE)
    if unknown:
        raise ValueError(f"lane profile {source}: unknown keys {sorted(unknown)}")
    p = {**copy.deepcopy(_DEFAULT_PROFILE), **copy.deepcopy(profile)}
    p["hough"] = {**_DEFAULT_PROFILE["hough"], **(profile.get("hough") or {})}
    p["source"] = source
    if not p["colours"]:
        raise ValueError(f"lane profile {source}: 'colours' must define at least one paint colour")
    for cname, c in p["colours"].items():
        if not isinstance(c, dict) or set(c) - _COLOUR_KEYS:
            raise ValueError(f"lane profile {source}: colours.{cname} must be a mapping with keys {sorted(_COLOUR_KEYS)}")
        if c.get("role") not in ("left", "right", "center", "side"):
            raise ValueError(f"lane profile {source}: colours.{cname}.role must be left, right, center or side, "
                             f"got {c.get('role')!r}")
        for key in ("hsv_lo", "hsv_hi"):
            v = c.get(key)
            if not (isinstance(v, (list, tuple)) and len(v) == 3 and all(isinstance(x, (int, float)) for x in v)):
                raise ValueError(f"lane profile {source}: colours.{cname}.{key} must be [H, S, V] (H 0-180, S/V 0-255)")
        c["hsv_lo"] = np.array(c["hsv_lo"], np.uint8)
        c["hsv_hi"] = np.array(c["hsv_hi"], np.uint8)
        c["v_above_median"] = c.get("v_above_median")
    roi = np.asarray(p["roi"], dtype=float)
    if roi.ndim != 2 or roi.shape[1] != 2 or len(roi) < 3 or roi.min() < 0 or roi.max() > 1:
        raise ValueError(f"lane profile {source}: 'roi' must be >= 3 [x, y] image fractions in [0, 1]")
    p["roi"] = roi
    if p["left_boundary"] not in ("outer", "center"):
        raise ValueError(f"lane profile {source}: 'left_boundary' must be outer or center")
    if not 0.0 <= float(p["smoothing"]) < 1.0:
        raise ValueError(f"lane profile {source}: 'smoothing' must be in [0, 1)")
    if int(p["work_width"]) < 32:
        raise ValueError(f"lane profile {source}: 'work_width' must be >= 32 px")
    return p


# ====================================================================== results
@dataclass
class LaneLine:
    """One detected line: end points in original-image pixels, spanning the visible extent."""
    role: str
    x1: float
    y1: float
    x2: float
    y2: float
    confidence: float
    colour: str = ""
    points_base_link: np.ndarray | None = None   # [N,2] m in base_link (with a camera model)

    def x_at(self, y: float) -> float:
        """Column of the line (extended) at image row y."""
        if abs(self.y2 - self.y1) < 1e-9:
            return float("nan")
        return self.x1 + (y - self.y1) * (self.x2 - self.x1) / (self.y2 - self.y1)

    def as_dict(self) -> dict:
        return {"role": self.role, "x1": round(float(self.x1), 2), "y1": round(float(self.y1), 2),
                "x2": round(float(self.x2), 2), "y2": round(float(self.y2), 2),
                "confidence": round(float(self.confidence), 3)}


@dataclass
class LaneDetection:
    lines: list = field(default_factory=list)
    confidence: float = 0.0
    status: str = "ok"                 # ok | no_lines | black | saturated | uniform
    lateral_offset_m: float = 0.0      # failure-hook shift applied to the outer lines
    debug_image: np.ndarray | None = None

    def line(self, role: str):
        return next((ln for ln in self.lines if ln.role == role), None)


# ====================================================================== detector
class LaneDetector:
    """Colour-profile lane detector with temporal smoothing and the lane-offset failure hook."""

    def __init__(self, profile: dict | str | None = None, camera_model=None, lateral_offset_m: float = 0.0):
        if profile is None or isinstance(profile, str):
            profile = load_profile(profile or "minicity")
        elif "source" not in profile:
            profile = validate_profile(profile)
        self.profile = profile
        self.camera = camera_model
        self._roi_cache = {}
        self._state = {}
        self.lateral_offset_m = lateral_offset_m

    # ---------------------------------------------------------------- failure hook
    @property
    def lateral_offset_m(self) -> float:
        return self._lateral_offset_m

    @lateral_offset_m.setter
    def lateral_offset_m(self, value: float):
        value = float(value)
        if not np.isfinite(value):
            raise ValueError(f"lateral_offset_m must be finite, got {value}")
        if value != 0.0 and self.camera is None:
            raise ValueError("lateral_offset_m needs a camera model (the shift is applied in base_link metres)")
        self._lateral_offset_m = value

    def reset(self):
        """Forget the temporal smoothing state (new video, teleport, ...)."""
        self._state = {}

    # ---------------------------------------------------------------- input checks
    def _check_image(self, image):
        p = self.profile
        if not isinstance(image, np.ndarray):
            raise ValueError(f"lane detector: expected a numpy bgr8 image, got {type(image).__name__}")
        if image.dtype != np.uint8:
            raise ValueError(f"lane detector: expected bgr8 (uint8) pixels, got dtype {image.dtype}")
        if image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"lane detector: expected bgr8 HxWx3, got shape {image.shape}")
        h, w = image.shape[:2]
        if w < p["min_size"][0] or h < p["min_size"][1] or w > p["max_size"][0] or h > p["max_size"][1]:
            raise ValueError(f"lane detector: image size {w}x{h} outside {p['min_size']}..{p['max_size']}")
        expected = p["expected_size"] or ((self.camera.width, self.camera.height) if self.camera else None)
        if expected and (w, h) != tuple(expected):
            raise ValueError(f"lane detector: image size {w}x{h} does not match the calibration {expected[0]}x{expected[1]}")

    def _roi(self, w, h):
        key = (w, h)
        if key not in self._roi_cache:
            poly = np.round(self.profile["roi"] * [w - 1, h - 1]).astype(np.int32)
            x0, y0 = poly.min(axis=0)
            x1, y1 = poly.max(axis=0) + 1
            mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
            cv2.fillPoly(mask, [poly - [x0, y0]], 255)
            self._roi_cache[key] = (x0, y0, x1, y1, mask, mask.all())
        return self._roi_cache[key]

    # ---------------------------------------------------------------- detection
    def detect(self, image_bgr: np.ndarray, want_debug: bool = False) -> LaneDetection:
        """Lane lines of one bgr8 frame. ValueError for a wrong encoding/size; black/saturated -> empty."""
        self._check_image(image_bgr)
        p = self.profile
        h0, w0 = image_bgr.shape[:2]
        scale = min(1.0, p["work_width"] / w0)
        small = image_bgr if scale == 1.0 else cv2.resize(image_bgr, (round(w0 * scale), round(h0 * scale)),
                                                          interpolation=cv2.INTER_AREA)
        h, w = small.shape[:2]
        x0, y0, x1, y1, roi_mask, roi_full = self._roi(w, h)
        hsv = cv2.cvtColor(small[y0:y1, x0:x1], cv2.COLOR_BGR2HSV)
        value = hsv[:, :, 2]
        status = _exposure_status(value[::4, ::4], p)
        if status != "ok":
            self.reset()
            det = LaneDetection(status=status, lateral_offset_m=self.lateral_offset_m)
            if want_debug:
                det.debug_image = image_bgr.copy()
            return det
        median_v = None
        roi_h = y1 - y0
        hough = p["hough"]
        min_len = max(3, int(hough["min_line_length_frac"] * roi_h))
        max_gap = max(1, int(hough["max_line_gap_frac"] * roi_h))
        candidates, masks = [], {}
        for cname, c in p["colours"].items():
            lo = c["hsv_lo"]
            if c["v_above_median"] is not None:
                if median_v is None:
                    median_v = float(np.median(value[::4, ::4]))
                lo = lo.copy()
                lo[2] = np.uint8(min(254, max(int(lo[2]), median_v + c["v_above_median"])))
            mask = cv2.inRange(hsv, lo, c["hsv_hi"])
            if not roi_full:
                cv2.bitwise_and(mask, roi_mask, dst=mask)
            masks[cname] = mask
            edges = cv2.Canny(mask, *p["canny"])
            segs = cv2.HoughLinesP(edges, 1, np.pi / 180, int(hough["threshold"]),
                                   minLineLength=min_len, maxLineGap=max_gap)
            if segs is None:
                continue
            for fit in _group_segments(segs.reshape(-1, 4).astype(float), p, roi_h):
                fit["colour"], fit["role"] = cname, c["role"]
                candidates.append(fit)
        lines = self._assign_roles(candidates, w, roi_h, scale, x0, y0, masks)
        lines = self._smooth(lines, w0)
        if self.camera is not None:
            for ln in lines:
                ln.points_base_link = self._ground_points(ln)
        if self.lateral_offset_m != 0.0:
            lines = [self._shift_outer(ln) for ln in lines]
        det = LaneDetection(lines=lines, status="ok" if lines else "no_lines", lateral_offset_m=self.lateral_offset_m)
        det.confidence = _overall_confidence(lines, p)
        if want_debug:
            det.debug_image = self._overlay(image_bgr, det, masks, scale, (x0, y0))
        return det

    def _assign_roles(self, candidates, w, roi_h, scale, x0, y0, masks):
        """Pick at most one line per role: the ego-lane boundaries nearest the car on each side."""
        p = self.profile
        ego_x = p["ego_x_frac"] * w - x0
        y_ref = roi_h - 1.0
        for c in candidates:
            c["x_ref"] = c["a"] * y_ref + c["b"]
        centre = max((c for c in candidates if c["role"] == "center"), key=lambda c: c["confidence"], default=None)
        chosen = {}
        if centre is not None:
            chosen["center"] = centre
        for side in ("left", "right"):
            pool = [c for c in candidates if c["role"] in (side, "side") and c is not centre]
            # perspective: a left line leans "/" (x falls as y grows, a < 0), a right line "\\"
            lean = p["max_wrong_lean"]
            pool = [c for c in pool if (c["a"] <= lean if side == "left" else c["a"] >= -lean)]
            if side == "left":
                if p["left_boundary"] == "center":
                    continue
                pool = [c for c in pool if c["x_ref"] < ego_x or c["role"] == "left"]
            else:
                pool = [c for c in pool if c["x_ref"] >= ego_x or c["role"] == "right"]
                left_line = chosen.get("left") or (centre if p["left_boundary"] == "center" else None)
                if left_line is not None:  # the ego lane is right of its left boundary, a lane width away
                    gap = p["min_lane_width_frac"] * w
                    pool = [c for c in pool if c["x_ref"] > left_line["x_ref"] + gap]
            if pool:
                # the nearest of the well-supported candidates: adjacent-lane lines are farther out,
                # clutter (kerbs, objects) is weaker
                best = max(c["confidence"] for c in pool)
                pool = [c for c in pool if c["confidence"] >= p["near_pick_conf_ratio"] * best]
                chosen[side] = min(pool, key=lambda c: (c["role"] == "side", abs(c["x_ref"] - ego_x)))
        lines = []
        for role, c in chosen.items():
            if c["confidence"] < p["min_confidence"]:
                continue
            _refine_to_band_centre(c, masks[c["colour"]], p["band_refine_frac"] * p["work_width"])
            ys = np.array([c["y_max"], c["y_min"]])
            xs = c["a"] * ys + c["b"]
            lines.append(LaneLine(role, (xs[0] + x0) / scale, (ys[0] + y0) / scale, (xs[1] + x0) / scale,
                                  (ys[1] + y0) / scale, c["confidence"], c["colour"]))
        return lines

    def _smooth(self, lines, image_width):
        """EMA of each role's end points with the previous frame; lines not seen now are not kept."""
        alpha = float(self.profile["smoothing"])
        if alpha <= 0:
            return lines
        gate = self.profile["smoothing_gate_frac"] * image_width
        new_state = {}
        for ln in lines:
            prev = self._state.get(ln.role)
            cur = np.array([ln.x1, ln.y1, ln.x2, ln.y2])
            if prev is not None and np.max(np.abs(prev - cur)) < gate:
                cur = alpha * prev + (1 - alpha) * cur
                ln.x1, ln.y1, ln.x2, ln.y2 = (float(v) for v in cur)
            new_state[ln.role] = cur
        self._state = new_state
        return lines

    def _ground_points(self, ln):
        t = np.linspace(0.0, 1.0, int(self.profile["base_link_samples"]))
        uv = np.column_stack([ln.x1 + t * (ln.x2 - ln.x1), ln.y1 + t * (ln.y2 - ln.y1)])
        xy = self.camera.pixel_to_ground(uv)
        return xy[np.isfinite(xy).all(axis=1)]

    def _shift_outer(self, ln):
        if ln.role == "center" or ln.points_base_link is None or len(ln.points_base_link) < 2:
            return ln
        pts = ln.points_base_link
        ends = self.camera.pixel_to_ground(np.array([[ln.x1, ln.y1], [ln.x2, ln.y2]]))
        if not np.isfinite(ends).all():
            return ln
        ends = ends + [0.0, self.lateral_offset_m]
        uv = self.camera.ground_to_pixel(ends)
        if not np.isfinite(uv).all():
            return ln
        return LaneLine(ln.role, uv[0, 0], uv[0, 1], uv[1, 0], uv[1, 1], ln.confidence, ln.colour,
                        pts + [0.0, self.lateral_offset_m])

    # ---------------------------------------------------------------- debug
    def _overlay(self, image, det, masks, scale, offset):
        out = image.copy()
        h0, w0 = image.shape[:2]
        tint = {0: (255, 0, 255), 1: (255, 255, 0), 2: (0, 255, 0)}
        for i, mask in enumerate(masks.values()):
            full = np.zeros((h0, w0), np.uint8)
            ys, xs = np.nonzero(mask)
            full[np.clip(((ys + offset[1]) / scale).astype(int), 0, h0 - 1),
                 np.clip(((xs + offset[0]) / scale).astype(int), 0, w0 - 1)] = 255
            full = cv2.dilate(full, np.ones((max(1, int(1 / scale)),) * 2, np.uint8))
            out[full > 0] = (0.5 * out[full > 0] + 0.5 * np.array(tint[i % 3])).astype(np.uint8)
        poly = np.round(self.profile["roi"] * [w0 - 1, h0 - 1]).astype(np.int32)
        cv2.polylines(out, [poly], True, (0, 255, 0), max(1, w0 // 400))
        for ln in det.lines:
            cv2.line(out, (int(ln.x1), int(ln.y1)), (int(ln.x2), int(ln.y2)), _ROLE_BGR[ln.role], max(2, w0 // 160))
            cv2.putText(out, f"{ln.role} {ln.confidence:.2f}", (int(ln.x2), max(12, int(ln.y2) - 5)),
                        cv2.FONT_HERSHEY_SIMPLEX, max(0.4, w0 / 1600), _ROLE_BGR[ln.role], 1, cv2.LINE_AA)
        cv2.putText(out, f"{det.status} conf {det.confidence:.2f} shift {det.lateral_offset_m:+.2f} m", (5, 20),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 255, 0), 1, cv2.LINE_AA)
        return out


def _exposure_status(value, p) -> str:
    mean = float(value.mean())
    if mean <= p["black_v_max"]:
        return "black"
    if np.count_nonzero(value >= 250) >= p["saturated_frac"] * value.size:
        return "saturated"
    if float(value.std()) < p["uniform_v_std"]:
        return "uniform"
    return "ok"


def _line_fit(ys, xs, wts=None):
    """Weighted least squares x = a*y + b (closed form; np.polyfit is slow for tiny inputs)."""
    ys, xs = np.asarray(ys, float), np.asarray(xs, float)
    wts = np.ones_like(ys) if wts is None else np.asarray(wts, float)
    sw = wts.sum()
    my, mx = (wts * ys).sum() / sw, (wts * xs).sum() / sw
    dy = ys - my
    var = (wts * dy * dy).sum()
    a = (wts * dy * (xs - mx)).sum() / var if var > 1e-12 else 0.0
    return float(a), float(mx - a * my)


def _group_segments(segs: np.ndarray, p: dict, roi_h: int) -> list:
    """Hough segments [N,4] -> fitted lines x = a*y + b with extent, support and confidence."""
    dx, dy = segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]
    length = np.hypot(dx, dy)
    with np.errstate(divide="ignore"):
        slope = np.abs(dy / dx)
    keep = (slope >= p["min_abs_slope"]) & (slope <= p["max_abs_slope"]) & (length > 0)
    segs, dx, dy, length = segs[keep], dx[keep], dy[keep], length[keep]
    if not len(segs):
        return []
    a_seg = dx / dy                       # dx per image row
    angle = np.degrees(np.arctan(a_seg))
    ym = 0.5 * (segs[:, 1] + segs[:, 3])
    xm = 0.5 * (segs[:, 0] + segs[:, 2])
    tol = p["cluster_tol_frac"] * p["work_width"]
    order = np.argsort(-length)[: int(p["max_segments"])]
    clusters = []                         # [a, b, angle, member list]
    angle_tol = p["cluster_angle_deg"]
    angle, xm, ym = angle.tolist(), xm.tolist(), ym.tolist()
    for i in order.tolist():
        for cl in clusters:
            if abs(angle[i] - cl[2]) < angle_tol and abs(xm[i] - (cl[0] * ym[i] + cl[1])) < tol:
                cl[3].append(i)
                break
        else:
            clusters.append([float(a_seg[i]), xm[i] - float(a_seg[i]) * ym[i], angle[i], [i]])
    fits = []
    min_support = p["min_support_frac"] * roi_h
    for cl in clusters:
        idx = np.array(cl[3])
        support = float(length[idx].sum())
        if support < min_support:
            continue
        ys = np.concatenate([segs[idx, 1], segs[idx, 3]])
        xs = np.concatenate([segs[idx, 0], segs[idx, 2]])
        wts = np.concatenate([length[idx], length[idx]])
        if np.ptp(ys) < 2:
            continue
        a, b = _line_fit(ys, xs, wts)
        rms = float(np.sqrt((wts * (xs - (a * ys + b)) ** 2).sum() / wts.sum()))
        extent = float(np.ptp(ys))
        conf = min(1.0, support / (p["full_support_frac"] * 2 * roi_h))   # two Canny edges per painted line
        conf *= float(np.exp(-((rms / (p["residual_scale_frac"] * p["work_width"])) ** 2)))
        conf *= min(1.0, extent / (0.25 * roi_h))
        fits.append({"a": float(a), "b": float(b), "y_min": float(ys.min()), "y_max": float(ys.max()),
                     "support": support, "rms": rms, "confidence": conf})
    return fits


def _refine_to_band_centre(fit: dict, mask: np.ndarray, window: float, rows: int = 8):
    """Hough follows one edge of a wide painted band: move the fit to the band's centre in the mask."""
    if window < 1:
        return
    h, w = mask.shape
    ys = np.linspace(fit["y_min"], fit["y_max"], rows).round().astype(int).clip(0, h - 1)
    cy, cx = [], []
    for y in ys:
        x_line = fit["a"] * y + fit["b"]
        lo, hi = int(max(0, x_line - window)), int(min(w, x_line + window + 1))
        if hi - lo < 2:
            continue
        on = np.flatnonzero(mask[y, lo:hi]) + lo
        if not len(on):
            continue
        # the whole run of mask pixels (in the full row) nearest the line
        k = int(on[np.argmin(np.abs(on - x_line))])
        off = np.flatnonzero(mask[y] == 0)
        before, after = off[off < k], off[off > k]
        start = before[-1] + 1 if len(before) else 0
        end = after[0] - 1 if len(after) else w - 1
        if start == 0 or end == w - 1:   # band cut by the image border: its centre is unknown
            continue
        cy.append(y)
        cx.append(0.5 * (start + end))
    if len(cy) >= 3 and np.ptp(cy) > 0:
        fit["a"], fit["b"] = _line_fit(cy, cx)


def _overall_confidence(lines, p) -> float:
    """Mean confidence of the ego-lane boundaries, halved when only one of the two is seen."""
    left_role = "center" if p["left_boundary"] == "center" else "left"
    confs = [ln.confidence for ln in lines if ln.role in (left_role, "right")]
    if not confs:
        return 0.0
    return float(np.mean(confs) * (1.0 if len(confs) == 2 else 0.5))


# ====================================================================== lane centre for the planner
def _fit_y_of_x(points: np.ndarray):
    if points is None or len(points) < 2 or np.ptp(points[:, 0]) < 1e-3:
        return None
    c1, c0 = np.polyfit(points[:, 0], points[:, 1], 1)
    return c0, c1


def lane_center_polyline(det: LaneDetection, lane_width: float, xs=None, left_boundary: str = "auto"):
    """Lane centreline estimate [N,2] in base_link at stations ``xs`` (m ahead), or None without lines.

    The centre is the middle of the two ego-lane boundaries (centre line or left outer line, and
    the right outer line); with one boundary, that line offset by half the lane width.
    """
    xs = np.linspace(0.3, 1.5, 7) if xs is None else np.asarray(xs, dtype=float)
    fits = {}
    for ln in det.lines:
        f = _fit_y_of_x(ln.points_base_link)
        if f is not None:
            fits[ln.role] = f
    left_key = "center" if "center" in fits else ("left" if "left" in fits else None)
    if left_boundary in ("center", "left"):
        left_key = left_boundary if left_boundary in fits else None
    right = fits.get("right")
    left = fits.get(left_key) if left_key else None
    if left is None and right is None:
        return None
    if left is not None and right is not None:
        ys = 0.5 * ((left[0] + left[1] * xs) + (right[0] + right[1] * xs))
    elif left is not None:
        ys = left[0] + left[1] * xs - lane_width / 2.0
    else:
        ys = right[0] + right[1] * xs + lane_width / 2.0
    return np.column_stack([xs, ys])


def lane_center_from_detection(det: LaneDetection, lane_width: float, left_boundary: str = "auto"):
    """(lateral_offset_m, heading_error_rad, confidence) of the car relative to the detected lane centre.

    lateral_offset_m: the car's (base_link origin's) lateral offset from the lane centre, positive =
    car left of the centre (REP-103 y); heading_error_rad: car heading minus lane heading, positive =
    car turned left of the lane. Without a usable line (or without a camera model): (nan, nan, 0.0).
    """
    if lane_width <= 0:
        raise ValueError(f"lane_width must be > 0 m, got {lane_width}")
    centre = lane_center_polyline(det, lane_width, xs=np.array([0.0, 1.0]), left_boundary=left_boundary)
    if centre is None:
        return float("nan"), float("nan"), 0.0
    c0 = centre[0, 1]
    c1 = centre[1, 1] - centre[0, 1]
    return float(-c0), float(-np.arctan(c1)), float(det.confidence)
