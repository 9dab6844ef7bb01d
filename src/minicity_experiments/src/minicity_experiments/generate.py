"""Headless batch SIL data generation: the real autonomy, failure injection and vehicle model -> ROS 1 bags.

The requested hours of driving are split into runs (``run_minutes`` each, one bag per run, ``n_cars``
cars per run), balanced over the requested modes (car j of run i drives ``modes[(i*N + j) % M]``).
Each run is seeded from ``SeedSequence([seed, run index])`` only, so the bags are bit-identical for a
seed whatever the worker count. A run composes:

* :class:`minicity_sim.world.World` (vehicle dynamics, collisions, road departures) stepped at ``dt``;
* :class:`minicity_experiments.driver.FleetDriver` at ``control_period_s`` (the car step: mocap
  localization and stamped perception -> planner -> controller -> noisy / reckless driver -> mux)
  with each car's failure profile drawn from its seeded rng; the cars localize from the same mocap
  poses the bag records;
* lane detections from :class:`minicity_experiments.lane_observation.LaneObservationModel` (measured
  detector errors on the map lines) or, with ``camera=True``, render + real detector per frame;
* :class:`minicity_sim.mocap.Mocap` at 100 Hz (noise, dropouts).

Each bag holds what a live ``record.launch`` recording holds for these topics:
``/vrpn_client_node/<car>/pose`` (geometry_msgs/PoseStamped, noisy mocap, dropouts),
``/<car>/failure_status`` (minicity_msgs/FailureStatus, latched, at the start), ``/<car>/ackermann_cmd``
(ackermann_msgs/AckermannDriveStamped, the mux output at the control rate) and ``/sim/collisions``
(minicity_msgs/CollisionEvent). Stamps are sim time from ``epoch_s``.

Handover: a car off the road for ``off_road_handover_s`` or without ``stuck_min_progress_m`` of progress
for ``stuck_timeout_s`` is handed over (the paper's human intervention): with ``handover: respawn`` it
is taken out of the mocap volume for ``handover_gap_s`` (no pose messages: the dataset splits the stream
there) and put back on the nearest lane; ``end`` ends the run there; ``none`` only records it. Every
handover, departure and collision is in the manifest.
"""
from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import tempfile
import time
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from minicity_common.params import load_params_yaml

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"
DEFAULT_CONFIG = CONFIG_DIR / "generate.yaml"
MANIFEST_NAME = "generate_manifest.json"
HANDOVER_POLICIES = ("respawn", "end", "none")
COMPRESSIONS = ("none", "lz4", "bz2")
SCENARIOS = ("free", "city_traffic")


@dataclass
class GenerateParams:
    """Batch generation settings (units and defaults documented in config/generate.yaml)."""

    run_minutes: float = 5.0
    control_period_s: float = 0.05
    world_dt_s: float = 0.01
    epoch_s: float = 1700000000.0
    map_name: str = "minicity"
    lane_observation: str = ""
    handover: str = "respawn"
    off_road_handover_s: float = 3.0
    stuck_timeout_s: float = 30.0
    stuck_min_progress_m: float = 0.1
    handover_gap_s: float = 2.0
    write_collisions: bool = True
    compression: str = "none"
    status_topic: str = "/{car}/failure_status"
    command_topic: str = "/{car}/ackermann_cmd"
    collision_topic: str = "/sim/collisions"
    scenario: str = "free"
    severity: tuple = ()
    onset_s: tuple = (30.0, 180.0)
    from_start_fraction: float = 0.25
    recover_fraction: float = 0.3
    failure_duration_s: tuple = (60.0, 120.0)
    min_phase_s: float = 20.0

    def validate(self, source: str = "generate params") -> None:
        for name in ("run_minutes", "control_period_s", "world_dt_s", "off_road_handover_s", "stuck_timeout_s",
                     "handover_gap_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"{source}: {name} must be a positive number of {'min' if name == 'run_minutes' else 's'}, "
                                 f"got {v!r}")
        for name in ("epoch_s", "stuck_min_progress_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{source}: {name} must be a number >= 0, got {v!r}")
        ratio = self.control_period_s / self.world_dt_s
        if abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(f"{source}: control_period_s ({self.control_period_s}) must be a multiple of "
                             f"world_dt_s ({self.world_dt_s})")
        if self.handover not in HANDOVER_POLICIES:
            raise ValueError(f"{source}: handover must be one of {', '.join(HANDOVER_POLICIES)}, got {self.handover!r}")
        if self.compression not in COMPRESSIONS:
            raise ValueError(f"{source}: compression must be one of {', '.join(COMPRESSIONS)}, got {self.compression!r}")
        for name in ("status_topic", "command_topic"):
            if "{car}" not in getattr(self, name):
                raise ValueError(f"{source}: {name} must contain {{car}}, got {getattr(self, name)!r}")
        if self.scenario not in SCENARIOS:
            raise ValueError(f"{source}: scenario must be one of {', '.join(SCENARIOS)}, got {self.scenario!r}")
        sev = self.severity
        if sev is None or (isinstance(sev, (list, tuple)) and len(sev) == 0):
            self.severity = ()
        elif (not isinstance(sev, (list, tuple)) or len(sev) != 2
              or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in sev)
              or not 0.0 <= sev[0] <= sev[1] <= 1.0):
            raise ValueError(f"{source}: severity must be [] (each profile's own range) or [low, high] with "
                             f"0 <= low <= high <= 1, got {sev!r}")
        else:
            self.severity = (float(sev[0]), float(sev[1]))
        self.schedule_params(source)

    def schedule_params(self, source: str = "generate params"):
        """The city-traffic scenario's failure schedule settings."""
        from failure_injection.schedule import ScheduleParams

        try:
            sp = ScheduleParams(self.onset_s, self.from_start_fraction, self.recover_fraction,
                                self.failure_duration_s, self.min_phase_s)
        except ValueError as exc:
            raise ValueError(f"{source}: {str(exc).removeprefix('failure schedule: ')}") from None
        self.onset_s, self.failure_duration_s = sp.onset_s, sp.failure_duration_s
        return sp

    def __post_init__(self):
        self.validate()

    @classmethod
    def from_yaml(cls, path=DEFAULT_CONFIG, **overrides) -> "GenerateParams":
        return load_params_yaml(cls, path, "generate config", overrides=overrides)


@dataclass
class RunSpec:
    index: int
    seed: int
    profiles: list          # one failure profile name per car
    duration_s: float
    bag: str                # file name inside the output dir
    camera: bool = False


def plan_runs(hours: float, modes, n_cars: int = 1, seed: int = 0, run_minutes: float = 5.0,
              camera: bool = False) -> list:
    """Split ``hours`` of driving (car-hours) into runs balanced over ``modes``."""
    from failure_injection.modes import MODES
    from failure_injection.profiles import load_profile

    if not (isinstance(hours, (int, float)) and math.isfinite(hours) and hours > 0):
        raise ValueError(f"--hours must be a positive number, got {hours!r}")
    if int(n_cars) < 1:
        raise ValueError(f"--cars must be >= 1, got {n_cars!r}")
    modes = list(modes)
    if not modes:
        raise ValueError("--modes: give at least one mode")
    from failure_injection.profiles import available_profiles

    for m in modes:
        if m not in MODES and m not in available_profiles() and not Path(m).suffix:
            raise ValueError(f"--modes: unknown mode {m!r}; expected a subset of {', '.join(MODES)}, a profile "
                             f"({', '.join(available_profiles())}) or profile yaml paths")
        load_profile(m)  # a bad profile fails here, before any worker starts
    run_s = run_minutes * 60.0
    total_s = hours * 3600.0
    n_runs = max(1, math.ceil(total_s / (run_s * n_cars) - 1e-9))
    # every run but the last is run_s long; the last gets the remainder (at least one control tick)
    specs = []
    for i in range(n_runs):
        dur = run_s if i < n_runs - 1 else max(total_s / n_cars - run_s * (n_runs - 1), 1.0)
        profiles = [modes[(i * n_cars + j) % len(modes)] for j in range(n_cars)]
        tag = "-".join(dict.fromkeys(Path(p).stem for p in profiles))
        specs.append(RunSpec(i, int(seed), profiles, round(dur, 6), f"run_{i:04d}_{tag}.bag", camera))
    return specs


_MAPS: dict = {}


def _load_map(name):
    from minicity_common.map import load_map

    if name not in _MAPS:
        _MAPS[name] = load_map(name)
    return _MAPS[name]


def _lane_pose_near(city, x, y, yaw):
    """A pose on the centreline of the road lane nearest (x, y, yaw): where a person puts the car back."""
    lane_id, s, _ = city.nearest_lane(x, y, yaw)
    lane = city.lanes[lane_id]
    if lane.kind != "road":   # inside a box: put it at the start of the lane after the turn
        lane_id, s = lane.successors[0] if lane.successors else lane_id, 0.3
        lane = city.lanes[lane_id]
    s = float(np.clip(s, 0.1, max(lane.length - 0.6, 0.1)))
    return city.pose_at(lane_id, s, 0.0)


def simulate_run(spec: RunSpec, params: GenerateParams, out_dir) -> dict:
    """Simulate one run into ``out_dir/spec.bag``; returns its manifest entry (never raises)."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    bag_path = Path(out_dir) / spec.bag
    entry = {"index": spec.index, "bag": spec.bag, "profiles": list(spec.profiles),
             "requested_duration_s": spec.duration_s, "camera": spec.camera}
    try:
        if bag_path.exists():          # regenerating into the same directory overwrites the run
            bag_path.unlink()
        entry.update((_simulate_city if params.scenario == "city_traffic" else _simulate)(spec, params, bag_path))
        entry["status"] = "ok"
    except Exception as exc:  # noqa: BLE001 - reported in the manifest, the other runs go on
        entry["status"] = "failed"
        entry["error"] = f"{type(exc).__name__}: {exc}"
        entry["traceback"] = traceback.format_exc(limit=6)
        for p in (bag_path, bag_path.with_name(bag_path.name + ".active")):
            if p.exists():
                p.unlink()
    entry["wall_s"] = round(time.perf_counter() - wall0, 3)
    entry["cpu_s"] = round(time.process_time() - cpu0, 3)    # this process's CPU: robust on a busy machine
    sim = entry.get("duration_s", 0.0)
    entry["x_real_time"] = round(sim / entry["wall_s"], 2) if entry["wall_s"] > 0 else None
    return entry


def _seeds(spec: RunSpec):
    """The run's random streams: ``SeedSequence([seed, run index])`` only (module doc)."""
    return np.random.SeedSequence([int(spec.seed), int(spec.index)])


def _lane_params(params: GenerateParams):
    """The lane observation model's parameters (``params.lane_observation``, default its yaml)."""
    from minicity_experiments.lane_observation import LaneObservationParams

    return LaneObservationParams.from_yaml(params.lane_observation) if params.lane_observation \
        else LaneObservationParams.from_yaml()


def _simulate(spec: RunSpec, params: GenerateParams, bag_path: Path) -> dict:
    """One free run: the cars drive the map on the planners' all-way stop, no intersection
    computer, each in one mode for the whole run; they localize from the poses written to the bag."""
    from minicity_experiments.batch_sil import BatchSil, SessionSeeds
    from minicity_learning.bagio import BagWriter
    from minicity_sim.mocap import MocapParams

    n = len(spec.profiles)
    city = _load_map(params.map_name)
    names = [f"car{j + 1}" for j in range(n)]
    lane_params = _lane_params(params)
    session = BatchSil(city, list(zip(names, spec.profiles)), SessionSeeds(*_seeds(spec).spawn(4)),
                       intersections=False, lanes="camera" if spec.camera else "model", lane_params=lane_params,
                       world_dt_s=params.world_dt_s, control_period_s=params.control_period_s, spawn=None)
    world, fleet = session.world, session.fleet
    mocap_params = MocapParams.from_yaml()
    epoch = float(params.epoch_s)
    pose_topics = [mocap_params.topic(c) for c in names]
    cmd_topics = [params.command_topic.format(car=c) for c in names]
    cars = [_car_entry(names[j], drv.status()) for j, drv in enumerate(fleet.drivers)]
    handovers = _Handovers(params, world, city, cars)
    session.sil.visible_at = handovers.visible
    compression = None if params.compression == "none" else params.compression

    with BagWriter(bag_path, compression=compression) as bag:
        for j, drv in enumerate(fleet.drivers):
            st = drv.status()
            bag.write_failure_status(params.status_topic.format(car=names[j]), epoch, names[j], st["mode"],
                                     st["unsafe"], st["profile"], st["param_names"], st["param_values"])

        def commanded(t):
            _write_commands(bag, cmd_topics, epoch + t, fleet.outputs)
            handovers.check(t)

        session.before_control = lambda t: handovers.place_due(t, fleet.drivers)
        session.after_control = commanded
        _run(session, spec, params, bag, pose_topics, epoch, mocap_params.frame_id, cars, names, handovers)
    return _run_entry(world, cars, handovers.ended, int(session.lanes.frames))


def _run(session, spec, params, bag, pose_topics, epoch, frame_id, cars, names, handovers, before_step=None,
         after_tick=None):
    """Step ``session`` for the run's duration, writing every delivered mocap frame and world event;
    ``before_step(t, tick)`` runs before each world step (``tick``: the step holds a control tick),
    ``after_tick(t)`` after each step that held one (t: the time of the step or tick)."""
    world = session.world
    per_tick = max(int(round(params.control_period_s / params.world_dt_s)), 1)
    for _ in range(int(round(spec.duration_s / world.dt))):
        t = world.t
        tick = world.steps % per_tick == 0
        if before_step is not None:
            before_step(t, tick)
        events = session.step()
        if tick and after_tick is not None:
            after_tick(t)
        for sample in session.last_mocap:
            _write_poses(bag, pose_topics, epoch, sample, world.t, frame_id, cars)
        _write_events(bag, params, epoch, events, cars, names)
        if handovers.ended:
            break


def _write_commands(bag, topics, t, outputs):
    """The mux outputs of one control tick, at bag time ``t``."""
    bag.write_ackermann_frame(topics, t, [(float(out.steering_angle), float(out.speed)) for out in outputs])


class _Handovers:
    """The paper's human intervention (module doc): a car off the road for ``off_road_handover_s``
    or without progress for ``stuck_timeout_s`` is handed over by ``params.handover``; every
    handover lands in its car's manifest entry (``cars``)."""

    def __init__(self, params: GenerateParams, world, city, cars):
        n = world.n
        self.params, self.world, self.city, self.cars = params, world, city, cars
        self.off_since = np.full(n, np.nan)
        self.anchor = world.poses[:, :2].copy()
        self.anchor_t = np.zeros(n)
        self.carried_until = np.full(n, -np.inf)   # respawn: out of the mocap volume until then
        self.pending_place = np.zeros(n, bool)
        self.ended = None
        self.last_xy = world.poses[:, :2].copy()

    def visible(self, t: float) -> np.ndarray:
        """bool[N]: the cars inside the mocap volume at ``t`` (s)."""
        return self.carried_until <= t

    def _hand_over(self, j, t, reason):
        w, p = self.world, self.params
        self.cars[j]["handovers"].append({"t": round(t, 3), "reason": reason,
                                          "x": round(float(w.poses[j, 0]), 3), "y": round(float(w.poses[j, 1]), 3)})
        if p.handover == "end":
            self.ended = f"{self.cars[j]['name']} {reason}"
        elif p.handover == "respawn":
            w.frozen[j] = True
            self.carried_until[j] = t + p.handover_gap_s
            self.pending_place[j] = True
        self.off_since[j] = np.nan
        self.anchor[j] = w.poses[j, :2]
        self.anchor_t[j] = t + p.handover_gap_s

    def place_due(self, t: float, drivers):
        """Put the carried cars whose gap is over back on the nearest lane; they relocalize."""
        w = self.world
        for j in np.flatnonzero(self.pending_place & (t >= self.carried_until)):
            x, y, yaw = _lane_pose_near(self.city, *w.poses[j])
            w.place(int(j), x, y, yaw)
            drivers[j].car.relocalize()          # carried elsewhere: localize from the new poses
            self.pending_place[j] = False
            self.last_xy[j] = (x, y)

    def check(self, t: float):
        """Distance driven, then the off-road and stuck timers, at one control tick."""
        w, p = self.world, self.params
        xy = w.poses[:, :2]
        step = np.hypot(*(xy - self.last_xy).T).tolist()
        pending = self.pending_place.tolist()
        for j in range(w.n):
            if not pending[j]:
                self.cars[j]["distance_m"] += step[j]
        self.last_xy[:] = xy
        # all cars' progress at once: the loop moves only car j's own anchor, after using it
        progress = np.hypot(*(xy - self.anchor).T).tolist()
        off_road = w.off_road.tolist()
        for j in range(w.n):
            if pending[j]:
                continue
            if off_road[j]:
                if math.isnan(self.off_since[j]):
                    self.off_since[j] = t
                elif t - self.off_since[j] >= p.off_road_handover_s:
                    self._hand_over(j, t, "off_road")
                    continue
            else:
                self.off_since[j] = np.nan
            if progress[j] >= p.stuck_min_progress_m:
                self.anchor[j], self.anchor_t[j] = xy[j], t
            elif t - self.anchor_t[j] >= p.stuck_timeout_s:
                self._hand_over(j, t, "stuck")


def _car_entry(name, status) -> dict:
    return {"name": name, "mode": status["mode"], "unsafe": status["unsafe"], "profile": status["profile"],
            "parameters": dict(zip(status["param_names"], status["param_values"])), "handovers": [],
            "road_departures": 0, "collisions": 0, "distance_m": 0.0, "pose_messages": 0}


def _simulate_city(spec: RunSpec, params: GenerateParams, bag_path: Path) -> dict:
    """One city-traffic run: every intersection computer's light or reservations, no detector
    (the detectors are what the data is for), every car on an endless seeded mission, each failing
    car on a :func:`failure_injection.schedule.draw_schedule` schedule with its parameters drawn at
    ``params.severity`` (or its profile's own range)."""
    from failure_injection.profiles import draw_parameters, load_profile
    from failure_injection.schedule import draw_schedule
    from minicity_autonomy.planner import load_planner_params
    from minicity_learning.bagio import BagWriter
    from minicity_experiments.batch_sil import BatchSil, SessionSeeds
    from minicity_sim.mocap import MocapParams

    n = len(spec.profiles)
    city = _load_map(params.map_name)
    lane_params = _lane_params(params)
    s_city, s_spawn, s_schedule, s_draw = _seeds(spec).spawn(4)
    names = [f"car{j + 1}" for j in range(n)]
    spawns = city.spawn_poses(n, np.random.default_rng(s_spawn))
    s_world, s_mocap, s_fleet, s_lanes, _ = np.random.SeedSequence(int(s_city.generate_state(1)[0])).spawn(5)
    session = BatchSil(city, [(nm, "nominal") for nm in names], SessionSeeds(s_world, s_mocap, s_fleet, s_lanes),
                       warnings=False, lane_params=lane_params, world_dt_s=params.world_dt_s,
                       control_period_s=params.control_period_s,
                       planner_params=load_planner_params(route_mode="mission", mission_kind="endless"),
                       spawn=spawns)
    world, fleet = session.world, session.fleet
    schedule_params = params.schedule_params()
    rng_schedule, rng_draw = np.random.default_rng(s_schedule), np.random.default_rng(s_draw)
    severity = params.severity or None
    schedules, drawn = [], []
    for prof_name in spec.profiles:
        prof = load_profile(prof_name)
        schedules.append(draw_schedule(prof_name, prof.unsafe, spec.duration_s, schedule_params, rng_schedule))
        # a car's nominal and failing parameters are drawn once: a failure that stops and the
        # nominal driving around it are the same car's
        drawn.append({"nominal": draw_parameters(load_profile("nominal"), rng_draw),
                      prof_name: draw_parameters(prof, rng_draw, severity=severity) if prof.unsafe
                      else draw_parameters(prof, rng_draw)})
    mocap_params = MocapParams.from_yaml()
    epoch = float(params.epoch_s)
    pose_topics = [mocap_params.topic(c) for c in names]
    cmd_topics = [params.command_topic.format(car=c) for c in names]
    status_topics = [params.status_topic.format(car=c) for c in names]
    cars = []
    compression = None if params.compression == "none" else params.compression
    next_phase = [0] * n

    with BagWriter(bag_path, compression=compression) as bag:
        def switch_due(t):
            for j, phases in enumerate(schedules):
                while next_phase[j] < len(phases) and phases[next_phase[j]].start_s <= t + 1e-9:
                    ph = phases[next_phase[j]]
                    drv = fleet.drivers[j]
                    drv.set_profile(ph.profile, parameters=drawn[j][ph.profile])
                    st = drv.status()
                    bag.write_failure_status(status_topics[j], epoch + t, names[j], st["mode"], st["unsafe"],
                                             st["profile"], st["param_names"], st["param_values"])
                    if next_phase[j] == 0:
                        cars.append(_car_entry(names[j], st))
                    cars[j].setdefault("phases", []).append(
                        {"t": round(t, 3), "profile": st["profile"], "mode": st["mode"], "unsafe": st["unsafe"],
                         "severity": dict(zip(st["param_names"], st["param_values"])).get("severity")})
                    next_phase[j] += 1

        switch_due(0.0)
        for j, prof_name in enumerate(spec.profiles):   # a car is listed under the mode it is scheduled to fail in
            prof = load_profile(prof_name)
            cars[j].update(mode=prof.mode, unsafe=prof.unsafe, profile=prof.name,
                           parameters={k: float(v) for k, v in drawn[j][prof_name].items()})
        handovers = _Handovers(params, world, city, cars)

        def before_step(t, tick):
            if tick:
                switch_due(t)
                handovers.place_due(t, fleet.drivers)
            session.hidden[:] = ~handovers.visible(t + world.dt)

        def after_tick(t):
            _write_commands(bag, cmd_topics, epoch + t, fleet.outputs)
            handovers.check(t)

        _run(session, spec, params, bag, pose_topics, epoch, mocap_params.frame_id, cars, names, handovers,
             before_step, after_tick)
    entry = _run_entry(world, cars, handovers.ended, int(session.lanes.frames) if session.lanes is not None else 0)
    entry["destinations_reached"] = [len(d.planner.mission.reached) if d.planner.mission is not None else 0
                                     for d in fleet.drivers]
    return entry


def _write_poses(bag, topics, epoch, sample, delivered_t, frame_id, cars):
    """A delivered mocap frame's visible poses: header stamp the capture, record time the delivery."""
    seen = sample.visible.nonzero()[0].tolist()
    rows = sample.poses.tolist()
    bag.write_pose_frame([topics[j] for j in seen], epoch + sample.stamp, [rows[j] for j in seen], frame_id,
                         recv_t=epoch + delivered_t)
    for j in seen:
        cars[j]["pose_messages"] += 1


def _write_events(bag, params, epoch, events, cars, names):
    for ev in events:
        for j in ev.cars:
            cars[j]["collisions" if ev.kind == "collision" else "road_departures"] += 1
        if params.write_collisions:
            _write_collision(bag, params.collision_topic, epoch + ev.t, ev, names)


def _run_entry(world, cars, ended, lane_frames) -> dict:
    duration = world.t
    for c in cars:
        c["distance_m"] = round(c["distance_m"], 3)
        c["mean_speed_mps"] = round(c["distance_m"] / duration, 4) if duration > 0 else 0.0
    return {"duration_s": round(duration, 6), "ended_early": ended, "cars": cars,
            "events": [{"t": round(e.t, 3), "kind": e.kind, "cars": [world.names[k] for k in e.cars],
                        "x": round(e.x, 3), "y": round(e.y, 3)} for e in world.events],
            "lane_frames": lane_frames}


def _write_collision(bag, topic, t, ev, names):
    from minicity_learning.bagio import time_to_ns

    st = bag.store.types
    ns = time_to_ns(t)
    who = [names[k] for k in ev.cars]
    msg = st["minicity_msgs/msg/CollisionEvent"](
        header=st["std_msgs/msg/Header"](seq=bag._next_seq(topic), frame_id="world",
                                         stamp=st["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)),
        kind="car_car" if ev.kind == "collision" else ev.kind, vehicle_a=who[0],
        vehicle_b=who[1] if len(who) > 1 else "", location=st["geometry_msgs/msg/Point"](x=ev.x, y=ev.y, z=0.0))
    bag.write_message(topic, t, msg, "minicity_msgs/msg/CollisionEvent")


def check_run_arguments(seed, workers) -> int:
    """Refuse a bad ``--seed`` / ``--workers`` before anything is simulated; returns the worker count
    (None = one per core)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"--seed must be an integer >= 0, got {seed!r}")
    if workers is None:
        return int(os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"--workers must be an integer >= 1, got {workers!r}")
    return int(workers)


def prepare_output_dir(out_dir) -> Path:
    """The output directory, created and proven writable (a probe file) before any run is simulated."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-probe-"):
            pass
    except OSError as exc:
        raise ValueError(f"--out {out}: not a writable directory ({exc.strerror or exc})") from None
    return out


def _worker(args):
    spec, params, out_dir = args
    return simulate_run(spec, params, out_dir)


def generate(out_dir, hours: float = 3.0, modes=None, n_cars: int = 1, seed: int = 0, workers: int | None = None,
             params: GenerateParams | None = None, camera: bool = False, progress: bool = True, echo=print) -> dict:
    """Generate the runs into ``out_dir``; writes and returns the manifest (see module doc)."""
    from failure_injection.modes import MODES

    params = params or GenerateParams.from_yaml()
    modes = list(modes) if modes else list(MODES)
    workers = check_run_arguments(seed, workers)
    _load_map(params.map_name)      # a bad map fails here, before any worker starts
    specs = plan_runs(hours, modes, n_cars, seed, params.run_minutes, camera)
    out = prepare_output_dir(out_dir)
    wall0 = time.perf_counter()
    results = []
    jobs = [(s, params, str(out)) for s in specs]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(sum(s.duration_s for s in specs) * n_cars / 60.0, 2), unit="car-min",
                   desc="generate", dynamic_ncols=True)
    try:
        if workers == 1 or len(specs) == 1:
            it = map(_worker, jobs)
            pool = None
        else:
            pool = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn").Pool(min(workers, len(specs)))
            it = pool.imap_unordered(_worker, jobs)
        for r in it:
            results.append(r)
            if bar is not None:
                bar.update(round(r["requested_duration_s"] * len(r["profiles"]) / 60.0, 2))
                bar.set_postfix(failed=sum(x["status"] != "ok" for x in results))
            if r["status"] != "ok":
                echo(f"generate: run {r['index']} ({r['bag']}) FAILED and was skipped: {r['error']}")
        if pool is not None:
            pool.close()
            pool.join()
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall0
    results.sort(key=lambda r: r["index"])
    ok = [r for r in results if r["status"] == "ok"]
    sim_s = sum(r["duration_s"] for r in ok)
    car_s = sum(r["duration_s"] * len(r["profiles"]) for r in ok)
    cpu_s = sum(r.get("cpu_s", 0.0) for r in results)
    per_mode: dict = {}
    for r in ok:
        for c in r["cars"]:
            m = per_mode.setdefault(c["mode"], {"runs": 0, "hours": 0.0, "handovers": 0, "road_departures": 0,
                                                "collisions": 0})
            m["runs"] += 1
            m["hours"] += r["duration_s"] / 3600.0
            m["handovers"] += len(c["handovers"])
            m["road_departures"] += c["road_departures"]
            m["collisions"] += c["collisions"]
    for m in per_mode.values():
        m["hours"] = round(m["hours"], 4)
    manifest = {
        "version": 1, "seed": int(seed), "hours_requested": hours, "modes": modes, "cars_per_run": int(n_cars),
        "camera_in_the_loop": bool(camera), "workers": workers, "params": asdict(params),
        "runs_total": len(specs), "runs_ok": len(ok), "runs_failed": len(results) - len(ok),
        "sim_hours": round(sim_s / 3600.0, 4), "car_hours": round(car_s / 3600.0, 4), "per_mode": per_mode,
        "wall_s": round(wall, 2), "x_real_time": round(car_s / wall, 1) if wall > 0 else None,
        "cpu_s": round(cpu_s, 2), "x_real_time_per_core": round(car_s / cpu_s, 1) if cpu_s > 0 else None,
        "runs": results,
    }
    (out / MANIFEST_NAME).write_text(json.dumps(manifest, indent=1))
    return manifest
