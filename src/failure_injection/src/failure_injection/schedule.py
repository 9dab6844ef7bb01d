"""Failure schedules: when a failing car's failure starts within a run, and whether it stops again.

A schedule is a list of :class:`Phase` (start time, profile driven from then on), the first at 0 s.
A nominal car has one nominal phase. A failing car either fails from the start (a share
``from_start_fraction``), or drives nominally until an onset drawn from ``onset_s``; a share
``recover_fraction`` of those onsets is followed by a return to nominal driving after a
``failure_duration_s`` draw. Every car draws the same four numbers whatever its branch, so one
car's schedule never shifts another's random stream.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

NOMINAL = "nominal"


@dataclass(frozen=True)
class Phase:
    start_s: float      # s from the start of the run
    profile: str        # failure profile (name or path) driven from start_s on


@dataclass
class ScheduleParams:
    """When failures start and stop (units s and -, defaults in minicity_experiments config/generate.yaml)."""

    onset_s: tuple = (30.0, 180.0)
    from_start_fraction: float = 0.25
    recover_fraction: float = 0.3
    failure_duration_s: tuple = (60.0, 120.0)
    min_phase_s: float = 20.0

    def __post_init__(self):
        self.validate("failure schedule")

    def validate(self, origin: str):
        for name in ("onset_s", "failure_duration_s"):
            v = getattr(self, name)
            if (not isinstance(v, (list, tuple)) or len(v) != 2
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
                    or not 0 <= v[0] <= v[1]):
                raise ValueError(f"{origin}: {name} must be [min, max] s with 0 <= min <= max, got {v!r}")
            setattr(self, name, (float(v[0]), float(v[1])))
        for name in ("from_start_fraction", "recover_fraction"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0:
                raise ValueError(f"{origin}: {name} must be a fraction in [0, 1], got {v!r}")
        v = self.min_phase_s
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{origin}: min_phase_s must be a number of s >= 0, got {v!r}")


def draw_schedule(profile: str, is_failure: bool, duration_s: float, params: ScheduleParams,
                  rng: np.random.Generator) -> list:
    """The phases of one car in a run of ``duration_s``; ``profile`` is the car's failure profile.

    A phase change is never closer than ``min_phase_s`` to the start, to another change or to the
    end of the run: every phase lasts long enough to fill a detector window.
    """
    u_start, u_onset, u_recover, u_duration = rng.random(4)
    if not is_failure:
        return [Phase(0.0, profile)]
    lo, hi = params.onset_s
    onset = lo + u_onset * (hi - lo)
    gap = params.min_phase_s
    if u_start < params.from_start_fraction or onset < gap or onset > duration_s - gap:
        return [Phase(0.0, profile)]
    phases = [Phase(0.0, NOMINAL), Phase(round(onset, 3), profile)]
    if u_recover < params.recover_fraction:
        dlo, dhi = params.failure_duration_s
        end = onset + max(dlo + u_duration * (dhi - dlo), gap)
        if end <= duration_s - gap:
            phases.append(Phase(round(end, 3), NOMINAL))
    return phases


def profile_at(phases, t: float) -> str:
    """The profile a schedule drives at time ``t`` (s)."""
    current = phases[0].profile
    for ph in phases:
        if ph.start_s <= t:
            current = ph.profile
    return current
