"""Planner of a MiniCity car (pure Python, no ROS): route, lane-centre path and speed.

* **Route** - a list of lane ids through the map's successor graph, extended as the car drives:
  ``scripted`` cycles ``route_turns`` (left, straight, right) at each intersection, ``random``
  picks successors with the seeded rng, ``mission`` follows the shortest routes to a seeded
  mission's destinations (:mod:`minicity_autonomy.missions`).
* **Path** - the HD-map centreline of the route ahead, laterally corrected by the lane centre the
  detector sees (mid-line of the left/right lines, or one line +- half a lane width). Inside the
  intersection box there are no lines, so the map alone is used there. Localization is the
  car's pose (simulated GPS from mocap); a stale or missing pose makes the planner stop.
* **Speed** - ``desired_speed`` (0.3 m/s nominal), capped by the lane speed limit, slower in tight
  turns (v = sqrt(a_lat / curvature)), stopping at the stop line unless the intersection admits the
  car (without an intersection manager: all-way stop - one car in the box at a time, first to stop
  goes first, ties to the car on the right, all judged from the car's own sensors: see
  :meth:`Planner._all_way_stop`); at a signalized intersection obeying its light
  (:meth:`Planner._signal_hold`); never entering a box without room beyond it
  (:meth:`Planner._exit_blocked`); yielding at a roundabout entry by gap acceptance
  (:meth:`Planner._roundabout_hold`); and keeping distance to a perceived car ahead.
  ``ignore_traffic_rules`` and ``collision_avoidance`` are switched by failure injection.

Perceived cars are relative positions ``(x, y[, yaw])`` in base_link, as the car's own sensors
would report them; the planner never looks at other cars' global state.
"""
import functools
import math
from dataclasses import dataclass, field, fields

import numpy as np

from minicity_autonomy.package_paths import CONFIG_DIR
from minicity_autonomy.missions import MISSION_KINDS, LaneRouter, Mission
from minicity_common.geometry import clamped_segment_residuals, to_base_link, wrap_angle
from minicity_common.params import ParameterError, load_params_yaml
from minicity_common.traffic_light import GREEN, YELLOW

try:   # np.interp's compiled core: for real data np.interp only adds Python-level checks to it
    from numpy._core.multiarray import interp as _interp       # numpy >= 2
except ImportError:
    from numpy.core.multiarray import interp as _interp        # numpy < 2

DEFAULT_PLANNER_PATH = CONFIG_DIR / "planner.yaml"
ROLES = ("left", "right", "center")

# stop reasons
LOCALIZATION = "localization"
STOP_LINE = "stop_line"
WAITING_PERMISSION = "waiting_permission"
BOX_OCCUPIED = "box_occupied"
YIELD = "yield"
RED_LIGHT = "red_light"
YELLOW_LIGHT = "yellow_light"
NO_LIGHT = "no_light"           # signalized intersection without a fresh light: hold (fail safe)
EXIT_BLOCKED = "exit_blocked"   # no room on the exit lane beyond the box
ROUNDABOUT_YIELD = "roundabout_yield"
MISSION_COMPLETE = "mission_complete"
CAR_AHEAD = "car_ahead"
NO_ROUTE = "no_route"
PERCEPTION = "perception"


@dataclass
class PlannerParams:
    """Planner parameters; defaults mirror config/planner.yaml (units there)."""

    desired_speed: float = 0.3
    respect_speed_limit: bool = True
    ignore_traffic_rules: bool = False
    collision_avoidance: bool = True
    route_mode: str = "scripted"
    route_turns: list = field(default_factory=lambda: ["left", "straight", "right"])
    route_horizon: int = 4
    mission_kind: str = "endless"
    mission_destinations: int = 3
    mission_seed: int = 0
    mission_margin: float = 0.8
    path_length: float = 2.0
    path_step: float = 0.05
    path_behind: float = 0.2
    detection_weight: float = 1.0
    detection_min_confidence: float = 0.3
    intersection_fade: float = 0.3
    max_lateral_accel: float = 0.06
    min_turn_speed_ratio: float = 0.75
    min_speed: float = 0.1
    curvature_preview: float = 0.8
    stop_decel: float = 0.4
    yellow_decel: float = 0.5
    stop_lag: float = 0.45
    stop_line_margin: float = 0.50
    yield_line_margin: float = 0.45
    stop_tolerance: float = 0.06
    stop_dwell: float = 1.0
    stop_dwell_jitter: float = 0.5
    stop_max_wait: float = 6.0
    at_line_distance: float = 0.25
    standing_speed: float = 0.05
    standing_time: float = 0.8
    tie_tolerance: float = 0.4
    timing_uncertainty: float = 0.5
    car_front_reach: float = 0.42
    track_timeout: float = 0.5
    critical_gap: float = 8.0
    circulating_speed: float = 0.3
    sensor_range: float = 3.5
    sensor_fov: float = 2.1
    car_length: float = 0.5
    corridor_half_width: float = 0.25
    min_gap: float = 0.35
    time_gap: float = 1.0
    localization_timeout: float = 0.5
    perception_timeout: float = 0.5

    def __post_init__(self):
        self.validate("planner")

    def validate(self, origin: str):
        for f in fields(self):
            value, default = getattr(self, f.name), getattr(PlannerParams, f.name, None)
            if isinstance(default, bool):
                if not isinstance(value, bool):
                    raise ParameterError(f"{origin}: '{f.name}' must be true or false, got {value!r}")
            elif isinstance(default, (int, float)):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ParameterError(f"{origin}: '{f.name}' must be a number, got {value!r}")
                if not (math.isfinite(value) and value >= 0):
                    raise ParameterError(f"{origin}: '{f.name}' must be a finite number >= 0, got {value!r}")
                setattr(self, f.name, type(default)(value))
        if self.route_mode not in ("scripted", "random", "mission"):
            raise ParameterError(f"{origin}: 'route_mode' must be 'scripted', 'random' or 'mission', "
                                 f"got {self.route_mode!r}")
        if self.mission_kind not in MISSION_KINDS:
            raise ParameterError(f"{origin}: 'mission_kind' must be one of {list(MISSION_KINDS)}, "
                                 f"got {self.mission_kind!r}")
        if self.mission_destinations < 1:
            raise ParameterError(f"{origin}: 'mission_destinations' must be >= 1")
        if not (self.stop_line_margin > 0 and self.yield_line_margin > 0):
            raise ParameterError(f"{origin}: 'stop_line_margin' and 'yield_line_margin' must be > 0 m")
        if self.yellow_decel <= 0 or self.stop_decel <= 0:
            raise ParameterError(f"{origin}: 'stop_decel' and 'yellow_decel' must be > 0 m/s^2")
        if (not isinstance(self.route_turns, (list, tuple)) or not self.route_turns
                or any(t not in ("left", "straight", "right") for t in self.route_turns)):
            raise ParameterError(f"{origin}: 'route_turns' must be a non-empty list of left/straight/right, "
                                 f"got {self.route_turns!r}")
        self.route_turns = list(self.route_turns)
        if self.path_step <= 0 or self.path_length <= self.path_step:
            raise ParameterError(f"{origin}: need 0 < path_step < path_length")
        if not 0 <= self.detection_weight <= 1:
            raise ParameterError(f"{origin}: 'detection_weight' must be in [0, 1], got {self.detection_weight}")
        if self.route_horizon < 2:
            raise ParameterError(f"{origin}: 'route_horizon' must be >= 2 lanes")


def load_planner_params(path=None, **overrides) -> PlannerParams:
    return load_params_yaml(PlannerParams, path if path is not None else DEFAULT_PLANNER_PATH, "planner",
                            overrides=overrides)


@dataclass
class PlanOutput:
    path: np.ndarray  # [N,2] world frame, from slightly behind the car forward; None when stopped blind
    desired_speed: float  # m/s
    stop_reason: str = ""  # "" while driving; else why the planned speed is 0
    lane_id: str = None
    s: float = float("nan")  # m along lane_id
    d: float = float("nan")  # m, lateral offset from the map centreline (+ left)
    route: list = field(default_factory=list)  # lanes ahead, current first
    next_turn: str = None  # left | straight | right at the next intersection
    distance_to_stop_line: float = math.inf  # m
    intersection_id: str = None  # intersection whose box the car is in
    used_detection: bool = False
    lane_correction: float = 0.0  # m, lateral correction applied from the detected lines (+ left)
    destination: tuple = None  # mission: (lane_id, s) the car drives to; None without a mission or when done
    destinations_reached: int = 0  # mission: destinations reached so far


# ------------------------------------------------------------------------------------------------
# geometry
# ------------------------------------------------------------------------------------------------
def _as_points(points) -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 2 or arr.shape[1] < 2:
        raise ValueError(f"lane line points must be [N,2] (or [N,3]), got shape {arr.shape}")
    return arr[:, :2]


def polyline_gradient(points: np.ndarray) -> np.ndarray:
    """``np.gradient(points, axis=0)`` (unit spacing, N >= 2) as plain slice differences.

    Central differences inside, one-sided at the ends; the same arithmetic as numpy's, so the
    result is bit-identical, without np.gradient's per-call overhead on short paths.
    """
    points = np.asarray(points, dtype=float)
    out = np.empty_like(points)
    out[1:-1] = (points[2:] - points[:-2]) / 2.0
    out[0] = points[1] - points[0]
    out[-1] = points[-1] - points[-2]
    return out


_FLIP = np.array((-1.0, 1.0))


def _unit_left_normals(tangent: np.ndarray) -> np.ndarray:
    """Unit left normals of tangents [N,2] (tangents are overwritten)."""
    tangent /= np.maximum(np.sqrt(tangent[:, 0] * tangent[:, 0] + tangent[:, 1] * tangent[:, 1]), 1e-12)[:, None]
    return tangent[:, ::-1] * _FLIP   # (-ty, tx)


def polyline_normals(points: np.ndarray) -> np.ndarray:
    """Unit left normals [N,2] of a polyline."""
    tangent = polyline_gradient(points) if len(points) > 1 else np.array([[1.0, 0.0]])
    return _unit_left_normals(tangent)


class PolylineNormals:
    """Normals of every contiguous window ``points[a:b]`` of one polyline, precomputed once.

    ``window(a, b)`` equals ``polyline_normals(points[a:b])``: central-difference normals inside,
    one-sided at the window's ends (the per-tick lane-line stand-in offsets a moving window of the
    route centreline; this keeps its result exactly while computing the normals once per route).
    """

    def __init__(self, points: np.ndarray):
        points = np.asarray(points, dtype=float)[:, :2]
        self.n = len(points)
        if self.n < 2:
            raise ValueError(f"PolylineNormals: need >= 2 points, got {self.n}")
        self.central = polyline_normals(points)
        self.forward = _unit_left_normals(np.diff(points, axis=0))   # [N-1], segment i -> i+1

    def window(self, a: int, b: int) -> np.ndarray:
        if not (0 <= a and b <= self.n and b - a >= 2):
            raise ValueError(f"PolylineNormals.window: need 0 <= a, b - a >= 2, b <= {self.n}; got ({a}, {b})")
        out = self.central[a:b].copy()
        out[0] = self.forward[a]
        out[-1] = self.forward[b - 2]
        return out


def offset_polyline(points: np.ndarray, d) -> np.ndarray:
    """Shift a polyline laterally by ``d`` (m, + left of its direction; scalar or per point)."""
    return points + np.asarray(d, dtype=float).reshape(-1, 1) * polyline_normals(points)


def project_on_polyline(points: np.ndarray, polyline: np.ndarray) -> tuple:
    """Station (m along ``polyline``) and signed lateral offset (+ left) of each point [K,2]."""
    ax, ay = polyline[:-1, 0], polyline[:-1, 1]
    abx, aby = polyline[1:, 0] - ax, polyline[1:, 1] - ay
    seg_len = np.maximum(np.sqrt(abx * abx + aby * aby), 1e-12)
    px, py = points[:, 0:1], points[:, 1:2]
    rx, ry = px - ax, py - ay  # [K,S]
    u = (rx * abx + ry * aby) / seg_len**2
    d2 = clamped_segment_residuals(px, py, ax, ay, abx, aby, u)
    i = np.sqrt(d2, out=d2).argmin(axis=1)
    k = np.arange(len(points))
    sl = seg_len[i]
    cum = np.concatenate(([0.0], seg_len.cumsum()))
    station = cum[i] + u[k, i] * sl
    lateral = abx[i] / sl * ry[k, i] - aby[i] / sl * rx[k, i]
    return station, lateral


def resample_polyline(points: np.ndarray, step: float) -> np.ndarray:
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate(([0.0], np.cumsum(seg)))
    if s[-1] < 1e-9:
        return points[:1].copy()
    grid = np.arange(0.0, s[-1] + 1e-9, step)
    return np.column_stack((_interp(grid, s, points[:, 0]), _interp(grid, s, points[:, 1])))


def polyline_curvature(points: np.ndarray) -> np.ndarray:
    """|curvature| (1/m) at each point of a polyline (finite differences)."""
    if len(points) < 3:
        return np.zeros(len(points))
    d1 = polyline_gradient(points)
    d2 = polyline_gradient(d1)
    cross = d1 * d2[:, ::-1]    # (x' y'', y' x'')
    sq = d1 * d1
    num = np.abs(cross[:, 0] - cross[:, 1])
    den = np.maximum(np.sqrt(sq[:, 0] + sq[:, 1]) ** 3, 1e-12)
    return num / den


def polyline_curvature_slice(points: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """``polyline_curvature(points)[lo:hi]`` computed on ``points[lo-2:hi+2]`` only (same values:
    a point's curvature depends on its neighbours up to two points away)."""
    n = len(points)
    if not 0 <= lo < hi <= n:
        raise ValueError(f"polyline_curvature_slice: need 0 <= lo < hi <= {n}, got ({lo}, {hi})")
    if n < 3:
        return np.zeros(hi - lo)
    a, b = max(lo - 2, 0), min(hi + 2, n)
    return polyline_curvature(points[a:b])[lo - a:hi - a]


def _median(values: np.ndarray) -> float:
    """``float(np.median(values))`` of a short 1-D array, without np.median's overhead."""
    v = np.sort(values)
    n = len(v)
    if n == 0 or np.isnan(v[-1]):
        return float(np.median(values))
    h = n // 2
    return float(v[h]) if n % 2 else float((v[h - 1] + v[h]) / 2.0)


def extract_lines(detection, min_confidence: float = 0.0) -> dict:
    """Lane lines of a detection as {role: [N,2] base_link points}.

    Accepts a mapping ``{role: points}`` or an object with ``.lines`` whose items carry ``role``
    and ``points_base_link`` (or ``points``), as attributes or keys. Lines (or a whole detection)
    below ``min_confidence`` and lines with fewer than 2 points are dropped.
    """
    if detection is None:
        return {}
    lines = {}
    if isinstance(detection, dict) and "lines" not in detection:
        # a plain {role: points} mapping: confidence 1 for the detection and each line
        if 1.0 < min_confidence:
            return {}
        for role, pts in detection.items():
            if role in ROLES and pts is not None:
                _add_line(lines, role, pts)
        return lines
    get = (lambda o, k, d=None: o.get(k, d)) if isinstance(detection, dict) else (lambda o, k, d=None: getattr(o, k, d))
    items = get(detection, "lines", []) or []
    overall = get(detection, "confidence", 1.0)
    overall = 1.0 if overall is None else float(overall)
    if overall < min_confidence:
        return {}
    for item in items:
        get = (lambda k, d=None: item.get(k, d)) if isinstance(item, dict) else (lambda k, d=None: getattr(item, k, d))
        role = get("role")
        pts = get("points_base_link")
        if pts is None:
            pts = get("points")
        conf = get("confidence", 1.0)
        if role not in ROLES or pts is None or (conf is not None and float(conf) < min_confidence):
            continue
        _add_line(lines, role, pts)
    return lines


def _add_line(lines: dict, role: str, pts):
    """``lines[role]`` = the [N,2] points of one detected line, if it has at least 2."""
    if isinstance(pts, np.ndarray) and pts.dtype != object:
        if len(pts) >= 2:
            lines[role] = _as_points(pts).copy()   # already an array: no per-point round trip
        return
    pts = [(p.x, p.y) if hasattr(p, "x") else p for p in pts]
    if len(pts) >= 2:
        lines[role] = _as_points(pts)


def _sorted_by_x(line: np.ndarray) -> tuple:
    """(x, y, min x, max x) of a line's points in increasing x (detected lines usually are already)."""
    x = line[:, 0]
    if len(x) > 1 and not (x[1:] > x[:-1]).all():
        order = np.argsort(x)
        return x[order], line[order, 1], x.min(), x.max()
    return x, line[:, 1], x[0], x[-1]


def centerline_from_lines(lines: dict, lane_width: float, step: float = 0.05) -> np.ndarray:
    """Ego-lane centreline [N,2] (base_link) from detected lines, or None.

    Both ego-lane boundaries (``left``, ``right``): their mid-line over the forward range they share.
    One boundary: that line shifted half a lane width towards the lane. As in
    :mod:`minicity_autonomy.lane_detection`, the ``center`` (yellow) line is the ego lane's left
    boundary under right-hand traffic; ``left`` stands in for it when no centre line is seen.
    """
    left = lines.get("center")
    if left is None:
        left = lines.get("left")
    right = lines.get("right")
    if left is not None and right is not None:
        (lx, ly, l_lo, l_hi), (rx, ry, r_lo, r_hi) = _sorted_by_x(left), _sorted_by_x(right)
        lo = max(l_lo, r_lo)
        hi = min(l_hi, r_hi)
        if hi - lo >= step:
            xs = np.arange(lo, hi + 1e-9, step)
            out = np.empty((len(xs), 2))
            out[:, 0] = xs
            out[:, 1] = 0.5 * (_interp(xs, lx, ly) + _interp(xs, rx, ry))
            return out
        # no common forward range: fall back to the longer line
        if np.ptp(left[:, 0]) >= np.ptp(right[:, 0]):
            right = None
        else:
            left = None
    if left is not None:
        return offset_polyline(resample_polyline(left, step), -0.5 * lane_width)
    if right is not None:
        return offset_polyline(resample_polyline(right, step), 0.5 * lane_width)
    return None


def to_world(points_bl, pose) -> np.ndarray:
    x, y, yaw = pose[:3]
    c, s = math.cos(yaw), math.sin(yaw)
    k = np.array((x, y, c, s, -s, c))   # one conversion for the three row constants
    p = np.asarray(points_bl, dtype=float)
    # (x + c px - s py, y + s px + c py) for both columns at once
    out = p[:, 0:1] * k[2:4]
    out += k[0:2]
    out += p[:, 1:2] * k[4:6]
    return out


def map_lane_lines(centerline_world: np.ndarray, pose, lane_width: float, lateral_offset_m: float = 0.0,
                   view_min: float = 0.2, view_max: float = 1.2, fov: float = 1.4, skip_mask=None,
                   normals: np.ndarray = None) -> dict:
    """SIL stand-in for the camera + detector: the ego lane's boundaries from the HD map, in base_link.

    ``center`` (the yellow line, ego lane's left boundary) and ``right`` (the outer white line) are
    the map centreline +- half a lane width, kept where they are ``view_min``..``view_max`` m ahead
    inside the camera ``fov`` (rad) and not inside an intersection box (``skip_mask``, bool per
    centreline point: no paint there). The lane-offset failure hook is the detector's
    (:mod:`minicity_autonomy.lane_detection`): ``lateral_offset_m`` shifts the outer line only, so
    the centreline the planner derives moves by about ``lateral_offset_m / 2``. ``normals``: the
    centreline's unit left normals if already known (default :func:`polyline_normals`).
    """
    if normals is None:
        normals = polyline_normals(centerline_world)
    n = len(centerline_world)
    # rows 0..n-1: the centre line (+ half a lane width), rows n..2n-1: the right line
    offsets = np.array([[[0.5 * lane_width]], [[-0.5 * lane_width + lateral_offset_m]]])
    lines = (centerline_world + offsets * normals).reshape(2 * n, 2)
    bl = to_base_link(lines, tuple(pose[:3]))
    bx, by = bl[:, 0], bl[:, 1]
    keep = (bx >= view_min) & (np.hypot(bx, by) <= view_max) & (np.abs(np.arctan2(by, bx)) <= fov / 2)
    keep = keep.reshape(2, n)
    if skip_mask is not None:
        keep &= ~np.asarray(skip_mask, bool)
    out = {}
    for k, role in enumerate(("center", "right")):
        mask = keep[k]
        if np.count_nonzero(mask) >= 2:
            out[role] = bl[k * n:(k + 1) * n][mask]
    return out


@functools.lru_cache(maxsize=8)
def _router(city_map) -> LaneRouter:
    """One LaneRouter per map object, shared by every planner on it."""
    return LaneRouter(city_map)


# ------------------------------------------------------------------------------------------------
# the planner
# ------------------------------------------------------------------------------------------------
class Planner:
    """Route + path + speed planner for one car over a :class:`minicity_common.map.CityMap`."""

    def __init__(self, city_map, params: PlannerParams = None, rng: np.random.Generator = None, route=None,
                 mission: Mission = None):
        self.map = city_map
        self.params = params or PlannerParams()
        self.rng = rng if rng is not None else np.random.default_rng()
        p = self.params
        if mission is None and p.route_mode == "mission":
            seed = p.mission_seed if p.mission_seed > 0 else int(self.rng.integers(2 ** 63))
            mission = Mission(city_map, p.mission_kind, p.mission_destinations, np.random.default_rng(seed),
                              router=_router(city_map), margin=p.mission_margin)
        self.mission = mission  # None: turns by route_mode (scripted or random)
        self._last_on_lane = None   # (lane_id, s) of the previous plan, for arrivals
        self._turn_index = 0
        self.route = list(route) if route else []  # lane ids, route[0] = current lane
        self._cache_key = None
        self._route_normals = None
        self._loc_key = self._loc_route = self._loc_result = None
        self._approach = None  # state of the current stop-line approach
        self._stop_tracks = {}  # all-way stop: other approach lane -> track of the car perceived at its stop line
        self._own_track = None  # all-way stop: this car's own standing track (same rule as for the others)
        self._approach_rank = {a.lane_id: k for it in city_map.intersections.values()
                               for k, a in enumerate(sorted(it.approaches, key=lambda a: it.arms[a.arm] % (2 * math.pi)))}
        self._approach_of_lane = {a.lane_id: (iid, a) for iid, it in city_map.intersections.items()
                                  for a in it.approaches}
        self._entry_of_lane = {e.lane_id: (rb, e) for rb in city_map.roundabouts.values() for e in rb.entries}
        self._yield = None      # state of the current roundabout entry approach
        self._seen = []         # (t, [M,2] world xy) of the perceived cars over the last standing_time

    # ---- route -----------------------------------------------------------------------------
    def _next_lane(self, lane_id: str) -> str:
        if self.mission is not None:
            return self.mission.next_lane(lane_id)
        lane = self.map.lanes[lane_id]
        if not lane.successors:
            return None
        if lane_id in self._approach_of_lane and len(lane.successors) > 1:
            _, approach = self._approach_of_lane[lane_id]
            if self.params.route_mode == "scripted":
                turns = self.params.route_turns
                for k in range(len(turns)):
                    turn = turns[(self._turn_index + k) % len(turns)]
                    if turn in approach.turns:
                        self._turn_index += k + 1
                        return approach.turns[turn]
            return lane.successors[int(self.rng.integers(len(lane.successors)))]
        return lane.successors[0] if len(lane.successors) == 1 else lane.successors[
            int(self.rng.integers(len(lane.successors)))]

    def _extend_route(self):
        while len(self.route) < self.params.route_horizon:
            nxt = self._next_lane(self.route[-1])
            if nxt is None:
                break
            self.route.append(nxt)

    def _localize(self, x: float, y: float, yaw: float):
        """(s, d) on route[0], advancing the route as lanes are passed; re-routes when off route.

        Calling it again with the same pose and route returns the same (s, d) without changing the
        route, so that result is cached (the SIL lane-line stand-in and the plan of one tick both
        localize the same pose). A re-route is not cached: the next call may still advance it.
        """
        key = (x, y, yaw)
        if key == self._loc_key and self.route == self._loc_route:
            return self._loc_result
        self._loc_key = None
        if not self.route:
            self._start_route(x, y, yaw)
        self._extend_route()
        s, d = self.map.frenet(self.route[0], x, y)
        while len(self.route) > 1 and s > self.map.lanes[self.route[0]].length:
            s_next, d_next = self.map.frenet(self.route[1], x, y)
            if s_next < 0 and abs(d_next) > abs(d):
                break
            self.route.pop(0)
            self._extend_route()
            s, d = s_next, d_next
        if abs(d) > self.map.lane_width * 2:
            # far off the planned lanes (teleported, drove off): plan again from the nearest lane
            lane_id = self._start_route(x, y, yaw)
            self._extend_route()
            s, d = self.map.frenet(lane_id, x, y)
            return s, d
        self._loc_key, self._loc_route, self._loc_result = key, list(self.route), (s, d)
        return s, d

    def _start_route(self, x: float, y: float, yaw: float) -> str:
        """Route from the lane nearest the pose (a mission plans from there to its destination)."""
        lane_id, s, _ = self.map.nearest_lane(x, y, yaw)
        self.route = [lane_id]
        if self.mission is not None:
            self.mission.replan(lane_id, s)
        self._last_on_lane = None
        return lane_id

    def _mission_progress(self, t: float, s: float):
        """Count an arrival when the car passes its destination point (on the destination lane,
        coming from another lane or from before the point); the route already continues to the
        next destination."""
        dest = self.mission.current
        here = (self.route[0], s)
        last, self._last_on_lane = self._last_on_lane, here
        if dest is None or here[0] != dest.lane_id or s < dest.s:
            return
        if last is not None and (last[0] != dest.lane_id or last[1] < dest.s):
            self.mission.arrive(t)

    def _distance_to_destination(self, s: float) -> float:
        """m along the route to the last destination of a sequence (inf if not on the route yet)."""
        dest = self.mission.current
        if dest is None or not self.mission.is_last or dest.lane_id not in self.route:
            return math.inf
        k = self.route.index(dest.lane_id)
        return sum(self.map.lanes[lid].length for lid in self.route[:k]) - s + dest.s

    def _route_polyline(self):
        """Concatenated centreline of the route lanes with stations from the start of route[0]."""
        key = tuple(self.route)
        if key != self._cache_key:
            pts, stations, in_box, unlined, offset = [], [], [], [], 0.0
            for lid in self.route:
                lane = self.map.lanes[lid]
                start = 1 if pts else 0
                pts.append(lane.centerline[start:])
                stations.append(lane.s[start:] + offset)
                box = lane.intersection_id is not None and lane.kind == "turn"
                in_box.append(np.full(len(lane.s) - start, box))
                unlined.append(np.full(len(lane.s) - start, box or lane.roundabout_id is not None))
                offset += lane.length
            self._cache_key = key
            self._route_pts = np.vstack(pts)
            self._route_s = np.concatenate(stations)
            self._route_box = np.concatenate(in_box)
            self._route_unlined = np.concatenate(unlined)
            self._route_normals = None
            # contiguous float copies for interp, which would otherwise convert them every call
            self._route_x = np.ascontiguousarray(self._route_pts[:, 0])
            self._route_y = np.ascontiguousarray(self._route_pts[:, 1])
            self._route_unlined_f = self._route_unlined.astype(float)
        return self._route_pts, self._route_s, self._route_box

    def route_normals(self) -> PolylineNormals:
        """Window normals of the current route polyline (cached with it)."""
        pts = self._route_polyline()[0]
        if self._route_normals is None:
            self._route_normals = PolylineNormals(pts)
        return self._route_normals

    def _unlined(self, stations: np.ndarray) -> np.ndarray:
        """Per path station: inside a box or on a roundabout lane (no lines of one lane there)."""
        _, st, _ = self._route_polyline()
        return _interp(np.minimum(np.maximum(stations, st[0]), st[-1]), st, self._route_unlined_f) > 0.5

    def _map_path(self, s0: float):
        """(path [N,2] world, its route stations) of the map centreline around station ``s0``."""
        pts, st, _ = self._route_polyline()
        p = self.params
        raw = np.arange(s0 - p.path_behind, s0 + p.path_length + 1e-9, p.path_step)
        grid = np.minimum(np.maximum(raw, st[0]), st[-1])
        path = np.empty((len(grid), 2))
        path[:, 0] = _interp(grid, st, self._route_x)
        path[:, 1] = _interp(grid, st, self._route_y)
        # extrapolate before the route start along the first heading (a car just spawned before s=0)
        if s0 - p.path_behind < st[0]:
            before = grid < st[0] + 1e-9
            if before.any():
                h = self.map.lanes[self.route[0]].headings[0]
                path[before] = pts[0] + np.outer(raw[before] - st[0], (math.cos(h), math.sin(h)))
        return path, grid

    # ---- speed pieces ------------------------------------------------------------------------
    def _turn_speed(self, path: np.ndarray, stations: np.ndarray, s0: float, desired: float) -> float:
        p = self.params
        # the preview (s0 <= station <= s0 + curvature_preview) is a contiguous run of the
        # (non-decreasing) stations: find its ends by bisection, curvature of that slice only
        lo = int(stations.searchsorted(s0, side="left"))
        hi = int(stations.searchsorted(s0 + p.curvature_preview, side="right"))
        if hi - lo < 3:
            return desired
        kappa = float(polyline_curvature_slice(path, lo, hi).max())
        if kappa < 1e-6:
            return desired
        return max(min(desired, math.sqrt(p.max_lateral_accel / kappa)), p.min_turn_speed_ratio * desired)

    def _stop_speed(self, distance: float, decel: float = None) -> float:
        """Highest speed from which the car still stops within ``distance``: it keeps going for
        ``stop_lag`` (actuation delay and speed lag) before braking at ``decel`` (default
        ``stop_decel``): v * lag + v^2 / (2 a) = d."""
        a = self.params.stop_decel if decel is None else decel
        lag, d = self.params.stop_lag, max(distance, 0.0)
        return a * (math.sqrt(lag * lag + 2.0 * d / a) - lag)

    def _perceived_in_view(self, perceived_cars) -> np.ndarray:
        if perceived_cars is None or len(perceived_cars) == 0:
            return np.zeros((0, 2))
        given = np.atleast_2d(np.asarray(perceived_cars, dtype=float))
        if given.shape[1] >= 3:
            cars = given[:, :3]
        else:
            cars = np.full((len(given), 3), np.nan)   # x, y, yaw (NaN: the sensor gave no heading)
            cars[:, :given.shape[1]] = given
        finite = np.isfinite(cars[:, 0]) & np.isfinite(cars[:, 1])
        if not finite.all():
            cars = cars[finite]
        rng = np.hypot(cars[:, 0], cars[:, 1])
        bearing = np.abs(np.arctan2(cars[:, 1], cars[:, 0]))
        return cars[(rng <= self.params.sensor_range) & (bearing <= self.params.sensor_fov / 2)]

    def _follow_speed(self, path_bl: np.ndarray, cars_bl: np.ndarray, speed_now: float) -> float:
        p = self.params
        if len(cars_bl) == 0:
            return math.inf
        # the cars and, in the last row, this car (the origin) in one projection
        points = np.zeros((len(cars_bl) + 1, 2))
        points[:-1] = cars_bl[:, :2]
        station, lateral = project_on_polyline(points, path_bl)
        along = station[:-1] - station[-1]
        ahead = (along > 0) & (np.abs(lateral[:-1]) <= p.corridor_half_width) & (cars_bl[:, 0] > 0)
        if not ahead.any():
            return math.inf
        gap = float(np.min(along[ahead])) - p.car_length
        # stop within the gap, never closer than min_gap; time gap softens the approach
        return max(0.0, min(self._stop_speed(gap - p.min_gap), (gap - p.min_gap) / max(p.time_gap, 1e-3)))

    # ---- all-way stop (no intersection manager) -----------------------------------------------
    def _update_track(self, track, t: float, to_stop: float) -> dict:
        """Track of one car at its stop line from its distance to its stop point along its lane (m;
        along the lane, so the lateral jitter of a far car seen through a noisy heading does not
        count). It stands while the least-squares speed over the last ``standing_time`` is below
        ``standing_speed`` (a fresh track does not stand yet); ``since`` is when it first stood there
        (kept while it stays at the line, so sensor noise cannot make it lose its turn),
        ``moving_time`` how long it has not stood there in all."""
        p = self.params
        if track is None:
            track = {"samples": [], "first_t": t, "last_t": t, "standing": False, "since": None, "moving_time": 0.0}
        if not track["standing"]:
            track["moving_time"] += t - track["last_t"]
        track["last_t"] = t
        samples = track["samples"]
        samples.append((t, float(to_stop)))
        while samples[0][0] < t - p.standing_time - 1e-9:
            samples.pop(0)
        standing = False
        if t - track["first_t"] >= p.standing_time - 1e-9 and len(samples) >= 3:
            ts = np.array([q[0] for q in samples])
            xs = np.array([q[1] for q in samples])
            ts -= ts.mean()
            spread = float(ts @ ts)
            standing = spread > 0 and abs(float(ts @ (xs - xs.mean())) / spread) < p.standing_speed
        if standing and track["since"] is None:
            track["since"] = t
        track["standing"] = standing
        return track

    def _track_stop_lines(self, t: float, iid: str, approach_lane: str, to_stop_point: float, pose, cars_bl):
        """Update the tracks of the cars perceived at the other stop lines of ``iid`` (the front car
        of each approach, rear axle within ``at_line_distance`` of its stop point or past it) and
        this car's own track."""
        p = self.params
        at_line = {}
        for x, y, _ in self._cars_world(cars_bl, pose):
            zone = self.map.entrance_zone_of(x, y)
            if zone is None or zone[0] != iid or zone[1] == approach_lane:
                continue
            lane = self.map.lanes[zone[1]]
            to_stop = lane.length - self.map.frenet(zone[1], x, y)[0] - p.stop_line_margin
            if to_stop <= p.at_line_distance and (zone[1] not in at_line or to_stop < at_line[zone[1]][1]):
                at_line[zone[1]] = ((x, y), to_stop)
        for lane_id, (_, to_stop) in at_line.items():
            self._stop_tracks[lane_id] = self._update_track(self._stop_tracks.get(lane_id), t, to_stop)
        for lane_id in [k for k, tr in self._stop_tracks.items()
                        if k not in at_line and t - tr["last_t"] > p.track_timeout]:
            del self._stop_tracks[lane_id]
        if to_stop_point <= p.at_line_distance:
            self._own_track = self._update_track(self._own_track, t, to_stop_point)

    def _cars_world(self, cars_bl, pose) -> np.ndarray:
        """[M,3] world x, y, yaw of perceived cars; a car reported without a heading gets the
        heading of the map lane it is on."""
        if len(cars_bl) == 0:
            return np.zeros((0, 3))
        out = np.empty((len(cars_bl), 3))
        out[:, :2] = to_world(cars_bl, pose)
        out[:, 2] = np.asarray(cars_bl, dtype=float)[:, 2] + float(pose[2])
        for k in np.flatnonzero(~np.isfinite(out[:, 2])):
            lane_id, s, _ = self.map.nearest_lane(out[k, 0], out[k, 1])
            out[k, 2] = self.map.pose_at(lane_id, s)[2]
        return out

    def _body_in_box(self, iid: str, x: float, y: float, yaw: float) -> bool:
        """Does a car at rear-axle pose (x, y, yaw) reach into the box of ``iid`` (a car standing
        up to ``stop_tolerance`` past its stop point does not; a car leaving it does until its rear
        bumper is out, e.g. one that stopped there when its localization was lost)?"""
        reach = max(self.params.car_front_reach - self.params.stop_tolerance, 0.0)
        rear_overhang = max(self.params.car_length - self.params.car_front_reach, 0.0)
        for u in (-rear_overhang, 0.0, 0.5 * reach, reach):
            if self.map.in_intersection(x + u * math.cos(yaw), y + u * math.sin(yaw)) == iid:
                return True
        return False

    def _yields_in_tie(self, approach_lane: str, other_lane: str) -> bool:
        """Right-hand rule between two approaches: True if a car on ``other_lane`` goes first in a
        tie (it comes from our right; between opposite approaches the one earlier in the map's
        counter-clockwise arm order goes first, so that the relation is the same from both sides)."""
        mine = float(self.map.lanes[approach_lane].headings[-1])
        rel = (float(self.map.lanes[other_lane].headings[-1]) - mine + math.pi) % (2 * math.pi) - math.pi
        if math.pi / 4 <= rel <= 3 * math.pi / 4:   # it travels leftwards across our path: on our right
            return True
        if -3 * math.pi / 4 <= rel <= -math.pi / 4:
            return False
        return self._approach_rank[other_lane] < self._approach_rank[approach_lane]

    def _all_way_stop(self, t: float, iid: str, approach_lane: str, pose, cars_bl) -> str:
        """'' if this car, standing at its stop line with its dwell done, may enter ``iid`` now,
        else BOX_OCCUPIED or YIELD (the rule is described in docs/architecture.md).

        1. The box is occupied while a perceived car's body is in it, or a car perceived at another
           stop line is moving (arriving or entering; for at most ``stop_max_wait`` in all, so a car
           that never stands still there does not block for ever).
        2. First to stop goes first: a car standing at another stop line goes first if it stood more
           than ``tie_tolerance`` before us; within the tie it goes first if it is on our right
           (``_yields_in_tie``), and a car on our right keeps that up to ``tie_tolerance +
           timing_uncertainty`` after us, so two cars whose estimates of who stopped first differ by
           less than ``timing_uncertainty`` never both go (at worst both wait: rule 3).
        3. Deadlock breaker, counted from when the box was last busy (or our dwell ended): after
           ``stop_max_wait`` the car earliest in the map's arm order among those standing goes; after
           ``2 stop_max_wait`` plus a random patience of up to ``stop_max_wait`` a car standing at its
           line that does not take its turn no longer holds us.
        """
        p = self.params
        state = self._approach
        for x, y, yaw in self._cars_world(cars_bl, pose):
            if self._body_in_box(iid, x, y, yaw):
                state["busy_t"] = t
                return BOX_OCCUPIED
        for tr in self._stop_tracks.values():
            if not tr["standing"] and tr["moving_time"] <= p.stop_max_wait:
                state["busy_t"] = t
                return BOX_OCCUPIED
        own = self._own_track
        mine = own["since"] if own is not None and own["since"] is not None else t
        standing = {lane_id: tr["since"] for lane_id, tr in self._stop_tracks.items()
                    if tr["since"] is not None and tr["standing"]}
        first = []
        for lane_id, since in standing.items():
            later = since - mine     # s that car stopped after us (< 0: before us)
            if self._yields_in_tie(approach_lane, lane_id):
                if later <= p.tie_tolerance + p.timing_uncertainty:
                    first.append(lane_id)
            elif later < -p.tie_tolerance:
                first.append(lane_id)
        if not first:
            state["admitted_by"] = "rule"
            return ""
        idle = t - max(state.get("busy_t", -math.inf), state["arrived"] + state["dwell"])
        rank = self._approach_rank
        if idle >= p.stop_max_wait and all(rank[approach_lane] < rank[k] for k in standing):
            state["admitted_by"] = "arm_order"
            return ""
        if idle >= 2 * p.stop_max_wait + state["patience"]:
            state["admitted_by"] = "patience"
            return ""
        return YIELD

    # ---- main entry --------------------------------------------------------------------------
    def plan(self, t: float, pose, lane_detection=None, perceived_cars=(), intersection_permission=None,
             pose_stamp: float = None, measured_speed: float = None, perception_stamp: float = None,
             light=None) -> PlanOutput:
        """Plan at time ``t`` (s).

        ``pose``: (x, y, yaw) world, or None if localization is missing; ``pose_stamp``: when it was
        measured (None = now). ``lane_detection``: detected lines (see :func:`extract_lines`) or None.
        ``perceived_cars``: [(x, y, ...)] base_link positions of other cars seen by the car's sensors.
        ``intersection_permission``: True (admitted), False (hold at the stop line) or None (no
        intersection manager: all-way stop). ``perception_stamp``: when ``perceived_cars`` was
        sensed (None = now); older than ``perception_timeout`` (or -inf: nothing yet) makes a car
        with collision avoidance stop: it cannot see what is ahead (``perception_timeout`` 0: no check).
        ``light``: the :class:`minicity_common.traffic_light.ApproachLight` of the car's approach at
        the next signalized stop line, or None (no fresh light: at a signalized intersection the car
        holds at the stop line, fail safe).
        """
        p = self.params
        finite = False
        if pose is not None and len(pose) >= 3:
            x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
            finite = math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)
        if not finite or (pose_stamp is not None and not (0.0 <= t - pose_stamp <= p.localization_timeout)):
            return PlanOutput(None, 0.0, LOCALIZATION, route=list(self.route),
                              destinations_reached=len(self.mission.reached) if self.mission is not None else 0)
        s, d = self._localize(x, y, yaw)
        if not self.route:
            return PlanOutput(None, 0.0, NO_ROUTE,
                              destinations_reached=len(self.mission.reached) if self.mission is not None else 0)
        if self.mission is not None:
            self._mission_progress(t, s)
        lane = self.map.lanes[self.route[0]]
        path, stations = self._map_path(s)
        iid_here = self.map.in_intersection(x, y)

        # lateral correction from the detected lane lines, not where the lines do not outline one
        # lane: inside a box (no paint) and on a roundabout, whose ring splits and merges at every
        # arm (there the camera's lines lead into the exits: measured up to 16 cm off the route)
        correction, used = 0.0, False
        unlined = self._unlined(stations)
        any_unlined = bool(unlined.any())
        if lane_detection is not None and iid_here is None and lane.roundabout_id is None and p.detection_weight > 0:
            lines = extract_lines(lane_detection, p.detection_min_confidence)
            center_bl = centerline_from_lines(lines, self.map.lane_width)
            if center_bl is not None and len(center_bl) >= 2:
                center_w = to_world(center_bl, (x, y, yaw))
                st_c, lat_c = project_on_polyline(center_w, path)
                if any_unlined:
                    valid = ~_interp(st_c, stations - stations[0], unlined.astype(float)).astype(bool)
                else:   # the interpolated mask is 0 everywhere, NaN at a NaN station
                    valid = ~np.isnan(st_c)
                if valid.any():
                    correction = _median(lat_c[valid]) * p.detection_weight
                    used = True
        if used and correction != 0.0:
            if any_unlined:
                # 1 before the first unlined station, fading to 0 over intersection_fade beyond it
                # (before it the ramp is > 1: clipped to exactly 1)
                entry = stations[unlined.argmax()]
                fade = 1.0 - (stations - entry) / max(p.intersection_fade, 1e-6)
                np.minimum(np.maximum(fade, 0.0, out=fade), 1.0, out=fade)
                path = offset_polyline(path, correction * fade)
            else:
                path = offset_polyline(path, correction)

        # speed
        desired = p.desired_speed
        if p.respect_speed_limit and not p.ignore_traffic_rules:
            desired = min(desired, lane.speed_limit)
        speed = self._turn_speed(path, stations, s, desired)
        reason = ""
        cars_bl = self._perceived_in_view(perceived_cars)
        self._remember_seen(t, cars_bl, (x, y, yaw))
        v_now = measured_speed if measured_speed is not None else speed
        dist_stop = self.map.distance_to_stop_line(lane.id, s) if lane.kind == "road" else math.inf
        if pose_stamp is not None and math.isfinite(dist_stop):
            # the car has driven on since its pose (a mocap dropout or occlusion ages it up to the
            # localization timeout): hold as if it were as far along as it can be
            dist_stop -= max(v_now, 0.0) * max(t - pose_stamp, 0.0)
        if not p.ignore_traffic_rules and math.isfinite(dist_stop):
            stop_lane = self._stop_lane_ahead(lane.id)
            to_stop_point = dist_stop - p.stop_line_margin
            hold = self._stop_line_hold(t, stop_lane, to_stop_point, (x, y, yaw), cars_bl, intersection_permission,
                                        light, v_now)
            if hold:
                decel = p.yellow_decel if hold in (RED_LIGHT, YELLOW_LIGHT) else p.stop_decel
                v_stop = self._stop_speed(to_stop_point, decel) if to_stop_point > p.stop_tolerance else 0.0
                if v_stop < speed:
                    speed, reason = v_stop, hold
        else:
            self._approach = None
        entry = self._roundabout_entry_ahead(lane.id, s) if lane.kind == "road" else None
        if not p.ignore_traffic_rules and entry is not None:
            rb, rb_entry, dist_yield = entry
            to_yield_point = dist_yield - p.yield_line_margin
            hold = self._roundabout_hold(rb, rb_entry, to_yield_point, (x, y, yaw), cars_bl)
            if hold:
                v_stop = self._stop_speed(to_yield_point) if to_yield_point > p.stop_tolerance else 0.0
                if v_stop < speed:
                    speed, reason = v_stop, hold
        else:
            self._yield = None
        if self.mission is not None:
            to_end = self._distance_to_destination(s) if not self.mission.done else 0.0
            if math.isfinite(to_end):
                v_end = self._stop_speed(to_end) if to_end > p.stop_tolerance else 0.0
                if v_end < speed:
                    speed, reason = v_end, MISSION_COMPLETE
        if (p.collision_avoidance and p.perception_timeout > 0 and perception_stamp is not None
                and not t - perception_stamp <= p.perception_timeout):
            speed, reason = 0.0, PERCEPTION
        elif p.collision_avoidance and len(cars_bl):   # no car in view: nothing to follow
            v_follow = self._follow_speed(to_base_link(path, (x, y, yaw)), cars_bl, measured_speed or speed)
            if v_follow < speed:
                speed, reason = v_follow, CAR_AHEAD
        if speed < p.min_speed:
            speed = 0.0
            reason = reason or STOP_LINE
        elif reason and speed > 0:
            reason = reason  # slowing for it, not yet stopped
        next_turn = next((self.map.lanes[l].turn for l in self.route if self.map.lanes[l].turn), None)
        dest, reached = None, 0
        if self.mission is not None:
            reached = len(self.mission.reached)
            if self.mission.current is not None:
                dest = (self.mission.current.lane_id, self.mission.current.s)
        return PlanOutput(path, float(speed), reason if speed == 0.0 else "", lane.id, float(s), float(d),
                          list(self.route), next_turn, float(dist_stop), iid_here, used, correction, dest, reached)

    def _stop_lane_ahead(self, lane_id: str) -> str:
        lane, seen = self.map.lanes[lane_id], set()
        while lane.id not in self._approach_of_lane and len(lane.successors) == 1 and lane.id not in seen:
            seen.add(lane.id)
            lane = self.map.lanes[lane.successors[0]]
        return lane.id

    def _stop_line_hold(self, t, approach_lane, to_stop_point, pose, cars_bl, permission, light=None,
                        v_now: float = 0.0) -> str:
        """Why the car must (still) stop at the upcoming stop line, or '' if it may go.

        Signalized intersections (``control: signal``) obey ``light`` (no light and no
        permission: hold); the others, and a signalized one whose intersection computer runs
        reservations (a permission, no light), the intersection permission or, without one, the
        all-way stop. Whatever admits the car, it
        does not enter the box while its exit lane has no room for it (:meth:`_exit_blocked`)."""
        p = self.params
        iid = self._approach_of_lane[approach_lane][0] if approach_lane in self._approach_of_lane else None
        if iid is None:
            return ""
        if self._approach is None or self._approach["lane"] != approach_lane:
            self._approach = {"lane": approach_lane, "arrived": None, "committed": False, "waited": 0.0,
                              "dwell": p.stop_dwell + float(self.rng.uniform(0.0, p.stop_dwell_jitter)),
                              "patience": float(self.rng.uniform(0.0, p.stop_max_wait)), "yellow": None}
            self._stop_tracks, self._own_track = {}, None
        state = self._approach
        if self._committed(state, to_stop_point):
            return ""
        if self.map.intersections[iid].control == "signal" and (light is not None or permission is None):
            hold = self._signal_hold(state, light, to_stop_point, v_now)
            if not hold and self._exit_blocked(approach_lane, to_stop_point, pose, cars_bl):
                hold = EXIT_BLOCKED
            if not hold:
                # a green commits the car only once it rolls over the line: held there by something
                # else (a warning stops it through the mux), it must see the red that follows
                state["committed"] = ((to_stop_point <= p.stop_tolerance and v_now > p.min_speed)
                                      or state["yellow"] == "go")
            return hold
        if permission is True:
            if self._exit_blocked(approach_lane, to_stop_point, pose, cars_bl):
                return EXIT_BLOCKED
            state["committed"] = to_stop_point <= p.stop_tolerance
            return ""
        if permission is False:
            return WAITING_PERMISSION
        # all-way stop: come to a stop, wait the dwell, then go when the rule admits us
        if to_stop_point <= max(p.sensor_range, p.stop_tolerance):
            self._track_stop_lines(t, iid, approach_lane, to_stop_point, pose, cars_bl)
        if to_stop_point > p.stop_tolerance:
            return STOP_LINE
        if state["arrived"] is None:
            state["arrived"] = t
        state["waited"] = t - state["arrived"]
        if state["waited"] < state["dwell"]:
            return STOP_LINE
        blocked = self._all_way_stop(t, iid, approach_lane, pose, cars_bl)
        if blocked:
            return blocked
        if self._exit_blocked(approach_lane, to_stop_point, pose, cars_bl):
            return EXIT_BLOCKED
        state["committed"] = True
        return ""

    def _committed(self, state: dict, to_stop_point: float) -> bool:
        """Has the car committed to this stop or yield line (it was admitted at the line, or its
        rear axle is past the line: in the box or on the entry, e.g. spawned there, where it must
        not stop)? A braking overshoot of a few cm past the stop point still holds the car."""
        if to_stop_point < -self.params.stop_line_margin:
            state["committed"] = True
        return state["committed"]

    # ---- traffic lights ----------------------------------------------------------------------------
    def _can_stop(self, to_stop_point: float, v_now: float) -> bool:
        """Can the car stop at the stop point from ``v_now`` braking at ``yellow_decel`` after
        ``stop_lag``?"""
        p = self.params
        return self._stop_speed(to_stop_point + p.stop_tolerance, p.yellow_decel) >= v_now

    def _signal_hold(self, state: dict, light, to_stop_point: float, v_now: float) -> str:
        """Red: stop. Green: go. Yellow: stop if the car can stop comfortably before the line
        (:meth:`_can_stop`, decided once when the car first sees this yellow), else go on. No
        light (None: none received or gone stale): hold, the light may be dead."""
        if light is None:
            return NO_LIGHT
        if light.colour != YELLOW:
            state["yellow"] = None
            return "" if light.colour == GREEN else RED_LIGHT
        if state["yellow"] is None:
            state["yellow"] = "stop" if self._can_stop(to_stop_point, max(v_now, 0.0)) else "go"
        return YELLOW_LIGHT if state["yellow"] == "stop" else ""

    # ---- room beyond the box -----------------------------------------------------------------------
    def _remember_seen(self, t: float, cars_bl: np.ndarray, pose):
        """Keep the world positions of the perceived cars over the last ``standing_time``."""
        keep = t - self.params.standing_time - 0.5
        self._seen = [(ts, xy) for ts, xy in self._seen if ts >= keep and ts < t]
        self._seen.append((t, to_world(cars_bl, pose) if len(cars_bl) else np.zeros((0, 2))))

    def _standing(self, t: float, xy) -> bool:
        """Was a car perceived within ``standing_speed * standing_time`` of ``xy`` a
        ``standing_time`` ago (or is the history too short to tell: then it may be standing)?"""
        p = self.params
        old = [(ts, pts) for ts, pts in self._seen if ts <= t - p.standing_time + 1e-9]
        if not old:
            return True
        pts = old[-1][1]
        return len(pts) > 0 and float(np.min(np.hypot(pts[:, 0] - xy[0], pts[:, 1] - xy[1]))) \
            <= p.standing_speed * p.standing_time

    def _exit_blocked(self, approach_lane: str, to_stop_point: float, pose, cars_bl) -> bool:
        """No room for the car on the lane beyond the box (no spill-back into the box).

        From the car's own perception: the perceived cars on the route's exit lane and on the turn
        lanes into it (heading along them). For each of them standing still (:meth:`_standing`)
        the cars behind it and this car need ``car_length + min_gap`` each; if this car's rear
        would then still be in the box, the exit is blocked. Moving cars are expected to drive
        on; a standing queue beyond the sensor range is not seen. Judged only within
        ``sensor_range`` of the stop point (farther away the exit is out of sight)."""
        p = self.params
        if to_stop_point > p.sensor_range or approach_lane not in self.route or len(cars_bl) == 0:
            return False
        k = self.route.index(approach_lane)
        if k + 2 >= len(self.route):
            return False
        exit_lane = self.map.lanes[self.route[k + 2]]
        feeders = [self.map.lanes[lid] for lid in exit_lane.predecessors if self.map.lanes[lid].kind == "turn"]
        t = self._seen[-1][0] if self._seen else 0.0
        rear_overhang = max(p.car_length - p.car_front_reach, 0.0)
        on_exit = []   # (station on the exit lane, standing), cars in the box get stations < 0
        for x, y, yaw in self._cars_world(cars_bl, pose):
            for lane, offset in [(exit_lane, 0.0)] + [(f, -f.length) for f in feeders]:
                st, d = self.map.frenet(lane.id, x, y)
                if not (-0.05 <= st <= lane.length + 0.05 and abs(d) <= p.corridor_half_width):
                    continue
                heading = self.map.pose_at(lane.id, st)[2]
                if abs(wrap_angle(yaw - heading)) > math.pi / 4:
                    continue
                on_exit.append((st + offset, self._standing(t, (x, y))))
                break
        on_exit.sort()
        pitch = p.car_length + p.min_gap
        for rank, (st, standing) in enumerate(on_exit):
            # this car's rear bumper if everyone closed up behind a standing car at st
            if standing and st - rear_overhang - (rank + 1) * pitch < 0.0:
                return True
        return False

    # ---- roundabouts -------------------------------------------------------------------------------
    def _roundabout_entry_ahead(self, lane_id: str, s: float):
        """(roundabout, entry, m to its yield line) if the road lanes ahead (single successors)
        end at a roundabout entry, else None."""
        lane, dist, seen = self.map.lanes[lane_id], self.map.lanes[lane_id].length - s, set()
        while lane.id not in self._entry_of_lane:
            if lane.kind != "road" or len(lane.successors) != 1 or lane.id in seen:
                return None
            seen.add(lane.id)
            lane = self.map.lanes[lane.successors[0]]
            dist += lane.length
        rb, entry = self._entry_of_lane[lane.id]
        return rb, entry, dist

    def _roundabout_hold(self, rb, entry, to_yield_point: float, pose, cars_bl) -> str:
        """Gap acceptance at a roundabout entry: ROUNDABOUT_YIELD while a perceived car on the
        ring (or already past another entry's yield line) would reach this entry's merge point
        within ``critical_gap`` at ``circulating_speed``, or its body still covers the merge point;
        else '' (the car drives on without stopping). Once the car's front reaches the yield line
        with a gap it is committed. Cars waiting at other yield lines are never waited for, and a
        circulating car never yields to an entry: see docs/architecture.md for why no two entries
        can deadlock."""
        p = self.params
        if self._yield is None or self._yield["lane"] != entry.lane_id:
            self._yield = {"lane": entry.lane_id, "committed": False}
        state = self._yield
        if self._committed(state, to_yield_point):
            return ""
        if to_yield_point > p.sensor_range:
            return ""
        if self._gap_blocked(rb, entry, pose, cars_bl):
            return ROUNDABOUT_YIELD
        state["committed"] = to_yield_point <= p.stop_tolerance
        return ""

    def _gap_blocked(self, rb, entry, pose, cars_bl) -> bool:
        p = self.params
        cx, cy = float(rb.center[0]), float(rb.center[1])
        circumference = 2.0 * math.pi * rb.radius

        def angle_of(xy):
            return math.atan2(float(xy[1]) - cy, float(xy[0]) - cx)

        merge_angle = angle_of(self.map.lanes[entry.merge_lane].centerline[0])
        reach = p.critical_gap * p.circulating_speed
        covers = max(p.car_length - p.car_front_reach, 0.0) + p.min_gap
        for x, y, yaw in self._cars_world(cars_bl, pose):
            r = math.hypot(x - cx, y - cy)
            if r > rb.arm_distance + self.map.lane_width:
                continue
            phi = angle_of((x, y))
            if abs(r - rb.radius) <= self.map.lane_width / 2 and abs(wrap_angle(yaw - phi - math.pi / 2)) < math.pi / 3:
                # on the ring and heading round it (where an exit leaves the ring the two overlap:
                # a car there may still be circulating)
                upstream = ((merge_angle - phi) % (2 * math.pi)) * rb.radius
            else:
                lane_id, s, d = self.map.nearest_lane(x, y, yaw)
                lane = self.map.lanes[lane_id]
                if lane.roundabout_id != rb.id or lane.kind != "entry" or lane_id == entry.entry_lane \
                        or abs(d) > lane.width:
                    continue   # leaving, not at this roundabout, or ahead of us on our own entry (followed)
                # entering elsewhere: it joins the ring at its own merge point
                other = next(e for e in rb.entries if e.entry_lane == lane_id)
                its_merge = angle_of(self.map.lanes[other.merge_lane].centerline[0])
                upstream = max(lane.length - s, 0.0) + ((merge_angle - its_merge) % (2 * math.pi)) * rb.radius
            if upstream <= reach or circumference - upstream <= covers:
                return True
        return False
