"""Lockstep of the SIL clock with the cars' control loops (sim time only), as PX4's SITL does.

On a loaded computer the simulator keeps its own pace while a car's lane detection or autonomy
falls behind: the car then steers on old images and weaves, which is the computer's fault, not
the stack's. With lockstep the simulator does not advance sim time while a car's stamped
output (its lane detection, its autonomy command) is more than ``max_lag_s`` of sim time behind
the clock: a slow computer slows the session down (the achieved real-time factor is reported)
instead of changing what the cars do. A topic silent for ``max_wait_s`` of wall time (its node
died or a test killed it) is stalled: the clock goes on without it until it publishes again, so
a dead node never freezes the world.
"""
import math
import struct
from dataclasses import dataclass, field

from minicity_common.params import ParameterError, require_finite


@dataclass
class LockstepParams:
    """``~lockstep/*`` of nodes/sim (config/sim.yaml)."""

    enabled: bool = False
    max_lag_s: float = 0.2          # s of sim time a car's output may lag the clock
    max_wait_s: float = 1.0         # s of wall time the clock waits for one silent topic
    topics: list = field(default_factory=lambda: ["lane_lines", "autonomy/cmd_raw"])   # per car, relative

    def validate(self, origin: str = "lockstep") -> None:
        require_finite(origin, max_lag_s=self.max_lag_s, max_wait_s=self.max_wait_s)
        if self.max_lag_s <= 0 or self.max_wait_s <= 0:
            raise ParameterError(f"{origin}: need max_lag_s > 0 and max_wait_s > 0 "
                                 f"(got {self.max_lag_s}, {self.max_wait_s})")
        if not isinstance(self.topics, list) or not all(isinstance(t, str) and t and not t.startswith("/")
                                                        for t in self.topics):
            raise ParameterError(f"{origin}: 'topics' must be a list of relative topic names, got {self.topics!r}")


def header_stamp(buff: bytes) -> float:
    """The header stamp (s) of a serialized message whose first field is a std_msgs/Header
    (uint32 seq, uint32 secs, uint32 nsecs): read without deserializing the message."""
    if len(buff) < 12:
        return math.nan
    secs, nsecs = struct.unpack_from("<II", buff, 4)
    return secs + nsecs * 1e-9


class Lockstep:
    """Stamps heard per (car, topic) and whether the clock may advance to a sim time."""

    def __init__(self, params: LockstepParams):
        self.params = params
        self._stamp = {}        # (car, topic) -> newest stamp (s, sim)
        self._stalled = set()   # (car, topic) the clock no longer waits for, until heard again
        self._waiting_since = None
        self.held_wall_s = 0.0  # wall time the clock was held, in all
        self.stalls = 0

    def heard(self, car: str, topic: str, stamp: float) -> None:
        key = (car, topic)
        if math.isfinite(stamp) and stamp >= self._stamp.get(key, -math.inf):
            self._stamp[key] = stamp
            self._stalled.discard(key)

    def behind(self, sim_t: float) -> list:
        """(car, topic) heard before, not stalled, and more than max_lag_s behind ``sim_t``."""
        lag = self.params.max_lag_s
        return [k for k, s in self._stamp.items() if k not in self._stalled and sim_t - s > lag]

    def may_advance(self, sim_t: float, wall: float) -> bool:
        """False while the clock should wait at ``sim_t``; True once every output caught up or the
        ones still behind have been waited for max_wait_s (they are stalled from then on)."""
        if not self.params.enabled:
            return True
        late = self.behind(sim_t)
        if not late:
            self._release(wall)
            return True
        if self._waiting_since is None:
            self._waiting_since = wall
        if wall - self._waiting_since >= self.params.max_wait_s:
            self._stalled.update(late)
            self.stalls += len(late)
            self._release(wall)
            return True
        return False

    def _release(self, wall: float) -> None:
        if self._waiting_since is not None:
            self.held_wall_s += wall - self._waiting_since
            self._waiting_since = None

    @property
    def stalled(self) -> list:
        return sorted(self._stalled)
