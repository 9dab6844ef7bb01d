"""Lane observations for batch SIL: a measured error model of the real detector, or the real detector.

Rendering a camera frame and running the OpenCV detector costs milliseconds per car per frame, so
batch generation (:mod:`minicity_experiments.generate`) feeds the planner instead from a
**lane-observation model**: the HD-map lane lines the camera would see
(:meth:`minicity_experiments.driver.AutonomyDriver.simulated_detection`, which already applies the
lane-offset fault hook to the outer line) perturbed with the error statistics of the real detector:

* per line (``center`` = yellow, ``right`` = outer white), a lateral offset error at
  ``ref_distance_m`` ahead and a heading error, each bias + Gaussian noise whose std, centre/right
  correlation and frame-to-frame (lag-1, AR(1)) correlation are measured;
* a line the map says is visible is dropped with the measured miss rate of its role.

The statistics are measured on rendered frames (:class:`minicity_sim.camera.CameraRenderer` of the
map's markings + :class:`minicity_autonomy.lane_detection.LaneDetector`, ``minicity`` profile) along
the lanes with random lateral offsets and yaws, and written to ``config/lane_observation.yaml``::

    python -m minicity_experiments.lane_observation --measure --out \
        src/minicity_experiments/config/lane_observation.yaml

:class:`CameraInTheLoop` keeps the real path available (render + detect per car per frame).
Both are ``detections(world, i)`` callables for :class:`minicity_experiments.driver.FleetDriver` that
hold the latest frame's lines between camera frames, as the autonomy node uses the latest
``lane_lines`` message.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import yaml

from minicity_common.params import load_params_yaml

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"
DEFAULT_CONFIG = CONFIG_DIR / "lane_observation.yaml"
ROLES = ("center", "right")


@dataclass
class LaneObservationParams:
    """Error model of the lane detector (units in config/lane_observation.yaml)."""

    ref_distance_m: float = 0.6
    camera_rate_hz: float = 15.0
    center_offset_bias_m: float = 0.0
    center_offset_std_m: float = 0.0
    center_heading_bias_rad: float = 0.0
    center_heading_std_rad: float = 0.0
    center_drop_rate: float = 0.0
    right_offset_bias_m: float = 0.0
    right_offset_std_m: float = 0.0
    right_heading_bias_rad: float = 0.0
    right_heading_std_rad: float = 0.0
    right_drop_rate: float = 0.0
    offset_role_correlation: float = 0.0
    heading_role_correlation: float = 0.0
    frame_correlation: float = 0.0

    def validate(self, source: str = "LaneObservationParams") -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{source}: {f.name} must be a finite number, got {v!r}")
            setattr(self, f.name, float(v))
            if f.name.endswith("_std_m") or f.name.endswith("_std_rad"):
                if v < 0:
                    raise ValueError(f"{source}: {f.name} must be >= 0, got {v!r}")
            if f.name.endswith("drop_rate") and not 0.0 <= v <= 1.0:
                raise ValueError(f"{source}: {f.name} must be in [0, 1], got {v!r}")
            if f.name.endswith("correlation") and not -1.0 < v < 1.0:
                raise ValueError(f"{source}: {f.name} must be in (-1, 1), got {v!r}")
        if self.camera_rate_hz <= 0:
            raise ValueError(f"{source}: camera_rate_hz must be > 0 Hz, got {self.camera_rate_hz!r}")
        if self.ref_distance_m < 0:
            raise ValueError(f"{source}: ref_distance_m must be >= 0 m, got {self.ref_distance_m!r}")

    def __post_init__(self):
        self.validate()

    @classmethod
    def from_yaml(cls, path=DEFAULT_CONFIG) -> "LaneObservationParams":
        # 'measured': documentation only (how the error statistics were measured)
        return load_params_yaml(cls, path, "lane observation config", ignore=("measured",))

    def role(self, role: str) -> tuple:
        """(offset bias, offset std, heading bias, heading std, drop rate) of ``role``."""
        g = lambda k: getattr(self, f"{role}_{k}")  # noqa: E731
        return g("offset_bias_m"), g("offset_std_m"), g("heading_bias_rad"), g("heading_std_rad"), g("drop_rate")


def perturb_line(points: np.ndarray, offset_m: float, heading_rad: float, ref_distance_m: float) -> np.ndarray:
    """Add a lateral error ``offset_m + (x - ref_distance_m) * tan(heading_rad)`` to a base_link line.

    The error is exactly what :func:`line_error` measures on the real detector: ``offset_m`` at
    ``ref_distance_m`` ahead, heading error ``heading_rad`` (errors are small, so a shear).
    """
    out = np.array(points, dtype=float, copy=True)
    out[:, 1] += offset_m + (out[:, 0] - ref_distance_m) * math.tan(heading_rad)
    return out


def line_error(detected: np.ndarray, truth: np.ndarray, ref_distance_m: float):
    """(lateral error at ref_distance_m, heading error) of a detected line against the true one.

    The lateral difference detected - truth is taken at the detected points' x inside the true
    line's x range and fitted with a straight line (so curvature common to both cancels);
    None without 2 overlapping points spanning >= 0.1 m.
    """
    order = np.argsort(truth[:, 0])
    tx, ty = truth[order, 0], truth[order, 1]
    det = np.asarray(detected, float)
    inside = (det[:, 0] >= tx[0]) & (det[:, 0] <= tx[-1])
    if np.count_nonzero(inside) < 2 or np.ptp(det[inside, 0]) < 0.1:
        return None
    xs = det[inside, 0]
    diff = det[inside, 1] - np.interp(xs, tx, ty)
    slope, intercept = np.polyfit(xs, diff, 1)
    return float(intercept + slope * ref_distance_m), float(math.atan(slope))


def _centre_error(det, truth: dict, lane_width: float, ref: float) -> tuple:
    """(lateral, heading) error of the detector's lane centre vs the map's at ``ref`` m ahead."""
    from minicity_autonomy.lane_detection import lane_center_polyline
    from minicity_autonomy.planner import centerline_from_lines

    xs = np.array([ref - 0.25, ref, ref + 0.25])
    c_det = lane_center_polyline(det, lane_width, xs=xs)
    c_true = centerline_from_lines(truth, lane_width) if truth else None
    if c_det is None or c_true is None or len(c_true) < 2:
        return np.nan, np.nan
    o = np.argsort(c_true[:, 0])
    y_true = np.interp(xs, c_true[o, 0], c_true[o, 1])
    diff = c_det[:, 1] - y_true
    return float(diff[1]), float(math.atan((diff[2] - diff[0]) / (xs[2] - xs[0])))


class LaneObservationModel:
    """Map lane lines + measured detector errors, as a FleetDriver ``detections`` callable.

    Use: ``model = LaneObservationModel(params, n_cars, rng)``, ``fleet = FleetDriver(world, ...,
    detections=model)``, ``model.bind(fleet)``. Each car gets a new observation at camera frames
    (``camera_rate_hz``); between frames the last one is returned (stale in base_link, like live).
    """

    def __init__(self, params: LaneObservationParams | None = None, n_cars: int = 1, rng=None):
        self.params = params or LaneObservationParams.from_yaml()
        self.n = int(n_cars)
        self.rng = rng if rng is not None else np.random.default_rng()
        p = self.params
        self.period = 1.0 / p.camera_rate_hz
        self.rho = p.frame_correlation
        self.bias = np.array([[p.center_offset_bias_m, p.right_offset_bias_m],
                              [p.center_heading_bias_rad, p.right_heading_bias_rad]])
        self.chol = []
        for kind, corr in (("offset", p.offset_role_correlation), ("heading", p.heading_role_correlation)):
            unit = "m" if kind == "offset" else "rad"
            sd = np.array([getattr(p, f"center_{kind}_std_{unit}"), getattr(p, f"right_{kind}_std_{unit}")])
            cov = np.outer(sd, sd) * np.array([[1.0, corr], [corr, 1.0]])
            self.chol.append(np.linalg.cholesky(cov + 1e-18 * np.eye(2)))
        self.chol = np.array(self.chol)                       # [2 kinds, 2 roles, 2]
        self.drop = np.array([p.center_drop_rate, p.right_drop_rate])
        # stationary start: the AR(1) state begins with the stationary distribution
        self.state = np.einsum("kij,ckj->cki", self.chol, self.rng.standard_normal((self.n, 2, 2)))
        self.next_frame = np.zeros(self.n)
        self.latest = [{} for _ in range(self.n)]
        self.fleet = None
        self.frames = 0

    def bind(self, fleet) -> "LaneObservationModel":
        self.fleet = fleet
        return self

    def _advance(self, i: int) -> np.ndarray:
        """Errors [kind (offset, heading), role (center, right)] for car i's next frame."""
        innovation = np.einsum("kij,kj->ki", self.chol, self.rng.standard_normal((2, 2)))
        self.state[i] = self.rho * self.state[i] + math.sqrt(1.0 - self.rho ** 2) * innovation
        return self.bias + self.state[i]

    def observe(self, lines: dict, i: int = 0) -> dict:
        """One frame of car i: the map lines {role: [N,2] base_link} with errors applied and drops."""
        err = self._advance(i)
        keep = self.rng.random(2) >= self.drop
        out = {}
        for k, role in enumerate(ROLES):
            pts = lines.get(role)
            if pts is None or not keep[k]:
                continue
            out[role] = perturb_line(pts, err[0, k], err[1, k], self.params.ref_distance_m)
        self.frames += 1
        return out

    def __call__(self, world, i: int) -> dict:
        if world.t + 1e-9 >= self.next_frame[i]:
            self.next_frame[i] += self.period
            if self.next_frame[i] <= world.t:
                self.next_frame[i] = world.t + self.period
            driver = self.fleet.drivers[i]
            self.latest[i] = self.observe(driver.simulated_detection(world.state[i, :3]), i)
        return self.latest[i]


class CameraInTheLoop:
    """Render + real detector per car per camera frame, as a FleetDriver ``detections`` callable.

    The detector's lane-offset hook is set from each car's profile (``driver.lane_offset``), so the
    fault sits at the same place as on the car. ``bind(fleet)`` after building the FleetDriver.
    """

    def __init__(self, city_map, n_cars: int = 1, rng=None, camera_rate_hz: float = 15.0,
                 profile: str = "minicity"):
        from minicity_autonomy.lane_detection import LaneDetector, load_profile
        from minicity_sim.camera import CameraModel, CameraRenderer, load_render_params

        self.camera = CameraModel.default()
        self.renderer = CameraRenderer(self.camera, city_map.markings, load_render_params())
        if rng is not None:
            self.renderer.rng = rng            # per-run lighting/noise draws, seeded by the run
        lane_profile = load_profile(profile)
        self.detectors = [LaneDetector(lane_profile, self.camera) for _ in range(int(n_cars))]
        self.period = 1.0 / float(camera_rate_hz)
        self.next_frame = np.zeros(int(n_cars))
        self.latest = [None] * int(n_cars)
        self.fleet = None
        self.frames = 0

    def bind(self, fleet) -> "CameraInTheLoop":
        self.fleet = fleet
        for det, drv in zip(self.detectors, fleet.drivers):
            det.lateral_offset_m = drv.lane_offset
        return self

    def __call__(self, world, i: int):
        if world.t + 1e-9 >= self.next_frame[i]:
            self.next_frame[i] += self.period
            if self.next_frame[i] <= world.t:
                self.next_frame[i] = world.t + self.period
            det = self.detectors[i]
            offset = self.fleet.drivers[i].lane_offset
            if det.lateral_offset_m != offset:       # mode switched at runtime
                det.lateral_offset_m = offset
            x, y, yaw = (float(v) for v in world.state[i, :3])
            self.latest[i] = det.detect(self.renderer.render(x, y, yaw))
            self.frames += 1
        return self.latest[i] if self.latest[i] is not None else {}


# ================================================================ measurement
def _detected_lines(det) -> dict:
    return {ln.role: ln.points_base_link for ln in det.lines if ln.points_base_link is not None}


def measure(n_sequences: int = 120, frames_per_sequence: int = 30, seed: int = 0, map_name: str = "minicity",
            ref_distance_m: float = 0.6, camera_rate_hz: float = 15.0, speed_mps: float = 0.3,
            max_offset_m: float = 0.08, max_yaw_rad: float = 0.15, echo=print) -> dict:
    """Detector error statistics on rendered frames; returns {"params": {...}, "measured": {...}}.

    Sequences of ``frames_per_sequence`` frames at ``camera_rate_hz`` start at random stations of
    random road lanes (not inside intersections) and drive along at ``speed_mps`` with a lateral
    offset and yaw relative to the lane that wander smoothly within +-``max_offset_m`` /
    +-``max_yaw_rad``. The detector is reset at each sequence start (its temporal smoothing is what
    makes errors correlated between frames). Ground truth is the HD-map lines the camera sees
    (``simulated_detection``), evaluated with the same straight-line fit as the detected ones.
    """
    from minicity_experiments.driver import AutonomyDriver
    from minicity_autonomy.lane_detection import LaneDetector, load_profile
    from minicity_sim.camera import CameraModel, CameraRenderer, load_render_params
    from minicity_common.map import load_map, wrap_angle

    rng = np.random.default_rng(seed)
    city = load_map(map_name)
    camera = CameraModel.default()
    render_params = load_render_params()
    renderer = CameraRenderer(camera, city.markings, {**render_params, "seed": seed})
    detector = LaneDetector(load_profile("minicity"), camera)
    roads = [lid for lid in city.road_lane_ids() if city.lanes[lid].length > 1.5]
    step = speed_mps / camera_rate_hz
    err = {role: [] for role in ROLES}          # per frame: (seq, frame, offset err, heading err) or NaN
    seen = {role: [0, 0] for role in ROLES}     # [map has the line, detector found it too]
    spurious = {role: 0 for role in ("center", "right", "left")}
    centre_err, frames, n_lines = [], 0, np.zeros(3, int)
    t0 = time.perf_counter()
    for seq in range(n_sequences):
        lane_id = roads[int(rng.integers(len(roads)))]
        lane = city.lanes[lane_id]
        s = float(rng.uniform(0.1, max(0.11, lane.length - 0.1 - frames_per_sequence * step)))
        d0, y0 = rng.uniform(-max_offset_m, max_offset_m), rng.uniform(-max_yaw_rad, max_yaw_rad)
        d1, y1 = rng.uniform(-max_offset_m, max_offset_m), rng.uniform(-max_yaw_rad, max_yaw_rad)
        truth_driver = AutonomyDriver(city, None, np.random.default_rng(seq), route=[lane_id])
        detector.reset()
        for k in range(frames_per_sequence):
            f = k / max(frames_per_sequence - 1, 1)
            w = 0.5 - 0.5 * math.cos(math.pi * f)       # smooth wander from (d0, y0) to (d1, y1)
            d, dyaw = d0 + (d1 - d0) * w, y0 + (y1 - y0) * w
            if s + k * step > lane.length - 0.05:
                break
            x, y, h = city.pose_at(lane_id, s + k * step, d)
            pose = (x, y, float(wrap_angle(h + dyaw)))
            if city.in_intersection(x, y) is not None:
                break
            truth = truth_driver.simulated_detection(pose)
            det = detector.detect(renderer.render(*pose))
            found = _detected_lines(det)
            frames += 1
            n_lines[min(len([r for r in ROLES if r in found]), 2)] += 1
            for role in found:
                if role not in truth:
                    spurious[role] += 1
            for role in ROLES:
                if role not in truth:
                    err[role].append((seq, k, np.nan, np.nan))
                    continue
                seen[role][0] += 1
                if role not in found:
                    err[role].append((seq, k, np.nan, np.nan))
                    continue
                seen[role][1] += 1
                e = line_error(found[role], truth[role], ref_distance_m)
                err[role].append((seq, k, *(e if e is not None else (np.nan, np.nan))))
            centre_err.append(_centre_error(det, truth, city.lane_width, ref_distance_m))
    wall = time.perf_counter() - t0
    arr = {role: np.array(err[role], float).reshape(-1, 4) for role in ROLES}
    return _summarize(arr, seen, spurious, np.array(centre_err, float).reshape(-1, 2), n_lines, frames, wall,
                      ref_distance_m, camera_rate_hz,
                      dict(n_sequences=n_sequences, frames_per_sequence=frames_per_sequence, seed=seed,
                           map_name=map_name, speed_mps=speed_mps, max_offset_m=max_offset_m,
                           max_yaw_rad=max_yaw_rad), echo)


def _robust(x: np.ndarray, gross: float) -> tuple:
    """(bias, std, outlier fraction) of finite x; |x - median| > gross counts as an outlier (misdetection)."""
    x = x[np.isfinite(x)]
    if len(x) < 3:
        return 0.0, 0.0, 0.0
    inlier = np.abs(x - np.median(x)) <= gross
    return float(np.mean(x[inlier])), float(np.std(x[inlier], ddof=1)), float(1.0 - inlier.mean())


def _lag1(arr: np.ndarray, col: int, bias: float, gross: float) -> list:
    pairs = []
    for a, b in zip(arr[:-1], arr[1:]):
        if a[0] == b[0] and b[1] == a[1] + 1 and np.isfinite(a[col]) and np.isfinite(b[col]):
            if abs(a[col] - bias) <= gross and abs(b[col] - bias) <= gross:
                pairs.append((a[col] - bias, b[col] - bias))
    return pairs


def _summarize(arr, seen, spurious, centre, n_lines, frames, wall, ref, rate, setup, echo) -> dict:
    gross_m, gross_rad = 0.1, 0.3
    params = {"ref_distance_m": ref, "camera_rate_hz": rate}
    measured = {"setup": setup, "frames": int(frames), "wall_s": round(wall, 1)}
    pairs_all = []
    for role in ROLES:
        a = arr[role]
        ob, osd, oout = _robust(a[:, 2], gross_m)
        hb, hsd, hout = _robust(a[:, 3], gross_rad)
        has, found = seen[role]
        params.update({f"{role}_offset_bias_m": ob, f"{role}_offset_std_m": osd, f"{role}_heading_bias_rad": hb,
                       f"{role}_heading_std_rad": hsd, f"{role}_drop_rate": 1.0 - found / max(has, 1)})
        measured[f"{role}_frames_with_map_line"] = int(has)
        measured[f"{role}_offset_outlier_rate"] = oout
        measured[f"{role}_heading_outlier_rate"] = hout
        for col, bias, gross, sd in ((2, ob, gross_m, osd), (3, hb, gross_rad, hsd)):
            p = np.array(_lag1(a, col, bias, gross))
            if len(p) > 10 and sd > 0:
                pairs_all.append(np.corrcoef(p[:, 0], p[:, 1])[0, 1])
    for col, key, bias_keys, gross in ((2, "offset_role_correlation", ("center_offset_bias_m", "right_offset_bias_m"), gross_m),
                                       (3, "heading_role_correlation", ("center_heading_bias_rad", "right_heading_bias_rad"), gross_rad)):
        c, r = arr["center"][:, col] - params[bias_keys[0]], arr["right"][:, col] - params[bias_keys[1]]
        ok = np.isfinite(c) & np.isfinite(r) & (np.abs(c) <= gross) & (np.abs(r) <= gross)
        params[key] = float(np.clip(np.corrcoef(c[ok], r[ok])[0, 1], -0.95, 0.95)) if ok.sum() > 10 else 0.0
    params["frame_correlation"] = float(np.clip(np.mean(pairs_all), 0.0, 0.95)) if pairs_all else 0.0
    measured["frame_correlation_per_series"] = [round(float(v), 3) for v in pairs_all]
    for role, n in spurious.items():
        measured[f"{role}_spurious_rate"] = n / max(frames, 1)    # detector line where the map shows none
    measured["frames_no_line_rate"] = float(n_lines[0] / max(frames, 1))
    measured["frames_one_line_rate"] = float(n_lines[1] / max(frames, 1))
    cb, csd, cout = _robust(centre[:, 0], gross_m)
    hb, hsd, hout = _robust(centre[:, 1], gross_rad)
    measured.update({"lane_centre_lateral_bias_m": cb, "lane_centre_lateral_std_m": csd,
                     "lane_centre_lateral_outlier_rate": cout, "lane_centre_heading_bias_rad": hb,
                     "lane_centre_heading_std_rad": hsd, "lane_centre_heading_outlier_rate": hout,
                     "lane_centre_missing_rate": float(np.mean(~np.isfinite(centre[:, 0]))) if len(centre) else 1.0})
    params = {k: (round(v, 6) if isinstance(v, float) else v) for k, v in params.items()}
    measured = {k: (round(v, 6) if isinstance(v, float) else v) for k, v in measured.items()}
    if echo:
        echo(f"lane observation: {frames} frames in {wall:.1f} s")
        for k, v in {**params, **measured}.items():
            if k != "setup":
                echo(f"  {k}: {v}")
    LaneObservationParams(**params)  # validates
    return {"params": params, "measured": measured}


_HEADER = """\
# Lane-observation model of the lane detector (minicity_experiments.lane_observation): batch SIL
# (minicity generate) perturbs the HD-map lane lines the camera would see with these errors
# instead of rendering and detecting every frame.
# MEASURED, not hand-set. Regenerate with (repo root, after `source env.sh`; about a minute):
#   {command}
# on rendered frames (minicity_sim.camera.CameraRenderer of the map markings, config/camera/render.yaml)
# through minicity_autonomy.lane_detection.LaneDetector (profile minicity).
# Per line role (center = yellow centre line, right = outer white line), each frame:
#   offset error  (m, lateral, + left, at ref_distance_m ahead) ~ bias + AR(1) Gaussian noise
#   heading error (rad, + counter-clockwise)                   ~ bias + AR(1) Gaussian noise
#   the line is dropped with probability <role>_drop_rate (it is visible on the map but not detected)
# Errors beyond 0.1 m / 0.3 rad are gross misdetections (rate under 'measured'); they are not in the
# std and not modelled.
# Keys (default 0 when absent):
#   ref_distance_m            m, base_link x where the offset error is measured and applied
#   camera_rate_hz            Hz, camera frame rate (SIL camera_sim default 15); lines are held between frames
#   <role>_offset_bias_m      m, mean lateral error
#   <role>_offset_std_m       m, std of the lateral error
#   <role>_heading_bias_rad   rad, mean heading error
#   <role>_heading_std_rad    rad, std of the heading error
#   <role>_drop_rate          -, P(line missed | the map line is in view)
#   offset_role_correlation   -, correlation of the centre and right lateral errors in one frame
#   heading_role_correlation  -, same for the heading errors
#   frame_correlation         -, lag-1 (frame to frame) autocorrelation of every error (AR(1) coefficient)
# 'measured' documents the measurement (setup, frames, lane-centre statistics, no/one-line rates); it is
# not read by the model.
"""


def write_config(result: dict, out, command: str) -> None:
    doc = {**result["params"], "measured": result["measured"]}
    Path(out).write_text(_HEADER.format(command=command) + yaml.safe_dump(doc, sort_keys=False))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m minicity_experiments.lane_observation", description=__doc__.splitlines()[0])
    ap.add_argument("--measure", action="store_true", help="measure the detector's errors on rendered frames")
    ap.add_argument("--out", default=str(DEFAULT_CONFIG), help="yaml to write (default: config/lane_observation.yaml)")
    ap.add_argument("--sequences", type=int, default=120, help="number of frame sequences (default 120)")
    ap.add_argument("--frames", type=int, default=30, help="frames per sequence (default 30)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if not args.measure:
        print(yaml.safe_dump(asdict(LaneObservationParams.from_yaml()), sort_keys=False))
        return 0
    result = measure(args.sequences, args.frames, args.seed)
    command = (f"python -m minicity_experiments.lane_observation --measure --sequences {args.sequences} "
               f"--frames {args.frames} --seed {args.seed} --out {args.out}")
    write_config(result, args.out, command)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
