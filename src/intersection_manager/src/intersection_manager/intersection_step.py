"""The intersection computer's step, shared by its two ROS nodes and the batch SIL.

new mocap samples -> windows -> estimates -> flags -> warnings -> reservations or the light:

* :class:`DetectorStep` (``nodes/failure_detector``): :meth:`DetectorStep.add_pose` validates one
  mocap pose (watched vehicle, frame, finite values, unit quaternion, stamp not in the future nor
  too old against the clock; a pose farther than ``watch_radius_m`` from the intersection's own
  box is ignored) and feeds the vehicle's window; :meth:`DetectorStep.tick` runs one batched
  inference and returns estimates, hysteretic flags and warnings (only to cars in the
  intersection's own entrance zones); :meth:`DetectorStep.status` is the detector's heartbeat content.
* the controller of ``nodes/reservation_manager``, chosen by the map's ``control`` of the
  intersection (:func:`controller_for`): :class:`ReservationStep` (control ``reservation``:
  requests, releases, the flag/clear handling of each estimate and the display state) or
  :class:`SignalControllerStep` (control ``signal``: the fixed-time light of the map's plan,
  :class:`intersection_manager.signal_plan.FixedTimeSignal`). Both return a :class:`Signal`
  from ``tick(now)``, the content of SignalState.
* :class:`IntersectionStep` (the batch SIL): both, fed the same inputs the nodes get (noisy mocap
  poses with their stamps, the clock's now).

"now" is always the clock of the caller (``rospy.Time.now()`` in a node, sim or wall; the sim
time in the batch), never the largest stamp seen. Parameters: :func:`load_detector_params` /
:func:`load_reservation_params` (yaml, libraries and batch) or :func:`minicity_common.params.params_from_dict`
with :class:`FailureDetectorNodeParams` / :class:`ReservationNodeParams` (nodes).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from intersection_manager.online import DEFAULT_CONFIG as DETECTOR_CONFIG
from intersection_manager.online import OnlineDetector, OnlineDetectorParams
from intersection_manager.reservations import DEFAULT_CONFIG as RESERVATION_CONFIG
from intersection_manager.reservations import ReservationManager, ReservationParams
from intersection_manager.signal_plan import FixedTimeSignal, clearance_time_s
from minicity_common.geometry import quaternion_from_yaw, yaw_from_quaternion
from minicity_common.map import CONTROL_MODES
from minicity_common.params import load_params_yaml
from minicity_common.traffic_light import ApproachLight

SIGNAL, RESERVATION = "signal", "reservation"     # the map's control modes of an intersection


# ------------------------------------------------------------------------------------------------
# parameters
# ------------------------------------------------------------------------------------------------
def _require_positive(source: str, name: str, val) -> None:
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val) or val <= 0:
        raise ValueError(f"{source}: {name}={val!r} must be a number > 0")


@dataclass
class FailureDetectorNodeParams(OnlineDetectorParams):
    """Everything ``nodes/failure_detector`` reads (config/failure_detector.yaml)."""

    vehicles: list = field(default_factory=list)
    mocap_topic_template: str = "/vrpn_client_node/{car}/pose"
    batch_window: float = 0.002
    estimates_topic: str = "failure_estimates"
    send_warnings: bool = True
    heartbeat_rate: float = 2.0

    def validate(self, source: str = "failure detector parameters") -> None:
        super().validate(source)
        if (not isinstance(self.vehicles, (list, tuple)) or not self.vehicles
                or not all(isinstance(v, str) and v and "/" not in v for v in self.vehicles)):
            raise ValueError(f"{source}: vehicles={self.vehicles!r} must be a non-empty list of vehicle ids "
                             "(the session's cars, e.g. intersection.launch vehicles:=[car1,car2]); the detector "
                             "watches only listed vehicles")
        if "{car}" not in str(self.mocap_topic_template):
            raise ValueError(f"{source}: mocap_topic_template={self.mocap_topic_template!r} must contain {{car}}")
        _require_positive(source, "batch_window", self.batch_window)
        _require_positive(source, "heartbeat_rate", self.heartbeat_rate)
        if not isinstance(self.send_warnings, bool):
            raise ValueError(f"{source}: send_warnings={self.send_warnings!r} must be true or false")

    @property
    def detector_params(self) -> OnlineDetectorParams:
        return _library_part(self, OnlineDetectorParams)


def _library_part(node_params, library_cls):
    """The library dataclass's fields of a node's parameters."""
    return library_cls(**{f.name: getattr(node_params, f.name) for f in fields(library_cls)})


def _node_only_keys(node_cls, library_cls) -> tuple:
    return tuple(f.name for f in fields(node_cls) if f.name not in {g.name for g in fields(library_cls)})


DETECTOR_NODE_KEYS = _node_only_keys(FailureDetectorNodeParams, OnlineDetectorParams)


@dataclass
class ReservationNodeParams(ReservationParams):
    """Everything ``nodes/reservation_manager`` reads (config/reservation_manager.yaml)."""

    map: str = "city"
    intersection_id: str = "I1"
    signal_rate: float = 2.0
    clearance_speed_mps: float = 0.225

    def validate(self, source: str = "reservation parameters") -> None:
        super().validate(source)
        for name in ("map", "intersection_id"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ValueError(f"{source}: {name}={getattr(self, name)!r} must be a non-empty string")
        _require_positive(source, "signal_rate", self.signal_rate)
        val = self.clearance_speed_mps
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val) or val < 0:
            raise ValueError(f"{source}: clearance_speed_mps={val!r} must be a number >= 0 (0: not checked)")

    @property
    def reservation_params(self) -> ReservationParams:
        return _library_part(self, ReservationParams)


RESERVATION_NODE_KEYS = _node_only_keys(ReservationNodeParams, ReservationParams)


def check_intersection(city_map, intersection_id, parameter: str = "intersection_id") -> None:
    """KeyError naming the parameter and the map unless ``intersection_id`` is an intersection of it."""
    if intersection_id not in city_map.intersections:
        raise KeyError(f"{parameter}={intersection_id!r} is not an intersection of map {city_map.name!r} "
                       f"({city_map.source or 'no file'}); its intersections: {', '.join(city_map.intersections)}")


def load_detector_params(path=DETECTOR_CONFIG, **overrides) -> OnlineDetectorParams:
    """The library part of failure_detector.yaml (node-only keys are skipped, unknown keys refused)."""
    return load_params_yaml(OnlineDetectorParams, path, "failure detector config", ignore=DETECTOR_NODE_KEYS,
                            overrides=overrides)


def load_reservation_params(path=RESERVATION_CONFIG, **overrides) -> ReservationParams:
    """The library part of reservation_manager.yaml (node-only keys are skipped, unknown keys refused)."""
    return load_params_yaml(ReservationParams, path, "reservation config", ignore=RESERVATION_NODE_KEYS,
                            overrides=overrides)


# ------------------------------------------------------------------------------------------------
# the detector part
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MocapPose:
    """One mocap pose as the detector receives it (geometry_msgs/PoseStamped fields)."""

    vehicle_id: str
    stamp: float          # s, header.stamp
    frame_id: str
    x: float              # m
    y: float              # m
    qx: float
    qy: float
    qz: float
    qw: float

    @classmethod
    def from_yaw(cls, vehicle_id, stamp, x, y, yaw, frame_id="world") -> "MocapPose":
        qx, qy, qz, qw = (float(v) for v in quaternion_from_yaw(float(yaw)))
        return cls(str(vehicle_id), float(stamp), frame_id, float(x), float(y), qx, qy, qz, qw)


@dataclass(frozen=True)
class PoseVerdict:
    accepted: bool
    new_sample: bool = False     # the vehicle's 2 Hz window advanced: time to tick
    reason: str = ""             # why it was dropped ("" when accepted)

    @property
    def bad(self) -> bool:
        """Dropped as bad data (worth a log line), not just another intersection's car."""
        return not self.accepted and self.reason not in ("out_of_range", "not_watched")


@dataclass
class DetectorOutput:
    """One tick: estimates, the hysteretic flags (vehicle -> probability), warnings (recipient ->
    WarningMessage) and the latest accepted pose of every tracked vehicle."""

    estimates: list
    flagged: dict
    warnings: dict
    poses: dict
    revoked: list = field(default_factory=list)     # filled by IntersectionStep (batch)


@dataclass
class DetectorStatus:
    """The detector's heartbeat: ready iff every vehicle currently seen has a full window and has
    been judged (:attr:`OnlineDetector.judged`). A car whose poses this detector drops as too old
    (the detector is behind the mocap: a loaded computer) is seen but has no window: the detector
    is blind to it, so not ready. A restarted detector has lost its flags: until it has judged a
    car standing near the box (which shows nothing to judge) it must not call itself ready, or the
    cars it held would go while a failing car is still there."""

    ready: bool
    watched: tuple
    current: tuple          # vehicles with a pose (accepted, or dropped as too old) within stale_s of now
    windowed: tuple         # of those, the ones with a full window
    dropped: dict           # vehicle -> {reason: count}
    judged: tuple = ()      # of the windowed, the ones judged since the detector started


class DetectorStep:
    """The failure detector node's step: validated poses in, estimates/flags/warnings out."""

    def __init__(self, online: OnlineDetector, vehicles, frame_id: str = "world", quaternion_tolerance: float = 0.01,
                 watch_radius_m: float = 0.0):
        self.online = online
        self.vehicles = tuple(str(v) for v in vehicles)
        if not self.vehicles:
            raise ValueError("DetectorStep: give the list of vehicles to watch (the session's cars)")
        self.frame_id = str(frame_id)
        self.quaternion_tolerance = float(quaternion_tolerance)
        self.watch_radius_m = float(watch_radius_m)
        if self.watch_radius_m > 0 and online.city_map is None:
            raise ValueError("DetectorStep: watch_radius_m > 0 needs the detector's city_map (its box)")
        self._samples: dict[str, int] = {}
        self.ignored: dict[str, int] = {}     # poses of vehicles outside the list, by vehicle
        self.out_of_range: dict[str, int] = {}   # poses farther than watch_radius_m from the box, by vehicle
        self._behind: dict[str, float] = {}       # vehicle -> now of its last pose dropped as too old

    @classmethod
    def from_params(cls, detector, params: OnlineDetectorParams, vehicles, city_map=None) -> "DetectorStep":
        online = OnlineDetector
        if getattr(detector, "streaming", False):
            from intersection_manager.stream_online import StreamingOnlineDetector as online
        return cls(online.from_params(detector, params, city_map), vehicles, params.frame_id,
                   params.quaternion_tolerance, params.watch_radius_m if city_map is not None else 0.0)

    def check(self, pose: MocapPose) -> str:
        """'' for a usable pose, else the reason it is dropped."""
        if pose.frame_id != self.frame_id:
            return "wrong_frame"
        values = (pose.stamp, pose.x, pose.y, pose.qx, pose.qy, pose.qz, pose.qw)
        try:
            if not all(math.isfinite(float(v)) for v in values):
                return "non_finite"
        except (TypeError, ValueError):
            return "invalid"
        norm = math.sqrt(pose.qx ** 2 + pose.qy ** 2 + pose.qz ** 2 + pose.qw ** 2)
        if abs(norm - 1.0) > self.quaternion_tolerance:
            return "bad_quaternion"
        return ""

    def add_pose(self, pose: MocapPose, now: float) -> PoseVerdict:
        """Validate one pose against the clock ``now`` (s) and feed its vehicle's window."""
        vid = pose.vehicle_id
        if vid not in self.vehicles:
            self.ignored[vid] = self.ignored.get(vid, 0) + 1
            return PoseVerdict(False, reason="not_watched")
        reason = self.check(pose)
        if reason:
            self.online.track(vid).buffer.dropped[reason] += 1
            return PoseVerdict(False, reason=reason)
        if self.watch_radius_m > 0 and not self.online.near_box_point(pose.x, pose.y, self.watch_radius_m):
            # another intersection's car: not an error, so not counted as a drop of a bad pose
            self.out_of_range[vid] = self.out_of_range.get(vid, 0) + 1
            return PoseVerdict(False, reason="out_of_range")
        yaw = float(yaw_from_quaternion(pose.qx, pose.qy, pose.qz, pose.qw))
        before = self.online.track(vid).buffer.dropped.copy()
        if not self.online.push(vid, pose.stamp, pose.x, pose.y, yaw, now=now):
            grown = self.online.track(vid).buffer.dropped - before
            reason = next(iter(grown), "dropped")
            if reason == "too_old":
                self._behind[vid] = now
            return PoseVerdict(False, reason=reason)
        n = self.online.buffer(vid).n_samples
        new = n != self._samples.get(vid)
        self._samples[vid] = n
        return PoseVerdict(True, new_sample=new)

    def tick(self, now: float) -> DetectorOutput:
        """One batched inference over the current windows, flags and warnings, at clock ``now``."""
        online = self.online
        estimates = online.tick(now)
        warnings = online.warnings(estimates)
        return DetectorOutput(estimates, online.flagged, warnings, online.latest_poses())

    def status(self, now: float) -> DetectorStatus:
        stale = self.online.params.stale_s
        current, windowed = [], []
        for vid in self.online.vehicles:
            track = self.online.track(vid)
            fresh = track.last_t is not None and now - track.last_t <= stale
            if fresh or now - self._behind.get(vid, -math.inf) <= stale:
                current.append(vid)
                if fresh and track.buffer.ready:
                    windowed.append(vid)
        dropped = {vid: dict(s["dropped"]) for vid, s in self.online.stats().items() if s["dropped"]}
        judged = self.online.judged
        judged_windowed = tuple(v for v in windowed if v in judged)
        return DetectorStatus(len(judged_windowed) == len(windowed) == len(current), self.vehicles, tuple(current),
                              tuple(windowed), dropped, judged_windowed)


# ------------------------------------------------------------------------------------------------
# the reservation part
# ------------------------------------------------------------------------------------------------
@dataclass
class EstimateOutcome:
    revoked: list              # reservations revoked because the vehicle is flagged
    cleared: bool = False      # the vehicle's flag was lifted


@dataclass
class Signal:
    """What SignalState carries: per approach lane id its state (reservations: ``red`` | ``green``
    | ``warning``; signal: ``red`` | ``yellow`` | ``green``) and s to its next change (inf: no timed
    change), the vehicles holding a grant and the flagged ones."""

    control: str               # SIGNAL | RESERVATION
    states: dict               # approach lane id -> state string
    time_to_change: dict       # approach lane id -> s
    holders: list
    flagged: list


class ReservationStep:
    """The reservation manager node's step under control ``reservation``: requests, releases,
    estimates, display state."""

    control = RESERVATION

    def __init__(self, manager: ReservationManager):
        self.manager = manager

    def request(self, vehicle_id, entry_lane, turn, arrival_time, speed, now: float):
        self.manager.tick(now)
        return self.manager.request(vehicle_id, entry_lane, turn, arrival_time, speed, now=now)

    def release(self, key):
        return self.manager.release(key)

    def on_estimate(self, vehicle_id: str, unsafe: bool, position, now: float) -> EstimateOutcome:
        """A flagged vehicle (``unsafe``: the detector's hysteretic flag) gets no grant and the
        paths of its approach (from its latest ``position`` (x, y), else the whole box) are kept
        free; an unflagged one is cleared."""
        if unsafe:
            approach = self.manager.closest_approach(position[0], position[1]) if position is not None else None
            return EstimateOutcome(self.manager.flag_unsafe(vehicle_id, approach, now))
        return EstimateOutcome([], self.manager.clear_unsafe(vehicle_id))

    def tick(self, now: float) -> Signal:
        m = self.manager
        m.tick(now)
        states = m.signal_state(now)
        return Signal(RESERVATION, {lane: st.state for lane, st in states.items()}, dict.fromkeys(states, math.inf),
                      sorted({r.vehicle_id for r in m.reservations.values()}), sorted(m.unsafe))


class SignalControllerStep:
    """The same node's step under control ``signal``: the fixed-time light of the intersection's
    plan (from the map, inline or in the per-intersection yaml the map names), on the clock the
    caller passes (ROS time). Warnings are the detector's and independent of the light; flags are
    only shown (``Signal.flagged``): a light cannot hold one car, the warned cars stop themselves."""

    control = SIGNAL

    def __init__(self, signal: FixedTimeSignal, unsafe_horizon_s: float = 10.0):
        self.signal = signal
        self.unsafe_horizon_s = float(unsafe_horizon_s)
        self._flagged: dict[str, float] = {}      # vehicle -> t of the last unsafe estimate

    @classmethod
    def from_map(cls, city_map, intersection_id: str, clearance_speed_mps: float = 0.0,
                 vehicle_length_m: float = 0.5, unsafe_horizon_s: float = 10.0) -> "SignalControllerStep":
        """The light of a map intersection's plan. ``clearance_speed_mps`` > 0: refuse a plan whose
        yellow + all-red before a conflicting phase is shorter than a car at that speed needs to
        clear the box's longest path (:func:`~intersection_manager.signal_plan.clearance_time_s`)."""
        check_intersection(city_map, intersection_id)
        clearance = (clearance_time_s(city_map, intersection_id, clearance_speed_mps, vehicle_length_m)
                     if clearance_speed_mps > 0 else 0.0)
        return cls(FixedTimeSignal.from_map(city_map, intersection_id, min_clearance_s=clearance), unsafe_horizon_s)

    def lights(self, now: float) -> dict:
        """Approach lane id -> :class:`minicity_common.traffic_light.ApproachLight` at ``now`` (s)."""
        return {lane: ApproachLight(st.colour, st.time_to_change_s, float(now))
                for lane, st in self.signal.state(now).items()}

    def on_estimate(self, vehicle_id: str, unsafe: bool, position, now: float) -> EstimateOutcome:
        if unsafe:
            self._flagged[vehicle_id] = float(now)
            return EstimateOutcome([])
        return EstimateOutcome([], self._flagged.pop(vehicle_id, None) is not None)

    def tick(self, now: float) -> Signal:
        for vid in [v for v, t in self._flagged.items() if now - t > self.unsafe_horizon_s]:
            del self._flagged[vid]
        state = self.signal.state(now)
        return Signal(SIGNAL, {lane: st.colour for lane, st in state.items()},
                      {lane: st.time_to_change_s for lane, st in state.items()}, [], sorted(self._flagged))


def controller_for(city_map, intersection_id: str, params: ReservationParams | None = None,
                   clearance_speed_mps: float = 0.0, known_vehicles=()):
    """The controller the map's ``control`` of the intersection selects: a
    :class:`SignalControllerStep` (``signal``) or a :class:`ReservationStep` (``reservation``)."""
    check_intersection(city_map, intersection_id)
    params = params or ReservationParams()
    control = city_map.intersections[intersection_id].control
    if control == SIGNAL:
        return SignalControllerStep.from_map(city_map, intersection_id, clearance_speed_mps, params.vehicle_length_m,
                                             params.unsafe_horizon_s)
    if control != RESERVATION:
        raise ValueError(f"map {city_map.name!r}: intersection {intersection_id!r} has control {control!r}, "
                         f"not one of {CONTROL_MODES}")
    return ReservationStep(ReservationManager(city_map, intersection_id, params, known_vehicles))


# ------------------------------------------------------------------------------------------------
# both, in one process (batch SIL)
# ------------------------------------------------------------------------------------------------
class IntersectionStep:
    """One whole intersection computer for the batch SIL: the nodes' steps wired as ROS wires them.

    ``reservations``: the controller (:class:`ReservationStep` or :class:`SignalControllerStep`,
    see :func:`controller_for`), or None. ``flags_to_reservations`` False: estimates do not reach
    the controller (the batch's ``warnings=False``: the detector only observes).
    """

    def __init__(self, detector: DetectorStep | None, reservations: ReservationStep | SignalControllerStep | None,
                 flags_to_reservations: bool = True):
        self.detector = detector
        self.reservations = reservations
        self.flags_to_reservations = bool(flags_to_reservations)

    def step(self, now: float, poses) -> DetectorOutput | None:
        """Feed the mocap poses received since the last call; tick (and pass the flags on) when a
        new 2 Hz sample exists. None when no tick ran."""
        if self.detector is None:
            return None
        new = False
        for pose in poses:
            new |= self.detector.add_pose(pose, now).new_sample
        if not new:
            return None
        out = self.detector.tick(now)
        if self.reservations is not None and self.flags_to_reservations:
            for e in out.estimates:
                vid = e.vehicle_id
                out.revoked += [(r, vid) for r in self.reservations.on_estimate(
                    vid, vid in out.flagged, out.poses.get(vid), now).revoked]
        return out
