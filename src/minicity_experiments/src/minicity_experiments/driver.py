"""One car's onboard decision/control chain, and a batch driver for the SIL World.

Chain (same functions the ROS nodes call): planner -> controller -> failure wrapper (noisy driver
for ``periodic``; the synthetic reckless driver replaces the controller for ``manual``) -> mux
(autonomy input, safety stop requests, watchdog, final clamp).

* :class:`AutonomyDriver` - one car. ``step(t, pose, ...)`` -> :class:`DriverOutput`.
* :class:`FleetDriver` - N AutonomyDrivers as a ``World.add_driver`` callback: reads the world's
  poses and speeds, gives each car only what its own sensors see (``minicity_sim.perception``) and
  a lane detection (the world's camera + detector when supplied, else the HD-map lane-line
  stand-in :func:`minicity_autonomy.planner.map_lane_lines` with the lane-offset hook).

Failure profiles come from ``failure_injection.profiles``; a profile's drawn parameters configure
the planner (desired speed, traffic rules, collision avoidance), controller gains, noise and the
lane-offset hook. Switching the mode at runtime (:meth:`AutonomyDriver.set_profile`) rebuilds them.
"""
import math
from dataclasses import dataclass, replace

import numpy as np

from minicity_autonomy.controller import Controller, ControllerParams, load_controller_params
from minicity_autonomy.limits import Limits, load_limits
from minicity_autonomy.mux import CommandMux, MuxParams, load_mux_params
from minicity_autonomy.planner import Planner, PlannerParams, PlanOutput, load_planner_params, map_lane_lines



@dataclass
class DriverOutput:
    steering_angle: float  # rad, what goes to the car (after failure wrapper, mux and clamp)
    speed: float  # m/s
    source: str  # mux source selected ("autonomy", "safety", "watchdog", ...)
    plan: PlanOutput
    controller_steering: float = 0.0  # rad, controller output before the failure wrapper
    controller_speed: float = 0.0  # m/s


def _load_profile(profile):
    from failure_injection.profiles import Profile, load_profile

    if profile is None:
        return None
    return profile if isinstance(profile, Profile) else load_profile(profile)


class AutonomyDriver:
    """Planner + controller (+ failure injection) + mux for one car.

    Args:
        city_map: minicity_common.map.CityMap.
        profile: failure profile name/path/Profile (None: nominal library defaults, no draw).
        rng: numpy Generator; parameters, routes and noise are all drawn from it (seeded runs).
        planner_params / controller_params / limits / mux_params: base parameters (default: the
            package yaml files); profile draws override individual fields.
        route: optional scripted list of lane ids to start with.
        lane_source: "map_lines" (SIL stand-in for the camera when no detection is passed to
            :meth:`step`) or "none" (map only).
    """

    def __init__(self, city_map, profile=None, rng=None, planner_params: PlannerParams = None,
                 controller_params: ControllerParams = None, limits: Limits = None, mux_params: MuxParams = None,
                 route=None, lane_source: str = "map_lines", parameters: dict = None):
        if lane_source not in ("map_lines", "none"):
            raise ValueError(f"AutonomyDriver: lane_source must be 'map_lines' or 'none', got {lane_source!r}")
        self.map = city_map
        self.rng = rng if rng is not None else np.random.default_rng()
        self.base_planner_params = planner_params or load_planner_params()
        self.base_controller_params = controller_params or load_controller_params()
        self.limits = limits or load_limits()
        self.mux = CommandMux(mux_params or load_mux_params(), self.limits)
        self.lane_source = lane_source
        self._initial_route = route
        self.set_profile(profile, parameters=parameters)

    # ---- configuration ----------------------------------------------------------------------
    def set_profile(self, profile, parameters: dict = None):
        """(Re)configure for a failure profile; draws its parameters unless ``parameters`` is given.

        The drawn parameters become a :class:`failure_injection.injection.ActiveFailure`, the same
        object the car's nodes build from the ``failure_status`` message.
        """
        from failure_injection.injection import ActiveFailure
        from failure_injection.profiles import draw_parameters

        self.profile = _load_profile(profile)
        if parameters is not None:
            drawn = dict(parameters)
        elif self.profile is not None:
            drawn = draw_parameters(self.profile, self.rng)
        else:
            drawn = {}
        self.parameters = drawn
        self.mode = self.profile.mode if self.profile is not None else "nominal"
        failure = ActiveFailure("", self.mode, self.profile.name if self.profile is not None else "", drawn)
        planner_kw = {"collision_avoidance": failure.collision_avoidance,
                      "ignore_traffic_rules": failure.ignore_traffic_rules}
        if failure.desired_speed is not None:
            planner_kw["desired_speed"] = float(failure.desired_speed)
        old_route = getattr(getattr(self, "planner", None), "route", None)
        self.planner = Planner(self.map, replace(self.base_planner_params, **planner_kw), self.rng,
                               route=old_route or self._initial_route)
        self.controller = Controller(replace(self.base_controller_params, **failure.controller_overrides()),
                                     self.limits)
        self.noise = failure.make_noisy_driver(self.rng)
        self.reckless = failure.make_reckless_driver(self.rng, self.base_controller_params.wheelbase,
                                                     self.limits.max_steering_angle)
        self.lane_offset = failure.lane_offset_m

    def status(self) -> dict:
        """Ground truth for the FailureStatus message: mode, unsafe, profile, param names/values."""
        from failure_injection.modes import is_unsafe
        from failure_injection.profiles import flat_parameters

        names, values = flat_parameters(self.parameters)
        return {"mode": self.mode, "unsafe": is_unsafe(self.mode),
                "profile": self.profile.name if self.profile is not None else "", "param_names": names,
                "param_values": values}

    # ---- one control tick --------------------------------------------------------------------
    def simulated_detection(self, pose) -> dict:
        """HD-map lane lines in base_link as the camera would see them, with the lane-offset hook."""
        x, y, yaw = (float(v) for v in pose[:3])
        s, _ = self.planner._localize(x, y, yaw)
        pts, st, box = self.planner._route_polyline()
        # the window of the (increasing) route stations is contiguous: slice it
        a = int(np.searchsorted(st, s - 0.1, side="left"))     # first station >= s - 0.1
        b = int(np.searchsorted(st, s + 1.5, side="right"))    # first station > s + 1.5
        if b - a < 2:
            return {}
        return map_lane_lines(pts[a:b], (x, y, yaw), self.map.lane_width, self.lane_offset,
                              skip_mask=box[a:b], normals=self.planner.route_normals().window(a, b))

    def step(self, t: float, pose, measured_speed: float = None, lane_detection=None, perceived_cars=(),
             intersection_permission=None, pose_stamp: float = None) -> DriverOutput:
        """Plan, control, inject the failure and arbitrate for time ``t`` (s); see Planner.plan."""
        pose_ok = pose is not None and all(math.isfinite(float(v)) for v in pose[:3])
        if lane_detection is None and self.lane_source == "map_lines" and pose_ok:
            lane_detection = self.simulated_detection(pose)
        plan = self.planner.plan(t, pose, lane_detection, perceived_cars, intersection_permission,
                                 pose_stamp=pose_stamp, measured_speed=measured_speed)
        if plan.path is None:
            self.controller.speed_command(t, 0.0, measured_speed)
            cmd_steer, cmd_speed = 0.0, 0.0
        elif self.reckless is not None:
            cmd_steer, cmd_speed = self.reckless.step(t, pose, plan.path)
        else:
            # while the mux holds the car for safety the set-point is zero too, so the speed PI does
            # not wind up and lurch the car forward when the hold is released
            desired = 0.0 if self.mux.stop_requested else plan.desired_speed
            out = self.controller.step(t, pose, plan.path, desired, measured_speed)
            cmd_steer, cmd_speed = out.steering_angle, out.speed
        steer, speed = cmd_steer, cmd_speed
        if self.noise is not None and plan.path is not None:
            steer, speed = self.noise.apply(t, steer, speed)
        self.mux.update("autonomy", t, steer, speed)
        source, steer, speed = self.mux.select(t)
        return DriverOutput(steer, speed, source, plan, cmd_steer, cmd_speed)


class FleetDriver:
    """Drives every car of a World: ``world.add_driver(FleetDriver(world, profiles, seed), period_s)``.

    ``profiles``: one profile (name/path/Profile/None) for all cars or a list, one per car.
    ``detections``: optional callable ``(world, i) -> detection or None`` (camera + detector);
    ``permissions``: optional callable ``(world, i, driver) -> True/False/None`` (intersection
    manager); None -> all-way stop. Safety stops (intersection warnings) go through
    ``driver.mux.request_stop``. ``outputs`` holds the last DriverOutput per car.
    """

    def __init__(self, world, profiles=None, seed: int = 0, detections=None, permissions=None, **driver_kw):
        n = world.n
        if not isinstance(profiles, (list, tuple)):
            profiles = [profiles] * n
        if len(profiles) != n:
            raise ValueError(f"FleetDriver: {len(profiles)} profiles for {n} cars")
        seeds = np.random.SeedSequence(seed).spawn(n)
        self.drivers = [AutonomyDriver(world.map, p, np.random.default_rng(s), **driver_kw)
                        for p, s in zip(profiles, seeds)]
        self.detections = detections
        self.permissions = permissions
        self.outputs = [None] * n
        params = self.drivers[0].planner.params
        self.sensor_range, self.sensor_fov = params.sensor_range, params.sensor_fov

    def __call__(self, world):
        from minicity_sim.perception import perceived_cars

        state = world.state
        # a lone car sees nobody: skip the all-pairs geometry (same empty [0,3] result)
        seen = (perceived_cars(state[:, :3], self.sensor_range, self.sensor_fov) if world.n > 1
                else [np.zeros((0, 3))])
        steer = np.zeros(world.n)
        speed = np.zeros(world.n)
        for i, drv in enumerate(self.drivers):
            det = self.detections(world, i) if self.detections is not None else None
            perm = self.permissions(world, i, drv) if self.permissions is not None else None
            out = drv.step(world.t, state[i, :3], float(state[i, 3]), det, seen[i], perm)
            self.outputs[i] = out
            steer[i], speed[i] = out.steering_angle, out.speed
        return steer, speed


def step_fleet(drivers, t: float, poses, speeds, perceived, detections=None, permissions=None) -> tuple:
    """Batch step without a World: lists/arrays per car -> (steer[N], speed[N], outputs)."""
    n = len(drivers)
    steer, speed, outputs = np.zeros(n), np.zeros(n), []
    for i, drv in enumerate(drivers):
        out = drv.step(t, poses[i], speeds[i], None if detections is None else detections[i], perceived[i],
                       None if permissions is None else permissions[i])
        outputs.append(out)
        steer[i], speed[i] = out.steering_angle, out.speed
    return steer, speed, outputs
