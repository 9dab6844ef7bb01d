"""Headless batch SIL of the whole intelligent intersection, in one process and on sim time.

Composes the library objects the ROS nodes use, wired the way the nodes wire them:

* :class:`minicity_sim.world.World` + :class:`minicity_sim.mocap.Mocap` (the sim node),
* :class:`minicity_experiments.driver.FleetDriver` with each car's failure profile and the lane
  observation model (:class:`minicity_experiments.lane_observation.LaneObservationModel`),
* per car the car's step (:class:`minicity_autonomy.car_step.CarStep`, what ``nodes/autonomy``
  calls) fed the session's mocap samples and stamped perception reports, never the ground truth;
  its intersection client's requests reach the reservation manager (``_reserve``, the service) and
  its releases ``_release`` (the topic); its safety stop goes to the car's mux in the same tick,
* one intersection computer per intersection of the map, each the step the nodes of its
  intersection.launch call, :class:`intersection_manager.intersection_step.IntersectionStep`:
  every visible noisy mocap pose with its stamp (as a PoseStamped's fields) and the sim clock's now
  -> validation (the cars within its watch radius) and windows -> one batched tick each time a new
  2 Hz sample exists -> warnings delivered to the clients in its entrance zones, naming the
  intersection (``nodes/failure_detector``'s :class:`~intersection_manager.intersection_step.DetectorStep`)
  -> for each estimate the flag or clear of its controller (``nodes/reservation_manager``'s step,
  chosen by the map's ``control``: :class:`~intersection_manager.intersection_step.ReservationStep`,
  which also serves the requests and releases sent to that intersection, or the fixed-time light
  :class:`~intersection_manager.intersection_step.SignalControllerStep`, whose lights reach every
  client every 0.5 s as the node's latched ``signal_state`` does).

The in-process hops have no latency of their own (the ROS hops take a few ms); the mocap frames
arrive as the sim node publishes them, ``latency_s`` (mocap.yaml) after the capture stamp they carry.
Differences from ROS: none in the logic; the reservation manager knows the flagged car's position
from the first flag (the node subscribes to its pose on the first flag and uses the whole box once).

``warnings=False`` is the intersection without FailureNet: the detector still runs (its estimates
are recorded) but no warning reaches a car and no flag reaches the reservation manager.
``reservations=False``: no reservation manager at intersections under reservation control (the
planners' all-way stop applies there); signalized intersections keep their light.

:func:`crossing_scenario` places two or more cars on perpendicular approaches so that they reach
the box at about the same time (seeded jitter), the setting of ``minicity safety-eval``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml

from minicity_autonomy.package_paths import CONFIG_DIR as _AUTONOMY_CONFIG_DIR

from intersection_manager.intersection_step import MocapPose

AUTONOMY_CONFIG = _AUTONOMY_CONFIG_DIR / "autonomy.yaml"


def load_client_params(path=AUTONOMY_CONFIG):
    """IntersectionClient parameters from the autonomy node's yaml (``intersection:`` section)."""
    from minicity_autonomy.intersection_client import ClientParams
    from minicity_common.params import load_params_yaml

    return load_params_yaml(ClientParams, path, "autonomy", section="intersection")


# ------------------------------------------------------------------------------------------------
# geometry helpers
# ------------------------------------------------------------------------------------------------
def footprint_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Minimum distance (m) between two convex footprints [4,2]; 0 when they overlap."""
    from minicity_sim.vehicle import rectangles_overlap

    if rectangles_overlap(a[None], b[None])[0]:
        return 0.0

    def vertex_to_edges(p, q):
        s0, s1 = q, np.roll(q, -1, axis=0)                 # [4,2] edges of q
        d = s1 - s0
        w = p[:, None, :] - s0[None]                       # [4 vertices, 4 edges, 2]
        u = np.clip(np.einsum("ijk,jk->ij", w, d) / np.einsum("jk,jk->j", d, d), 0.0, 1.0)
        return np.min(np.linalg.norm(w - u[..., None] * d[None], axis=2))

    return float(min(vertex_to_edges(a, b), vertex_to_edges(b, a)))


def front_bumper(pose, vehicle_params) -> np.ndarray:
    """World (x, y) of the middle of the front bumper of a car at rear-axle pose (x, y, yaw)."""
    x, y, yaw = (float(v) for v in pose[:3])
    reach = vehicle_params.length - vehicle_params.rear_overhang
    return np.array([x + reach * math.cos(yaw), y + reach * math.sin(yaw)])


def distance_before_stop_line(city_map, approach_lane_id: str, point) -> float:
    """Signed distance (m) of a point before the stop line of an approach (negative: past it)."""
    for it in city_map.intersections.values():
        for ap in it.approaches:
            if ap.lane_id == approach_lane_id:
                heading = float(city_map.lanes[approach_lane_id].headings[-1])
                mid = ap.stop_line.mean(axis=0)
                return float(-(np.asarray(point, float)[:2] - mid) @ np.array([math.cos(heading), math.sin(heading)]))
    raise KeyError(f"map {city_map.name!r} has no approach lane {approach_lane_id!r}")


# ------------------------------------------------------------------------------------------------
# scenario: cars on perpendicular approaches arriving together
# ------------------------------------------------------------------------------------------------
def expected_cruise_speed(driver) -> float:
    """The speed (m/s) a configured AutonomyDriver cruises at on a straight."""
    if driver.reckless is not None:
        p = driver.reckless.params
        # throttle base plus the mean contribution of bursts (rate * duration * amplitude / 2)
        burst_share = min(p.burst_rate * p.burst_duration, 1.0)
        return float(p.throttle_base + burst_share * p.burst_amplitude / 2.0)
    pp = driver.planner.params
    return float(pp.desired_speed)


def expected_travel_time(city_map, lane_id: str, s_from: float, s_to: float, driver) -> float:
    """Estimated time (s) to drive lane ``lane_id`` from station s_from to s_to from standstill.

    Uses the planner's turn-speed rule (lateral acceleration limit with curvature preview and the
    minimum turn-speed ratio; the reckless driver does not slow in turns) and the speed loop's lag.
    """
    lane = city_map.lanes[lane_id]
    v_cruise = expected_cruise_speed(driver)
    pp = driver.planner.params
    if not pp.ignore_traffic_rules and pp.respect_speed_limit:
        v_cruise = min(v_cruise, lane.speed_limit)
    s = np.linspace(s_from, s_to, max(int((s_to - s_from) / 0.02), 2))
    if driver.reckless is None:
        heading = np.unwrap(lane.headings)
        curvature = np.abs(np.gradient(heading, lane.s))
        kappa = np.interp(s, lane.s, curvature)
        step = s[1] - s[0]
        n_preview = max(int(round(pp.curvature_preview / step)), 1)
        padded = np.concatenate([kappa, np.full(n_preview, kappa[-1])])
        kappa = np.lib.stride_tricks.sliding_window_view(padded, n_preview + 1)[:len(s)].max(axis=1)
        v_turn = np.sqrt(pp.max_lateral_accel / np.maximum(kappa, 1e-9))
        v = np.clip(v_turn, pp.min_turn_speed_ratio * v_cruise, v_cruise)
    else:
        v = np.full(len(s), v_cruise)
    lag = 0.45   # s: command delay (0.15) + speed time constant (0.3) of vehicle.yaml, from rest
    integrate = getattr(np, "trapezoid", None) or np.trapz
    return float(integrate(1.0 / v, s) + lag)


@dataclass
class CrossingScenario:
    """Cars on perpendicular approaches of one intersection, reaching the box together.

    ``time_to_box_s``: range (s) of the drawn time for the *last* car (the failing one in
    safety-eval) to reach the stop line; every other car is placed to arrive ``offset_s`` (drawn
    from ``offset_range_s``) earlier than it. ``turns``: the turn each car takes (straight paths
    of perpendicular approaches always cross). Deterministic given the rng.
    """

    intersection_id: str = "I0"
    time_to_box_s: tuple = (18.0, 22.0)
    offset_range_s: tuple = (-0.5, 2.5)
    turns: tuple = ("straight", "straight")
    min_spawn_s: float = 0.7   # m from the lane start (the box exit) so no car starts in a box

    def __call__(self, city_map, drivers, rng):
        """-> (spawns [(lane_id, s)], routes [[lane ids]], info dict)."""
        it = city_map.intersections[self.intersection_id]
        n = len(drivers)
        if n < 2:
            raise ValueError("CrossingScenario needs at least two cars")
        turns = list(self.turns) + [self.turns[-1]] * (n - len(self.turns))
        aps = list(it.approaches)
        k0 = int(rng.integers(len(aps)))
        first = aps[k0]
        h0 = it.arms[first.arm]
        perpendicular = [a for a in aps if abs(abs(math.remainder(it.arms[a.arm] - h0, 2 * math.pi)) - math.pi / 2) < 0.1]
        if not perpendicular:
            raise ValueError(f"intersection {self.intersection_id!r} has no perpendicular approaches")
        chosen = [first]
        order = rng.permutation(len(perpendicular))
        for j in range(1, n):
            chosen.append(perpendicular[order[(j - 1) % len(perpendicular)]])
        last = n - 1
        t_last = float(rng.uniform(*self.time_to_box_s))
        spawns, routes, targets = [None] * n, [None] * n, [0.0] * n
        for i in range(n):
            target = t_last if i == last else t_last - float(rng.uniform(*self.offset_range_s))
            targets[i] = target
            ap = chosen[i]
            s_spawn = self._station_for_time(city_map, ap.lane_id, target, drivers[i])
            spawns[i] = (ap.lane_id, s_spawn)
            turn = turns[i] if turns[i] in ap.turns else next(iter(ap.turns))
            routes[i] = [ap.lane_id, ap.turns[turn], ap.exit_lanes[turn]]
        info = {"approaches": [a.lane_id for a in chosen], "turns": turns,
                "target_arrival_s": [round(t, 3) for t in targets]}
        return spawns, routes, info

    def _station_for_time(self, city_map, lane_id, target_s, driver) -> float:
        lane = city_map.lanes[lane_id]
        lo, hi = self.min_spawn_s, lane.length - 0.1
        if expected_travel_time(city_map, lane_id, lo, lane.length, driver) < target_s:
            return lo                                     # as far as the lane allows
        for _ in range(40):                                # bisection on the spawn station
            mid = 0.5 * (lo + hi)
            if expected_travel_time(city_map, lane_id, mid, lane.length, driver) > target_s:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)


# ------------------------------------------------------------------------------------------------
# the batch city
# ------------------------------------------------------------------------------------------------
@dataclass
class BatchCityResult:
    """What one session produced. Times are sim seconds from the start.

    Per record tick (every control period): ``t`` [T], ``poses`` [T,N,3] (rear axle, world),
    ``speeds`` [T,N], ``in_box`` [T,N] (any footprint corner inside the box), ``warned`` [T,N]
    (client holds an active warning), ``safety_stop`` [T,N] (stop requested at the mux),
    ``permission`` [T,N] (1 granted, 0 hold, -1 no manager), ``stop_line_margin`` [T,N] (m, front
    bumper before the stop line of the approach the car is on, within entrance_length + 1 m of it;
    NaN elsewhere).
    Logs (lists of dicts): ``estimates``, ``warnings``, ``requests``, ``releases``, ``revoked``,
    ``events`` (World events with names and ``near_box``). ``passages``: name -> [(t_enter,
    t_exit or None)]. ``min_distance``: "a|b" -> {"d", "t", "near_box"} smallest footprint distance
    near the box. ``first_flag_t``: name -> first time flagged.
    """

    names: list
    modes: list
    unsafe: list
    seed: int
    warnings_enabled: bool
    reservations_enabled: bool
    scenario: dict
    duration_s: float = 0.0
    t: np.ndarray = None
    poses: np.ndarray = None
    speeds: np.ndarray = None
    in_box: np.ndarray = None
    warned: np.ndarray = None
    safety_stop: np.ndarray = None
    permission: np.ndarray = None
    stop_line_margin: np.ndarray = None
    estimates: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    requests: list = field(default_factory=list)
    releases: list = field(default_factory=list)
    revoked: list = field(default_factory=list)
    events: list = field(default_factory=list)
    passages: dict = field(default_factory=dict)
    min_distance: dict = field(default_factory=dict)
    first_flag_t: dict = field(default_factory=dict)
    stopped_because: str = "time_limit"

    def index(self, name: str) -> int:
        return self.names.index(name)


class BatchCity:
    """A headless SIL session of N cars in a city of intelligent intersections (one computer each).

    Args:
        cars: [(name, mode_or_profile)], e.g. [("carA", "nominal"), ("carB", "speeding")].
        detector: a Detector (``predict_proba([B, L, 3])``), a shipped model name or a checkpoint
            path for :func:`intersection_manager.checkpoint.load_detector`, or None (no detector).
        seed: every random draw of the session (profiles, spawn jitter, noise) derives from it.
        warnings: deliver warnings and unsafe flags (False: the detectors only observe).
        reservations: run the reservation managers of the intersections under reservation control
            (False: no manager there, all-way stop); the lights of signalized ones always run.
        scenario: a callable ``(city_map, drivers, rng) -> (spawns, routes, info)`` such as
            :class:`CrossingScenario` (default), or an explicit list of (lane_id, s) spawns.
        routes: with explicit spawns, optional list of scripted routes (lane ids) per car.
        detector_params: OnlineDetectorParams, or a dict of overrides of failure_detector.yaml.
        reservation_params: ReservationParams, or a dict of overrides of reservation_manager.yaml.
        client_params: ClientParams (default: autonomy.yaml ``intersection:``).
        intersection_id: the intersection of the default scenario; :attr:`online`, :attr:`manager`
            and :attr:`reservation_step` are its computer's (every intersection's are in
            :attr:`intersections`, :attr:`controllers`).
        near_box_margin_m: events / distances within this of a box count as at the intersection.
        planner_params: PlannerParams of every car (default planner.yaml), e.g. ``route_mode: mission``.
    """

    def __init__(self, cars, detector="lstm", seed: int = 0, *, warnings: bool = True,
                 reservations: bool = True, scenario=None, routes=None, city_map="minicity",
                 detector_params=None, reservation_params=None, client_params=None,
                 world_dt_s: float = 0.01, control_period_s: float = 0.05, intersection_id: str = "I0",
                 near_box_margin_m: float = 0.5, lane_observation: bool = True, planner_params=None):
        from minicity_experiments.lane_observation import LaneObservationModel, LaneObservationParams
        from intersection_manager.intersection_step import (RESERVATION, RESERVATION_CONFIG, DetectorStep,
                                                            IntersectionStep, ReservationNodeParams, controller_for,
                                                            load_detector_params, load_reservation_params)
        from minicity_common.params import load_params_yaml
        from intersection_manager.online import OnlineDetectorParams
        from intersection_manager.reservations import ReservationParams
        from failure_injection.modes import is_unsafe
        from minicity_experiments.driver import FleetDriver
        from minicity_common.map import CityMap, load_map
        from minicity_sim.mocap import Mocap, MocapParams
        from minicity_sim.world import World

        cars = [(str(n), str(m)) for n, m in cars]
        if not cars:
            raise ValueError("BatchCity: give at least one car (name, mode)")
        self.names = [n for n, _ in cars]
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"BatchCity: car names must be unique, got {self.names}")
        self.map = city_map if isinstance(city_map, CityMap) else load_map(city_map)
        if intersection_id not in self.map.intersections:
            raise KeyError(f"BatchCity: map {self.map.name!r} has no intersection {intersection_id!r}")
        self.intersection_id = intersection_id
        self.seed = int(seed)
        self.warnings_enabled = bool(warnings)
        self.reservations_enabled = bool(reservations)
        self.near_box_margin_m = float(near_box_margin_m)
        n = len(cars)
        self.n = n
        s_world, s_mocap, s_fleet, s_lanes, s_scenario = np.random.SeedSequence(self.seed).spawn(5)

        self.world = World(self.map, n, rng=np.random.default_rng(s_world), dt=world_dt_s, names=self.names,
                           spawn=False)
        self.mocap = Mocap(MocapParams.from_yaml(), n, np.random.default_rng(s_mocap),
                           occlusion_zones=self.map.mocap_occlusion_zones)
        if lane_observation:
            self.lanes = LaneObservationModel(LaneObservationParams.from_yaml(), n, np.random.default_rng(s_lanes))
        else:
            self.lanes = None
        # the cars, fed as the nodes are: the session's mocap samples (on_mocap in step), stamped
        # perception; reservations through _reserve/_release (the service and topic of the nodes)
        from minicity_autonomy.car_step import load_autonomy_params

        autonomy = replace(load_autonomy_params(), intersection=client_params or load_client_params())
        if planner_params is not None:
            autonomy = replace(autonomy, planner=planner_params)
        self.fleet = FleetDriver(self.world, [m for _, m in cars], seed=int(s_fleet.generate_state(1)[0]),
                                 detections=self.lanes, reserve=self._reserve, release=self._release,
                                 mocap="external", autonomy_params=autonomy)
        if self.lanes is not None:
            self.lanes.bind(self.fleet)
        self.modes = [d.mode for d in self.fleet.drivers]
        self.unsafe = [bool(is_unsafe(m)) for m in self.modes]

        # scenario: where the cars start and which way they go
        scenario = CrossingScenario(intersection_id=intersection_id) if scenario is None else scenario
        if callable(scenario):
            spawns, routes, info = scenario(self.map, self.fleet.drivers, np.random.default_rng(s_scenario))
        else:
            spawns, info = list(scenario), {}
        self.scenario_info = dict(info, spawns=[(lid, round(float(s), 3)) for lid, s in spawns])
        self.world.spawn([tuple(sp) for sp in spawns])
        if routes is not None:
            if len(routes) != n:
                raise ValueError(f"BatchCity: {len(routes)} routes for {n} cars")
            for drv, route in zip(self.fleet.drivers, routes):
                if route:
                    drv.planner.route = list(route)

        # one intersection computer per intersection of the map (intersection.launch each)
        self.detector = None
        dparams = None
        if detector is not None:
            from intersection_manager.checkpoint import load_detector

            if isinstance(detector_params, OnlineDetectorParams):
                dparams = detector_params
            else:
                overrides = dict(detector_params or {})
                if isinstance(detector, (str, Path)):
                    overrides.setdefault("model", str(detector))
                dparams = load_detector_params(**{"map_name": self.map.name, **overrides})
            if isinstance(detector, (str, Path)):
                detector = load_detector(str(detector), expected_L=dparams.L, expected_rate_hz=dparams.rate_hz,
                                         map_name=self.map.name)
            self.detector = detector
        if isinstance(reservation_params, ReservationParams):
            rparams = reservation_params
        else:
            rparams = load_reservation_params(**dict(reservation_params or {}))
        rparams = replace(rparams, known_vehicles=sorted(set(rparams.known_vehicles) | set(self.names)))
        clearance = load_params_yaml(ReservationNodeParams, RESERVATION_CONFIG, "reservation config").clearance_speed_mps
        self.intersections, self.controllers = {}, {}
        for iid, it in self.map.intersections.items():
            controller = None
            if it.control != RESERVATION or self.reservations_enabled:
                controller = controller_for(self.map, iid, rparams, clearance, known_vehicles=self.names)
                self.controllers[iid] = controller
            detector_step = (DetectorStep.from_params(detector, replace(dparams, intersection_id=iid), self.names,
                                                      self.map) if detector is not None else None)
            self.intersections[iid] = IntersectionStep(detector_step, controller,
                                                       flags_to_reservations=self.warnings_enabled)
        self.intersection = self.intersections[intersection_id]
        self.online = self.intersection.detector.online if self.intersection.detector is not None else None
        self.reservation_step = self.intersection.reservations if self.map.intersections[intersection_id].control \
            == RESERVATION else None
        self.manager = self.reservation_step.manager if self.reservation_step is not None else None
        self._granted = {}          # (car index, reservation id) -> intersection that granted it
        self.clients = [d.car.client for d in self.fleet.drivers]     # each car step's intersection client
        self.control_period_s = float(control_period_s)
        self.world.add_driver(self.fleet, self.control_period_s)

        self._next_signal_t = 0.0
        self._signal_period = 0.5    # s, the reservation node's 2 Hz signal timer (ticks the manager)
        self._approach_lanes = {a.lane_id for it in self.map.intersections.values() for a in it.approaches}
        # stop_line_margin is recorded this close to the stop line (m): the entrance zone and a bit
        self._margin_range_m = self.map.intersections[intersection_id].entrance_length + 1.0
        self.result = BatchCityResult(self.names, self.modes, self.unsafe, self.seed, self.warnings_enabled,
                                      self.reservations_enabled, self.scenario_info)
        self.result.passages = {nm: [] for nm in self.names}
        self._rec = {k: [] for k in ("t", "poses", "speeds", "in_box", "warned", "safety_stop", "permission",
                                     "stop_line_margin")}
        self._inside = np.zeros(n, bool)
        self.hidden = np.zeros(n, bool)    # cars outside the mocap volume (a person carries them)
        self.last_mocap = []               # the mocap frames the last step delivered (MocapSample)

    # ---- the car side: what nodes/autonomy's service call and release topic reach ----------------
    def _reserve(self, i, t, request):
        """A car's reservation request to the intersection it names (that intersection's
        request_reservation service): (granted, id, valid_until) or None when that intersection has
        no reservation manager (the car then uses the all-way stop)."""
        step = self.controllers.get(request.intersection_id)
        if step is None or step.control != "reservation":
            return None
        d = step.request(self.names[i], request.entry_lane, request.turn, request.arrival_time, request.speed, t)
        r = d.reservation
        if r is not None:
            self._granted[(i, r.id)] = request.intersection_id
        self.result.requests.append({"t": round(t, 3), "vehicle": self.names[i], "intersection": request.intersection_id,
                                     "lane": request.entry_lane, "turn": request.turn,
                                     "arrival": round(request.arrival_time, 3), "granted": bool(d.granted),
                                     "reason": d.reason, "id": r.id if r is not None else 0})
        return d.granted, r.id if r is not None else 0, r.valid_until if r is not None else 0.0

    def _release(self, i, t, reservation_id):
        """The car's release topic of the intersection that granted ``reservation_id``."""
        iid = self._granted.pop((i, int(reservation_id)), None)
        step = self.controllers.get(iid)
        if step is not None:
            freed = step.release(int(reservation_id))
            self.result.releases.append({"t": round(t, 3), "vehicle": self.names[i], "intersection": iid,
                                         "id": int(reservation_id), "freed": len(freed)})

    # ---- the intersection computer (nodes/failure_detector + nodes/reservation_manager) --------
    def _record_tick(self, iid, t, out):
        """Log one tick of intersection ``iid`` and deliver its warnings to the clients."""
        for e in out.estimates:
            flagged = e.vehicle_id in out.flagged
            self.result.estimates.append({"t": round(t, 3), "intersection": iid, "vehicle": e.vehicle_id,
                                          "probability": round(e.probability, 5), "flagged": flagged})
            if flagged:
                self.result.first_flag_t.setdefault(e.vehicle_id, round(t, 3))
        if not self.warnings_enabled:
            return
        for recipient, w in out.warnings.items():
            if recipient in self.names:
                self.clients[self.names.index(recipient)].on_warning(t, w.active, iid)
            self.result.warnings.append({"t": round(t, 3), "intersection": iid, "recipient": recipient,
                                         "active": bool(w.active), "flagged": list(w.flagged)})
        for r, because in out.revoked:
            self.result.revoked.append({"t": round(t, 3), "intersection": iid, "vehicle": r.vehicle_id, "id": r.id,
                                        "because": because})

    def _heartbeat(self, t):
        """Each controller node's 2 Hz signal timer (ticks the manager or computes the light) and both
        nodes' heartbeats, heard by every client as the autonomy node hears each intersection's
        /intersection/<id>/signal_state (with its lights) and /intersection/<id>/detector_status."""
        for iid, step in self.intersections.items():
            signal = step.reservations.tick(t) if step.reservations is not None else None
            lights = step.reservations.lights(t) if signal is not None and signal.control == "signal" else {}
            ready = step.detector.status(t).ready if step.detector is not None else None
            for client in self.clients:
                if signal is not None:
                    client.on_signal(t, iid, signal.control, lights)
                if ready is not None:
                    client.on_heartbeat(t, "detector", ready, iid)

    # ---- stepping -----------------------------------------------------------------------------
    def _in_box(self, corners) -> np.ndarray:
        return self.map.in_intersection_many(corners.reshape(-1, 2)).reshape(self.n, 4).any(axis=1)

    def _record(self, t, corners):
        r = self._rec
        w = self.world
        r["t"].append(t)
        r["poses"].append(w.poses.copy())
        r["speeds"].append(w.state[:, 3].copy())
        r["in_box"].append(self._inside.copy())
        r["warned"].append([c.warned(t) for c in self.clients])
        r["safety_stop"].append([d.mux.stop_requested for d in self.fleet.drivers])
        perm = []
        margin = []
        for i, c in enumerate(self.clients):
            p = c.permission(t)
            perm.append(-1 if p is None else int(p))
            out = self.fleet.outputs[i]
            plan = out.plan if out is not None else None
            if (plan is not None and plan.lane_id in self._approach_lanes
                    and plan.distance_to_stop_line <= self._margin_range_m):
                margin.append(distance_before_stop_line(self.map, plan.lane_id, front_bumper(w.poses[i], w.params)))
            else:
                margin.append(np.nan)
        r["permission"].append(perm)
        r["stop_line_margin"].append(margin)

    def _track_distances(self, t, corners):
        centres = corners.mean(axis=1)
        near = self.map.near_intersection_many(centres, self.near_box_margin_m)
        for i in range(self.n):
            for j in range(i + 1, self.n):
                if not (near[i] or near[j]) or np.hypot(*(centres[i] - centres[j])) > 1.2:
                    continue
                d = footprint_distance(corners[i], corners[j])
                key = f"{self.names[i]}|{self.names[j]}"
                best = self.result.min_distance.get(key)
                if best is None or d < best["d"]:
                    self.result.min_distance[key] = {"d": round(d, 4), "t": round(t, 3), "near_box": True}

    def step(self):
        """One world step (dt): drivers, dynamics, mocap, detector tick when a 2 Hz sample is new."""
        w = self.world
        events = w.step()
        t = w.t
        for ev in events:
            self.result.events.append({"t": round(ev.t, 3), "kind": ev.kind, "cars": [self.names[k] for k in ev.cars],
                                       "x": round(ev.x, 3), "y": round(ev.y, 3),
                                       "near_box": bool(self.map.near_intersection_many([[ev.x, ev.y]],
                                                                                         self.near_box_margin_m)[0])})
        self.last_mocap = self.mocap.poll(t, w.poses)    # frames delivered now, stamped at capture
        if self.hidden.any():                             # carried out of the mocap volume
            self.last_mocap = [s._replace(visible=s.visible & ~self.hidden) for s in self.last_mocap]
        for sample in self.last_mocap:
            self.fleet.on_mocap(sample.stamp, sample.visible, sample.poses)   # the cars' localization
            if self.detector is not None:
                poses = [MocapPose.from_yaw(self.names[j], sample.stamp, *sample.poses[j])
                         for j in np.flatnonzero(sample.visible)]
                for iid, step in self.intersections.items():
                    out = step.step(t, poses)
                    if out is not None:
                        self._record_tick(iid, t, out)
        if t + 1e-9 >= self._next_signal_t:
            self._heartbeat(t)
            self._next_signal_t += self._signal_period
        corners = w.footprints()
        inside = self._in_box(corners)
        for i in np.flatnonzero(inside != self._inside):
            name = self.names[i]
            if inside[i]:
                self.result.passages[name].append([round(t, 3), None])
            elif self.result.passages[name]:
                self.result.passages[name][-1][1] = round(t, 3)
        self._inside = inside
        if self.n > 1:
            self._track_distances(t, corners)
        if w.steps % max(int(round(self.control_period_s / w.dt)), 1) == 0:
            self._record(t, corners)
        return events

    def passed(self, name: str) -> bool:
        """Has the car entered and left the box at least once."""
        return any(exit_t is not None for _, exit_t in self.result.passages[name])

    def run(self, duration_s: float, stop_when="all_passed", settle_s: float = 3.0) -> BatchCityResult:
        """Run up to ``duration_s`` of sim time and return the :class:`BatchCityResult`.

        ``stop_when``: "all_passed" (every car crossed once), "unsafe_passed" (as well: every
        unsafe car crossed, ``settle_s`` after its exit, even if a warned car still waits) or None.
        """
        if stop_when not in ("all_passed", "unsafe_passed", None):
            raise ValueError(f"BatchCity.run: stop_when must be 'all_passed', 'unsafe_passed' or None, "
                             f"got {stop_when!r}")
        n_steps = int(round(duration_s / self.world.dt))
        check_every = max(int(round(0.1 / self.world.dt)), 1)
        for k in range(n_steps):
            self.step()
            if stop_when is None or k % check_every:
                continue
            if all(self.passed(nm) for nm in self.names):
                self.result.stopped_because = "all_passed"
                break
            if stop_when == "unsafe_passed":
                exits = [self.result.passages[nm][0][1] if self.result.passages[nm] else None
                         for nm, u in zip(self.names, self.unsafe) if u]
                if exits and all(e is not None and self.world.t >= e + settle_s for e in exits):
                    self.result.stopped_because = "unsafe_passed"
                    break
        return self.finish()

    def finish(self) -> BatchCityResult:
        res = self.result
        res.duration_s = round(self.world.t, 6)
        for k, v in self._rec.items():
            setattr(res, k, np.asarray(v, dtype=float if k in ("t", "poses", "speeds", "stop_line_margin") else None))
        res.in_box = res.in_box.astype(bool)
        res.warned = res.warned.astype(bool)
        res.safety_stop = res.safety_stop.astype(bool)
        res.permission = res.permission.astype(int)
        res.passages = {k: [tuple(p) for p in v] for k, v in res.passages.items()}
        return res
