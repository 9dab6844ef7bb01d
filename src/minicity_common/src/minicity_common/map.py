"""HD map of the MiniCity: roads, lanes, markings, intersections, roundabouts and the route graph.

The map is data (``config/maps/<name>.yaml``): roads are centre lines built from straight and arc
segments that start and end at intersection or roundabout arms (or at explicit poses), each with up
to one lane per direction (right-hand traffic). The loader derives everything else: sampled lane
centre lines, turn paths through each intersection box, the circulating lanes, entries and exits of
each roundabout, painted markings, stop and yield lines, entrance zones and the successor graph.
An intersection also carries its control mode (``reservation`` or ``signal``) and, when it has one,
its fixed-time signal plan (:class:`SignalPlan`; the controller is
``intersection_manager.signal_plan``). Optional ``mocap_occlusion_zones`` (:class:`OcclusionZone`)
mark where buildings hide cars from the motion-capture cameras. All coordinates are in the ``world`` frame, metres and
radians (REP-103); times in seconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from minicity_common.geometry import clamped_segment_residuals, wrap_angle
from minicity_common.params import read_yaml_mapping

MAPS_DIR = Path(__file__).resolve().parents[2] / "config" / "maps"
TURNS = ("left", "straight", "right")
CONTROL_MODES = ("reservation", "signal")
# lane kinds whose strips are paved road (turn paths lie inside an intersection box instead)
PAVED_LANE_KINDS = ("road", "ring", "entry", "exit")


def default_map_path(name: str = "minicity") -> Path:
    """Path of the packaged map ``config/maps/<name>.yaml``."""
    return MAPS_DIR / f"{name}.yaml"


# --------------------------------------------------------------------------------------------
# data classes
# --------------------------------------------------------------------------------------------
@dataclass
class Lane:
    id: str
    centerline: np.ndarray            # [N,2] world m, sampled every ~sample_step
    headings: np.ndarray              # [N] rad, direction of travel
    s: np.ndarray                     # [N] arc length from the lane start, m
    width: float                      # m
    successors: list = field(default_factory=list)
    predecessors: list = field(default_factory=list)
    kind: str = "road"                # "road" | "turn" | roundabout "ring" | "entry" | "exit"
    turn: str | None = None           # "left" | "straight" | "right" for turn lanes
    intersection_id: str | None = None
    speed_limit: float = 0.3          # m/s
    road_id: str | None = None
    roundabout_id: str | None = None  # for ring, entry and exit lanes

    @property
    def length(self) -> float:
        return float(self.s[-1])


@dataclass
class Marking:
    kind: str                         # "white" | "yellow" | "stop"
    points: np.ndarray                # [N,2] world m
    width_m: float = 0.05
    dashed: bool = False


@dataclass
class Approach:
    lane_id: str                      # the road lane that ends at the stop line
    arm: str                          # name of the intersection arm it comes from
    stop_line: np.ndarray             # [2,2] world m, across the approach lane
    entrance_zone: np.ndarray         # [K,2] polygon over the last entrance_length before the stop line
    turns: dict = field(default_factory=dict)        # turn -> turn-lane id
    exit_lanes: dict = field(default_factory=dict)   # turn -> road lane id leaving the box


@dataclass
class SignalPhase:
    """One phase of a fixed-time plan: its approaches (arm names) get green, then yellow, then
    every approach of the intersection is red for all_red_s before the next phase."""

    approaches: tuple                 # arm names
    green_s: float
    yellow_s: float
    all_red_s: float

    @property
    def duration_s(self) -> float:
        return self.green_s + self.yellow_s + self.all_red_s


@dataclass
class SignalPlan:
    """Fixed-time phase plan of one signalized intersection; phases run in order, cyclically.

    Phase 0 turns green at t = offset_s (mod the cycle), t on the clock the controller runs on.
    """

    phases: list                      # [SignalPhase]
    offset_s: float = 0.0
    source: str = ""                  # where it was read from, for error messages

    @property
    def cycle_s(self) -> float:
        return float(sum(p.duration_s for p in self.phases))

    def check(self, approach_arms) -> None:
        """Raise ValueError unless every approach arm is in exactly one phase and durations are
        finite with green, yellow > 0 and all_red >= 0 (conflict checks: intersection_manager)."""
        where = self.source or "signal plan"
        if not self.phases:
            raise ValueError(f"{where}: no phases")
        if not math.isfinite(self.offset_s):
            raise ValueError(f"{where}: offset {self.offset_s!r} s must be finite")
        seen = {}
        for k, ph in enumerate(self.phases):
            for name, val, lowest in (("green", ph.green_s, 0.0), ("yellow", ph.yellow_s, 0.0),
                                      ("all_red", ph.all_red_s, None)):
                if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val) \
                        or (val <= 0 if lowest is not None else val < 0):
                    bound = "> 0" if lowest is not None else ">= 0"
                    raise ValueError(f"{where}: phase {k}: {name} must be a finite number {bound} s, "
                                     f"got {val!r}")
            if not ph.approaches:
                raise ValueError(f"{where}: phase {k} has no approaches")
            for arm in ph.approaches:
                if arm in seen:
                    raise ValueError(f"{where}: approach {arm!r} is in phase {seen[arm]} and phase {k}; "
                                     f"each approach belongs to exactly one phase")
                seen[arm] = k
        unknown = sorted(set(seen) - set(approach_arms))
        if unknown:
            raise ValueError(f"{where}: {unknown} are not approaches of the intersection "
                             f"(its approaches: {sorted(approach_arms)})")
        missing = sorted(set(approach_arms) - set(seen))
        if missing:
            raise ValueError(f"{where}: approaches {missing} are in no phase")


@dataclass
class Intersection:
    id: str
    center: np.ndarray                # [2]
    box: np.ndarray                   # [K,2] polygon of the paved box (rounded corners)
    half_size: float
    entrance_length: float
    arms: dict                        # arm name -> outward heading, rad
    approaches: list = field(default_factory=list)
    control: str = "reservation"      # "reservation" | "signal"
    signal_plan: SignalPlan | None = None

    def approach(self, lane_id: str) -> Approach:
        for a in self.approaches:
            if a.lane_id == lane_id:
                return a
        raise KeyError(f"intersection {self.id!r} has no approach lane {lane_id!r}")

    def approach_of_arm(self, arm: str) -> Approach:
        for a in self.approaches:
            if a.arm == arm:
                return a
        raise KeyError(f"intersection {self.id!r} has no approach from arm {arm!r}")

    @property
    def signalized(self) -> bool:
        return self.signal_plan is not None


@dataclass
class RoundaboutEntry:
    """Where a road lane enters a roundabout: it yields at the yield line to circulating traffic."""

    arm: str
    lane_id: str                      # road lane that ends at the yield line
    yield_line: np.ndarray            # [2,2] world m, across the lane
    entrance_zone: np.ndarray         # [K,2] polygon over the last entrance_length before it
    entry_lane: str                   # connector from the yield line onto the ring
    merge_lane: str                   # ring lane the connector joins
    yield_to: list = field(default_factory=list)   # ring lanes upstream of the merge point


@dataclass
class RoundaboutExit:
    arm: str
    ring_lane: str                    # ring lane the exit leaves from (at its end)
    exit_lane: str                    # connector from the ring to the road
    road_lane: str                    # road lane leaving the roundabout


@dataclass
class Roundabout:
    """A one-lane roundabout, counter-clockwise (right-hand traffic), with entries and exits.

    The ring is split into lanes at every merge and diverge point, in counter-clockwise order.
    """

    id: str
    center: np.ndarray                # [2]
    radius: float                     # m, circulating lane centre line
    island_radius: float              # m, central island kerb
    entry_radius: float               # m, entry and exit connector arcs
    arm_distance: float               # m, from the centre to the yield line / road ends
    entrance_length: float
    arms: dict                        # arm name -> outward heading, rad
    ring_lanes: list = field(default_factory=list)
    entries: list = field(default_factory=list)
    exits: list = field(default_factory=list)

    def entry(self, lane_id: str) -> RoundaboutEntry:
        for e in self.entries:
            if e.lane_id == lane_id:
                return e
        raise KeyError(f"roundabout {self.id!r} has no entry lane {lane_id!r}")


# --------------------------------------------------------------------------------------------
# geometry helpers
# --------------------------------------------------------------------------------------------
class _PolygonTest:
    """Even-odd ray casting against one polygon with its edges precomputed."""

    def __init__(self, poly):
        poly = np.asarray(poly, float)
        self.poly = poly
        self.x0, self.y0 = poly[:, 0], poly[:, 1]
        x1, y1 = np.roll(self.x0, -1), np.roll(self.y0, -1)
        dy = y1 - self.y0
        self.y1 = y1
        self.slope = np.divide(x1 - self.x0, dy, out=np.zeros_like(dy), where=dy != 0)
        self.lo, self.hi = poly.min(axis=0), poly.max(axis=0)

    def __call__(self, xy):
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        out = np.zeros(len(xy), bool)
        cand = np.flatnonzero((xy[:, 0] >= self.lo[0]) & (xy[:, 0] <= self.hi[0])
                              & (xy[:, 1] >= self.lo[1]) & (xy[:, 1] <= self.hi[1]))
        if len(cand):
            x, y = xy[cand, 0:1], xy[cand, 1:2]
            crosses = (self.y0 > y) != (self.y1 > y)
            x_at = self.x0 + (y - self.y0) * self.slope
            out[cand] = np.count_nonzero(crosses & (x < x_at), axis=1) % 2 == 1
        return out


class OcclusionZone:
    """A world-frame polygon where the mocap loses cars more often (a building in the cameras' view).

    ``rate_multiplier``: factor on the mocap occlusion rate of a car whose rigid body is inside.
    """

    def __init__(self, zone_id: str, polygon, rate_multiplier: float):
        self.id = str(zone_id)
        self.polygon = np.asarray(polygon, float)
        self.rate_multiplier = float(rate_multiplier)
        self._test = _PolygonTest(self.polygon)

    def contains(self, xy) -> np.ndarray:
        """bool[N]: which points [N,2] are inside."""
        return self._test(xy)

    def __repr__(self):
        return f"OcclusionZone({self.id!r}, {len(self.polygon)} vertices, x{self.rate_multiplier:g})"


def points_in_polygon(xy: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd ray casting, vectorised over points: bool[N] for xy [N,2] in polygon [K,2]."""
    return _PolygonTest(poly)(xy)


def distance_to_polyline(xy: np.ndarray, poly: np.ndarray, closed: bool = True) -> np.ndarray:
    """Euclidean distance of each point [N,2] to the polyline/polygon boundary [K,2]."""
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    a = poly
    b = np.roll(poly, -1, axis=0) if closed else poly[1:]
    a = a if closed else poly[:-1]
    ab = b - a
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    ap = xy[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("nkj,kj->nk", ap, ab) / ab2, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(xy[:, None, :] - closest, axis=2), axis=1)


class _BoxGrid:
    """Uniform grid over polygons that answers inside / near queries where a whole cell is certain.

    Per cell: 1 if every point of it is inside some polygon, 0 if none is, 2 if unknown (the cell
    may touch an edge); and bounds on the distance from any of its points to the nearest edge.
    Callers run the exact test only on points in unknown cells. The grid extends ``pad`` beyond
    the polygons' bounding box; points beyond it (or NaN) fall into the outermost ring of cells,
    whose labels hold for everything outside.

    A point farther than _EPS from every edge gets the geometrically right answer from the float
    ray casting and distance code (their rounding errors are ~1e-14 m here), so a cell clear of
    the edges is labelled by testing its centre.
    """

    _EPS = 1e-7    # m

    def __init__(self, tests, polys, exact_inside, cell: float = 0.05, pad: float = 1.0, spacing: float = 0.01):
        lo = np.min([t.lo for t in tests], axis=0) - pad
        hi = np.max([t.hi for t in tests], axis=0) + pad
        self.nx, self.ny = (int(v) for v in np.ceil((hi - lo) / cell))
        self.origin, self.inv_cell = lo, 1.0 / cell
        self.top = np.array([self.nx - 1, self.ny - 1], float)
        self.strides = np.array([1, self.nx], np.intp)
        ix, iy = np.meshgrid(np.arange(self.nx), np.arange(self.ny))
        ix, iy = ix.ravel(), iy.ravel()
        centre = lo + (np.column_stack([ix, iy]) + 0.5) * cell
        # half diagonal, grown for a point assigned to a neighbouring cell by rounding
        r = cell * math.sqrt(0.5) * (1 + 1e-6) + self._EPS
        # edge distance of the centres from samples every <= spacing along the edges: the true
        # distance d satisfies dn - spacing / 2 <= d <= dn for the nearest sample's distance dn
        samples = []
        for poly in polys:
            a = np.asarray(poly, float)
            b = np.roll(a, -1, axis=0)
            for p, q in zip(a, b):
                n = int(math.ceil(math.hypot(*(q - p)) / spacing)) + 1
                samples.append(p + np.linspace(0.0, 1.0, n)[:, None] * (q - p))
        dn, _ = cKDTree(np.vstack(samples)).query(centre, distance_upper_bound=pad)
        found = np.isfinite(dn)
        d_lo = np.where(found, dn - spacing / 2, pad - spacing / 2)
        d_hi = np.where(found, dn, np.inf)
        self.inside = np.full(len(centre), 2, np.int8)
        clear = d_lo > r
        self.inside[clear] = exact_inside(centre[clear])
        self.dist_lo = np.maximum(d_lo - r, 0.0)
        self.dist_hi = d_hi + r
        ring = (ix == 0) | (iy == 0) | (ix == self.nx - 1) | (iy == self.ny - 1)
        self.inside[ring] = 0
        self.dist_lo[ring] = pad - 2 * cell
        self.dist_hi[ring] = np.inf
        self._near = {}

    def cells(self, xy: np.ndarray) -> np.ndarray:
        """Flat cell index of each point [N,2] (the outermost ring for points beyond the grid)."""
        f = (xy - self.origin) * self.inv_cell
        np.fmax(f, 0.0, out=f)      # fmax/fmin map NaN to the ring too
        np.fmin(f, self.top, out=f)
        return f.astype(np.intp) @ self.strides

    def near_labels(self, margin_m: float) -> np.ndarray:
        """Per cell 1 / 0 / 2 (unknown) for "within margin_m of or inside a polygon"."""
        labels = self._near.get(margin_m)
        if labels is None:
            labels = np.full(len(self.inside), 2, np.int8)
            labels[(self.inside == 0) & (self.dist_lo > margin_m + self._EPS)] = 0
            labels[(self.inside == 1) | (self.dist_hi < margin_m - self._EPS)] = 1
            if len(self._near) < 16:
                self._near[margin_m] = labels
        return labels


def _resample(points: np.ndarray, headings: np.ndarray, step: float):
    """Resample a polyline (with unwrapped headings) uniformly in arc length."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    points, headings = points[keep], np.unwrap(headings[keep])
    s_raw = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    n = max(2, int(math.ceil(s_raw[-1] / step)) + 1)
    s = np.linspace(0.0, s_raw[-1], n)
    pts = np.column_stack([np.interp(s, s_raw, points[:, 0]), np.interp(s, s_raw, points[:, 1])])
    return pts, wrap_angle(np.interp(s, s_raw, headings)), s


def _offset(points: np.ndarray, headings: np.ndarray, d: float) -> np.ndarray:
    """Offset a curve by d to the left of its headings."""
    return points + d * np.column_stack([-np.sin(headings), np.cos(headings)])


def _bezier_turn(p0, h0, p1, h1, n: int = 200):
    """Cubic Bezier from pose (p0, h0) to (p1, h1); exact circle-like for arcs, a line if straight.

    The control length 4/3 tan(theta/4) r is the standard best circular-arc approximation, so a
    90 degree turn follows the quarter circle to within 0.03 % of its radius.
    """
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    chord = float(np.linalg.norm(p1 - p0))
    theta = abs(float(wrap_angle(h1 - h0)))
    if theta < 1e-6:
        k = chord / 3.0
    else:
        r = chord / (2.0 * math.sin(theta / 2.0))
        k = 4.0 / 3.0 * math.tan(theta / 4.0) * r
    c0 = p0 + k * np.array([math.cos(h0), math.sin(h0)])
    c1 = p1 - k * np.array([math.cos(h1), math.sin(h1)])
    t = np.linspace(0.0, 1.0, n)[:, None]
    pts = (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * c0 + 3 * (1 - t) * t ** 2 * c1 + t ** 3 * p1
    der = 3 * (1 - t) ** 2 * (c0 - p0) + 6 * (1 - t) * t * (c1 - c0) + 3 * t ** 2 * (p1 - c1)
    return pts, np.arctan2(der[:, 1], der[:, 0])


def _across(point, heading: float, width: float) -> np.ndarray:
    """[2,2] segment of ``width`` across the direction ``heading`` at ``point``, left end first."""
    return np.array([_offset(point[None], np.array([heading]), width / 2)[0],
                     _offset(point[None], np.array([heading]), -width / 2)[0]])


def _strip_polygon(points: np.ndarray, headings: np.ndarray, half_width: float) -> np.ndarray:
    left = _offset(points, headings, half_width)
    right = _offset(points, headings, -half_width)
    return np.vstack([right, left[::-1]])


# --------------------------------------------------------------------------------------------
# yaml parsing with errors that name the file and the key
# --------------------------------------------------------------------------------------------
class _Spec:
    def __init__(self, path):
        self.path = str(path)

    def err(self, where, msg):
        return ValueError(f"{self.path}: {where}: {msg}")

    def get(self, d, key, where, types, default=...):
        if not isinstance(d, dict):
            raise self.err(where, f"expected a mapping, got {type(d).__name__}")
        if key not in d:
            if default is ...:
                raise self.err(where, f"missing key {key!r}")
            return default
        val = d[key]
        if isinstance(val, bool) or not isinstance(val, types):
            names = types.__name__ if isinstance(types, type) else "/".join(t.__name__ for t in types)
            raise self.err(where, f"key {key!r} must be {names}, got {val!r}")
        return val

    def only(self, d, where, known):
        """Refuse keys of mapping ``d`` outside ``known`` (a misspelt key would silently keep a default)."""
        if not isinstance(d, dict):
            raise self.err(where, f"expected a mapping, got {type(d).__name__}")
        unknown = sorted(set(d) - set(known), key=str)
        if unknown:
            raise self.err(where, f"unknown key(s) {unknown}; known: {sorted(known)}")

    def num(self, d, key, where, default=..., positive=False):
        val = self.get(d, key, where, (int, float), default)
        if val is not None and not math.isfinite(val):
            raise self.err(where, f"key {key!r} must be finite, got {val!r}")
        if positive and val is not None and val <= 0:
            raise self.err(where, f"key {key!r} must be > 0, got {val!r}")
        return None if val is None else float(val)

    def vec(self, d, key, where, n):
        val = self.get(d, key, where, list)
        if len(val) != n or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in val):
            raise self.err(where, f"key {key!r} must be a list of {n} numbers, got {val!r}")
        return [float(v) for v in val]


# --------------------------------------------------------------------------------------------
# the map
# --------------------------------------------------------------------------------------------
class CityMap:
    """A loaded HD map with geometric queries. Build with :func:`load_map`."""

    def __init__(self, name, lane_width, lanes, markings, intersections, source=None,
                 sample_step=0.02, roundabouts=None, mocap_occlusion_zones=None):
        self.name = name
        self.lane_width = float(lane_width)
        self.lanes: dict[str, Lane] = lanes
        self.markings: list[Marking] = markings
        self.intersections: dict[str, Intersection] = intersections
        self.roundabouts: dict[str, Roundabout] = dict(roundabouts or {})
        self.mocap_occlusion_zones: list[OcclusionZone] = list(mocap_occlusion_zones or [])
        self.source = source
        self.sample_step = sample_step
        self._index()

    # ---- precomputed lookup tables -----------------------------------------------------------
    def _index(self):
        self.lane_ids = list(self.lanes)
        pts, idx, hd = [], [], []
        for i, lid in enumerate(self.lane_ids):
            lane = self.lanes[lid]
            pts.append(lane.centerline)
            idx.append(np.full(len(lane.s), i))
            hd.append(lane.headings)
        self._pts = np.vstack(pts)
        self._pt_lane = np.concatenate(idx)
        self._pt_heading = np.concatenate(hd)
        paved = np.array([self.lanes[lid].kind in PAVED_LANE_KINDS for lid in self.lane_ids])
        road = paved[self._pt_lane]
        self._road_pts = self._pts[road]
        self._road_half_width = np.array([self.lanes[self.lane_ids[i]].width / 2
                                          for i in self._pt_lane[road]])
        self._road_tree = cKDTree(self._road_pts)
        self._approach_of_lane = {a.lane_id: (iid, a) for iid, it in self.intersections.items()
                                  for a in it.approaches}
        self._boxes = [(iid, it.box, it.box.min(axis=0), it.box.max(axis=0))
                       for iid, it in self.intersections.items()]
        self._box_tests = [(iid, _PolygonTest(it.box)) for iid, it in self.intersections.items()]
        self._zone_tests = [(iid, a.lane_id, _PolygonTest(a.entrance_zone))
                            for iid, it in self.intersections.items() for a in it.approaches]
        self._box_grid_cache = False
        self._seg_cache = {}
        self._roundabout_trees = []
        for rid, rb in self.roundabouts.items():
            ids = [lid for lid, lane in self.lanes.items() if lane.roundabout_id == rid]
            self._roundabout_trees.append((rid, rb, cKDTree(np.vstack([self.lanes[i].centerline for i in ids])),
                                           min(self.lanes[i].width for i in ids) / 2))

    def __repr__(self):
        return (f"CityMap({self.name!r}, {len(self.lanes)} lanes, "
                f"{len(self.intersections)} intersections, {len(self.roundabouts)} roundabouts)")

    def _lane(self, lane_id) -> Lane:
        try:
            return self.lanes[lane_id]
        except KeyError:
            raise KeyError(f"map {self.name!r} has no lane {lane_id!r}") from None

    # ---- lane-relative coordinates ------------------------------------------------------------
    def _segments(self, lane: Lane):
        """Cached per-lane segment arrays for :meth:`_project`: ax, ay, abx, aby, |ab|^2 [M], zeros and
        ones [M] (the clip bounds), and the same numbers plus the stations as lists for scalar use."""
        seg = self._seg_cache.get(lane.id)
        if seg is None or seg[0] is not lane.centerline or seg[1] is not lane.s:
            p = lane.centerline
            ab = np.diff(p, axis=0)
            seg_len2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
            arrays = (np.ascontiguousarray(p[:-1, 0]), np.ascontiguousarray(p[:-1, 1]),
                      np.ascontiguousarray(ab[:, 0]), np.ascontiguousarray(ab[:, 1]), seg_len2)
            seg = ((p, lane.s) + arrays + (np.zeros(len(ab)), np.ones(len(ab)))
                   + tuple(a.tolist() for a in arrays) + (np.asarray(lane.s, float).tolist(),))
            self._seg_cache[lane.id] = seg
        return seg

    def _project(self, lane: Lane, x, y):
        """Project a point on a lane's polyline: (s, d, segment index)."""
        (_, _, ax, ay, abx, aby, seg_len2, zeros, ones,
         ax_l, ay_l, abx_l, aby_l, len2_l, stations) = self._segments(lane)
        x, y = float(x), float(y)
        # elementwise the same IEEE operations as t = clip((r . ab) / |ab|^2, 0, 1) and
        # |(x, y) - (a + t ab)|^2, with fewer and cheaper numpy calls (0-d and array operands,
        # in place); the scalar tail uses the same numbers as Python floats
        xa, ya = np.array(x), np.array(y)
        t = xa - ax
        ry = ya - ay
        t *= abx
        ry *= aby
        t += ry
        t /= seg_len2
        i = int(clamped_segment_residuals(xa, ya, ax, ay, abx, aby, t, zeros, ones).argmin())
        seg_len = math.sqrt(len2_l[i])
        tx, ty = abx_l[i] / seg_len, aby_l[i] / seg_len
        rx, ry = x - ax_l[i], y - ay_l[i]
        along = rx * tx + ry * ty
        # beyond the ends, extrapolate along the end tangent so s stays continuous
        if i == 0 and along < 0:
            s = along
        elif i == len(abx_l) - 1 and along > seg_len:
            s = stations[i] + along
        else:
            s = stations[i] + float(t[i]) * seg_len
        d = tx * ry - ty * rx
        return float(s), float(d), i

    def frenet(self, lane_id: str, x: float, y: float):
        """Station s (m from the lane start) and lateral offset d (m, + left) of (x, y)."""
        s, d, _ = self._project(self._lane(lane_id), x, y)
        return s, d

    def pose_at(self, lane_id: str, s: float, d: float = 0.0):
        """World pose (x, y, heading) at station s and lateral offset d (+ left) of a lane."""
        lane = self._lane(lane_id)
        if s <= 0.0 or s >= lane.length:
            i = 0 if s <= 0.0 else len(lane.s) - 1
            h = float(lane.headings[i])
            ds = s - lane.s[i]
            x = lane.centerline[i, 0] + ds * math.cos(h)
            y = lane.centerline[i, 1] + ds * math.sin(h)
        else:
            x = float(np.interp(s, lane.s, lane.centerline[:, 0]))
            y = float(np.interp(s, lane.s, lane.centerline[:, 1]))
            i = int(np.searchsorted(lane.s, s)) - 1
            f = (s - lane.s[i]) / (lane.s[i + 1] - lane.s[i])
            h0 = lane.headings[i]
            h = float(wrap_angle(h0 + f * wrap_angle(lane.headings[i + 1] - h0)))
        return float(x - d * math.sin(h)), float(y + d * math.cos(h)), h

    def nearest_lane(self, x: float, y: float, heading: float | None = None,
                     heading_weight: float = 0.5):
        """(lane_id, s, d) of the lane closest to (x, y).

        With ``heading`` (rad), lanes are ranked by distance + heading_weight [m/rad] * heading
        error, which picks the right lane where opposite lanes or turn paths overlap.
        """
        dist = np.hypot(self._pts[:, 0] - x, self._pts[:, 1] - y)
        cost = dist
        if heading is not None:
            cost = dist + heading_weight * np.abs(wrap_angle(self._pt_heading - heading))
        lid = self.lane_ids[int(self._pt_lane[int(np.argmin(cost))])]
        s, d = self.frenet(lid, x, y)
        return lid, s, d

    # ---- intersections ------------------------------------------------------------------------
    def in_intersection(self, x: float, y: float):
        """Id of the intersection box containing (x, y), or None."""
        for iid, test in self._box_tests:
            # bounding-box reject first (the test does the same check, with more overhead)
            if test.lo[0] <= x <= test.hi[0] and test.lo[1] <= y <= test.hi[1] and test([[x, y]])[0]:
                return iid
        return None

    def in_intersection_many(self, xy) -> np.ndarray:
        """bool[N]: is each point [N,2] inside any intersection box."""
        xy = np.atleast_2d(np.asarray(xy, float))
        grid = self._box_grid
        if grid is None:
            return self._in_boxes_exact(xy)
        labels = grid.inside[grid.cells(xy)]
        return self._resolve(labels, xy, self._in_boxes_exact)

    def near_intersection_many(self, xy, margin_m: float) -> np.ndarray:
        """bool[N]: inside any intersection box grown by margin_m (m)."""
        xy = np.atleast_2d(np.asarray(xy, float))
        grid = self._box_grid
        if grid is None:
            return self._near_boxes_exact(xy, margin_m)
        labels = grid.near_labels(margin_m)[grid.cells(xy)]
        return self._resolve(labels, xy, lambda pts: self._near_boxes_exact(pts, margin_m))

    @staticmethod
    def _resolve(labels, xy, exact):
        """bool[N] from grid labels 0 / 1 / 2, the exact test on the points labelled 2 (unknown)."""
        out = labels == 1
        unknown = labels == 2
        if unknown.any():
            out[unknown] = exact(xy[unknown])
        return out

    @property
    def _box_grid(self):
        """The :class:`_BoxGrid` of the intersection boxes, built on first use (None without boxes)."""
        if self._box_grid_cache is False:
            self._box_grid_cache = (_BoxGrid([t for _, t in self._box_tests], [b for _, b, _, _ in self._boxes],
                                             self._in_boxes_exact) if self._box_tests else None)
        return self._box_grid_cache

    def _in_boxes_exact(self, xy) -> np.ndarray:
        out = np.zeros(len(xy), bool)
        for _, test in self._box_tests:
            out |= test(xy)
        return out

    def _near_boxes_exact(self, xy, margin_m: float) -> np.ndarray:
        out = self._in_boxes_exact(xy)
        for _, box, lo, hi in self._boxes:
            cand = ~out & np.all((xy >= lo - margin_m) & (xy <= hi + margin_m), axis=1)
            if np.any(cand):
                out[cand] = distance_to_polyline(xy[cand], box) <= margin_m
        return out

    def in_roundabout(self, x: float, y: float):
        """Id of the roundabout whose ring, entry or exit lanes' paved strip contains (x, y), or None."""
        for rid, rb, tree, half_width in self._roundabout_trees:
            if math.hypot(x - rb.center[0], y - rb.center[1]) <= rb.arm_distance + half_width:
                if tree.query([x, y])[0] <= half_width:
                    return rid
        return None

    def entrance_zone_of(self, x: float, y: float):
        """(intersection_id, approach_lane_id) whose entrance zone contains (x, y), or None."""
        for iid, lane_id, test in self._zone_tests:
            if test.lo[0] <= x <= test.hi[0] and test.lo[1] <= y <= test.hi[1] and test([[x, y]])[0]:
                return iid, lane_id
        return None

    def distance_to_stop_line(self, lane_id: str, s: float) -> float:
        """Distance (m) along the route from station s of a lane to the next stop line.

        Follows a lane's single successor when the lane itself has no stop line; inf if no stop
        line is reachable without a route choice (or the lane is inside an intersection).
        """
        lane = self._lane(lane_id)
        dist = lane.length - s
        seen = set()
        while lane.id not in self._approach_of_lane:
            if lane.kind != "road" or len(lane.successors) != 1 or lane.id in seen:
                return math.inf
            seen.add(lane.id)
            lane = self.lanes[lane.successors[0]]
            dist += lane.length
        return float(dist)

    # ---- drivable area -----------------------------------------------------------------------
    def on_road_many(self, xy, margin_m: float = 0.0) -> np.ndarray:
        """bool[N]: inside any road lane (|d| <= width/2 + margin) or intersection box."""
        xy = np.atleast_2d(np.asarray(xy, float))
        dist, idx = self._road_tree.query(xy)
        out = dist <= self._road_half_width[idx] + margin_m
        if not out.all():
            rest = np.flatnonzero(~out)
            pts = xy[rest]
            for _, test in self._box_tests:
                cand = np.flatnonzero(np.all((pts >= test.lo - margin_m) & (pts <= test.hi + margin_m),
                                             axis=1))
                if len(cand) == 0:
                    continue
                inside = test(pts[cand])
                if margin_m > 0 and not inside.all():
                    near = ~inside
                    inside[near] = distance_to_polyline(pts[cand[near]], test.poly) <= margin_m
                out[rest[cand]] |= inside
        return out

    def on_road(self, x: float, y: float, margin_m: float = 0.0) -> bool:
        """Is (x, y) inside any lane's drivable area or intersection box."""
        return bool(self.on_road_many([[x, y]], margin_m)[0])

    # ---- routes -------------------------------------------------------------------------------
    def random_route(self, rng, start_lane: str, n_lanes: int) -> list:
        """A random walk of n_lanes lanes through the successor graph starting with start_lane."""
        route = [self._lane(start_lane).id]
        while len(route) < n_lanes:
            succ = self.lanes[route[-1]].successors
            if not succ:
                break
            route.append(succ[int(rng.integers(len(succ)))])
        return route

    def road_lane_ids(self) -> list:
        return [lid for lid, lane in self.lanes.items() if lane.kind == "road"]

    def spawn_poses(self, n: int, rng=None, min_gap_m: float = 0.8) -> list:
        """n start poses (lane_id, s) spread evenly over all road lanes (random phase with rng).

        Poses keep at least min_gap_m (m) from the lane ends so a car never starts on a stop line
        or inside a box.
        """
        ids = self.road_lane_ids()
        usable = np.array([max(self.lanes[i].length - 2 * min_gap_m, 0.0) for i in ids])
        total = float(usable.sum())
        if n <= 0:
            return []
        if total <= 0:
            raise ValueError(f"map {self.name!r}: lanes too short to spawn cars")
        phase = float(rng.random()) if rng is not None else 0.5
        targets = (np.arange(n) + phase) * total / n
        edges = np.concatenate([[0.0], np.cumsum(usable)])
        out = []
        for t in targets:
            k = int(np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(ids) - 1))
            out.append((ids[k], float(min_gap_m + t - edges[k])))
        return out


# --------------------------------------------------------------------------------------------
# loader
# --------------------------------------------------------------------------------------------
def _resolve(path_or_name) -> Path:
    p = Path(path_or_name)
    if p.suffix in (".yaml", ".yml") or len(p.parts) > 1:
        path = p.expanduser()
    else:
        path = default_map_path(str(path_or_name))
    if not path.is_file():
        avail = ", ".join(sorted(q.stem for q in MAPS_DIR.glob("*.yaml"))) or "none"
        raise FileNotFoundError(f"map file not found: {path} (packaged maps: {avail})")
    return path


def _entrance_zone(lane: Lane, length: float, lw: float) -> np.ndarray:
    """Polygon over the last ``length`` m of a lane (its width lw)."""
    mask = lane.s >= lane.length - length
    return _strip_polygon(lane.centerline[mask], lane.headings[mask], lw / 2)


def _arc(center, radius: float, a0: float, a1: float, step: float):
    """Points and headings of a circular arc around center from polar angle a0 to a1 (rad);
    counter-clockwise if a1 > a0, else clockwise."""
    n = max(3, int(math.ceil(abs(a1 - a0) * radius / (step / 2))) + 1)
    a = np.linspace(a0, a1, n)
    pts = np.asarray(center, float) + radius * np.column_stack([np.cos(a), np.sin(a)])
    return pts, a + (math.pi / 2 if a1 > a0 else -math.pi / 2)


def _roundabout_shape(node, node_id, where, center, entrance_length, lw, spec) -> Roundabout:
    """A roundabout's dimensions from its yaml mapping (arms are added by the caller)."""
    radius = spec.num(node, "radius", where, positive=True)
    entry_radius = spec.num(node, "entry_radius", where, positive=True)
    arm_distance = spec.num(node, "arm_distance", where, positive=True)
    if radius <= lw:
        raise spec.err(where, f"radius {radius} m must exceed the lane width {lw} m (room for the island)")
    if entry_radius <= lw / 2:
        raise spec.err(where, f"entry_radius {entry_radius} m must exceed half the lane width {lw / 2} m")
    tangent = _entry_tangent_distance(radius, entry_radius, lw)
    if arm_distance < tangent - 1e-9:
        raise spec.err(where, f"arm_distance {arm_distance} m is inside the entry curves: with radius "
                       f"{radius} m and entry_radius {entry_radius} m it must be >= {tangent:.3f} m")
    return Roundabout(node_id, center, radius, radius - lw / 2, entry_radius, arm_distance,
                      entrance_length, {})


def _entry_tangent_distance(radius: float, entry_radius: float, lw: float) -> float:
    """Distance from the centre at which an entry's arc (radius entry_radius, on a lane lw / 2 off
    the arm's axis) leaves the straight arm; the arc touches the ring's centre circle from outside."""
    return math.sqrt((radius + entry_radius) ** 2 - (lw / 2 + entry_radius) ** 2)


def _merge_angle(rb: Roundabout, lw: float) -> float:
    """Polar angle (rad) between an arm's axis and the point where its entry joins the ring
    (its exit leaves the ring at the same angle on the other side)."""
    return math.atan2(lw / 2 + rb.entry_radius, _entry_tangent_distance(rb.radius, rb.entry_radius, lw))


def _check_roundabout_arms(rb: Roundabout, lw: float, where, spec) -> None:
    delta = _merge_angle(rb, lw)
    order = sorted(rb.arms, key=lambda a: rb.arms[a] % (2 * math.pi))
    for i, arm in enumerate(order):
        nxt = order[(i + 1) % len(order)]
        gap = (rb.arms[nxt] - rb.arms[arm]) % (2 * math.pi)
        ring_between = (gap - 2 * delta) * rb.radius
        if ring_between < lw / 2:
            need = math.degrees(2 * delta + lw / 2 / rb.radius)
            raise spec.err(where, f"arms {arm!r} and {nxt!r} are {math.degrees(gap):.1f} deg apart; "
                           f"with radius {rb.radius} m and entry_radius {rb.entry_radius} m arms must be "
                           f">= {need:.1f} deg apart (entry of one and exit of the next would overlap)")


def _build_roundabout(rb: Roundabout, lanes, markings, lane_end_arm, lane_start_arm, lw, step, line_w,
                      spec) -> None:
    """Ring lanes, entry and exit connectors, kerbs, splitter islands and yield lines of a roundabout.

    Counter-clockwise circulation. An arm at outward heading th (unit u, v = u turned +90 deg) has
    its incoming lane lw / 2 on the +v side and its outgoing lane on the -v side. The entry runs
    straight in to the tangent distance, then turns right on an arc of entry_radius that touches
    the ring's centre circle at polar angle th + delta; the exit mirrors it from th - delta.
    """
    where = f"roundabout {rb.id!r}"
    c, R, rho, D = rb.center, rb.radius, rb.entry_radius, rb.arm_distance
    x_a = _entry_tangent_distance(R, rho, lw)
    delta = _merge_angle(rb, lw)
    order = sorted(rb.arms, key=lambda a: rb.arms[a] % (2 * math.pi))
    incoming, outgoing = {}, {}
    for arm in order:
        ins = [l for l, a in lane_end_arm.items() if a == (rb.id, arm)]
        outs = [l for l, a in lane_start_arm.items() if a == (rb.id, arm)]
        if len(ins) != 1 or len(outs) != 1:
            raise spec.err(where, f"arm {arm!r} needs one two-way road (one lane in, one lane out), "
                           f"got lanes in {ins} and out {outs}")
        incoming[arm], outgoing[arm] = ins[0], outs[0]

    def lane(lid, pts, hds, kind):
        if lid in lanes:
            raise spec.err(where, f"its lane id {lid!r} is already a road lane's id")
        cl, ch, s = _resample(np.vstack(pts), np.concatenate(hds), step)
        lanes[lid] = Lane(lid, cl, ch, s, lw, kind=kind, roundabout_id=rb.id,
                          speed_limit=min(lanes[incoming[a]].speed_limit for a in order))
        return lanes[lid]

    entry_of, exit_of = {}, {}
    for arm in order:
        th = rb.arms[arm]
        u, v = np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])
        # entry: straight from the yield line to the tangent point, then right onto the ring
        p0, p1 = c + D * u + lw / 2 * v, c + x_a * u + lw / 2 * v
        arc_c = c + x_a * u + (lw / 2 + rho) * v
        arc_pts, arc_h = _arc(arc_c, rho, th - math.pi / 2, th + delta - math.pi, step)
        n = max(2, int(math.ceil((D - x_a) / (step / 2))) + 1)
        straight = p0 + np.linspace(0.0, 1.0, n)[:, None] * (p1 - p0)
        entry_of[arm] = lane(f"{rb.id}.{arm}.entry", [straight, arc_pts[1:]],
                             [np.full(n, th + math.pi), arc_h[1:]], "entry")
        # exit: right off the ring, then straight out to the road
        arc_c = c + x_a * u - (lw / 2 + rho) * v
        arc_pts, arc_h = _arc(arc_c, rho, th - delta + math.pi, th + math.pi / 2, step)
        straight = (c + x_a * u - lw / 2 * v) + np.linspace(0.0, 1.0, n)[:, None] * (D - x_a) * u
        exit_of[arm] = lane(f"{rb.id}.{arm}.exit", [arc_pts, straight[1:]],
                            [arc_h, np.full(n - 1, th)], "exit")

    # ring: split at every diverge (th - delta) and merge (th + delta) point, counter-clockwise
    ring_after = {}     # arm -> (lane passing the arm, lane from its merge to the next arm's diverge)
    for i, arm in enumerate(order):
        nxt = order[(i + 1) % len(order)]
        a0 = rb.arms[arm] % (2 * math.pi)
        a1 = a0 + (rb.arms[nxt] - rb.arms[arm]) % (2 * math.pi)
        pts, hds = _arc(c, R, a0 - delta, a0 + delta, step)
        passing = lane(f"{rb.id}.ring.{arm}", [pts], [hds], "ring")
        pts, hds = _arc(c, R, a0 + delta, a1 - delta, step)
        ring_after[arm] = (passing, lane(f"{rb.id}.ring.{arm}.{nxt}", [pts], [hds], "ring"))
    for i, arm in enumerate(order):
        nxt = order[(i + 1) % len(order)]
        prev = order[i - 1]
        passing, between = ring_after[arm]
        passing.successors.append(between.id)
        between.successors.extend([exit_of[nxt].id, ring_after[nxt][0].id])
        entry_of[arm].successors.append(between.id)
        exit_of[arm].successors.append(outgoing[arm])
        in_lane = lanes[incoming[arm]]
        in_lane.successors.append(entry_of[arm].id)
        rb.ring_lanes.extend([passing.id, between.id])
        end_p, end_h = in_lane.centerline[-1], float(in_lane.headings[-1])
        yield_line = _across(end_p, end_h, lw)
        rb.entries.append(RoundaboutEntry(arm, in_lane.id, yield_line,
                                          _entrance_zone(in_lane, rb.entrance_length, lw),
                                          entry_of[arm].id, between.id,
                                          [passing.id, ring_after[prev][1].id]))
        rb.exits.append(RoundaboutExit(arm, ring_after[prev][1].id, exit_of[arm].id, outgoing[arm]))
        markings.append(Marking("white", yield_line, line_w, dashed=True))

    # kerbs: the island, and between arms: entry's outer edge, the ring's outer edge, next exit's
    island, _ = _arc(c, rb.island_radius, 0.0, 2 * math.pi, step)
    markings.append(Marking("white", island, line_w))
    outer = R + lw / 2
    for i, arm in enumerate(order):
        nxt = order[(i + 1) % len(order)]
        ent, ext = lanes[entry_of[arm].id], lanes[exit_of[nxt].id]
        a0 = rb.arms[arm] % (2 * math.pi)
        a1 = a0 + (rb.arms[nxt] - rb.arms[arm]) % (2 * math.pi)
        ring_edge, _ = _arc(c, outer, a0 + delta, a1 - delta, step)
        markings.append(Marking("white", np.vstack([_offset(ent.centerline, ent.headings, -lw / 2),
                                                    ring_edge[1:-1],
                                                    _offset(ext.centerline, ext.headings, -lw / 2)]), line_w))
        # splitter island of this arm: the inner edges of its exit and entry outside the ring
        ent_in = _offset(ent.centerline, ent.headings, lw / 2)
        ext_in = _offset(lanes[exit_of[arm].id].centerline, lanes[exit_of[arm].id].headings, lw / 2)
        keep_ent = np.linalg.norm(ent_in - c, axis=1) >= outer
        keep_ext = np.linalg.norm(ext_in - c, axis=1) >= outer
        markings.append(Marking("yellow", np.vstack([ext_in[keep_ext], ent_in[keep_ent][1:]]), line_w))


def _parse_control(it: Intersection, node, where, spec) -> None:
    """The intersection's control mode and signal plan (inline mapping or a yaml file it names)."""
    it.control = spec.get(node, "control", where, str, "reservation")
    if it.control not in CONTROL_MODES:
        raise spec.err(where, f"control must be one of {list(CONTROL_MODES)}, got {it.control!r}")
    plan_doc = node.get("signal_plan")
    if plan_doc is None:
        if it.control == "signal":
            raise spec.err(where, "control 'signal' needs a signal_plan")
        return
    if isinstance(plan_doc, str):
        path = Path(spec.path).parent / plan_doc
        if not path.is_file():
            raise spec.err(where, f"signal_plan file not found: {path}")
        pspec, plan_doc, pwhere = _Spec(path), read_yaml_mapping(path, "signal plan"), "top level"
    elif isinstance(plan_doc, dict):
        pspec, pwhere = spec, f"{where} signal_plan"
    else:
        raise spec.err(where, f"signal_plan must be a mapping or a yaml file name, got {plan_doc!r}")
    pspec.only(plan_doc, pwhere, SIGNAL_PLAN_KEYS)
    offset = pspec.num(plan_doc, "offset", pwhere, 0.0)
    phases = []
    for k, ph in enumerate(pspec.get(plan_doc, "phases", pwhere, list)):
        phwhere = f"{pwhere} phases[{k}]"
        pspec.only(ph, phwhere, SIGNAL_PHASE_KEYS)
        arms = pspec.get(ph, "approaches", phwhere, list)
        if not all(isinstance(a, str) for a in arms):
            raise pspec.err(phwhere, f"approaches must be arm names (strings), got {arms!r}")
        all_red = pspec.num(ph, "all_red", phwhere)
        if all_red < 0:
            raise pspec.err(phwhere, f"key 'all_red' must be >= 0, got {all_red!r}")
        phases.append(SignalPhase(tuple(arms), pspec.num(ph, "green", phwhere, positive=True),
                                  pspec.num(ph, "yellow", phwhere, positive=True), all_red))
    plan = SignalPlan(phases, offset, source=f"{pspec.path}: {pwhere}")
    plan.check([a.arm for a in it.approaches])
    it.signal_plan = plan


def load_map(path_or_name: str = "minicity") -> CityMap:
    """Load a map yaml; a bare name such as "minicity" means config/maps/<name>.yaml."""
    path = _resolve(path_or_name)
    return _build(read_yaml_mapping(path, "map"), _Spec(path))


TOP_KEYS = ("name", "lane_width", "sample_step", "speed_limit", "connect_tolerance", "line_width",
            "intersections", "roundabouts", "roads", "mocap_occlusion_zones")
INTERSECTION_KEYS = ("id", "center", "half_size", "entrance_length", "arms", "control", "signal_plan")
ROUNDABOUT_KEYS = ("id", "center", "radius", "entry_radius", "arm_distance", "entrance_length", "arms")
SIGNAL_PLAN_KEYS = ("offset", "phases")
SIGNAL_PHASE_KEYS = ("approaches", "green", "yellow", "all_red")
ROAD_KEYS = ("id", "speed_limit", "start", "segments", "end", "lanes", "dashed_centre")
ROAD_END_KEYS = ("intersection", "roundabout", "arm", "pose")
NODE_KINDS = ("intersection", "roundabout")
SEGMENT_KEYS = ("straight", "arc", "radius")
LANE_KEYS = ("id", "speed_limit", "successors")
OCCLUSION_ZONE_KEYS = ("id", "polygon", "occlusion_rate_multiplier")


def _occlusion_zones(doc, spec: _Spec) -> list:
    zones = []
    for k, zd in enumerate(spec.get(doc, "mocap_occlusion_zones", "top level", list, [])):
        where = f"mocap_occlusion_zones[{k}]"
        spec.only(zd, where, OCCLUSION_ZONE_KEYS)
        zone_id = spec.get(zd, "id", where, str)
        where = f"mocap occlusion zone {zone_id!r}"
        if any(z.id == zone_id for z in zones):
            raise spec.err(where, "duplicate id")
        poly = spec.get(zd, "polygon", where, list)
        if (len(poly) < 3 or not all(isinstance(v, list) and len(v) == 2 and all(
                isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in v)
                for v in poly)):
            raise spec.err(where, f"key 'polygon' must be a list of at least 3 [x, y] points (m), got {poly!r}")
        mult = spec.num(zd, "occlusion_rate_multiplier", where)
        if mult < 0:
            raise spec.err(where, f"key 'occlusion_rate_multiplier' must be >= 0, got {mult!r}")
        zones.append(OcclusionZone(zone_id, poly, mult))
    return zones


def _build(doc, spec: _Spec) -> CityMap:
    spec.only(doc, "top level", TOP_KEYS)
    name = spec.get(doc, "name", "top level", str)
    lw = spec.num(doc, "lane_width", "top level", positive=True)
    step = spec.num(doc, "sample_step", "top level", 0.02, positive=True)
    vmax_default = spec.num(doc, "speed_limit", "top level", 0.5, positive=True)
    tol = spec.num(doc, "connect_tolerance", "top level", 0.03, positive=True)
    line_w = spec.num(doc, "line_width", "top level", 0.05, positive=True)

    # intersections and roundabouts: their arms are the places roads attach to
    intersections, roundabouts = {}, {}
    node_kind = {}      # node id -> "intersection" | "roundabout"
    node_docs = {}      # node id -> (yaml mapping, where) for the second pass
    arm_pose = {}       # (node id, arm) -> (edge centre point, outward heading)

    def parse_arms(node, node_id, where, center, distance):
        arms_deg = spec.get(node, "arms", where, dict)
        if len(arms_deg) < 2:
            raise spec.err(where, "needs at least 2 arms")
        arms = {}
        for arm, deg in arms_deg.items():
            if isinstance(deg, bool) or not isinstance(deg, (int, float)):
                raise spec.err(where, f"arm {arm!r}: heading must be a number (deg), got {deg!r}")
            arms[str(arm)] = float(wrap_angle(math.radians(deg)))
            h = arms[str(arm)]
            arm_pose[(node_id, str(arm))] = (center + distance * np.array([math.cos(h), math.sin(h)]), h)
        return arms

    for kind, listing in (("intersection", "intersections"), ("roundabout", "roundabouts")):
        for k, node in enumerate(spec.get(doc, listing, "top level", list, [])):
            node_id = spec.get(node, "id", f"{listing}[{k}]", str)
            where = f"{kind} {node_id!r}"
            spec.only(node, where, INTERSECTION_KEYS if kind == "intersection" else ROUNDABOUT_KEYS)
            if node_id in node_kind:
                raise spec.err(where, f"duplicate intersection/roundabout id (also a {node_kind[node_id]})")
            node_kind[node_id] = kind
            node_docs[node_id] = (node, where)
            center = np.array(spec.vec(node, "center", where, 2))
            entr = spec.num(node, "entrance_length", where, 1.5, positive=True)
            if kind == "intersection":
                half = spec.num(node, "half_size", where, positive=True)
                arms = parse_arms(node, node_id, where, center, half)
                if half <= lw:
                    raise spec.err(where, f"half_size {half} m must exceed the road half width {lw} m")
                intersections[node_id] = Intersection(node_id, center, np.zeros((0, 2)), half, entr, arms)
            else:
                rb = _roundabout_shape(node, node_id, where, center, entr, lw, spec)
                rb.arms = parse_arms(node, node_id, where, center, rb.arm_distance)
                _check_roundabout_arms(rb, lw, where, spec)
                roundabouts[node_id] = rb

    def arm_ref(end, where, side):
        """(node id, arm) of a road end {intersection|roundabout: id, arm: name}, or None for a pose."""
        kinds = [k for k in NODE_KINDS if k in end]
        if not kinds:
            return None
        if len(kinds) > 1:
            raise spec.err(f"{where} {side}", "give 'intersection' or 'roundabout', not both")
        key = (spec.get(end, kinds[0], f"{where} {side}", str), spec.get(end, "arm", f"{where} {side}", str))
        if key not in arm_pose or node_kind[key[0]] != kinds[0]:
            raise spec.err(where, f"{side} refers to unknown {kinds[0]} arm {key[0]}/{key[1]}")
        return key

    # roads -> lanes
    lanes: dict[str, Lane] = {}
    markings: list[Marking] = []
    explicit_succ = {}     # lane id -> list from yaml
    lane_end_arm = {}      # lane id -> (iid, arm) where the lane reaches a stop line
    lane_start_arm = {}    # lane id -> (iid, arm) where the lane leaves a box
    roads = spec.get(doc, "roads", "top level", list)
    if not roads:
        raise spec.err("top level", "key 'roads' is empty")
    road_ids = set()
    for k, rd in enumerate(roads):
        rid = spec.get(rd, "id", f"roads[{k}]", str)
        where = f"road {rid!r}"
        spec.only(rd, where, ROAD_KEYS)
        if rid in road_ids:
            raise spec.err(where, "duplicate road id")
        road_ids.add(rid)
        vmax = spec.num(rd, "speed_limit", where, vmax_default, positive=True)
        start = spec.get(rd, "start", where, dict)
        spec.only(start, where + " start", ROAD_END_KEYS)
        start_arm = arm_ref(start, where, "start")
        if start_arm is not None:
            p, h = arm_pose[start_arm]
        else:
            x, y, hdeg = spec.vec(start, "pose", where + " start", 3)
            p, h = np.array([x, y]), math.radians(hdeg)
        pts, hds = [np.array(p, float)], [h]
        segs = spec.get(rd, "segments", where, list)
        if not segs:
            raise spec.err(where, "key 'segments' is empty")
        for j, sg in enumerate(segs):
            swhere = f"{where} segments[{j}]"
            if not isinstance(sg, dict):
                raise spec.err(swhere, f"expected a mapping, got {sg!r}")
            spec.only(sg, swhere, SEGMENT_KEYS)
            x0, y0, h0 = pts[-1][0], pts[-1][1], hds[-1]
            if "straight" in sg:
                length = spec.num(sg, "straight", swhere, positive=True)
                n = max(2, int(math.ceil(length / (step / 2))))
                u = np.linspace(0, length, n)[1:]
                pts.extend(np.column_stack([x0 + u * math.cos(h0), y0 + u * math.sin(h0)]))
                hds.extend([h0] * len(u))
            elif "arc" in sg:
                ang = math.radians(spec.num(sg, "arc", swhere))
                r = spec.num(sg, "radius", swhere, positive=True)
                if r <= lw:
                    raise spec.err(swhere, f"radius {r} m must exceed the road half width {lw} m")
                n = max(3, int(math.ceil(abs(ang) * r / (step / 2))))
                a = np.linspace(0, ang, n)[1:]
                sign = 1.0 if ang > 0 else -1.0
                cx, cy = x0 - sign * r * math.sin(h0), y0 + sign * r * math.cos(h0)
                hh = h0 + a
                pts.extend(np.column_stack([cx + sign * r * np.sin(hh), cy - sign * r * np.cos(hh)]))
                hds.extend(hh)
            else:
                raise spec.err(swhere, "needs key 'straight' (m) or 'arc' (deg, + left) with 'radius' (m)")
        pts, hds = np.vstack(pts), np.array(hds)
        end_arm = None
        if "end" in rd:
            end = spec.get(rd, "end", where, dict)
            spec.only(end, where + " end", NODE_KINDS + ("arm",))
            key = arm_ref(end, where, "end")
            if key is None:
                raise spec.err(where + " end", "missing key 'intersection' or 'roundabout'")
            ep, eh = arm_pose[key]
            gap = float(np.linalg.norm(pts[-1] - ep))
            herr = abs(float(wrap_angle(hds[-1] - (eh + math.pi))))
            if gap > tol or herr > 0.05:
                raise spec.err(where, f"segments end at ({pts[-1][0]:.3f}, {pts[-1][1]:.3f}) heading "
                               f"{math.degrees(hds[-1]):.1f} deg, but arm {key[0]}/{key[1]} is at "
                               f"({ep[0]:.3f}, {ep[1]:.3f}) heading inward "
                               f"{math.degrees(eh + math.pi):.1f} deg (gap {gap:.3f} m, "
                               f"tolerance {tol} m)")
            end_arm = key
        centre, centre_h, _ = _resample(pts, hds, step)

        # markings of the road: outer white lines and yellow centre line
        lanes_spec = spec.get(rd, "lanes", where, dict)
        unknown = set(lanes_spec) - {"forward", "backward"}
        if unknown or not lanes_spec:
            raise spec.err(where, f"'lanes' needs keys forward and/or backward, got {sorted(lanes_spec)}")
        two_way = len(lanes_spec) == 2
        if two_way:
            markings.append(Marking("yellow", centre, line_w, bool(rd.get("dashed_centre", False))))
            markings.append(Marking("white", _offset(centre, centre_h, -lw), line_w))
            markings.append(Marking("white", _offset(centre, centre_h, lw), line_w))
        for direction, lsp in lanes_spec.items():
            lwhere = f"{where} lane {direction}"
            lid = spec.get(lsp, "id", lwhere, str)
            spec.only(lsp, lwhere, LANE_KEYS)
            if lid in lanes:
                raise spec.err(f"lane {lid!r}", "duplicate lane id")
            if direction == "forward":
                cl = _offset(centre, centre_h, -lw / 2 if two_way else 0.0)
                ch = centre_h
                s_arm, e_arm = start_arm, end_arm
            else:
                cl = _offset(centre, centre_h, lw / 2 if two_way else 0.0)[::-1]
                ch = wrap_angle(centre_h[::-1] + math.pi)
                s_arm, e_arm = end_arm, start_arm
            if not two_way:
                markings.append(Marking("white", _offset(cl, ch, -lw / 2), line_w))
                markings.append(Marking("white", _offset(cl, ch, lw / 2), line_w))
            cl, ch, s = _resample(cl, ch, step)
            lanes[lid] = Lane(lid, cl, ch, s, lw, kind="road",
                              speed_limit=spec.num(lsp, "speed_limit", lwhere, vmax, positive=True),
                              road_id=rid)
            succ = spec.get(lsp, "successors", lwhere, list, [])
            if not all(isinstance(q, str) for q in succ):
                raise spec.err(f"lane {lid!r}", f"successors must be lane ids (strings), got {succ!r}")
            explicit_succ[lid] = list(succ)
            if e_arm:
                lane_end_arm[lid] = e_arm
            if s_arm:
                lane_start_arm[lid] = s_arm

    # intersection boxes, turn lanes, stop lines, entrance zones
    for iid, it in intersections.items():
        order = sorted(it.arms, key=lambda a: it.arms[a])
        box, corner_curves = [], []
        for i, arm in enumerate(order):
            p, h = arm_pose[(iid, arm)]
            nxt = order[(i + 1) % len(order)]
            q, g = arm_pose[(iid, nxt)]
            right_edge = _offset(p[None], np.array([h]), -lw)[0]
            left_edge = _offset(p[None], np.array([h]), lw)[0]
            next_right = _offset(q[None], np.array([g]), -lw)[0]
            curve, _ = _bezier_turn(left_edge, h + math.pi, next_right, g, n=40)
            box.extend([right_edge, left_edge])
            box.extend(curve[1:-1])
            corner_curves.append(curve)
        it.box = np.array(box)
        for curve in corner_curves:
            markings.append(Marking("white", curve, line_w))
        approach_lanes = [l for l, a in lane_end_arm.items() if a[0] == iid]
        exit_lanes = [l for l, a in lane_start_arm.items() if a[0] == iid]
        for al in sorted(approach_lanes, key=lambda l: order.index(lane_end_arm[l][1])):
            a_lane = lanes[al]
            arm = lane_end_arm[al][1]
            end_p, end_h = a_lane.centerline[-1], float(a_lane.headings[-1])
            stop = _across(end_p, end_h, lw)
            markings.append(Marking("stop", stop, line_w))
            ap = Approach(al, arm, stop, _entrance_zone(a_lane, it.entrance_length, lw))
            candidates = []
            for el in exit_lanes:
                if lane_start_arm[el][1] == arm:
                    continue
                e_lane = lanes[el]
                dh = float(wrap_angle(e_lane.headings[0] - end_h))
                turn = ("straight" if abs(dh) < math.pi / 4 else
                        "left" if math.pi / 4 <= dh <= 3 * math.pi / 4 else
                        "right" if -3 * math.pi / 4 <= dh <= -math.pi / 4 else None)
                if turn is not None:
                    candidates.append((TURNS.index(turn), turn, el))
            for _, turn, el in sorted(candidates):
                if turn in ap.turns:
                    continue
                e_lane = lanes[el]
                tp, th = _bezier_turn(end_p, end_h, e_lane.centerline[0], float(e_lane.headings[0]))
                tp, th, ts = _resample(tp, th, step)
                tid = f"{iid}.{arm}.{turn}"
                lanes[tid] = Lane(tid, tp, th, ts, lw, successors=[el], predecessors=[al],
                                  kind="turn", turn=turn, intersection_id=iid,
                                  speed_limit=min(a_lane.speed_limit, e_lane.speed_limit))
                ap.turns[turn] = tid
                ap.exit_lanes[turn] = el
                a_lane.successors.append(tid)
            it.approaches.append(ap)

    for rid, rb in roundabouts.items():
        _build_roundabout(rb, lanes, markings, lane_end_arm, lane_start_arm, lw, step, line_w, spec)
    for iid, it in intersections.items():
        _parse_control(it, *node_docs[iid], spec)

    # explicit successors between road lanes, then predecessors, then connectivity checks
    for lid, succ in explicit_succ.items():
        for q in succ:
            if q not in lanes:
                raise spec.err(f"lane {lid!r}", f"successor {q!r} does not exist")
            if q not in lanes[lid].successors:
                lanes[lid].successors.append(q)
    for lid, lane in lanes.items():
        for q in lane.successors:
            nxt = lanes[q]
            gap = float(np.linalg.norm(lane.centerline[-1] - nxt.centerline[0]))
            if gap > tol:
                raise spec.err(f"lane {lid!r}", f"its end ({lane.centerline[-1][0]:.3f}, "
                               f"{lane.centerline[-1][1]:.3f}) does not meet the start of successor "
                               f"{q!r} ({nxt.centerline[0][0]:.3f}, {nxt.centerline[0][1]:.3f}): gap "
                               f"{gap:.3f} m > tolerance {tol} m")
            if lid not in nxt.predecessors:
                nxt.predecessors.append(lid)
    for lid, lane in lanes.items():
        if lane.kind == "road" and not lane.successors:
            raise spec.err(f"lane {lid!r}", "dead end: no successors and it does not reach an "
                           "intersection arm")
    return CityMap(name, lw, lanes, markings, intersections, source=spec.path, sample_step=step,
                   roundabouts=roundabouts, mocap_occlusion_zones=_occlusion_zones(doc, spec))
