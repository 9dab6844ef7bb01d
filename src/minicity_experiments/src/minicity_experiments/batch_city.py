"""Headless batch SIL of the whole intelligent intersection, in one process and on sim time.

:class:`BatchCity` is an evaluation session on the one batch SIL composition,
:class:`minicity_experiments.batch_sil.BatchSil` (the world with its mocap and obstacle sensor, the
fleet of car steps with lane observation, one intersection computer per intersection, the clock):
it places the cars by a scenario and records, per control tick, what the evaluations score
(poses, speeds, box occupancy, warnings, stops, permissions, stop-line margins), the passages
through the box, the world's events and the smallest footprint distances near a box.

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
from dataclasses import dataclass, field

import numpy as np

from minicity_experiments.batch_sil import BatchSil, SessionSeeds, load_client_params  # noqa: F401 (re-exported)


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
        from intersection_manager.intersection_step import RESERVATION
        from minicity_common.map import CityMap, load_map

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
        self.sil = BatchSil(self.map, cars, SessionSeeds(s_world, s_mocap, s_fleet, s_lanes), detector=detector,
                            detector_params=detector_params, reservation_params=reservation_params,
                            client_params=client_params, warnings=warnings, reservations=reservations,
                            lanes="model" if lane_observation else None, world_dt_s=world_dt_s,
                            control_period_s=control_period_s, planner_params=planner_params, spawn=False)
        sil = self.sil
        self.world, self.mocap, self.lanes, self.fleet = sil.world, sil.mocap, sil.lanes, sil.fleet
        self.modes, self.unsafe, self.clients = sil.modes, sil.unsafe, sil.clients
        self.hidden = sil.hidden           # cars outside the mocap volume (a person carries them)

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

        self.detector = sil.detector
        self.intersections, self.controllers = sil.intersections, sil.controllers
        self.intersection = self.intersections[intersection_id]
        self.online = self.intersection.detector.online if self.intersection.detector is not None else None
        self.reservation_step = self.intersection.reservations if self.map.intersections[intersection_id].control \
            == RESERVATION else None
        self.manager = self.reservation_step.manager if self.reservation_step is not None else None
        self.control_period_s = float(control_period_s)

        self._approach_lanes = {a.lane_id for it in self.map.intersections.values() for a in it.approaches}
        # stop_line_margin is recorded this close to the stop line (m): the entrance zone and a bit
        self._margin_range_m = self.map.intersections[intersection_id].entrance_length + 1.0
        self.result = BatchCityResult(self.names, self.modes, self.unsafe, self.seed, self.warnings_enabled,
                                      self.reservations_enabled, self.scenario_info)
        self.result.passages = {nm: [] for nm in self.names}
        self._rec = {k: [] for k in ("t", "poses", "speeds", "in_box", "warned", "safety_stop", "permission",
                                     "stop_line_margin")}
        for name in ("estimates", "warnings", "requests", "releases", "revoked", "first_flag_t"):
            setattr(self.result, name, getattr(sil.logs, name))    # the session's logs are the result's
        self._inside = np.zeros(n, bool)

    @property
    def last_mocap(self) -> list:
        """The mocap frames the last step delivered (MocapSample)."""
        return self.sil.last_mocap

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
        if not near.any():
            return
        gap = centres[:, None, :] - centres[None, :, :]
        close = np.hypot(gap[..., 0], gap[..., 1]) <= 1.2
        close &= near[:, None] | near[None, :]
        for i, j in zip(*np.nonzero(np.triu(close, 1))):
            d = footprint_distance(corners[i], corners[j])
            key = f"{self.names[i]}|{self.names[j]}"
            best = self.result.min_distance.get(key)
            if best is None or d < best["d"]:
                self.result.min_distance[key] = {"d": round(d, 4), "t": round(t, 3), "near_box": True}

    def step(self):
        """One world step (dt): drivers, dynamics, mocap, detector tick when a 2 Hz sample is new."""
        w = self.world
        events = self.sil.step()
        t = w.t
        for ev in events:
            self.result.events.append({"t": round(ev.t, 3), "kind": ev.kind, "cars": [self.names[k] for k in ev.cars],
                                       "x": round(ev.x, 3), "y": round(ev.y, 3),
                                       "near_box": bool(self.map.near_intersection_many([[ev.x, ev.y]],
                                                                                         self.near_box_margin_m)[0])})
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
