"""Online failure detection on mocap poses: per-vehicle windows, one batched inference per tick,
warnings to the cars in the intersection's entrance zones (FailureNet paper, "Detecting Failures
and Warning Cross Traffic").

Each vehicle gets a :class:`~intersection_manager.windows.PoseWindowBuffer` on its first pose, so
its windows are built exactly like the training windows. :meth:`OnlineDetector.tick` stacks the
windows of every vehicle that has L poses into one [B, L, 3] batch and calls the detector's
``predict_proba`` once. A vehicle whose probability reaches the threshold Z_bar is flagged; every
other vehicle inside an entrance zone of the intersection then gets an active warning; vehicles
outside the entrance zones get nothing. A flag clears after ``clear_after_ticks`` ticks below
Z_bar, and each previously warned vehicle then gets one "cleared" message.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scipy.spatial import cKDTree

from intersection_manager.windows import PoseWindowBuffer
from minicity_common.map import points_in_polygon

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "config" / "failure_detector.yaml"
BOX_SAMPLE_M = 0.01     # m, sampling of the box boundary for distances to it


@dataclass
class OnlineDetectorParams:
    """Parameters of the online detector (documented in config/failure_detector.yaml)."""

    model: str = "stream-lstm"
    threshold: float = 0.5
    L: int = 20
    rate_hz: float = 2.0
    max_gap_s: float = 0.5
    stale_s: float = 1.0
    forget_s: float = 30.0
    clear_after_ticks: int = 4
    hold_near_box_m: float = 0.5
    min_travel_m: float = 0.5
    stopped_s: float = 2.0
    stopped_travel_m: float = 0.1
    threat_distance_m: float = 3.0
    absent_hold_ticks: int = 20
    standing_clear_ticks: int = 20
    intersection_id: str | None = "I1"
    map_name: str = "city"
    bridge_gap_s: float = 1.0
    max_plausible_speed_mps: float = 3.0
    future_tolerance_s: float = 0.5
    max_age_s: float = 2.0
    frame_id: str = "world"
    quaternion_tolerance: float = 0.01
    watch_radius_m: float = 5.0
    handover_max_age_s: float = 30.0

    def validate(self, source: str = "failure detector parameters") -> None:
        def bad(name, why):
            raise ValueError(f"{source}: {name}={getattr(self, name)!r} {why}")
        for name in ("threshold", "rate_hz", "max_gap_s", "stale_s", "forget_s", "stopped_s",
                     "stopped_travel_m", "bridge_gap_s", "future_tolerance_s", "max_age_s", "quaternion_tolerance",
                     "watch_radius_m"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
                bad(name, "must be a finite number")
        for name in ("rate_hz", "max_gap_s", "stale_s", "forget_s", "future_tolerance_s",
                     "max_age_s", "quaternion_tolerance"):
            if getattr(self, name) <= 0:
                bad(name, "must be > 0")
        h = self.handover_max_age_s
        if isinstance(h, bool) or not isinstance(h, (int, float)) or not math.isfinite(h) or h < 0:
            bad("handover_max_age_s", "must be a number >= 0 s (0: no hand-over)")
        if self.watch_radius_m < 0:
            bad("watch_radius_m", "must be >= 0 m (0: every pose, wherever the car is)")
        if self.bridge_gap_s < self.max_gap_s:
            bad("bridge_gap_s", f"must be >= max_gap_s ({self.max_gap_s} s)")
        v = self.max_plausible_speed_mps
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
            bad("max_plausible_speed_mps", "must be > 0 m/s (.inf: no gate)")
        if not 0.0 <= self.threshold <= 1.0:
            bad("threshold", "must be a probability in [0, 1]")
        if self.forget_s < self.stale_s:
            bad("forget_s", f"must be >= stale_s ({self.stale_s} s)")
        for name, lo in (("L", 1), ("clear_after_ticks", 1), ("absent_hold_ticks", 0), ("standing_clear_ticks", 0)):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int) or val < lo:
                bad(name, f"must be an integer >= {lo}")
        for name in ("model", "map_name", "frame_id"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                bad(name, "must be a non-empty string")
        if self.intersection_id is not None and (not isinstance(self.intersection_id, str)
                                                 or not self.intersection_id):
            bad("intersection_id", "must be a map intersection id (or null for any intersection)")


@dataclass
class Estimate:
    """Failure estimate of one vehicle from its latest window."""

    vehicle_id: str
    probability: float
    unsafe: bool                # probability >= threshold (this tick, before hysteresis)
    window_end_t: float         # grid time of the newest pose of the window (s)
    window: np.ndarray = field(repr=False, default=None)   # [L, 3] (x m, y m, theta rad), oldest first


@dataclass
class WarningMessage:
    """Message to one car: active (stop before the intersection) or cleared."""

    active: bool
    flagged: tuple = ()          # vehicle ids judged unsafe (never the recipient itself)
    probabilities: tuple = ()    # their latest probabilities, same order


@dataclass
class _Track:
    buffer: PoseWindowBuffer
    last_t: float | None = None           # time of the last accepted raw pose (s)
    pose: tuple | None = None             # last accepted raw (x, y, theta)
    first_tick_t: float | None = None


@dataclass
class _Flag:
    probability: float
    below: int = 0
    absent: int = 0
    standing: int = 0


class OnlineDetector:
    """Per-vehicle pose buffers, batched inference and cross-traffic warnings.

    Args:
        detector: anything with ``predict_proba([B, L, 3]) -> [B]`` (and optionally ``L``,
            ``rate_hz``, ``threshold``, ``name``), e.g. ``checkpoint.load_detector("lstm")``.
        L, rate_hz: window length and rate; default the detector's, and must match it.
        max_gap_s, bridge_gap_s: a step between raw poses longer than max_gap_s is a dropout; one up
            to bridge_gap_s (default max_gap_s) is interpolated across, a longer one resets that
            vehicle's buffer (s).
        max_plausible_speed_mps: a raw pose implying a faster move from the last accepted one is
            dropped and counted ("implausible_jump"; the dataset builder's gate; default inf: none).
        future_tolerance_s, max_age_s: with ``now`` given to :meth:`push`, a pose stamped more than
            future_tolerance_s after now or max_age_s before it is dropped (counted per vehicle).
        threshold: Z_bar; default the detector's ``threshold`` (else 0.5).
        stale_s: no estimate for a vehicle silent this long (s); forget_s: forget it (s).
        city_map, intersection_id: for :meth:`warnings` (entrance zones; None = any intersection).
        clear_after_ticks, absent_hold_ticks: warning hysteresis (see failure_detector.yaml).
    """

    def __init__(self, detector, L: int | None = None, rate_hz: float | None = None,
                 max_gap_s: float = 0.5, threshold: float | None = None, *, stale_s: float = 1.0,
                 forget_s: float = 30.0, city_map=None, intersection_id: str | None = None,
                 clear_after_ticks: int = 4, absent_hold_ticks: int = 20, hold_near_box_m: float = 0.5,
                 min_travel_m: float = 0.5, threat_distance_m: float = 3.0, standing_clear_ticks: int = 20,
                 stopped_s: float = 2.0, stopped_travel_m: float = 0.1, bridge_gap_s: float | None = None,
                 future_tolerance_s: float = 0.5, max_age_s: float = 2.0,
                 max_plausible_speed_mps: float = math.inf):
        det_L, det_rate = getattr(detector, "L", None), getattr(detector, "rate_hz", None)
        L = det_L if L is None else L
        rate_hz = det_rate if rate_hz is None else rate_hz
        if L is None or rate_hz is None:
            raise ValueError("OnlineDetector: L and rate_hz must be given when the detector does not declare them")
        if det_L is not None and int(det_L) != int(L):
            raise ValueError(f"OnlineDetector: detector {getattr(detector, 'name', detector)!r} expects "
                             f"L={det_L}, configured L={L}")
        if det_rate is not None and abs(float(det_rate) - float(rate_hz)) > 1e-9:
            raise ValueError(f"OnlineDetector: detector {getattr(detector, 'name', detector)!r} expects "
                             f"{det_rate} Hz, configured rate_hz={rate_hz}")
        if threshold is None:
            threshold = float(getattr(detector, "threshold", 0.5))
        self.params = OnlineDetectorParams(
            model=str(getattr(detector, "name", "detector")), threshold=float(threshold), L=int(L),
            rate_hz=float(rate_hz), max_gap_s=float(max_gap_s), stale_s=float(stale_s),
            forget_s=float(forget_s), clear_after_ticks=int(clear_after_ticks),
            absent_hold_ticks=int(absent_hold_ticks), intersection_id=intersection_id,
            hold_near_box_m=float(hold_near_box_m), min_travel_m=float(min_travel_m),
            threat_distance_m=float(threat_distance_m), standing_clear_ticks=int(standing_clear_ticks),
            stopped_s=float(stopped_s), stopped_travel_m=float(stopped_travel_m),
            bridge_gap_s=float(max_gap_s if bridge_gap_s is None else bridge_gap_s),
            future_tolerance_s=float(future_tolerance_s), max_age_s=float(max_age_s),
            max_plausible_speed_mps=float(max_plausible_speed_mps))
        self.params.validate()
        self._new_buffer()  # checks early
        self.detector = detector
        self.L, self.rate_hz, self.max_gap_s = self.params.L, self.params.rate_hz, self.params.max_gap_s
        self.threshold = self.params.threshold
        self.city_map = city_map
        self.intersection_id = intersection_id
        self._tracks: dict[str, _Track] = {}
        self._flags: dict[str, _Flag] = {}
        self._judged: set = set()            # vehicles with an estimate that could raise or clear a flag
        self._unjudged_standing: dict = {}   # vehicle -> consecutive standing ticks before its first judgement
        self._warned: set = set()
        self._box_index = None
        self._box_circle = None
        self.n_inference_calls = 0

    @classmethod
    def from_params(cls, detector, params: OnlineDetectorParams, city_map=None) -> "OnlineDetector":
        return cls(detector, params.L, params.rate_hz, params.max_gap_s, params.threshold,
                   stale_s=params.stale_s, forget_s=params.forget_s, city_map=city_map,
                   intersection_id=params.intersection_id, clear_after_ticks=params.clear_after_ticks,
                   absent_hold_ticks=params.absent_hold_ticks, hold_near_box_m=params.hold_near_box_m,
                   min_travel_m=params.min_travel_m, threat_distance_m=params.threat_distance_m,
                   standing_clear_ticks=params.standing_clear_ticks, stopped_s=params.stopped_s,
                   stopped_travel_m=params.stopped_travel_m, bridge_gap_s=params.bridge_gap_s,
                   future_tolerance_s=params.future_tolerance_s, max_age_s=params.max_age_s,
                   max_plausible_speed_mps=params.max_plausible_speed_mps)

    # ---- input -------------------------------------------------------------------------------
    def _new_buffer(self) -> PoseWindowBuffer:
        return PoseWindowBuffer(self.params.L, self.params.rate_hz, self.params.max_gap_s, self.params.bridge_gap_s,
                                self.params.max_plausible_speed_mps)

    def track(self, vehicle_id: str) -> _Track:
        """The vehicle's track (buffer, counters), created on first use."""
        track = self._tracks.get(vehicle_id)
        if track is None:
            track = self._tracks[vehicle_id] = _Track(self._new_buffer())
        return track

    def push(self, vehicle_id: str, t, x, y, theta, now: float | None = None) -> bool:
        """Add one raw pose of a vehicle; False if it was dropped (NaN, out of order, garbage, and
        with ``now`` (the clock, s): stamped beyond future_tolerance_s ahead of now or older than
        max_age_s). Drops are counted in the vehicle's own buffer; other vehicles are untouched."""
        track = self.track(vehicle_id)
        if now is not None:
            try:
                age = float(now) - float(t)
            except (TypeError, ValueError):
                age = math.nan
            if math.isfinite(age) and -age > self.params.future_tolerance_s:
                track.buffer.dropped["future_stamp"] += 1
                return False
            if math.isfinite(age) and age > self.params.max_age_s:
                track.buffer.dropped["too_old"] += 1
                return False
        try:
            ok = track.buffer.push(t, x, y, theta)
        except (TypeError, ValueError):
            track.buffer.dropped["invalid"] += 1
            return False
        if ok:
            track.last_t = float(t)
            track.pose = (float(x), float(y), float(theta))
        return ok

    # ---- inference ---------------------------------------------------------------------------
    def tick(self, t: float) -> list[Estimate]:
        """One batched inference over every vehicle with L current poses; [] during warm-up."""
        t = float(t)
        ids, windows, ends = [], [], []
        for vid in list(self._tracks):
            track = self._tracks[vid]
            if track.first_tick_t is None:
                track.first_tick_t = t
            last = track.last_t if track.last_t is not None else track.first_tick_t
            silent = t - last
            if silent > self.params.forget_s:
                del self._tracks[vid]
                self._judged.discard(vid)
                self._unjudged_standing.pop(vid, None)
                continue
            if silent > self.params.stale_s:
                continue
            window = track.buffer.window()
            if window is not None:
                ids.append(vid)
                windows.append(window)
                ends.append(track.buffer.last_sample_time)
        if not ids:
            return []
        X = np.stack(windows)
        proba = np.asarray(self.detector.predict_proba(X), dtype=np.float64).reshape(-1)
        self.n_inference_calls += 1
        if proba.shape != (len(ids),):
            raise RuntimeError(f"detector {getattr(self.detector, 'name', self.detector)!r} returned "
                               f"{proba.shape[0]} probabilities for a batch of {len(ids)} windows")
        return [Estimate(vid, float(p), bool(p >= self.threshold), float(end), w)
                for vid, p, end, w in zip(ids, proba, ends, windows)]

    # ---- warnings ----------------------------------------------------------------------------
    def _update_flags(self, estimates) -> None:
        seen = set()
        for e in estimates:
            seen.add(e.vehicle_id)
            flag = self._flags.get(e.vehicle_id)
            frozen = self._frozen(e)
            if e.vehicle_id not in self._judged:
                # a detector that has not judged a car yet (just started, or restarted and its flags
                # lost) knows nothing of it: judged by an estimate that counts, or by standing as
                # long as a standing flag takes to clear
                standing = self._unjudged_standing.get(e.vehicle_id, 0) + 1 if frozen == "standing" else 0
                self._unjudged_standing[e.vehicle_id] = standing
                if not frozen or 0 < self.params.standing_clear_ticks <= standing:
                    self._judged.add(e.vehicle_id)
                    self._unjudged_standing.pop(e.vehicle_id, None)
            if frozen:
                if flag is not None:            # keep the flag, neither raised nor cleared here
                    flag.probability, flag.absent = e.probability, 0
                    flag.standing = flag.standing + 1 if frozen == "standing" else 0
                    # ... except after standing still for a while: a car that is not moving
                    # endangers nobody, and a flagged car gets no reservation, so a false flag on
                    # a waiting car would otherwise hold it (and the cars behind it) for ever
                    if 0 < self.params.standing_clear_ticks <= flag.standing:
                        del self._flags[e.vehicle_id]
                continue
            if e.probability >= self.threshold:
                self._flags[e.vehicle_id] = _Flag(e.probability)
            elif flag is not None:
                flag.probability, flag.absent = e.probability, 0
                flag.below += 1
                if flag.below >= self.params.clear_after_ticks:
                    del self._flags[e.vehicle_id]
        for vid in [v for v in self._flags if v not in seen]:
            self._flags[vid].absent += 1
            if self._flags[vid].absent > self.params.absent_hold_ticks:
                del self._flags[vid]

    def _threats(self, flagged: dict, positions: dict) -> set:
        """Flagged vehicles close enough to the intersection to endanger cross traffic: within
        ``threat_distance_m`` of the box (0 = everywhere). A failing car driving far away does not
        hold every approaching car at the stop line."""
        if self.params.threat_distance_m <= 0 or self.city_map is None:
            return set(flagged)
        out = set()
        for vid in flagged:
            pos = positions.get(vid)
            if pos is None:
                out.add(vid)                        # position unknown: treat as a threat
                continue
            xy = np.array([[float(pos[0]), float(pos[1])]])
            if np.all(np.isfinite(xy)) and self.near_box(xy, self.params.threat_distance_m)[0]:
                out.add(vid)
        return out

    def near_box(self, xy, margin_m: float) -> np.ndarray:
        """bool[N]: is each point [N,2] (world m) within ``margin_m`` of this detector's intersection
        box (inside counts; to within half of BOX_SAMPLE_M; intersection_id None: of any
        intersection box). Needs city_map. Called for every mocap pose: a KD-tree of the sampled
        boundary, the polygon test only for points inside the bounding square but beyond the margin."""
        xy = np.atleast_2d(np.asarray(xy, float))
        if self.intersection_id is None:
            return self.city_map.near_intersection_many(xy, margin_m)
        if self._box_index is None:
            box = self.city_map.intersections[self.intersection_id].box
            ring = np.vstack([box, box[:1]])
            seg = np.hypot(*np.diff(ring, axis=0).T)
            s = np.concatenate([[0.0], np.cumsum(seg)])
            st = np.linspace(0.0, s[-1], int(np.ceil(s[-1] / BOX_SAMPLE_M)) + 1)
            boundary = np.column_stack([np.interp(st, s, ring[:, 0]), np.interp(st, s, ring[:, 1])])
            self._box_index = (box, cKDTree(boundary), box.min(axis=0), box.max(axis=0))
        box, tree, lo, hi = self._box_index
        out = tree.query(xy)[0] <= margin_m
        cand = ~out & np.all((xy >= lo) & (xy <= hi), axis=1)
        if np.any(cand):
            out[cand] = points_in_polygon(xy[cand], box)
        return out

    def near_box_point(self, x: float, y: float, margin_m: float) -> bool:
        """near_box for one point, for every mocap pose: a point beyond the circle around the box
        plus the margin, or within the disc inside the box plus the margin, is decided without
        numpy (most poses, in a city of several intersections); the rest go to near_box."""
        if self.intersection_id is not None:
            if self._box_circle is None:
                box = self.city_map.intersections[self.intersection_id].box
                cx, cy = (float(v) for v in box.mean(axis=0))
                r_out = float(np.hypot(box[:, 0] - cx, box[:, 1] - cy).max())
                inside = bool(points_in_polygon(np.array([[cx, cy]]), box)[0])
                r_in = max(self._boundary_distance(cx, cy) - BOX_SAMPLE_M, 0.0) if inside else -1.0
                self._box_circle = (cx, cy, r_out, r_in)
            cx, cy, r_out, r_in = self._box_circle
            d = math.hypot(x - cx, y - cy)
            if d > r_out + margin_m:
                return False
            if d <= r_in + margin_m:
                return True
        return bool(self.near_box([[x, y]], margin_m)[0])

    def _boundary_distance(self, x: float, y: float) -> float:
        self.near_box([[x, y]], 0.0)    # builds the boundary index
        return float(self._box_index[1].query([x, y])[0])

    def _frozen(self, estimate) -> str:
        """Estimates the models were never trained on neither raise nor clear a flag: windows of a
        car standing still ("standing": waiting at a line or in a queue shows no driving
        behaviour) and windows near or inside the intersection box ("near_box": removed from
        training, as in the paper). '' for an estimate that counts."""
        if estimate.window is not None:
            step = np.hypot(*np.diff(np.asarray(estimate.window)[:, :2], axis=0).T)
            if self.params.min_travel_m > 0 and step.sum() < self.params.min_travel_m:
                return "standing"
            # stopped now (waiting after a warning, or in a queue away from the stop line): the
            # window ends in a standstill the models never saw outside the removed stop-line zone
            recent = max(int(round(self.params.stopped_s * self.rate_hz)), 0)
            if recent and self.params.stopped_travel_m > 0 and step[-recent:].sum() < self.params.stopped_travel_m:
                return "standing"
        return "near_box" if self._near_box(estimate.vehicle_id) else ""

    def _near_box(self, vehicle_id: str) -> bool:
        """Near or inside the intersection box the models were not trained (the paper removes those
        windows), so a flag is held there rather than cleared on an out-of-distribution estimate."""
        track = self._tracks.get(vehicle_id)
        if self.city_map is None or track is None or track.pose is None or self.params.hold_near_box_m <= 0:
            return False
        return bool(self.near_box([track.pose[:2]], self.params.hold_near_box_m)[0])

    @property
    def judged(self) -> set:
        """Vehicles this detector has judged since it started (or since it forgot them): an estimate
        that could raise or clear a flag, or ``standing_clear_ticks`` standing ones."""
        return set(self._judged)

    @property
    def flagged(self) -> dict:
        """vehicle_id -> latest probability of the currently flagged (hysteretic) vehicles."""
        return {vid: f.probability for vid, f in sorted(self._flags.items())}

    def in_entrance_zone(self, x: float, y: float) -> bool:
        if self.city_map is None:
            raise ValueError("OnlineDetector.warnings needs city_map (the entrance zones)")
        zone = self.city_map.entrance_zone_of(x, y)
        return zone is not None and (self.intersection_id is None or zone[0] == self.intersection_id)

    def warnings(self, estimates, positions: dict | None = None) -> dict:
        """recipient vehicle id -> :class:`WarningMessage`; call once per tick with its estimates.

        ``positions``: vehicle id -> (x, y[, theta]) world m (default: each tracked vehicle's
        latest mocap pose). While any vehicle is flagged, every other vehicle inside an entrance
        zone gets an active warning; a vehicle warned last call and not now gets one cleared
        message. Others get nothing.
        """
        self._update_flags(estimates)
        if positions is None:
            positions = self.latest_poses()
        flagged = self.flagged
        threats = self._threats(flagged, positions)
        out = {}
        for vid, pos in positions.items():
            others = [(f, p) for f, p in flagged.items() if f != vid and f in threats]
            if not others:
                continue
            x, y = float(pos[0]), float(pos[1])
            if math.isfinite(x) and math.isfinite(y) and self.in_entrance_zone(x, y):
                out[vid] = WarningMessage(True, tuple(f for f, _ in others), tuple(p for _, p in others))
        for vid in self._warned - set(out):
            out[vid] = WarningMessage(False)
        self._warned = {vid for vid, w in out.items() if w.active}
        return out

    # ---- introspection -----------------------------------------------------------------------
    def latest_poses(self) -> dict:
        """vehicle id -> last accepted raw (x, y, theta) of every tracked vehicle."""
        return {vid: tr.pose for vid, tr in self._tracks.items() if tr.pose is not None}

    @property
    def vehicles(self) -> list:
        return list(self._tracks)

    def buffer(self, vehicle_id: str) -> PoseWindowBuffer:
        return self._tracks[vehicle_id].buffer

    def stats(self) -> dict:
        """vehicle id -> {"dropped": {reason: n}, "gaps": resets, "bridged": short dropouts bridged,
        "n_samples": grid samples}."""
        return {vid: {"dropped": dict(tr.buffer.dropped), "gaps": tr.buffer.gaps, "bridged": tr.buffer.bridged,
                      "n_samples": tr.buffer.n_samples} for vid, tr in self._tracks.items()}

    def dropped_total(self) -> Counter:
        total = Counter()
        for tr in self._tracks.values():
            total.update(tr.buffer.dropped)
        return total
