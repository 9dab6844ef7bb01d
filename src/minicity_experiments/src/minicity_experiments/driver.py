"""The cars of the batch SIL: the same pieces as the car's nodes, composed in the same order.

Per car (as ``nodes/autonomy`` -> ``nodes/noisy_driver`` -> ``nodes/command_mux``):
:class:`minicity_autonomy.car_step.CarStep` (mocap localization -> perceived cars with their
stamps -> intersection client -> planner -> controller, or the synthetic reckless driver of the
manual mode) -> :class:`failure_injection.noisy_driver.NoisyDriver` (periodic control failure) ->
:class:`minicity_autonomy.mux.CommandMux` (safety stop, watchdog, clamp, rate limits).

* :class:`AutonomyDriver` - one car. Feed it what the nodes get (``car.on_pose`` with mocap poses,
  ``car.on_perceived`` with stamped reports), then ``step(t, lane_detection, reserve, release)``.
* :class:`FleetDriver` - N AutonomyDrivers as a ``World.add_driver`` callback. It never hands the
  ground truth to a car: each car localizes from motion-capture poses (:mod:`minicity_sim.mocap`,
  noise and dropouts, stamped with the world time as the sim node publishes them; the caller's
  ``Mocap`` through :meth:`FleetDriver.on_mocap`, or its own) and sees other cars through stamped
  reports of :func:`minicity_sim.perception.perceived_cars` at the sim node's perception rate and
  range (config/sim.yaml). Lane detections come from the world's camera + detector or lane
  observation model when supplied, else the HD-map lane-line stand-in
  (:func:`minicity_autonomy.planner.map_lane_lines`, with the lane-offset hook); these sensor
  models look at the true pose, as a camera does.

Failure profiles come from ``failure_injection.profiles``; a profile's drawn parameters become an
:class:`failure_injection.injection.ActiveFailure`, the object the nodes build from the
``failure_status`` message. Switching the mode at runtime (:meth:`AutonomyDriver.set_profile`)
reconfigures the car step.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from minicity_autonomy.car_step import AutonomyParams, CarOutput, CarStep, load_autonomy_params
from minicity_autonomy.controller import ControllerParams
from minicity_autonomy.limits import Limits
from minicity_autonomy.mux import SAFETY_STOP, CommandMux, MuxParams, load_mux_params
from minicity_autonomy.planner import PlannerParams, PlanOutput, map_lane_lines
from minicity_sim.sil import PerceptionParams, SilWorld, attach_sensors


@dataclass
class DriverOutput:
    steering_angle: float  # rad, what goes to the car (after failure wrapper, mux and clamp)
    speed: float  # m/s
    source: str  # mux source selected ("autonomy", "safety", "watchdog", ...)
    plan: PlanOutput
    controller_steering: float = 0.0  # rad, the car step's raw command before the failure wrapper
    controller_speed: float = 0.0  # m/s
    car: CarOutput = None


def _load_profile(profile):
    from failure_injection.profiles import Profile, load_profile

    if profile is None:
        return None
    return profile if isinstance(profile, Profile) else load_profile(profile)


class AutonomyDriver:
    """The car step + noisy driver + mux of one car.

    Args:
        city_map: minicity_common.map.CityMap.
        profile: failure profile name/path/Profile (None: nominal library defaults, no draw).
        rng: numpy Generator; parameters, routes and noise are all drawn from it (seeded runs).
        autonomy_params: the autonomy node's parameters (default: its yaml files); ``planner_params``
            / ``controller_params`` / ``limits`` replace sections of it; ``mux_params``: the mux's
            (default mux.yaml + limits). Profile draws override individual fields.
        route: optional scripted list of lane ids to start with.
        lane_source: "map_lines" (the FleetDriver's SIL stand-in for the camera when no detection
            callable is given) or "none" (map only).
        severity: the failure severity of the draw (None: the profile's own range; a number in [0, 1]
            or (low, high)); see :func:`failure_injection.profiles.draw_parameters`.
    """

    def __init__(self, city_map, profile=None, rng=None, planner_params: PlannerParams = None,
                 controller_params: ControllerParams = None, limits: Limits = None, mux_params: MuxParams = None,
                 route=None, lane_source: str = "map_lines", parameters: dict = None,
                 autonomy_params: AutonomyParams = None, severity=None):
        if lane_source not in ("map_lines", "none"):
            raise ValueError(f"AutonomyDriver: lane_source must be 'map_lines' or 'none', got {lane_source!r}")
        self.map = city_map
        self.rng = rng if rng is not None else np.random.default_rng()
        params = autonomy_params or load_autonomy_params()
        sections = {k: v for k, v in (("planner", planner_params), ("controller", controller_params),
                                      ("limits", limits)) if v is not None}
        params = replace(params, **sections) if sections else params
        self.limits = params.limits
        mux_params = mux_params or load_mux_params()
        self.mux = CommandMux(mux_params, limits or mux_params.limits)
        self.lane_source = lane_source
        self.car = CarStep(city_map, params, self.rng, route=route)
        self.set_profile(profile, parameters=parameters, severity=severity)

    # the car step's parts, for scenarios and evaluations
    @property
    def planner(self):
        return self.car.planner

    @property
    def controller(self):
        return self.car.controller

    @property
    def reckless(self):
        return self.car.reckless

    # ---- configuration ----------------------------------------------------------------------
    def set_profile(self, profile, parameters: dict = None, severity=None):
        """(Re)configure for a failure profile; draws its parameters (at ``severity``: None = the
        profile's range, a number in [0, 1] or (low, high)) unless ``parameters`` is given."""
        from failure_injection.injection import ActiveFailure
        from failure_injection.profiles import draw_parameters

        self.profile = _load_profile(profile)
        if parameters is not None:
            drawn = dict(parameters)
        elif self.profile is not None:
            drawn = draw_parameters(self.profile, self.rng, severity)
        else:
            drawn = {}
        self.parameters = drawn
        self.mode = self.profile.mode if self.profile is not None else "nominal"
        failure = ActiveFailure("", self.mode, self.profile.name if self.profile is not None else "", drawn)
        self.car.configure(failure)
        self.noise = failure.make_noisy_driver(self.rng)
        self.lane_offset = failure.lane_offset_m

    def status(self) -> dict:
        """Ground truth for the FailureStatus message: mode, unsafe, profile, param names/values."""
        from failure_injection.modes import is_unsafe
        from failure_injection.profiles import flat_parameters

        names, values = flat_parameters(self.parameters)
        return {"mode": self.mode, "unsafe": is_unsafe(self.mode),
                "profile": self.profile.name if self.profile is not None else "", "param_names": names,
                "param_values": values}

    # ---- sensor model ------------------------------------------------------------------------
    def simulated_detection(self, pose) -> dict:
        """HD-map lane lines in base_link as the camera at ``pose`` (the true pose) would see them,
        with the lane-offset hook, along the car's route."""
        planner = self.car.planner
        x, y, yaw = (float(v) for v in pose[:3])
        s, _ = planner._localize(x, y, yaw)
        pts, st, box = planner._route_polyline()
        # the window of the (increasing) route stations is contiguous: slice it
        a = int(st.searchsorted(s - 0.1, side="left"))     # first station >= s - 0.1
        b = int(st.searchsorted(s + 1.5, side="right"))    # first station > s + 1.5
        if b - a < 2:
            return {}
        return map_lane_lines(pts[a:b], (x, y, yaw), self.map.lane_width, self.lane_offset,
                              skip_mask=box[a:b], normals=planner.route_normals().window(a, b))

    # ---- one control tick --------------------------------------------------------------------
    def step(self, t: float, lane_detection=None, reserve=None, release=None) -> DriverOutput:
        """The car step, the noisy driver and the mux at time ``t`` (s), in the nodes' order.

        ``lane_detection``: a new detection (None: keep the last, as the node does); ``reserve``:
        see :meth:`CarStep.step`; ``release(reservation_id)`` is called when the car frees its
        reservation (the node publishes ``/intersection/release``)."""
        if lane_detection is not None:
            self.car.on_lanes(lane_detection)
        out = self.car.step(t, reserve)
        if out.release is not None and release is not None:
            release(out.release)
        steer, speed = out.steering_angle, out.speed
        if self.noise is not None:
            steer, speed = self.noise.apply(t, steer, speed)
        self.mux.request_stop(t, out.safety_stop, SAFETY_STOP)
        self.mux.update("autonomy", t, steer, speed)
        source, steer, speed = self.mux.select(t)
        return DriverOutput(steer, speed, source, out.plan, out.steering_angle, out.speed, out)


class FleetDriver:
    """Drives every car of a World: ``world.add_driver(FleetDriver(world, profiles, seed), period_s)``.

    ``profiles``: one profile (name/path/Profile/None) for all cars or a list, one per car.
    ``detections``: optional callable ``(world, i) -> detection or None`` (camera + detector).
    ``reserve``: optional callable ``(i, t, request) -> (granted, id, valid_until) | None`` (the
    intersection manager's service; None -> no manager, all-way stop); ``release``: optional
    ``(i, t, reservation_id)``. ``mocap``: None = the fleet samples its own motion capture every
    world step (mocap.yaml, seeded from ``seed``); "external" = the caller polls its Mocap and
    passes each sample to :meth:`on_mocap`. ``outputs`` holds the last DriverOutput per car.
    ``driver_kw`` go to every :class:`AutonomyDriver` (e.g. ``severity=(0.1, 0.3)``). ``sensors``:
    the session's :class:`minicity_sim.sil.SilWorld`, whose obstacle sensor reports the cars get
    (default: the fleet's own around ``world``, with ``perception``).

    Building it registers a per-step sensing hook on the world (own mocap, perception reports);
    register the fleet itself afterwards so the cars sense before they plan.
    """

    def __init__(self, world, profiles=None, seed: int = 0, detections=None, reserve=None, release=None,
                 mocap=None, perception: PerceptionParams = None, sensors: SilWorld = None, **driver_kw):
        n = world.n
        if not isinstance(profiles, (list, tuple)):
            profiles = [profiles] * n
        if len(profiles) != n:
            raise ValueError(f"FleetDriver: {len(profiles)} profiles for {n} cars")
        if mocap not in (None, "external"):
            raise ValueError(f"FleetDriver: mocap must be None (own) or 'external', got {mocap!r}")
        seeds = np.random.SeedSequence(seed).spawn(n + 1)
        self.drivers = [AutonomyDriver(world.map, p, np.random.default_rng(s), **driver_kw)
                        for p, s in zip(profiles, seeds[:n])]
        self.detections = detections
        self.reserve = reserve
        self.release = release
        self.outputs = [None] * n
        if sensors is None:
            sensors = attach_sensors(world, np.random.default_rng(seeds[n]) if mocap is None else None,
                                     perception=perception)
        self.sensors = sensors
        self.perception = sensors.perception
        self._own_mocap = mocap is None
        world.add_driver(self._sense)

    # ---- what the cars' sensors deliver --------------------------------------------------------
    def on_mocap(self, t: float, visible, body_poses):
        """One delivered motion-capture frame: every visible car gets its (noisy) body pose stamped
        ``t``, the frame's capture stamp (``MocapSample.stamp``)."""
        rows = np.asarray(body_poses, float).tolist()    # Python floats: the same values, cheaper arithmetic
        drivers = self.drivers
        for j in np.asarray(visible).nonzero()[0].tolist():
            x, y, yaw = rows[j]
            drivers[j].car.on_pose(t, x, y, yaw)

    def _sense(self, world):
        if self._own_mocap:
            for sample in self.sensors.mocap.poll(world.t, world.poses):
                self.on_mocap(sample.stamp, sample.visible, sample.poses)
        seen = self.sensors.perceive()
        if seen is not None:
            t = world.t
            for drv, cars in zip(self.drivers, seen):
                drv.car.on_perceived(t, cars)
        return None

    # ---- one control tick ----------------------------------------------------------------------
    def __call__(self, world):
        t = world.t
        truth = world.state
        steer = np.zeros(world.n)
        speed = np.zeros(world.n)
        for i, drv in enumerate(self.drivers):
            if self.detections is not None:
                det = self.detections(world, i)
            elif drv.lane_source == "map_lines":
                det = drv.simulated_detection(truth[i, :3])
            else:
                det = None
            reserve = (lambda request, i=i: self.reserve(i, t, request)) if self.reserve is not None else None
            release = (lambda rid, i=i: self.release(i, t, rid)) if self.release is not None else None
            out = drv.step(t, det, reserve, release)
            self.outputs[i] = out
            steer[i], speed[i] = out.steering_angle, out.speed
        return steer, speed
