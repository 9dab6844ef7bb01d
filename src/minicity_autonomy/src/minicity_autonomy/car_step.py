"""The car's step: what ``nodes/autonomy`` does each tick, as pure library code (no ROS).

Called by the autonomy node (messages converted to plain values) and by the batch SIL
(:mod:`minicity_experiments.driver`), fed the same inputs:

* ``on_pose(stamp, x, y, yaw)``: every mocap body pose as it arrives (noise, dropouts, latency
  and all) -> :class:`minicity_autonomy.localization.MocapLocalization`;
* ``on_perceived(stamp, cars)``: each report of the car's own obstacle sensor (base_link at its
  stamp) -> :class:`minicity_autonomy.perceived.PerceivedCars` (placed with the pose at its
  stamp, motion-compensated to the planning time, too old = stop);
* ``on_lanes(detection)``: the lane detection; ``on_warning(t, active, intersection_id)``:
  intersection warnings; ``client.on_signal`` / ``client.on_heartbeat``: each intersection
  computer's signal_state (light, control mode) and detector_status;
* ``configure(failure)``: the car's failure status (an ActiveFailure, or None = nominal);
* ``step(now, reserve)``: intersection client of the intersection the route approaches
  (reservation request -> ``reserve`` -> reply, release; the fresh light of the car's approach)
  -> planner -> controller, or the synthetic reckless driver of failure injection ->
  :class:`CarOutput` (raw command, safety stop, plan and status, request and release).

Downstream the pieces are the same in both: the noisy driver
(:class:`failure_injection.noisy_driver.NoisyDriver`) wraps the raw command, then the mux
(:class:`minicity_autonomy.mux.CommandMux`) arbitrates it with the safety stop.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from minicity_autonomy.controller import Controller, ControllerParams, load_controller_params
from minicity_autonomy.intersection_client import ClientParams, IntersectionClient
from minicity_autonomy.limits import Limits, load_limits
from minicity_autonomy.localization import MocapLocalization
from minicity_autonomy.package_paths import CONFIG_DIR
from minicity_autonomy.perceived import PerceivedCars
from minicity_autonomy.planner import Planner, PlannerParams, PlanOutput, load_planner_params
from minicity_common.params import ParameterError, load_params_yaml, require_finite

AUTONOMY_CONFIG = CONFIG_DIR / "autonomy.yaml"
DRIVING = "driving"


@dataclass
class LocalizationParams:
    body_offset_x: float = 0.165   # m, mocap rigid-body origin ahead of base_link (rear axle)
    speed_window: float = 0.1      # s, speed from the pose this long ago
    max_plausible_speed_mps: float = 3.0   # m/s, a pose implying more is a mocap outlier (dropped)

    def validate(self, origin: str):
        require_finite(origin, body_offset_x=self.body_offset_x, speed_window=self.speed_window,
                       max_plausible_speed_mps=self.max_plausible_speed_mps)
        if not self.speed_window > 0:
            raise ParameterError(f"{origin}: 'speed_window' must be > 0 s, got {self.speed_window!r}")
        if not self.max_plausible_speed_mps > 0:
            raise ParameterError(f"{origin}: 'max_plausible_speed_mps' must be > 0 m/s, "
                                 f"got {self.max_plausible_speed_mps!r}")
        self.body_offset_x, self.speed_window = float(self.body_offset_x), float(self.speed_window)
        self.max_plausible_speed_mps = float(self.max_plausible_speed_mps)


@dataclass
class AutonomyParams:
    """The autonomy node's parameters: config/autonomy.yaml, with planner.yaml, controller.yaml and
    limits.yaml loaded under ``planner``, ``controller`` and ``limits``."""

    rate: float = 20.0
    map: str = "city"
    seed: int = 0
    synthetic_manual_driver: bool = True
    allow_failure_injection: bool = True
    failure_manager: str = "failure_manager"
    localization: LocalizationParams = field(default_factory=LocalizationParams)
    intersection: ClientParams = field(default_factory=ClientParams)
    planner: PlannerParams = field(default_factory=PlannerParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    limits: Limits = field(default_factory=Limits)

    def validate(self, origin: str):
        require_finite(origin, rate=self.rate)
        if not self.rate > 0:
            raise ParameterError(f"{origin}: 'rate' must be > 0 Hz, got {self.rate!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ParameterError(f"{origin}: 'seed' must be an integer, got {self.seed!r}")
        for name in ("synthetic_manual_driver", "allow_failure_injection"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{origin}: '{name}' must be true or false, got {getattr(self, name)!r}")
        for name in ("map", "failure_manager"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ParameterError(f"{origin}: '{name}' must be a non-empty string, got {getattr(self, name)!r}")
        self.rate = float(self.rate)


def load_autonomy_params(path=None, planner_path=None, controller_path=None, limits_path=None) -> AutonomyParams:
    """The autonomy node's parameters from its yaml files, as car.launch loads them."""
    params = load_params_yaml(AutonomyParams, path if path is not None else AUTONOMY_CONFIG, "autonomy")
    return replace(params, planner=load_planner_params(planner_path), controller=load_controller_params(controller_path),
                   limits=load_limits(limits_path))


@dataclass
class CarOutput:
    steering_angle: float          # rad, raw command (autonomy/cmd_raw: before the noisy driver and mux)
    speed: float                   # m/s
    safety_stop: bool              # safety/stop to the mux: warned and not in the box
    plan: PlanOutput
    status: str                    # plan/status: the stop reason or "driving"
    request: object = None         # the reservation Request sent this tick (its intersection_id: to whom), or None
    release: int = None            # reservation id released this tick, or None
    release_intersection: str = None   # the intersection that granted the released reservation
    intersection_id: str = None    # the intersection the car talks to (its route's next box), or None
    light: object = None           # the ApproachLight given to the planner, or None


class CarStep:
    """One car's localization, perception, intersection client, planner and controller."""

    def __init__(self, city_map, params: AutonomyParams = None, rng=None, route=None):
        self.map = city_map
        self.params = params or load_autonomy_params()
        self.rng = rng if rng is not None else np.random.default_rng(self.params.seed)
        self._reset_sensing()
        self.client = IntersectionClient(self.params.intersection)
        self.lanes = None
        self.plan = None
        self.failure = None
        self.planner = Planner(city_map, self.params.planner, self.rng, route=route)
        self.configure(None)

    # ---- configuration ------------------------------------------------------------------------
    def configure(self, failure):
        """Apply a failure status (:class:`failure_injection.injection.ActiveFailure`; None =
        nominal): planner flags and speed, controller gains, the synthetic reckless driver of the
        manual mode (only with ``synthetic_manual_driver``; on a real car a person drives through
        the mux's teleop input). The route and the mission are kept."""
        base_planner, base_controller = self.params.planner, self.params.controller
        planner_kw, controller_kw, reckless = {}, {}, None
        if failure is not None:
            planner_kw = {"collision_avoidance": failure.collision_avoidance,
                          "ignore_traffic_rules": failure.ignore_traffic_rules}
            if failure.desired_speed is not None:
                planner_kw["desired_speed"] = float(failure.desired_speed)
            controller_kw = failure.controller_overrides()
            if self.params.synthetic_manual_driver:
                reckless = failure.make_reckless_driver(self.rng, base_controller.wheelbase,
                                                        self.params.limits.max_steering_angle)
        planner = Planner(self.map, replace(base_planner, **planner_kw), self.rng, route=self.planner.route,
                          mission=self.planner.mission)
        controller = Controller(replace(base_controller, **controller_kw), self.params.limits)
        self.planner, self.controller, self.reckless, self.failure = planner, controller, reckless, failure

    def relocalize(self):
        """Forget where the car was (it was carried elsewhere): poses, perception and route."""
        self._reset_sensing()
        self.planner.route = []

    def _reset_sensing(self):
        loc = self.params.localization
        self.localization = MocapLocalization(loc.body_offset_x, loc.speed_window,
                                              self.params.planner.localization_timeout,
                                              max_plausible_speed_mps=loc.max_plausible_speed_mps)
        self.perceived = PerceivedCars()

    # ---- inputs -------------------------------------------------------------------------------
    def on_pose(self, stamp: float, x: float, y: float, yaw: float) -> bool:
        """One mocap body pose; False if rejected (non-finite, out of order)."""
        return self.localization.update(stamp, x, y, yaw)

    def on_perceived(self, stamp: float, cars) -> bool:
        """One obstacle-sensor report: cars [M, 2-3] (x, y[, yaw]) in base_link at ``stamp``; False if
        it could not be placed (no pose at its stamp, out of order, non-finite)."""
        return self.perceived.update(stamp, cars, self.localization.pose_at(stamp))

    def on_lanes(self, detection):
        self.lanes = detection

    def on_warning(self, t: float, active: bool, intersection_id: str = None):
        self.client.on_warning(t, active, intersection_id)

    # ---- one tick -----------------------------------------------------------------------------
    def next_intersection(self):
        """(intersection id, approach lane id) of the box the last plan's route approaches next;
        (the box's id, None) while the car is in a box; (None, None) with no box on the route ahead."""
        plan = self.plan
        if plan is None:
            return None, None
        if plan.intersection_id is not None:
            return plan.intersection_id, None
        for k, lane_id in enumerate(plan.route):
            lane = self.map.lanes[lane_id]
            if lane.kind == "turn" and lane.intersection_id is not None:
                return lane.intersection_id, plan.route[k - 1] if k > 0 else None
        return None, None

    def _talk_to_intersection(self, now: float, reserve):
        """The intersection client's tick with the intersection the route approaches: (request sent,
        (released id, to which intersection), that intersection, the light of the approach)."""
        client = self.client
        iid, approach = self.next_intersection()
        request = client.step(now, self.plan, self.planner.params.desired_speed, iid, approach)
        release = (client.to_release, client.to_release_intersection)
        client.to_release = client.to_release_intersection = None
        if request is not None:
            reply = reserve(request) if reserve is not None else None
            if reply is None:
                client.on_unavailable(request.intersection_id)
            else:
                client.on_reply(request, *reply)
        return request, release, iid, client.light(now, approach, iid)

    def step(self, now: float, reserve=None) -> CarOutput:
        """Plan and control at ``now`` (s). ``reserve(request)`` -> (granted, reservation_id,
        valid_until s) or None when no intersection manager answers (all-way stop);
        ``request.intersection_id`` names the intersection to ask."""
        request, (release, released_by), iid, light = self._talk_to_intersection(now, reserve)
        pose = self.localization.pose(now)
        speed_now = self.localization.speed
        perceived = self.perceived
        plan = self.planner.plan(now, pose, self.lanes, perceived.in_base_link(pose), self.client.permission(now),
                                 pose_stamp=self.localization.stamp, measured_speed=speed_now,
                                 perception_stamp=perceived.stamp if perceived.stamp is not None else -math.inf,
                                 light=light)
        self.plan = plan
        safety_stop = self.client.safety_stop(now, plan, self.planner.params.ignore_traffic_rules)
        if plan.path is None:
            self.controller.speed_command(now, 0.0, speed_now)
            steer, speed = 0.0, 0.0
        elif self.reckless is not None:
            steer, speed = self.reckless.step(now, pose, plan.path)
        else:
            desired = 0.0 if safety_stop else plan.desired_speed   # no PI windup while the mux holds the car
            out = self.controller.step(now, pose, plan.path, desired, speed_now)
            steer, speed = out.steering_angle, out.speed
        return CarOutput(steer, speed, safety_stop, plan, plan.stop_reason or DRIVING, request, release, released_by,
                         iid, light)
