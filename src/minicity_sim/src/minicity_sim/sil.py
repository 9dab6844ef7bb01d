"""The SIL world, composed once: the cars' dynamics with their motion capture and obstacle sensor.

``nodes/sim`` publishes what :class:`SilWorld` produces; the batch SIL
(:mod:`minicity_experiments.batch_sil`) hands the same to its cars in-process. Both build it with
:func:`build_sil_world`, so a change to the world or its sensors reaches every SIL.

* :attr:`SilWorld.world`: :class:`minicity_sim.world.World` (vehicle model, collisions, departures);
* :meth:`SilWorld.mocap_frames`: the motion-capture frames delivered by now
  (:class:`minicity_sim.mocap.Mocap`: capture stamp, delivery time, noise and artefacts), without
  the cars that are out of the mocap volume (:attr:`SilWorld.hidden`, or ``visible_at(stamp)``);
* :meth:`SilWorld.perceive`: the lidar stand-in's reports of the other cars
  (:func:`minicity_sim.perception.perceived_cars`) when one is due at the sensor's rate.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from minicity_common.params import ParameterError, load_params_yaml, require_finite
from minicity_sim.mocap import CONFIG_DIR, Mocap, MocapParams
from minicity_sim.perception import perceived_cars
from minicity_sim.world import World


@dataclass
class PerceptionParams:
    """The lidar stand-in of ``nodes/sim``: other cars a car's own sensors see."""

    range_m: float = 3.0
    fov_rad: float = 2.1
    rate: float = 10.0

    def validate(self, origin: str = "perception") -> None:
        require_finite(origin, range_m=self.range_m, fov_rad=self.fov_rad, rate=self.rate)
        for name in ("range_m", "fov_rad", "rate"):
            if getattr(self, name) <= 0:
                raise ParameterError(f"{origin}: '{name}' must be > 0, got {getattr(self, name)!r}")
        self.range_m, self.fov_rad, self.rate = float(self.range_m), float(self.fov_rad), float(self.rate)

    @classmethod
    def from_yaml(cls, path=None) -> "PerceptionParams":
        """The ``perception:`` section of the sim node's yaml (default config/sim.yaml)."""
        return load_params_yaml(cls, path if path is not None else CONFIG_DIR / "sim.yaml", "sim",
                                section="perception")


class SilWorld:
    """A :class:`World` with its motion capture and obstacle sensor (see the module doc).

    ``visible_at``: optional ``stamp -> bool[N]``, the cars inside the mocap volume at a frame's
    capture stamp (a car being carried is not); :attr:`hidden` (bool[N]) hides cars as well.
    """

    def __init__(self, world: World, mocap: Mocap | None, perception: PerceptionParams, visible_at=None):
        self.world = world
        self.mocap = mocap
        self.perception = perception
        self.hidden = np.zeros(world.n, bool)
        self.visible_at = visible_at
        self._sense_period = 1.0 / perception.rate
        self._next_sense = world.t
        self._none_seen = [np.zeros((0, 3))]

    def step(self) -> list:
        """One world step of dt (the registered drivers first); the events that started in it."""
        return self.world.step()

    def mocap_frames(self) -> list:
        """The :class:`~minicity_sim.mocap.MocapSample` frames delivered by the world's time, oldest
        first, each without the cars out of the mocap volume."""
        frames = self.mocap.poll(self.world.t, self.world.poses)
        if not frames:
            return frames
        if self.visible_at is not None:
            frames = [s._replace(visible=s.visible & self.visible_at(s.stamp)) for s in frames]
        if self.hidden.any():
            frames = [s._replace(visible=s.visible & ~self.hidden) for s in frames]
        return frames

    def perceive(self):
        """Each car's report of the cars it sees ([M_i, 3] in its base_link), when one is due at the
        world's time (the sensor's rate; a late call reports now and the next one period later),
        else None."""
        t = self.world.t
        if t + 1e-9 < self._next_sense:
            return None
        self._next_sense += self._sense_period
        if self._next_sense <= t:
            self._next_sense = t + self._sense_period
        if self.world.n == 1:
            return self._none_seen
        return perceived_cars(self.world.poses, self.perception.range_m, self.perception.fov_rad)


def build_sil_world(city_map, names, *, world_rng, mocap_rng=None, dt: float = 0.01, vehicle_params=None,
                    mocap_params: MocapParams | None = None, perception: PerceptionParams | None = None,
                    spawn=None, visible_at=None) -> SilWorld:
    """The one place a SIL world is built.

    ``world_rng`` draws the default spawn (``spawn`` None: :meth:`CityMap.spawn_poses`; or a list of
    (lane_id, s[, d]) per car; False: not yet, the caller spawns with ``world.spawn``);
    ``mocap_rng`` the motion capture's noise and artefacts (None: no motion capture, the caller
    brings its own). ``perception`` defaults to config/sim.yaml's.
    """
    world = World(city_map, len(names), vehicle_params, rng=world_rng, dt=dt, names=list(names), spawn=False)
    if spawn is not False:
        world.spawn([tuple(s) for s in spawn] if spawn is not None else None)
    return attach_sensors(world, mocap_rng, mocap_params, perception, visible_at)


def attach_sensors(world: World, mocap_rng=None, mocap_params: MocapParams | None = None,
                   perception: PerceptionParams | None = None, visible_at=None) -> SilWorld:
    """A built world's motion capture (``mocap_rng`` None: none) and obstacle sensor."""
    mocap = None
    if mocap_rng is not None:
        mocap = Mocap(mocap_params or MocapParams.from_yaml(), world.n, mocap_rng,
                      occlusion_zones=world.map.mocap_occlusion_zones)
    return SilWorld(world, mocap, perception or PerceptionParams.from_yaml(), visible_at=visible_at)
