"""Parameters of the SIL nodes (``nodes/sim``, ``nodes/camera_sim``), loaded with minicity_common.params.

Units and defaults are documented in config/sim.yaml (with vehicle.yaml under ``~vehicle`` and
mocap.yaml under ``~mocap``) and config/camera_sim.yaml (with camera/render.yaml under ``~render``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from minicity_common.params import ParameterError, require_finite
from minicity_sim.camera import RenderParams
from minicity_sim.mocap import MocapParams
from minicity_sim.vehicle import VehicleParams
from minicity_sim.lockstep import LockstepParams
from minicity_sim.sil import PerceptionParams


def car_names(cars, origin: str) -> list:
    """``cars`` as the nodes take it (a count, or a list of names) -> the list of car names."""
    if isinstance(cars, int) and not isinstance(cars, bool) and cars >= 1:
        return [f"car{i + 1}" for i in range(cars)]
    if isinstance(cars, (list, tuple)) and cars and all(isinstance(c, str) and c for c in cars):
        if len(set(cars)) != len(cars):
            raise ParameterError(f"{origin}: 'cars' lists a name twice: {list(cars)}")
        return list(cars)
    raise ParameterError(f"{origin}: 'cars' must be a count >= 1 or a list of names, got {cars!r}")


def check_cpu_priority(nice, origin: str) -> None:
    if isinstance(nice, bool) or not isinstance(nice, int) or not -20 <= nice <= 19:
        raise ParameterError(f"{origin}: 'cpu_priority' must be an integer nice value in [-20, 19], got {nice!r}")


@dataclass
class SimNodeParams:
    """Private parameters of ``nodes/sim``."""

    cars: object = 2                    # count, or list of names
    map: str = "city"                   # map name or yaml path
    seed: int = 0
    duration: float = 0.0               # s of sim time, 0 = run forever
    dt: float = 0.01                    # s, world step
    real_time_factor: float = 1.0       # sim s per wall s on sim time, 0 = as fast as possible
    clock_rate: float = 100.0           # Hz, /clock publications on sim time (a divisor of 1/dt)
    ground_truth_rate: float = 50.0     # Hz, /<car>/ground_truth/pose (a divisor of 1/dt)
    spawn: list = field(default_factory=list)     # optional [lane_id, s] per car
    perception: PerceptionParams = field(default_factory=PerceptionParams)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    mocap: MocapParams = field(default_factory=MocapParams)
    lockstep: LockstepParams = field(default_factory=LockstepParams)
    cpu_priority: int = 0               # nice of the node's scheduling group, 0 = leave it

    def validate(self, origin: str = "sim") -> None:
        self.names = car_names(self.cars, origin)
        check_cpu_priority(self.cpu_priority, origin)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f"{origin}: 'seed' must be an integer >= 0, got {self.seed!r}")
        require_finite(origin, duration=self.duration, dt=self.dt, real_time_factor=self.real_time_factor)
        if self.dt <= 0 or self.duration < 0 or self.real_time_factor < 0:
            raise ParameterError(f"{origin}: need dt > 0, duration >= 0, real_time_factor >= 0 "
                                 f"(got {self.dt}, {self.duration}, {self.real_time_factor})")
        self.clock_every = self._steps_per("clock_rate", origin)
        self.ground_truth_every = self._steps_per("ground_truth_rate", origin)
        if not isinstance(self.spawn, list) or not all(isinstance(s, (list, tuple)) and len(s) == 2
                                                      for s in self.spawn):
            raise ParameterError(f"{origin}: 'spawn' must be a list of [lane_id, s] per car, got {self.spawn!r}")

    def _steps_per(self, name: str, origin: str) -> int:
        """World steps per message of the rate parameter ``name`` (Hz), which must divide 1/dt."""
        rate = getattr(self, name)
        require_finite(origin, **{name: rate})
        steps = 1.0 / (rate * self.dt) if rate > 0 else 0.0
        if steps < 1.0 - 1e-9 or abs(steps - round(steps)) > 1e-6:
            raise ParameterError(f"{origin}: '{name}' must divide the step rate 1/dt = {1.0 / self.dt:g} Hz, "
                                 f"got {rate!r}")
        return int(round(steps))


@dataclass
class CameraSimParams:
    """Private parameters of ``nodes/camera_sim``."""

    intrinsics: str                     # camera_info yaml path
    extrinsics: str                     # mount yaml path (x y z roll pitch yaw in base_link)
    cars: object = 2
    map: str = "city"
    rate: float = 15.0                  # Hz, frames per car
    render: RenderParams = field(default_factory=RenderParams)
    cpu_priority: int = 0             # nice of the node's scheduling group, 0 = leave it

    def validate(self, origin: str = "camera_sim") -> None:
        self.names = car_names(self.cars, origin)
        check_cpu_priority(self.cpu_priority, origin)
        require_finite(origin, rate=self.rate)
        if self.rate <= 0:
            raise ParameterError(f"{origin}: 'rate' must be > 0 Hz, got {self.rate!r}")
