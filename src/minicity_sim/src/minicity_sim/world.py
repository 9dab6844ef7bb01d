"""The SIL world: N cars on a city map stepped at a fixed dt, with collision and road-departure events.

Free of ROS: the sim node calls :meth:`World.step` once per tick, the headless batch mode calls it as
fast as the CPU allows. Drivers (e.g. the autonomy library) plug in as callbacks run before each
step at their own period.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from minicity_common.map import CityMap, load_map
from minicity_sim.vehicle import Fleet, VehicleParams, colliding_pairs

log = logging.getLogger(__name__)


@dataclass
class Event:
    t: float                 # s, sim time of onset
    kind: str                # "collision" | "road_departure"
    cars: tuple              # car indices involved
    x: float                 # m, world position (midpoint of the cars for collisions)
    y: float

    def names(self, world: "World") -> tuple:
        return tuple(world.names[i] for i in self.cars)


@dataclass
class _Driver:
    fn: object
    period: float | None
    next_time: float = 0.0


class World:
    """N cars on ``city_map``.

    Args:
        city_map: a CityMap or a map name/path for :func:`load_map`.
        n_cars: number of cars, named car1..carN unless ``names`` is given.
        vehicle_params: VehicleParams (default config/vehicle.yaml).
        rng: numpy Generator used for spawn placement (and available to drivers as world.rng).
        dt: s, world step (a multiple of the vehicle integration_dt keeps the delay exact).
        departure_margin_m: m, how far a footprint corner may leave the paved area before it counts
            as a road departure.
        freeze_on_collision: stop cars that collided (speed 0, commands ignored) like a handover.
        contact_check_period_s: s, period of the collision/road-departure checks (default 0.05:
            a car at 0.5 m/s moves 2.5 cm between checks, a tenth of its width, so overlaps are
            not missed; events are stamped with the check time).
    """

    def __init__(self, city_map, n_cars: int = 1, vehicle_params: VehicleParams | None = None,
                 rng=None, dt: float = 0.01, names=None, departure_margin_m: float = 0.05,
                 freeze_on_collision: bool = False, spawn: bool = True,
                 contact_check_period_s: float = 0.05):
        self.map: CityMap = city_map if isinstance(city_map, CityMap) else load_map(city_map)
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"World: dt must be a positive number of seconds, got {dt!r}")
        if int(n_cars) < 1:
            raise ValueError(f"World: n_cars must be >= 1, got {n_cars!r}")
        self.n = int(n_cars)
        self.names = list(names) if names is not None else [f"car{i + 1}" for i in range(self.n)]
        if len(self.names) != self.n:
            raise ValueError(f"World: {len(self.names)} names for {self.n} cars")
        self.rng = rng if rng is not None else np.random.default_rng()
        self.dt = float(dt)
        self.fleet = Fleet(vehicle_params, self.n)
        self.params = self.fleet.params
        self.departure_margin_m = float(departure_margin_m)
        self.freeze_on_collision = bool(freeze_on_collision)
        self.t = 0.0
        self.steps = 0
        self.events: list[Event] = []
        self.colliding: set = set()                  # pairs (i, j) in contact now
        self.off_road = np.zeros(self.n, bool)       # cars currently departed
        self.frozen = np.zeros(self.n, bool)
        self._drivers: list[_Driver] = []
        self.contact_every = max(1, int(round(float(contact_check_period_s) / self.dt)))
        if spawn:
            self.spawn()

    # ---- setup --------------------------------------------------------------------------------
    def spawn(self, lane_poses=None):
        """Place cars at (lane_id, s[, d]) tuples, default spread over the loops by map.spawn_poses."""
        lane_poses = lane_poses if lane_poses is not None else self.map.spawn_poses(self.n, self.rng)
        if len(lane_poses) != self.n:
            raise ValueError(f"World.spawn: {len(lane_poses)} poses for {self.n} cars")
        for i, lp in enumerate(lane_poses):
            x, y, yaw = self.map.pose_at(*lp)
            self.fleet.reset(x, y, yaw, idx=i)
        self._update_contacts(record=False)

    def place(self, i: int, x: float, y: float, yaw: float, speed: float = 0.0):
        """Put car i at a world pose (rear axle), clearing its command history."""
        self.fleet.reset(x, y, yaw, speed, idx=i)
        self.frozen[i] = False

    def add_driver(self, fn, period_s: float | None = None):
        """Register ``fn(world) -> (steer[N], speed[N]) | None`` run before steps every period_s.

        Returning a tuple applies it with :meth:`set_commands`; a driver may instead call
        set_commands/set_command itself (e.g. for a subset of cars). None period = every step.
        """
        if period_s is not None and not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"World.add_driver: period_s must be > 0, got {period_s!r}")
        self._drivers.append(_Driver(fn, period_s, self.t))

    # ---- commands -----------------------------------------------------------------------------
    def set_commands(self, steer, speed) -> np.ndarray:
        """Commands for all cars (rad, m/s); bool[N] accepted (non-finite ones are rejected)."""
        ok = self.fleet.set_commands(steer, speed)
        self._hold_frozen()
        return ok

    def set_command(self, i: int, steer: float, speed: float) -> bool:
        ok = bool(self.fleet.set_commands([steer], [speed], idx=[i])[0])
        self._hold_frozen()
        return ok

    def _hold_frozen(self):
        if np.count_nonzero(self.frozen):     # (a cheaper np.any on bool[N])
            self.fleet.cmd_speed[self.frozen] = 0.0

    # ---- state --------------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """[N,5] x, y, yaw, speed, steer (rear axle, world)."""
        return self.fleet.state

    @property
    def poses(self) -> np.ndarray:
        """[N,3] x, y, yaw (rear axle, world)."""
        return self.fleet.poses

    def footprints(self) -> np.ndarray:
        return self.fleet.footprints()

    # ---- stepping -----------------------------------------------------------------------------
    def step(self, n_steps: int = 1) -> list:
        """Advance n_steps of dt; returns the events that started during them."""
        first = len(self.events)
        for _ in range(int(n_steps)):
            for d in self._drivers:
                if d.period is None or self.t + 1e-9 >= d.next_time:
                    out = d.fn(self)
                    if out is not None:
                        self.set_commands(*out)
                    if d.period is not None:
                        d.next_time += d.period
                        if d.next_time <= self.t:
                            d.next_time = self.t + d.period
            self.fleet.step(self.dt)
            self.steps += 1
            self.t = self.steps * self.dt
            if self.steps % self.contact_every == 0:
                self._update_contacts(record=True)
        return self.events[first:]

    def run(self, duration_s: float) -> list:
        return self.step(int(round(duration_s / self.dt)))

    def _update_contacts(self, record: bool):
        corners = self.fleet.footprints()
        pairs = set(colliding_pairs(corners))
        on = self.map.on_road_many(corners.reshape(-1, 2), self.departure_margin_m)
        off = ~on.reshape(self.n, 4).all(axis=1)
        new_departures = np.flatnonzero(off & ~self.off_road) if record else ()
        if record and (len(new_departures) or not pairs <= self.colliding):
            centre = corners.mean(axis=1)
            for i, j in sorted(pairs - self.colliding):
                x, y = (centre[i] + centre[j]) / 2
                self.events.append(Event(self.t, "collision", (i, j), float(x), float(y)))
                log.info("t=%.2f collision %s-%s", self.t, self.names[i], self.names[j])
                if self.freeze_on_collision:
                    self.frozen[[i, j]] = True
            for i in new_departures:
                self.events.append(Event(self.t, "road_departure", (int(i),),
                                         float(centre[i, 0]), float(centre[i, 1])))
                log.info("t=%.2f road departure %s", self.t, self.names[i])
        self.colliding = pairs
        self.off_road = off
        if np.count_nonzero(self.frozen):
            self.fleet.cmd_speed[self.frozen] = 0.0
            self.fleet.speed[self.frozen] = 0.0
