"""Priority command multiplexer of a car: teleop > safety > autonomy (pure Python, no ROS).

The one selection rule of the car, called by ``nodes/command_mux`` and by the batch SIL:

* Each input has a timeout; a stale input is never selected. A command's age is counted from its
  stamp when it has one: a stamp of 0 (never set) or more than ``stamp_future_tolerance`` in the
  future is stale at once, so a forged or broken stamp cannot keep a command alive.
* Teleop counts only while its deadman is held *and* fresh (:meth:`CommandMux.set_deadman`, no
  older than the teleop timeout); with ``teleop_release: stop`` a released deadman gives a zero
  command (the human is in charge and let go), with ``yield`` lower inputs take over.
* Safety inputs are either commands (``update("safety", ...)``) or latched stop requests
  (:meth:`CommandMux.request_stop`, e.g. an intersection warning) that zero the speed of every
  input below safety until cleared.
* Watchdog: when the selected input goes stale the output is zero speed; lower-priority inputs are
  only selected after ``watchdog_hold`` seconds, so a silent joystick stops the car.
* Every output is clamped to the car's physical limits whatever the source, never reverses unless
  ``allow_reverse``, and moves from the previous output at most at the acceleration, deceleration
  and steering-rate limits (the first output starts from standstill); a stop (speed 0: watchdog,
  stop request, released deadman, a stop command) is passed at once, never slowed by the limits.
"""
import math
from dataclasses import dataclass, field, replace

from minicity_autonomy.limits import Limits, clamp_command, load_limits, rate_limit_command
from minicity_autonomy.package_paths import CONFIG_DIR
from minicity_common.params import ParameterError, load_params_yaml, require_finite

DEFAULT_MUX_PATH = CONFIG_DIR / "mux.yaml"
WATCHDOG = "watchdog"
SAFETY_STOP = "safety/stop"   # reason of the stop request from the safety/stop topic
NONE = "none"


@dataclass
class MuxParams:
    """The command_mux node's parameters (config/mux.yaml; ``limits`` from config/limits.yaml)."""

    priorities: tuple = ("teleop", "safety", "autonomy")
    timeouts: dict = field(default_factory=lambda: {"teleop": 0.2, "safety": 0.2, "autonomy": 0.2})
    teleop_release: str = "stop"
    watchdog_hold: float = 1.0
    rate: float = 50.0
    allow_reverse: bool = False
    stamp_future_tolerance: float = 0.05
    limits: Limits = field(default_factory=Limits)

    def __post_init__(self):
        self.validate("mux")

    def validate(self, origin: str):
        if not isinstance(self.priorities, (list, tuple)):
            raise ParameterError(f"{origin}: 'priorities' must be a list of input names, got {self.priorities!r}")
        self.priorities = tuple(self.priorities)
        if len(set(self.priorities)) != len(self.priorities) or not self.priorities:
            raise ParameterError(f"{origin}: 'priorities' must be distinct input names, got {self.priorities!r}")
        if not isinstance(self.timeouts, dict):
            raise ParameterError(f"{origin}: 'timeouts' must map input names to seconds, got {self.timeouts!r}")
        missing = [s for s in self.priorities if s not in self.timeouts]
        if missing:
            raise ParameterError(f"{origin}: 'timeouts' missing for input(s) {missing}")
        unknown = sorted(set(self.timeouts) - set(self.priorities))
        if unknown:
            raise ParameterError(f"{origin}: 'timeouts' for unknown input(s) {unknown}")
        for name, value in self.timeouts.items():
            require_finite(origin, **{f"timeouts/{name}": value})
            if not value > 0:
                raise ParameterError(f"{origin}: 'timeouts/{name}' must be > 0 s, got {value!r}")
        self.timeouts = {k: float(v) for k, v in self.timeouts.items()}
        if self.teleop_release not in ("stop", "yield"):
            raise ParameterError(f"{origin}: 'teleop_release' must be 'stop' or 'yield', got {self.teleop_release!r}")
        require_finite(origin, watchdog_hold=self.watchdog_hold, rate=self.rate,
                       stamp_future_tolerance=self.stamp_future_tolerance)
        if not self.watchdog_hold >= 0 or not self.rate > 0 or not self.stamp_future_tolerance >= 0:
            raise ParameterError(f"{origin}: need watchdog_hold >= 0 s, rate > 0 Hz, stamp_future_tolerance >= 0 s")
        if not isinstance(self.allow_reverse, bool):
            raise ParameterError(f"{origin}: 'allow_reverse' must be true or false, got {self.allow_reverse!r}")
        if not isinstance(self.limits, Limits):
            raise ParameterError(f"{origin}: 'limits' must be a limits section")
        self.watchdog_hold, self.rate = float(self.watchdog_hold), float(self.rate)
        self.stamp_future_tolerance = float(self.stamp_future_tolerance)


def load_mux_params(path=None, limits_path=None) -> MuxParams:
    """mux.yaml (default: the package's) with the limits of limits.yaml, as car.launch loads them."""
    params = load_params_yaml(MuxParams, path if path is not None else DEFAULT_MUX_PATH, "mux")
    return replace(params, limits=load_limits(limits_path))


@dataclass
class _Input:
    t: float             # s, when it was received (or its stamp, when it carries one)
    steer: float
    speed: float
    deadman: bool
    stamp_ok: bool = True


class CommandMux:
    """Priority mux. ``update`` records an input, ``select(t)`` returns (source, steer, speed)."""

    def __init__(self, params: MuxParams = None, limits: Limits = None):
        self.params = params or MuxParams()
        self.limits = limits or self.params.limits
        # the clamp of every output: no reverse unless the parameter allows it
        self._clamp_limits = self.limits if self.params.allow_reverse else replace(
            self.limits, min_speed=max(self.limits.min_speed, 0.0))
        self._inputs = {}
        self._stop_requests = {}  # reason -> True while active
        self._selected = None  # source selected by the last select()
        self._stale_since = None  # when the selected source went stale (watchdog)
        self._deadman = (False, -math.inf)   # (held, when)
        self._output = (0.0, 0.0)            # last output (steer, speed): the car starts at rest
        self._output_t = None

    def set_deadman(self, t: float, held: bool):
        """The teleop deadman (``teleop/deadman``): held counts only while no older than the teleop timeout."""
        self._deadman = (bool(held), float(t))

    def deadman_held(self, t: float) -> bool:
        held, since = self._deadman
        return held and t - since <= self.params.timeouts.get("teleop", 0.0)

    def update(self, source: str, t: float, steer: float, speed: float, deadman: bool = None,
               stamp: float = None) -> bool:
        """Record a command of ``source`` received at ``t`` (s). ``stamp``: the message's header
        stamp (s) when it has one. ``deadman`` (teleop only): None = the :meth:`set_deadman`
        state at ``t``. Returns False when the command is stale on arrival (its stamp is 0 or
        in the future beyond the tolerance): it is kept, so it is never selected."""
        if source not in self.params.priorities:
            raise ValueError(f"mux: unknown input {source!r}; inputs are {list(self.params.priorities)}")
        if deadman is None:
            deadman = self.deadman_held(t) if source == "teleop" else True
        stamp_ok = True
        if stamp is not None:
            stamp = float(stamp)
            stamp_ok = math.isfinite(stamp) and stamp > 0.0 and stamp - t <= self.params.stamp_future_tolerance
        self._inputs[source] = _Input(float(stamp) if stamp is not None and stamp_ok else float(t),
                                      float(steer), float(speed), bool(deadman), stamp_ok)
        return stamp_ok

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
        if inp is None or not inp.stamp_ok:
            return False
        return -self.params.stamp_future_tolerance <= t - inp.t <= self.params.timeouts[source] + 1e-9

    def _eligible(self, source: str, t: float) -> bool:
        if not self._fresh(source, t):
            return False
        if source == "teleop" and not self._inputs[source].deadman:
            return self.params.teleop_release == "stop"
        return True

    def _limited(self, t: float, source: str, steer: float, speed: float) -> tuple:
        """Clamp, then rate-limit from the previous output: (source, steer, speed)."""
        command = clamp_command(steer, speed, self._clamp_limits)
        dt = 0.0 if self._output_t is None else t - self._output_t
        if dt < 0:            # time went backwards (sim clock reset): restart from the last output
            dt = 0.0
        limited = rate_limit_command(self._output, command, dt, self.limits)
        if command[1] == 0.0:
            limited = (limited[0], 0.0)   # a stop is never delayed: the car brakes as hard as it can
        self._output = limited
        self._output_t = t
        return (source,) + self._output

    def select(self, t: float) -> tuple:
        """(source, steering angle rad, speed m/s) at time ``t``; clamped and rate-limited.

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
                    return self._limited(t, WATCHDOG, steer, 0.0)
        self._stale_since = None
        self._selected = chosen
        if chosen is None:
            return self._limited(t, NONE, 0.0, 0.0)
        inp = self._inputs[chosen]
        steer, speed = inp.steer, inp.speed
        if chosen == "teleop" and not inp.deadman:
            steer, speed = 0.0, 0.0
        elif self._stop_requests and "safety" in priorities and priorities.index(chosen) > priorities.index("safety"):
            return self._limited(t, "safety", steer, 0.0)
        return self._limited(t, chosen, steer, speed)
