"""The intersection computer's step, shared by its two ROS nodes and the batch SIL.

new mocap samples -> windows -> estimates -> flags -> warnings -> reservations:

* :class:`DetectorStep` (``nodes/failure_detector``): :meth:`DetectorStep.add_pose` validates one
  mocap pose (watched vehicle, frame, finite values, unit quaternion, stamp not in the future nor
  too old against the clock) and feeds the vehicle's window; :meth:`DetectorStep.tick` runs one
  batched inference and returns estimates, hysteretic flags and warnings;
  :meth:`DetectorStep.status` is the detector's heartbeat content.
* :class:`ReservationStep` (``nodes/reservation_manager``): requests, releases, the flag/clear
  handling of each estimate and the signal state.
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
from minicity_common.geometry import quaternion_from_yaw, yaw_from_quaternion
from minicity_common.params import load_params_yaml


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
    estimates_topic: str = "/intersection/failure_estimates"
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

    map: str = "minicity"
    intersection_id: str = "I0"
    signal_rate: float = 2.0

    def validate(self, source: str = "reservation parameters") -> None:
        super().validate(source)
        for name in ("map", "intersection_id"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ValueError(f"{source}: {name}={getattr(self, name)!r} must be a non-empty string")
        _require_positive(source, "signal_rate", self.signal_rate)

    @property
    def reservation_params(self) -> ReservationParams:
        return _library_part(self, ReservationParams)


RESERVATION_NODE_KEYS = _node_only_keys(ReservationNodeParams, ReservationParams)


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
    """The detector's heartbeat: ready iff every vehicle currently seen has a full window."""

    ready: bool
    watched: tuple
    current: tuple          # vehicles with a pose within stale_s of now
    windowed: tuple         # of those, the ones with a full window
    dropped: dict           # vehicle -> {reason: count}


class DetectorStep:
    """The failure detector node's step: validated poses in, estimates/flags/warnings out."""

    def __init__(self, online: OnlineDetector, vehicles, frame_id: str = "world", quaternion_tolerance: float = 0.01):
        self.online = online
        self.vehicles = tuple(str(v) for v in vehicles)
        if not self.vehicles:
            raise ValueError("DetectorStep: give the list of vehicles to watch (the session's cars)")
        self.frame_id = str(frame_id)
        self.quaternion_tolerance = float(quaternion_tolerance)
        self._samples: dict[str, int] = {}
        self.ignored: dict[str, int] = {}     # poses of vehicles outside the list, by vehicle

    @classmethod
    def from_params(cls, detector, params: OnlineDetectorParams, vehicles, city_map=None) -> "DetectorStep":
        return cls(OnlineDetector.from_params(detector, params, city_map), vehicles, params.frame_id,
                   params.quaternion_tolerance)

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
        yaw = float(yaw_from_quaternion(pose.qx, pose.qy, pose.qz, pose.qw))
        before = self.online.track(vid).buffer.dropped.copy()
        if not self.online.push(vid, pose.stamp, pose.x, pose.y, yaw, now=now):
            grown = self.online.track(vid).buffer.dropped - before
            return PoseVerdict(False, reason=next(iter(grown), "dropped"))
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
            if track.last_t is not None and now - track.last_t <= stale:
                current.append(vid)
                if track.buffer.ready:
                    windowed.append(vid)
        dropped = {vid: dict(s["dropped"]) for vid, s in self.online.stats().items() if s["dropped"]}
        return DetectorStatus(len(windowed) == len(current), self.vehicles, tuple(current), tuple(windowed), dropped)


# ------------------------------------------------------------------------------------------------
# the reservation part
# ------------------------------------------------------------------------------------------------
@dataclass
class EstimateOutcome:
    revoked: list              # reservations revoked because the vehicle is flagged
    cleared: bool = False      # the vehicle's flag was lifted


@dataclass
class Signal:
    states: dict               # lane id -> reservations.SignalState
    holders: list
    flagged: list


class ReservationStep:
    """The reservation manager node's step: requests, releases, estimates, signal state."""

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
        return Signal(m.signal_state(now), sorted({r.vehicle_id for r in m.reservations.values()}), sorted(m.unsafe))


# ------------------------------------------------------------------------------------------------
# both, in one process (batch SIL)
# ------------------------------------------------------------------------------------------------
class IntersectionStep:
    """The whole intersection computer for the batch SIL: the nodes' steps wired as ROS wires them.

    ``flags_to_reservations`` False: estimates do not reach the reservation manager (the batch's
    ``warnings=False``: the detector only observes).
    """

    def __init__(self, detector: DetectorStep | None, reservations: ReservationStep | None,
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
