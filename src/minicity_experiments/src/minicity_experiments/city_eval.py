"""Batch-city driving evaluation (``minicity drive-eval --batch``): N cars on missions in the city.

Runs :class:`minicity_experiments.batch_city.BatchCity` (the nodes' step functions: a CarStep per
car fed mocap samples and stamped perception, one intersection computer per intersection of the
map) with every car on an endless seeded mission (planner ``route_mode: mission``), spawned evenly
over the road lanes (:meth:`minicity_common.map.CityMap.spawn_poses`), and scores the ground truth
every control period (20 Hz):

* **missions**: destinations each car reached (the planner's mission);
* **passages**: completed passages (entered and left) through each intersection box and each
  roundabout (its ring, entry and exit strips), per car; the cars that never passed some of them;
* **collisions**: the world's footprint contacts between two cars (nominal pairs are the ones that
  count for the verdict);
* **red-light violations**: a car's front bumper crossing the stop line of a signalized approach
  (within half a lane of the line's middle, heading along the approach) while the controller shows
  red on it; **yellow violations**: crossing during a yellow at whose onset the car could have
  stopped comfortably, judged ``light_delivery_s`` after the onset (the latest a car hears the
  2 Hz signal_state): its front bumper was at least the stopping distance (``stop_lag`` then
  ``yellow_decel`` of planner.yaml) plus ``yellow_margin_m`` before its stop point;
* **deadlock**: the fleet is deadlocked when for more than ``deadlock_s`` no car moved (true speed
  below ``moving_speed_mps``) and no car was held by a red or yellow light (a light always changes);
  a car is **stuck** when it stood still for more than ``stuck_s`` in one go (longer than any red
  light plus a queue should make it wait), whatever held it;
* **lane keeping**: |lateral offset| p50/p99 from the nearest lane centre outside the intersection
  boxes (:func:`minicity_sim.trajectory_metrics.lateral_offsets`), road departures (world events);
* **speed**: sim seconds per wall second of the whole run (``x_real_time``, start-up included); live,
  each car's loop rates from the bag (``loop_rate_hz``: autonomy commands and lane detections per
  second of the session's clock; a check when recorded: >= MIN_AUTONOMY_HZ and >= MIN_LANE_LINES_SHARE
  of the camera rate).

``passed`` is the verdict: no collision among nominal cars, no deadlock, no stuck nominal car, no
red-light or yellow violation by a nominal car, every nominal car reached a destination and passed
every intersection and roundabout (``require_all_passages``), no road departure; live, every car
kept its loop rate (when recorded).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from minicity_common.traffic_light import GREEN, RED, YELLOW

# a live car kept up when its autonomy ticked at >= 19 of 20 Hz and its lane detector delivered
# >= 0.9 of its SIL camera's frames, per second of the session's clock
MIN_AUTONOMY_HZ = 19.0
MIN_LANE_LINES_SHARE = 0.9
# a car standing at a signal's stop line: true speed below this for at least this long
STANDSTILL_MPS = 0.003
STANDSTILL_MIN_S = 1.0

HOLD_BY_LIGHT = ("red_light", "yellow_light")


@dataclass
class CityEvalConfig:
    """What to run and how to judge it (units in the names)."""

    map_name: str = "city"
    cars: int = 12
    minutes: float = 30.0
    seed: int = 0
    modes: tuple = ("nominal",)          # one per car, the last one repeats
    detector: str = None                 # the intersection computers' FailureNet (None: lights only)
    deadlock_s: float = 30.0
    stuck_s: float = 200.0
    moving_speed_mps: float = 0.02
    light_delivery_s: float = 0.5
    yellow_margin_m: float = 0.05
    require_all_passages: bool = True
    lane_observation: bool = True
    live: bool = False                   # a live SIL session scored from its bag (else the batch city)
    rtf: float = 1.0                     # live: sim seconds per wall second
    camera: bool = True                  # live: camera rendering and lane detection in the loop
    wall_clock: bool = False             # live: every node on the wall clock (no /clock, no lockstep; rtf 1)
    camera_rate: float = 15.0            # live: Hz of each car's SIL camera
    mocap_rate: float = 100.0            # live: Hz of each car's mocap pose (a divisor of the sim's 100 Hz steps)
    sim_priority: int = 0                # live: nice of the simulator's scheduling group

    def check(self):
        """ValueError naming the argument when one is out of range; the map must load."""
        from failure_injection.modes import MODES

        if isinstance(self.cars, bool) or not isinstance(self.cars, int) or self.cars < 1:
            raise ValueError(f"--cars must be an integer >= 1, got {self.cars!r}")
        for name in ("minutes", "deadlock_s", "stuck_s", "moving_speed_mps", "light_delivery_s", "rtf", "camera_rate",
                     "mocap_rate"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value <= 0:
                raise ValueError(f"--{name.replace('_', '-')} must be a finite number > 0, got {value!r}")
        if not (math.isfinite(self.yellow_margin_m) and self.yellow_margin_m >= 0):
            raise ValueError(f"--yellow-margin-m must be a finite number >= 0, got {self.yellow_margin_m!r}")
        if isinstance(self.sim_priority, bool) or not isinstance(self.sim_priority, int) \
                or not -20 <= self.sim_priority <= 19:
            raise ValueError(f"--sim-priority must be an integer in [-20, 19], got {self.sim_priority!r}")
        steps = 100.0 / self.mocap_rate
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError(f"--mocap-rate must divide the simulator's 100 Hz step rate, got {self.mocap_rate!r}")
        if self.wall_clock and (not self.live or self.rtf != 1.0):
            raise ValueError(f"--wall-clock is for a live session at --rtf 1, got "
                             f"{'--rtf %g' % self.rtf if self.live else '--batch'}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"--seed must be an integer >= 0, got {self.seed!r}")
        bad = [m for m in self.modes if m not in MODES]
        if bad or not self.modes:
            raise ValueError(f"--modes: unknown mode(s) {bad}; expected {', '.join(MODES)}")
        city_map = self.load_map()
        usable = sum(max(city_map.lanes[lid].length - 1.6, 0.0) for lid in city_map.road_lane_ids())
        if usable / self.cars < 1.0:
            raise ValueError(f"--cars {self.cars}: map {city_map.name!r} has room for at most "
                             f"{int(usable)} cars spaced 1 m apart on its road lanes")
        return city_map

    def load_map(self):
        from minicity_common.map import load_map

        try:
            return load_map(self.map_name)
        except (OSError, ValueError, KeyError) as exc:
            raise ValueError(f"--map {self.map_name!r}: {exc}") from None

    def car_modes(self) -> list:
        modes = list(self.modes)
        return (modes + [modes[-1]] * self.cars)[:self.cars]


class _Approach:
    """A signalized approach's stop line in the world: middle, direction along the lane, normal."""

    def __init__(self, iid, approach, city_map):
        self.iid, self.lane_id = iid, approach.lane_id
        self.mid = approach.stop_line.mean(axis=0)
        self.heading = float(city_map.lanes[approach.lane_id].headings[-1])
        self.along = np.array([math.cos(self.heading), math.sin(self.heading)])
        self.normal = np.array([-self.along[1], self.along[0]])


class CityMonitor:
    """Scores a city drive from plain per-tick inputs, one :meth:`update` per control period (50 ms).

    Fed by a :class:`BatchCity` (:func:`batch_inputs`, in :func:`drive`) or by a recorded live bag
    (:func:`score_bag`): the same definitions for both. ``length_m``/``rear_overhang_m``: the cars'
    footprint (rectangle from ``rear_overhang_m`` behind the pose to ``length_m`` ahead of that)."""

    def __init__(self, city_map, names, modes, config: CityEvalConfig, length_m: float, rear_overhang_m: float):
        from minicity_autonomy.planner import load_planner_params

        self.cfg = config
        m = city_map
        self.map = m
        self.names, self.modes = list(names), list(modes)
        self.n = len(self.names)
        self.regions = list(m.intersections) + list(m.roundabouts)
        self.passages = {nm: {r: 0 for r in self.regions} for nm in self.names}
        self.region_now = [None] * self.n
        self.signal_ids = [iid for iid, it in m.intersections.items() if it.control == "signal"]
        self.approaches = [_Approach(iid, ap, m) for iid in self.signal_ids
                           for ap in m.intersections[iid].approaches]
        self.half_lane = 0.5 * m.lane_width + 0.1
        self._before = np.full((self.n, len(self.approaches)), np.nan)   # m of the front bumper before each line
        self._at_line = {}          # (car, approach) -> front bumper before the line, per tick of this standstill
        self.line_stops = []        # (car, m of the front bumper before the line) per standstill at a signal's line
        self._colour = {}        # approach lane -> colour at the previous tick
        self.red_violations, self.yellow_violations = [], []
        self._yellow_watch = {}  # (car, approach lane) -> {"onset", "judge_t", "could_stop"}
        p = load_planner_params()
        self.stop_lag, self.yellow_decel = p.stop_lag, p.yellow_decel
        self.stop_point_m = p.stop_line_margin - p.car_front_reach   # front bumper before the line when stopped
        self.still_since = [None] * self.n
        self.longest_still = [0.0] * self.n
        self.longest_still_at = [None] * self.n
        self.stuck = []
        self._stuck_now = [False] * self.n
        self.fleet_still_since = None
        self.fleet_longest_still = 0.0
        self.deadlocks = []
        self._deadlocked = False
        self.reasons = [dict() for _ in range(self.n)]    # stop reason -> control ticks
        self.ticks = 0
        self.reach = length_m - rear_overhang_m              # rear axle to front bumper
        self.centre_offset = 0.5 * length_m - rear_overhang_m  # rear axle to footprint centre

    @classmethod
    def for_batch(cls, bc, config: CityEvalConfig) -> "CityMonitor":
        p = bc.world.params
        return cls(bc.map, bc.names, bc.modes, config, p.length, p.rear_overhang)

    def _stopping_distance(self, v: float) -> float:
        return v * self.stop_lag + v * v / (2.0 * self.yellow_decel)

    def update(self, t: float, poses, speeds, lights: dict, stop_reasons=None, lanes=None):
        """One control tick at time ``t`` (s): ``poses`` [n, 3] (x m, y m, yaw rad of the rear axle),
        ``speeds`` [n] m/s, ``lights`` {intersection id: {approach lane id: colour or None}},
        ``stop_reasons`` [n] the planner's stop reason ("driving" when none; None: unknown),
        ``lanes`` [n] the planner's lane (None: unknown)."""
        poses, speeds = np.asarray(poses, float), np.asarray(speeds, float)
        stop_reasons = list(stop_reasons) if stop_reasons is not None else [None] * self.n
        lanes = list(lanes) if lanes is not None else [None] * self.n
        self.ticks += 1
        centres = poses[:, :2] + self.centre_offset * np.column_stack((np.cos(poses[:, 2]), np.sin(poses[:, 2])))
        for i in range(self.n):
            x, y = float(centres[i, 0]), float(centres[i, 1])
            region = self.map.in_intersection(x, y) or self.map.in_roundabout(x, y)
            prev = self.region_now[i]
            if prev is not None and region != prev:
                self.passages[self.names[i]][prev] += 1
            self.region_now[i] = region
            reason = stop_reasons[i] or "none"
            self.reasons[i][reason] = self.reasons[i].get(reason, 0) + 1
        self._lights(t, poses, speeds, lights)
        self._standstill(t, poses, speeds, stop_reasons, lanes)

    # ---- lights ------------------------------------------------------------------------------
    def _lights(self, t, poses, speeds, lights):
        front = poses[:, :2] + self.reach * np.column_stack((np.cos(poses[:, 2]), np.sin(poses[:, 2])))
        for k, ap in enumerate(self.approaches):
            colour = lights.get(ap.iid, {}).get(ap.lane_id)
            rel = front - ap.mid
            before = -(rel @ ap.along)
            lateral = np.abs(rel @ ap.normal)
            aligned = np.abs((poses[:, 2] - ap.heading + math.pi) % (2 * math.pi) - math.pi) < math.pi / 3
            on_lane = aligned & (lateral <= self.half_lane)
            if colour == YELLOW and self._colour.get(ap.lane_id) != YELLOW:
                for i in np.flatnonzero(on_lane & (before > 0) & (before < 4.0)):
                    self._yellow_watch[(int(i), ap.lane_id)] = {"onset": t, "judge_t": t + self.cfg.light_delivery_s,
                                                                "could_stop": None}
            now = np.where(on_lane, before, np.nan)
            for key in [key for key in self._yellow_watch if key[1] == ap.lane_id]:
                watch, i = self._yellow_watch[key], key[0]
                if colour != YELLOW:
                    del self._yellow_watch[key]
                elif watch["could_stop"] is None and t >= watch["judge_t"] - 1e-9:
                    room = float(before[i]) - self.stop_point_m - self.cfg.yellow_margin_m
                    watch["could_stop"] = bool(on_lane[i] and before[i] > 0
                                               and self._stopping_distance(max(float(speeds[i]), 0.0)) <= room)
            was = self._before[:, k]
            with np.errstate(invalid="ignore"):
                crossed = np.flatnonzero((was > 0) & (was < 0.5) & (now <= 0))
            for i in crossed:
                event = {"t": round(t, 3), "car": self.names[i], "mode": self.modes[i],
                         "intersection": ap.iid, "approach": ap.lane_id, "colour": colour,
                         "speed_mps": round(float(speeds[i]), 3)}
                watch = self._yellow_watch.get((int(i), ap.lane_id))
                if colour == RED:
                    self.red_violations.append(event)
                elif colour == YELLOW and watch is not None and watch["could_stop"]:
                    self.yellow_violations.append(dict(event, yellow_onset_t=round(watch["onset"], 3)))
            self._before[:, k] = now
            self._colour[ap.lane_id] = colour
            # where the cars stand at the line (the stop point puts the front stop_line_margin -
            # reach before it): one median per standstill of at least STANDSTILL_MIN_S
            with np.errstate(invalid="ignore"):
                standing = on_lane & (speeds < STANDSTILL_MPS) & (np.abs(before) < 0.3)
            for i in range(self.n):
                if standing[i]:
                    self._at_line.setdefault((i, k), []).append((t, float(before[i])))
                elif (i, k) in self._at_line:
                    self._close_line_stop(i, k)

    def _close_line_stop(self, i, k):
        values = self._at_line.pop((i, k))
        if values[-1][0] - values[0][0] >= STANDSTILL_MIN_S - 1e-9:
            self.line_stops.append((self.names[i], float(np.median([b for _, b in values]))))

    def close(self):
        """End the standstills still open at the end of the drive."""
        for i, k in list(self._at_line):
            self._close_line_stop(i, k)

    # ---- standstill, deadlock ----------------------------------------------------------------
    def _standstill(self, t, poses, speeds, stop_reasons, lanes):
        moving = np.abs(speeds) > self.cfg.moving_speed_mps
        for i in range(self.n):
            if moving[i]:
                self.still_since[i] = None
                self._stuck_now[i] = False
                continue
            if self.still_since[i] is None:
                self.still_since[i] = t
            still = t - self.still_since[i]
            if still > self.longest_still[i]:
                self.longest_still[i] = still
                self.longest_still_at[i] = [round(float(v), 2) for v in poses[i, :2]]
            if still > self.cfg.stuck_s and not self._stuck_now[i]:
                self._stuck_now[i] = True
                self.stuck.append({"t": round(t, 3), "car": self.names[i], "mode": self.modes[i],
                                   "since": round(self.still_since[i], 3),
                                   "reason": stop_reasons[i], "lane": lanes[i]})
        held = any(reason in HOLD_BY_LIGHT for reason in stop_reasons)
        if np.any(moving) or held:
            if self._deadlocked:
                self.deadlocks[-1]["until"] = round(t, 3)
            self.fleet_still_since, self._deadlocked = None, False
            return
        if self.fleet_still_since is None:
            self.fleet_still_since = t
        still = t - self.fleet_still_since
        self.fleet_longest_still = max(self.fleet_longest_still, still)
        if still > self.cfg.deadlock_s and not self._deadlocked:
            self._deadlocked = True
            self.deadlocks.append({"since": round(self.fleet_still_since, 3), "until": None,
                                   "reasons": dict(zip(self.names, stop_reasons))})


def spawn_poses(city_map, n: int, seed: int) -> list:
    """n starts (lane_id, s) spread evenly over the road lanes, the phase drawn from the seed."""
    return city_map.spawn_poses(n, np.random.default_rng([seed, 15]))


def build_city(config: CityEvalConfig, city_map=None, spawns=None, detector_params=None):
    """The :class:`BatchCity` of a config: every car on an endless seeded mission, spawned by
    :func:`spawn_poses` (or at ``spawns`` [(lane_id, s)]); ``detector_params``: overrides of
    failure_detector.yaml for the intersection computers."""
    from minicity_autonomy.planner import load_planner_params
    from minicity_experiments.batch_city import BatchCity

    city_map = city_map if city_map is not None else config.check()
    names = [f"car{i + 1}" for i in range(config.cars)]
    planner = load_planner_params(route_mode="mission", mission_kind="endless")
    spawns = spawns if spawns is not None else spawn_poses(city_map, config.cars, config.seed)
    return BatchCity(list(zip(names, config.car_modes())), config.detector, seed=config.seed, scenario=spawns,
                     city_map=city_map, intersection_id=next(iter(city_map.intersections)),
                     planner_params=planner, lane_observation=config.lane_observation,
                     detector_params=detector_params)


def batch_inputs(bc) -> dict:
    """The :meth:`CityMonitor.update` inputs of a :class:`BatchCity` now (ground truth, the
    controllers' lights, the planners' stop reasons and lanes)."""
    w = bc.world
    lights = {iid: {lane: st.colour for lane, st in bc.controllers[iid].signal.state(w.t).items()}
              for iid, it in bc.map.intersections.items() if it.control == "signal"}
    plans = [out.plan if out is not None else None for out in bc.fleet.outputs]
    return {"poses": w.poses, "speeds": w.state[:, 3], "lights": lights,
            "stop_reasons": [(plan.stop_reason or "driving") if plan is not None else None for plan in plans],
            "lanes": [plan.lane_id if plan is not None else None for plan in plans]}


def drive(bc, config: CityEvalConfig, progress=None, setup_s: float = 0.0) -> dict:
    """Run ``bc`` for ``config.minutes`` of sim time scored by a :class:`CityMonitor`; the result
    dict (see :func:`summarize`). ``progress(text)`` gets a line every sim minute."""
    monitor = CityMonitor.for_batch(bc, config)
    n_steps = int(round(config.minutes * 60.0 / bc.world.dt))
    per_tick = max(int(round(bc.control_period_s / bc.world.dt)), 1)
    wall, cpu = time.perf_counter(), time.process_time()
    next_report = bc.world.t + 60.0
    for _ in range(n_steps):
        bc.step()
        if bc.world.steps % per_tick == 0:
            monitor.update(bc.world.t, **batch_inputs(bc))
        if progress is not None and bc.world.t + 1e-9 >= next_report:
            next_report += 60.0
            reached = sum(len(d.planner.mission.reached) for d in bc.fleet.drivers if d.planner.mission is not None)
            progress(f"t {bc.world.t:7.1f} s  wall {time.perf_counter() - wall:7.1f} s  destinations {reached}  "
                     f"collisions {sum(e.kind == 'collision' for e in bc.world.events)}  "
                     f"red {len(monitor.red_violations)}  stuck {len(monitor.stuck)}")
    run_wall_s, run_cpu_s = time.perf_counter() - wall, time.process_time() - cpu
    res = bc.finish()
    departures = {nm: 0 for nm in bc.names}
    collisions = []
    for ev in bc.world.events:
        if ev.kind == "road_departure":
            for k in ev.cars:
                departures[bc.names[k]] += 1
        elif ev.kind == "collision":
            collisions.append({"t": round(ev.t, 3), "cars": [bc.names[k] for k in ev.cars],
                               "x": round(ev.x, 3), "y": round(ev.y, 3)})
    destinations = {nm: len(d.planner.mission.reached) if d.planner.mission is not None else 0
                    for nm, d in zip(bc.names, bc.fleet.drivers)}
    result = summarize(monitor, config, {nm: res.poses[:, i] for i, nm in enumerate(bc.names)}, res.duration_s,
                       collisions, departures, destinations, run_wall_s, setup_s)
    result["overall"].update(detector_estimates=len(res.estimates),
                             cars_flagged_unsafe=sorted({e["vehicle"] for e in res.estimates if e["flagged"]}),
                             warnings_delivered=sum(w["active"] for w in res.warnings),
                             cpu_s=round(run_cpu_s, 1),
                             x_real_time_per_cpu_s=round(result["overall"]["sim_s"] / max(run_cpu_s, 1e-9), 3))
    return result


def run_city_eval(config: CityEvalConfig, progress=None) -> dict:
    """Check the config, build the city and drive it (see :func:`drive`)."""
    city_map = config.check()
    wall = time.perf_counter()
    bc = build_city(config, city_map)
    return drive(bc, config, progress, time.perf_counter() - wall)


# ---- a recorded live session -----------------------------------------------------------------
SIGNAL_COLOURS = {0: RED, 1: GREEN, 2: "warning", 3: YELLOW}   # minicity_msgs/SignalState states


def _stamp_s(header) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


class _SignalTimeline:
    """One intersection's recorded signal_state: the colour per approach at t is the last message's
    at or before t, or, once that message's time_to_change has run out, the next message's."""

    def __init__(self, messages):
        rows = sorted(((_stamp_s(m.header), m) for _, m in messages), key=lambda r: r[0])
        self.t = np.array([r[0] for r in rows])
        self.colours, self.change_at = [], []
        for stamp, m in rows:
            self.colours.append({lane: SIGNAL_COLOURS.get(int(s), "unknown") for lane, s in zip(m.approaches, m.states)})
            self.change_at.append({lane: stamp + float(ttc) for lane, ttc in zip(m.approaches, m.time_to_change)})

    def at(self, t: float) -> dict:
        k = int(np.searchsorted(self.t, t, side="right")) - 1
        if k < 0:
            return {}
        out = dict(self.colours[k])
        if k + 1 < len(self.t):
            for lane, change in self.change_at[k].items():
                if t >= change:
                    out[lane] = self.colours[k + 1].get(lane, out[lane])
        return out


def score_bag(bags, city_map, cars, config: CityEvalConfig, vehicle=None, run_wall_s=None, setup_s=0.0) -> dict:
    """Score a recorded live session (``bags``: its bag paths in order) with :class:`CityMonitor`:
    ground-truth poses (/<car>/ground_truth/pose) interpolated to the 50 ms grid, speeds from their
    differences, the lights from /intersection/<id>/signal_state (:class:`_SignalTimeline`), stop
    reasons from /<car>/plan/status (last at or before t; unknown when not recorded), destinations
    from /<car>/plan/destinations_reached (the last value; when a car's is not recorded,
    destinations are not scored: ``not_scored``), collisions and road departures from /sim/collisions.
    ``cars``: [(name, mode)]; ``vehicle``: the sim's VehicleParams (default its vehicle.yaml)."""
    from minicity_learning.bagio import read_bag, read_messages
    from minicity_sim.vehicle import VehicleParams

    vehicle = vehicle if vehicle is not None else VehicleParams.from_yaml()
    names = [n for n, _ in cars]
    bags = [bags] if isinstance(bags, (str, bytes)) or hasattr(bags, "suffix") else list(bags)
    tracks = {n: ([], []) for n in names}
    recorded, bag_topics = set(), {}
    signal_msgs = {iid: [] for iid in city_map.intersections}
    status = {n: [] for n in names}
    reached = {}
    events = []
    for bag in bags:
        contents = read_bag(bag, pose_topics=[f"/{n}/ground_truth/pose" for n in names])
        recorded |= set(contents.topics)
        bag_topics[bag] = set(contents.topics)
        for n in names:
            stream = contents.streams.get(f"/{n}/ground_truth/pose")
            if stream is not None:
                tracks[n][0].append(stream.t)
                tracks[n][1].append(stream.poses)
        for iid in signal_msgs:
            if f"/intersection/{iid}/signal_state" in contents.topics:
                signal_msgs[iid] += read_messages(bag, f"/intersection/{iid}/signal_state")
        for n in names:
            if f"/{n}/plan/status" in contents.topics:
                status[n] += [(t_ns * 1e-9, m.data) for t_ns, m in read_messages(bag, f"/{n}/plan/status")]
            if f"/{n}/plan/destinations_reached" in contents.topics:
                reached[n] = max([reached.get(n, 0)] + [int(m.data) for _, m in
                                                        read_messages(bag, f"/{n}/plan/destinations_reached")])
        if "/sim/collisions" in contents.topics:
            events += [m for _, m in read_messages(bag, "/sim/collisions")]
    t_of, pose_of = {}, {}
    for n in names:
        if not tracks[n][0] or sum(len(t) for t in tracks[n][0]) < 2:
            raise ValueError(f"{', '.join(map(str, bags))}: no ground-truth poses of {n}")
        t_of[n], pose_of[n] = np.concatenate(tracks[n][0]), np.concatenate(tracks[n][1])
    signal_ids = [iid for iid, it in city_map.intersections.items() if it.control == "signal"]
    missing = [iid for iid in signal_ids if not signal_msgs[iid]]
    if missing:
        raise ValueError(f"{', '.join(map(str, bags))}: no /intersection/<id>/signal_state of {', '.join(missing)}")
    lights = {iid: _SignalTimeline(signal_msgs[iid]) for iid in signal_ids}
    t0, t1 = max(t[0] for t in t_of.values()), min(t[-1] for t in t_of.values())
    grid = np.arange(t0, t1 + 1e-9, 0.05)
    poses = np.empty((len(grid), len(names), 3))
    speeds = np.empty((len(grid), len(names)))
    for i, n in enumerate(names):
        t, p = t_of[n], pose_of[n]
        poses[:, i, 0] = np.interp(grid, t, p[:, 0])
        poses[:, i, 1] = np.interp(grid, t, p[:, 1])
        poses[:, i, 2] = np.interp(grid, t, np.unwrap(p[:, 2]))
        dt = np.diff(t)
        v = np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1])) / np.where(dt > 0, dt, np.inf)
        speeds[:, i] = np.interp(grid, 0.5 * (t[1:] + t[:-1]), v)
    status_t = {n: np.array([r[0] for r in status[n]]) for n in names}
    have_status = all(f"/{n}/plan/status" in recorded for n in names)
    monitor = CityMonitor(city_map, names, [m for _, m in cars], config, vehicle.length, vehicle.rear_overhang)
    for k, t in enumerate(grid):
        reasons = None
        if have_status:
            reasons = []
            for n in names:
                j = int(np.searchsorted(status_t[n], t, side="right")) - 1
                reasons.append(status[n][j][1] if j >= 0 else None)
        monitor.update(float(t), poses[k], speeds[k], {iid: tl.at(float(t)) for iid, tl in lights.items()}, reasons)
    departures = {n: 0 for n in names}
    collisions = []
    for msg in events:
        if msg.kind == "road_departure" and msg.vehicle_a in departures:
            departures[msg.vehicle_a] += 1
        elif msg.kind == "car_car":
            collisions.append({"t": round(_stamp_s(msg.header), 3), "cars": [msg.vehicle_a, msg.vehicle_b],
                               "x": round(msg.location.x, 3), "y": round(msg.location.y, 3)})
    destinations = reached if all(n in reached for n in names) else None
    result = summarize(monitor, config, {n: pose_of[n] for n in names}, float(t1 - t0), collisions, departures,
                       destinations, run_wall_s, setup_s)
    rates = {}
    for iid in signal_ids:
        stamps = lights[iid].t
        rates[iid] = round((len(stamps) - 1) / (stamps[-1] - stamps[0]), 3) if len(stamps) > 1 and \
            stamps[-1] > stamps[0] else 0.0
    result["overall"]["signal_state_rate_hz"] = rates
    # did every car's loop keep its rate (a computer that cannot keep up drops frames and ticks):
    # messages per second of the scored span, by header stamp (the clock the session ran on)
    loop_rates = {}
    for n in names:
        for topic in ("autonomy/cmd_raw", "lane_lines"):
            full = f"/{n}/{topic}"
            if full in recorded:
                stamps = np.array([_stamp_s(m.header) for bag in bags if full in bag_topics[bag]
                                   for _, m in read_messages(bag, full)])
                inside = int(np.count_nonzero((stamps >= t0) & (stamps <= t1)))
                loop_rates.setdefault(n, {})[topic] = round(inside / max(float(t1 - t0), 1e-9), 2)
    result["overall"]["loop_rate_hz"] = loop_rates
    result["clock"] = "wall" if config.wall_clock else "sim"
    if loop_rates:
        result["checks"]["every_car_kept_its_loop_rate"] = all(
            r.get("autonomy/cmd_raw", 0.0) >= MIN_AUTONOMY_HZ and
            (not config.camera or r.get("lane_lines", 0.0) >= MIN_LANE_LINES_SHARE * config.camera_rate)
            for r in loop_rates.values())
        result["passed"] = all(result["checks"].values())
    result["stop_reasons_recorded"] = have_status
    result["not_scored"] = {}
    if destinations is None:
        result["not_scored"]["every_car_reached_a_destination"] = \
            "no /<car>/plan/destinations_reached of " + ", ".join(n for n in names if n not in reached)
    if not have_status:
        result["not_scored"]["held_by_a_light"] = "no /<car>/plan/status recorded: deadlock counts every fleet " \
                                                  "standstill, lights included"
    return result


def summarize(monitor, config, tracks, duration_s, collisions, departures, destinations,
              run_wall_s, setup_s) -> dict:
    """The result dict of a scored drive. ``tracks`` {car: poses [N, 3]} (lane keeping, distance);
    ``collisions`` [{"t", "cars", "x", "y"}]; ``departures`` {car: count}; ``destinations`` {car:
    count} or None (not known: the destination check is left out of the verdict)."""
    from minicity_sim.trajectory_metrics import lateral_offsets

    names, modes = monitor.names, monitor.modes
    nominal = {nm for nm, m in zip(names, modes) if m == "nominal"}
    collisions = [dict(c, nominal_pair=all(nm in nominal for nm in c["cars"])) for c in collisions]
    monitor.close()
    front = np.array([b for nm, b in monitor.line_stops if nm in nominal]) * 100
    line_stops = {"standstills": int(len(front)),
                  "front_before_line_cm_p50": round(float(np.median(front)), 2) if len(front) else None,
                  "front_before_line_cm_p10": round(float(np.percentile(front, 10)), 2) if len(front) else None,
                  "front_before_line_cm_min": round(float(front.min()), 2) if len(front) else None,
                  "past_the_line": int(np.count_nonzero(front < 0)),
                  "planned_cm": round(100 * monitor.stop_point_m, 2) if monitor.stop_point_m is not None else None}
    cars = {}
    for i, nm in enumerate(names):
        poses = np.asarray(tracks[nm], float)
        d = lateral_offsets(monitor.map, poses)
        step = np.hypot(np.diff(poses[:, 0]), np.diff(poses[:, 1]))
        missing = [r for r, k in monitor.passages[nm].items() if k == 0]
        cars[nm] = {
            "mode": modes[i],
            "destinations_reached": destinations[nm] if destinations is not None else None,
            "passages": dict(monitor.passages[nm]),
            "never_passed": missing,
            "distance_m": round(float(step.sum()), 2),
            "mean_speed_mps": round(float(step.sum() / max(duration_s, 1e-9)), 4),
            "lateral_offset_p50_m": round(float(np.percentile(d, 50)), 4) if len(d) else None,
            "lateral_offset_p99_m": round(float(np.percentile(d, 99)), 4) if len(d) else None,
            "road_departures": departures[nm],
            "longest_standstill_s": round(monitor.longest_still[i], 2),
            "longest_standstill_at": monitor.longest_still_at[i],
            "time_share_by_stop_reason": {k: round(v / max(monitor.ticks, 1), 4)
                                          for k, v in sorted(monitor.reasons[i].items(), key=lambda kv: -kv[1])},
        }
    nom = [c for nm, c in cars.items() if nm in nominal]
    p99 = [c["lateral_offset_p99_m"] for c in nom if c["lateral_offset_p99_m"] is not None]
    red = [v for v in monitor.red_violations if v["car"] in nominal]
    yellow = [v for v in monitor.yellow_violations if v["car"] in nominal]
    stuck = [s for s in monitor.stuck if s["car"] in nominal]
    missing = {nm: c["never_passed"] for nm, c in cars.items() if nm in nominal and c["never_passed"]}
    known = destinations is not None
    overall = {
        "destinations_reached": sum(c["destinations_reached"] for c in cars.values()) if known else None,
        "destinations_min_per_car": min(c["destinations_reached"] for c in nom) if nom and known else None,
        "passages": {r: sum(c["passages"][r] for c in cars.values()) for r in monitor.regions},
        "cars_missing_a_passage": missing,
        "collisions_nominal": sum(c["nominal_pair"] for c in collisions),
        "collisions_all": len(collisions),
        "deadlocks": len(monitor.deadlocks),
        "longest_fleet_standstill_not_at_a_light_s": round(monitor.fleet_longest_still, 2),
        "stuck_cars": len(stuck),
        "longest_standstill_s": round(max(monitor.longest_still), 2),
        "line_stops_nominal": line_stops,
        "red_light_violations_nominal": len(red),
        "yellow_violations_nominal": len(yellow),
        "red_light_violations_all": len(monitor.red_violations),
        "road_departures_nominal": sum(c["road_departures"] for c in nom),
        "lateral_offset_p99_m_max": round(max(p99), 4) if p99 else None,
        "lateral_offset_p99_m_median": round(float(np.median(p99)), 4) if p99 else None,
        "sim_s": round(duration_s, 3),
        "wall_s": round(run_wall_s, 1) if run_wall_s is not None else None,
        "setup_wall_s": round(setup_s, 1),
        "x_real_time": round(duration_s / max(run_wall_s, 1e-9), 3) if run_wall_s is not None else None,
    }
    checks = {
        "no_collision_among_nominal_cars": overall["collisions_nominal"] == 0,
        "no_deadlock": overall["deadlocks"] == 0 and overall["stuck_cars"] == 0,
        "no_red_light_violation": overall["red_light_violations_nominal"] == 0,
        "no_yellow_violation": overall["yellow_violations_nominal"] == 0,
        "every_car_reached_a_destination": bool(nom) and known and overall["destinations_min_per_car"] >= 1,
        "every_car_passed_every_intersection_and_roundabout": not missing or not config.require_all_passages,
        "no_road_departure": overall["road_departures_nominal"] == 0,
    }
    if not known:
        del checks["every_car_reached_a_destination"]
    return {
        "command": config_command(config),
        "map": monitor.map.name, "cars": len(names), "minutes": config.minutes, "seed": config.seed,
        "detector": config.detector, "lane_observation": config.lane_observation, "live": config.live,
        "definitions": {"deadlock_s": config.deadlock_s, "stuck_s": config.stuck_s,
                        "moving_speed_mps": config.moving_speed_mps, "light_delivery_s": config.light_delivery_s,
                        "yellow_margin_m": config.yellow_margin_m},
        "regions": monitor.regions,
        "passed": all(checks.values()), "checks": checks, "overall": overall, "per_car": cars,
        "collisions": collisions, "red_light_violations": monitor.red_violations,
        "yellow_violations": monitor.yellow_violations, "deadlocks": monitor.deadlocks, "stuck": monitor.stuck,
    }


def config_command(config: CityEvalConfig) -> str:
    cmd = (f"minicity drive-eval{'' if config.live else ' --batch'} --map {config.map_name} --cars {config.cars} "
           f"--minutes {config.minutes:g} --seed {config.seed}")
    if config.live and config.rtf != 1.0:
        cmd += f" --rtf {config.rtf:g}"
    if config.live and config.wall_clock:
        cmd += " --wall-clock"
    if config.live and config.camera and config.camera_rate != 15.0:
        cmd += f" --camera-rate {config.camera_rate:g}"
    if config.live and config.mocap_rate != 100.0:
        cmd += f" --mocap-rate {config.mocap_rate:g}"
    if config.live and config.sim_priority != 0:
        cmd += f" --sim-priority {config.sim_priority}"
    if config.live and not config.camera:
        cmd += " --no-camera"
    if tuple(config.modes) != ("nominal",):
        cmd += f" --modes {','.join(config.modes)}"
    if config.detector:
        cmd += f" --intersection {config.detector}"
    return cmd


def markdown(result: dict) -> str:
    """A short markdown report of :func:`run_city_eval`'s result."""
    o = result["overall"]
    kind = "Live SIL" if result.get("live") else "Batch city"
    dest = "not recorded" if o["destinations_reached"] is None else \
        f"{o['destinations_reached']} (min per car {o['destinations_min_per_car']})"
    speed = "" if o["x_real_time"] is None else f" (x{o['x_real_time']:.2f} real time, start-up included)"
    if result.get("clock") == "wall":
        speed = " (wall clock: the world at x1 by construction; the loop rates below say whether the cars kept up)"
    wall = "" if o["wall_s"] is None else f" in {o['wall_s']:.0f} wall s"
    lines = [f"# {kind}: {result['cars']} cars, {result['minutes']:g} sim min on `{result['map']}` "
             f"(seed {result['seed']})", "",
             f"`{result['command']}`", "",
             f"Verdict: **{'passed' if result['passed'] else 'FAILED'}** "
             + ", ".join(f"{k.replace('_', ' ')}: {'yes' if v else 'NO'}" for k, v in result["checks"].items()), "",
             f"{o['sim_s']:.0f} sim s{wall}{speed}; destinations reached {dest}; "
             f"collisions among nominal cars {o['collisions_nominal']}; deadlocks {o['deadlocks']}, stuck cars "
             f"{o['stuck_cars']} (longest standstill {o['longest_standstill_s']:.0f} s); red-light violations "
             f"{o['red_light_violations_nominal']}, yellow {o['yellow_violations_nominal']}; road departures "
             f"{o['road_departures_nominal']}; lateral p99 max {100 * (o['lateral_offset_p99_m_max'] or 0):.1f} cm.",
             ""]
    if result.get("callback_errors"):
        lines += [f"Node callbacks that raised during the session: {len(result['callback_errors'])}, first: "
                  f"`{result['callback_errors'][0]}`.", ""]
    for check, why in result.get("not_scored", {}).items():
        lines += [f"Not scored: {check.replace('_', ' ')}: {why}.", ""]
    if "signal_state_rate_hz" in o:
        lines += ["Recorded signal_state rate (Hz): " + ", ".join(f"{k} {v:.2f}" for k, v in
                                                                o["signal_state_rate_hz"].items()) + ".", ""]
    stops = o.get("line_stops_nominal")
    if stops and stops["standstills"]:
        lines += [f"Nominal cars standing at a light's stop line: {stops['standstills']} standstills, front bumper "
                  f"p50 {stops['front_before_line_cm_p50']:.1f} cm before the line (planned "
                  f"{stops['planned_cm']:.1f} cm), p10 {stops['front_before_line_cm_p10']:.1f} cm, min "
                  f"{stops['front_before_line_cm_min']:.1f} cm; {stops['past_the_line']} past the line.", ""]
    if o.get("loop_rate_hz"):
        by_topic = {}
        for rates in o["loop_rate_hz"].values():
            for topic, hz in rates.items():
                by_topic.setdefault(topic, []).append(hz)
        lines += ["Recorded loop rates, slowest car (Hz per second of the session's clock): " + ", ".join(
            f"{topic} {min(v):.2f} (fastest {max(v):.2f})" for topic, v in by_topic.items()) + ".", ""]
    if result["detector"] and "detector_estimates" in o:
        lines += [f"Intersection computers' detector `{result['detector']}`: {o['detector_estimates']} estimates, "
                  f"cars flagged unsafe: {', '.join(o['cars_flagged_unsafe']) or 'none'}, "
                  f"{o['warnings_delivered']} active warnings delivered.", ""]
    regions = result["regions"]
    lines.append("| car | mode | destinations | " + " | ".join(regions) + " | distance m | mean speed m/s | "
                 "p50 cm | p99 cm | departures | longest stop s |")
    lines.append("|" + "---|" * (9 + len(regions)))
    for nm, c in result["per_car"].items():
        p50, p99 = c["lateral_offset_p50_m"], c["lateral_offset_p99_m"]
        reached = "n/a" if c["destinations_reached"] is None else c["destinations_reached"]
        lines.append(f"| {nm} | {c['mode']} | {reached} | "
                     + " | ".join(str(c["passages"][r]) for r in regions)
                     + f" | {c['distance_m']:.0f} | {c['mean_speed_mps']:.3f} | "
                     f"{'' if p50 is None else f'{100 * p50:.1f}'} | {'' if p99 is None else f'{100 * p99:.1f}'} | "
                     f"{c['road_departures']} | {c['longest_standstill_s']:.0f} |")
    lines += ["", "Passages: completed passages through each intersection box / roundabout. "
              f"Deadlock: > {result['definitions']['deadlock_s']:g} s with no car moving and none held by a "
              f"red or yellow light; stuck: one car standing > {result['definitions']['stuck_s']:g} s."]
    if o["cars_missing_a_passage"]:
        lines.append("Never passed: " + "; ".join(f"{nm}: {', '.join(r)}"
                                                  for nm, r in o["cars_missing_a_passage"].items()) + ".")
    return "\n".join(lines) + "\n"

