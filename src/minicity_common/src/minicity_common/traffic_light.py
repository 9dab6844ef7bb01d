"""What a traffic light shows one approach: the vocabulary shared by the intersection computer's
signal controller (which computes it), the SignalState message (which carries it) and the car's
planner (which obeys it)."""
from __future__ import annotations

import math
from dataclasses import dataclass

RED, YELLOW, GREEN = "red", "yellow", "green"
COLOURS = (RED, YELLOW, GREEN)


@dataclass(frozen=True)
class ApproachLight:
    """The light of one approach as a car last received it."""

    colour: str               # RED | YELLOW | GREEN
    time_to_change_s: float   # s until the colour changes, as published (> 0; inf: never changes)
    stamp: float              # s (ROS time), when the intersection computer computed it

    def __post_init__(self):
        if self.colour not in COLOURS:
            raise ValueError(f"traffic light colour must be one of {COLOURS}, got {self.colour!r}")
        if not (self.time_to_change_s >= 0.0 and math.isfinite(self.stamp)):
            raise ValueError(f"traffic light: time_to_change_s {self.time_to_change_s!r} must be >= 0 "
                             f"and stamp {self.stamp!r} finite")

    def time_to_change_at(self, t: float) -> float:
        """s until the colour changes, seen at time ``t`` (s) rather than at the stamp."""
        return max(0.0, self.time_to_change_s - max(0.0, t - self.stamp))
