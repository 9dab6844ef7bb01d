"""Priority command multiplexer of a car: teleop > safety > autonomy (pure Python, no ROS).

* Each input has a timeout; a stale input is never selected.
* Teleop counts only while its deadman is held; with ``teleop_release: stop`` a released deadman
  gives a zero command (the human is in charge and let go), with ``yield`` lower inputs take over.
* Safety inputs are either commands (``update("safety", ...)``) or latched stop requests
  (:meth:`CommandMux.request_stop`, e.g. an intersection warning) that zero the speed of every
  input below safety until cleared.
* Watchdog: when the selected input goes stale the output is zero speed; lower-priority inputs are
  only selected after ``watchdog_hold`` seconds, so a silent joystick stops the car.
* The output is clamped to the car's physical limits whatever the source.
"""
import math
import os
from dataclasses import dataclass, field

import yaml

from minicity_autonomy.limits import Limits, clamp_command

DEFAULT_MUX_PATH = os.path.join(os.path.dirname(__file__), "..", "..", "config", "mux.yaml")
WATCHDOG = "watchdog"
NONE = "none"


@dataclass
class MuxParams:
    priorities: tuple = ("teleop", "safety", "autonomy")
    timeouts: dict = field(default_factory=lambda: {"teleop": 0.2, "safety": 0.2, "autonomy": 0.2})
    teleop_release: str = "stop"
    watchdog_hold: float = 1.0

    def __post_init__(self):
        self.priorities = tuple(self.priorities)
        if len(set(self.priorities)) != len(self.priorities) or not self.priorities:
            raise ValueError(f"mux: priorities must be distinct input names, got {self.priorities!r}")
        missing = [s for s in self.priorities if s not in self.timeouts]
        if missing:
            raise ValueError(f"mux: timeouts missing for input(s) {missing}")
        for name, value in self.timeouts.items():
            if not (isinstance(value, (int, float)) and value > 0):
                raise ValueError(f"mux: timeouts.{name} must be > 0 s, got {value!r}")
        if self.teleop_release not in ("stop", "yield"):
            raise ValueError(f"mux: teleop_release must be 'stop' or 'yield', got {self.teleop_release!r}")
        if not self.watchdog_hold >= 0:
            raise ValueError(f"mux: watchdog_hold must be >= 0 s, got {self.watchdog_hold!r}")


def load_mux_params(path: str = None) -> MuxParams:
    path = os.path.abspath(path or DEFAULT_MUX_PATH)
    with open(path) as f:
        values = yaml.safe_load(f) or {}
    try:
        return MuxParams(**values)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None


@dataclass
class _Input:
    t: float
    steer: float
    speed: float
    deadman: bool


class CommandMux:
    """Priority mux. ``update`` records an input, ``select(t)`` returns (source, steer, speed)."""

    def __init__(self, params: MuxParams = None, limits: Limits = None):
        self.params = params or MuxParams()
        self.limits = limits or Limits()
        self._inputs = {}
        self._stop_requests = {}  # reason -> True while active
        self._selected = None  # source selected by the last select()
        self._stale_since = None  # when the selected source went stale (watchdog)

    def update(self, source: str, t: float, steer: float, speed: float, deadman: bool = True):
        if source not in self.params.priorities:
            raise ValueError(f"mux: unknown input {source!r}; inputs are {list(self.params.priorities)}")
        self._inputs[source] = _Input(float(t), float(steer), float(speed), bool(deadman))

    def request_stop(self, t: float, active: bool, reason: str = "safety"):
        """Latch (active=True) or clear a stop request that overrides every input below ``safety``."""
        if active:
            self._stop_requests[reason] = float(t)
        else:
            self._stop_requests.pop(reason, None)

    @property
    def stop_requested(self) -> bool:
        return bool(self._stop_requests)

    def _fresh(self, source: str, t: float) -> bool:
        inp = self._inputs.get(source)
        return inp is not None and 0.0 <= t - inp.t <= self.params.timeouts[source] + 1e-9

    def _eligible(self, source: str, t: float) -> bool:
        if not self._fresh(source, t):
            return False
        if source == "teleop" and not self._inputs[source].deadman:
            return self.params.teleop_release == "stop"
        return True

    def select(self, t: float) -> tuple:
        """(source, steering angle rad, speed m/s) at time ``t``; the command is clamped to the limits.

        ``source`` is an input name, ``"watchdog"`` (selected input went stale: zero speed) or
        ``"none"`` (no input at all: zero speed).
        """
        priorities = self.params.priorities
        chosen = next((s for s in priorities if self._eligible(s, t)), None)
        previous = self._selected
        if previous is not None and chosen != previous and not self._eligible(previous, t):
            # the selected input went stale: only a higher-priority input may take over at once
            if chosen is None or priorities.index(chosen) > priorities.index(previous):
                if self._stale_since is None:
                    self._stale_since = t
                if t - self._stale_since < self.params.watchdog_hold:
                    last = self._inputs.get(previous)
                    steer = last.steer if last is not None and math.isfinite(last.steer) else 0.0
                    return (WATCHDOG,) + clamp_command(steer, 0.0, self.limits)
        self._stale_since = None
        self._selected = chosen
        if chosen is None:
            return (NONE, 0.0, 0.0)
        inp = self._inputs[chosen]
        steer, speed = inp.steer, inp.speed
        if chosen == "teleop" and not inp.deadman:
            steer, speed = 0.0, 0.0
        elif self._stop_requests and "safety" in priorities and priorities.index(chosen) > priorities.index("safety"):
            return ("safety",) + clamp_command(steer, 0.0, self.limits)
        return (chosen,) + clamp_command(steer, speed, self.limits)
