"""Fixed-time traffic signal of one intersection, pure Python + numpy: colours and times to change.

A plan (:class:`minicity_common.map.SignalPlan`, read from the map) is a cyclic sequence of phases.
Phase k gives its approaches green for ``green_s``, then yellow for ``yellow_s``, then every
approach is red for ``all_red_s`` before phase k + 1. Phase 0 turns green at t = ``offset_s``
(mod the cycle), t in seconds on the controller's clock (ROS time). Each approach is in exactly one
phase, so it is green, then yellow, then red for the rest of the cycle.

* :func:`conflicting_approaches`: which approaches of an intersection must never be green together,
  from the map (two of their turn paths cross or merge: centre lines closer than
  ``min_separation_m``).
* :func:`validate_plan`: refuses a plan with an approach in no or two phases, a non-positive green
  or yellow, two conflicting approaches in one phase, a zero all-red before a conflicting phase, or
  (optionally) a yellow + all-red shorter than the box clearance time.
* :class:`FixedTimeSignal`: each approach's colour at t and the time to its next change.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations

from scipy.spatial import cKDTree

from minicity_common.traffic_light import GREEN, RED, YELLOW

MIN_SEPARATION_M = 0.30   # m: a 0.25 m wide car plus 5 cm; the two lanes of a road are 0.36 m apart


@dataclass(frozen=True)
class ApproachSignal:
    """What one approach shows at a time t."""

    colour: str               # RED | YELLOW | GREEN
    time_to_change_s: float   # s until the colour changes (> 0)
    next_colour: str          # the colour it changes to


def conflicting_approaches(city_map, intersection_id: str,
                           min_separation_m: float = MIN_SEPARATION_M) -> frozenset:
    """Pairs (frozensets of two arm names) of approaches with a turn path each that cross or merge.

    Paths are compared by their sampled centre lines (2 cm apart): a pair closer than
    ``min_separation_m`` anywhere conflicts.
    """
    it = _intersection(city_map, intersection_id)
    if not (isinstance(min_separation_m, (int, float)) and math.isfinite(min_separation_m)
            and min_separation_m > 0):
        raise ValueError(f"min_separation_m must be a positive number of metres, got {min_separation_m!r}")
    trees = {ap.arm: [cKDTree(city_map.lanes[lid].centerline) for lid in ap.turns.values()]
             for ap in it.approaches}
    out = set()
    for a, b in combinations(sorted(trees), 2):
        if any(ta.count_neighbors(tb, min_separation_m) for ta in trees[a] for tb in trees[b]):
            out.add(frozenset((a, b)))
    return frozenset(out)


def clearance_time_s(city_map, intersection_id: str, speed_mps: float, vehicle_length_m: float) -> float:
    """s a car needs to leave the box on its longest turn path at ``speed_mps`` once its front
    bumper passes the stop line (path length + vehicle length, over the speed)."""
    if not (math.isfinite(speed_mps) and speed_mps > 0 and math.isfinite(vehicle_length_m)
            and vehicle_length_m >= 0):
        raise ValueError(f"clearance_time_s: speed_mps {speed_mps!r} must be > 0 and vehicle_length_m "
                         f"{vehicle_length_m!r} >= 0")
    it = _intersection(city_map, intersection_id)
    longest = max(city_map.lanes[lid].length for ap in it.approaches for lid in ap.turns.values())
    return (longest + vehicle_length_m) / speed_mps


def validate_plan(plan, approach_arms, conflicts=frozenset(), min_clearance_s: float = 0.0) -> None:
    """Raise ValueError (naming the plan's source, the phases and approaches) unless the plan is
    safe to run: see the module docstring. ``conflicts``: pairs of arm names, e.g. from
    :func:`conflicting_approaches`; ``min_clearance_s``: least yellow + all_red before a
    conflicting phase (0 = not checked)."""
    plan.check(approach_arms)
    where = plan.source or "signal plan"
    conflicts = {frozenset(c) for c in conflicts}
    phases = plan.phases
    for k, ph in enumerate(phases):
        for a, b in combinations(ph.approaches, 2):
            if frozenset((a, b)) in conflicts:
                raise ValueError(f"{where}: phase {k} gives green to conflicting approaches {a!r} and {b!r}")
    if len(phases) < 2:
        return
    for k, ph in enumerate(phases):
        nxt = phases[(k + 1) % len(phases)]
        clash = sorted((a, b) for a in ph.approaches for b in nxt.approaches if frozenset((a, b)) in conflicts)
        if not clash:
            continue
        if ph.all_red_s <= 0:
            raise ValueError(f"{where}: phase {k} needs all_red > 0 s before phase {(k + 1) % len(phases)}: "
                             f"approaches {clash[0][0]!r} and {clash[0][1]!r} conflict")
        if ph.yellow_s + ph.all_red_s < min_clearance_s:
            raise ValueError(f"{where}: phase {k}: yellow + all_red = {ph.yellow_s + ph.all_red_s:g} s is "
                             f"shorter than the clearance time {min_clearance_s:g} s before conflicting "
                             f"phase {(k + 1) % len(phases)}")


class FixedTimeSignal:
    """Colours of one intersection's approaches under a fixed-time plan.

    Args:
        plan: a :class:`minicity_common.map.SignalPlan` (validated here).
        approach_arms: the intersection's approach arm names.
        conflicts: pairs of conflicting arm names (see :func:`conflicting_approaches`).
        ids: arm name -> the id reported by :meth:`state` (default: the arm name).
    """

    def __init__(self, plan, approach_arms, conflicts=frozenset(), ids=None, min_clearance_s: float = 0.0):
        validate_plan(plan, approach_arms, conflicts, min_clearance_s)
        self.plan = plan
        self.cycle_s = plan.cycle_s
        self.conflicts = frozenset(frozenset(c) for c in conflicts)
        self.ids = dict(ids) if ids is not None else {arm: arm for arm in approach_arms}
        self._phase_start = []
        start = 0.0
        for ph in plan.phases:
            self._phase_start.append(start)
            start += ph.duration_s
        self._phase_of = {arm: k for k, ph in enumerate(plan.phases) for arm in ph.approaches}

    @classmethod
    def from_map(cls, city_map, intersection_id: str, min_separation_m: float = MIN_SEPARATION_M,
                 min_clearance_s: float = 0.0) -> "FixedTimeSignal":
        """The signal of a map intersection's plan, approaches reported by their lane ids."""
        it = _intersection(city_map, intersection_id)
        if it.signal_plan is None:
            raise ValueError(f"map {city_map.name!r}: intersection {intersection_id!r} has no signal_plan")
        ids = {ap.arm: ap.lane_id for ap in it.approaches}
        return cls(it.signal_plan, list(ids), conflicting_approaches(city_map, intersection_id, min_separation_m),
                   ids, min_clearance_s)

    def _cycle_time(self, t: float, since: float) -> float:
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            raise ValueError(f"FixedTimeSignal: time must be a finite number of seconds, got {t!r}")
        tau = (float(t) - self.plan.offset_s - since) % self.cycle_s
        return 0.0 if tau >= self.cycle_s else tau

    def phase_at(self, t: float):
        """(phase index, "green" | "yellow" | "all_red", s left in that stage) at time t."""
        tau = self._cycle_time(t, 0.0)
        for k, (start, ph) in enumerate(zip(self._phase_start, self.plan.phases)):
            if tau < start + ph.duration_s or k == len(self.plan.phases) - 1:
                into = tau - start
                if into < ph.green_s:
                    return k, GREEN, ph.green_s - into
                if into < ph.green_s + ph.yellow_s:
                    return k, YELLOW, ph.green_s + ph.yellow_s - into
                return k, "all_red", ph.duration_s - into
        raise AssertionError("unreachable")

    def approach_state(self, arm: str, t: float) -> ApproachSignal:
        """Colour of approach ``arm`` at time t and the time to its next change."""
        if arm not in self._phase_of:
            raise KeyError(f"{self.plan.source or 'signal plan'}: no approach {arm!r}; "
                           f"approaches: {sorted(self._phase_of)}")
        k = self._phase_of[arm]
        ph = self.plan.phases[k]
        tau = self._cycle_time(t, self._phase_start[k])
        red_s = self.cycle_s - ph.green_s - ph.yellow_s
        if tau < ph.green_s:
            return ApproachSignal(GREEN, ph.green_s - tau, YELLOW)
        if tau < ph.green_s + ph.yellow_s or red_s <= 0:
            return ApproachSignal(YELLOW, ph.green_s + ph.yellow_s - tau, RED if red_s > 0 else GREEN)
        return ApproachSignal(RED, self.cycle_s - tau, GREEN)

    def state(self, t: float) -> dict:
        """Approach id -> :class:`ApproachSignal` at time t, for every approach."""
        return {self.ids[arm]: self.approach_state(arm, t) for arm in self._phase_of}


def _intersection(city_map, intersection_id):
    try:
        return city_map.intersections[intersection_id]
    except KeyError:
        raise KeyError(f"map {city_map.name!r} has no intersection {intersection_id!r}; it has "
                       f"{', '.join(city_map.intersections)}") from None
