"""The city's safety scenario: a failing car runs a red light into nominal cross traffic on green.

:class:`SignalCrossingScenario` is a BatchCity scenario (``(city_map, drivers, rng) -> (spawns,
routes, info)``) for maps with signalized intersections. Roles by car index:

* car 0, nominal: the cross traffic. It approaches a signalized intersection and reaches its stop
  line ``nominal_arrival_s`` (drawn) after its approach turns green (negative: it arrives on red,
  stops at the line and starts on green);
* car 1, failing (traffic rules off): it approaches on a perpendicular approach, whose light is
  red while car 0's is green (one phase per approach in the city's plans), and reaches its stop
  line ``failing_offset_s`` (drawn) after car 0 enters the box; their turn paths conflict;
* car 2, nominal: queued behind car 0 on the same approach (``follower_gap_m`` behind it) when the
  lane has room, else on a mission like the others;
* cars 3...: nominal, each on a seeded endless mission (:class:`minicity_autonomy.missions.Mission`)
  from a spawn elsewhere in the city (never on the two crossing approach lanes).

The intersection, the two approaches, the green the scenario aims at (the first start of car 0's
green within ``green_window_s``) and the turns are drawn among the combinations for which car 1
can be placed on its approach lane far enough back to arrive on time at its expected speed
(:func:`minicity_experiments.batch_city.expected_travel_time`); the city's long approach lanes
decide which those are. :func:`threat_summary` tells afterwards whether car 1 actually threatened
anyone (shared the box with a nominal car), the colour it and car 0 entered on, and every nominal
car's box entries on red.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CONFLICT_SEPARATION_M = 0.30    # turn paths closer than this cross or merge (a 0.25 m car + 5 cm)


def _conflicting_turns(city_map, ap_a, ap_b, separation_m: float = CONFLICT_SEPARATION_M) -> list:
    """[(turn of a, turn of b)] whose paths through the box come closer than ``separation_m``."""
    from scipy.spatial import cKDTree

    out = []
    for ta, la in sorted(ap_a.turns.items()):
        tree_a = cKDTree(city_map.lanes[la].centerline)
        for tb, lb in sorted(ap_b.turns.items()):
            if tree_a.count_neighbors(cKDTree(city_map.lanes[lb].centerline), separation_m):
                out.append((ta, tb))
    return out


def _green_starts(signal, arm: str, lo: float, hi: float) -> list:
    """Times in [lo, hi] at which approach ``arm`` turns green."""
    t = float(lo)
    state = signal.approach_state(arm, t)
    while state.colour != "red":              # green or yellow now: wait for the red before the next green
        t += state.time_to_change_s + 1e-6
        state = signal.approach_state(arm, t)
    out = []
    g = t + state.time_to_change_s
    while g <= hi:
        out.append(float(g))
        g += signal.cycle_s
    return out


@dataclass
class SignalCrossingScenario:
    """A failing car running a red light into nominal cross traffic on green (see the module).

    Times in sim seconds from the session start (the signal controllers' clock), distances in m.
    """

    intersections: tuple = ()            # ids to draw from; () = every signalized intersection
    green_window_s: tuple = (15.0, 60.0)  # car 0's green must start in this window
    nominal_arrival_s: tuple = (-6.0, 1.0)  # car 0 at its stop line, relative to its green start
    startup_s: float = 1.5               # s from green to a car waiting at the line entering the box
    failing_offset_s: tuple = (0.0, 3.0)  # car 1 at its stop line, after car 0 enters the box
    follower_gap_m: tuple = (0.9, 1.3)   # car 2 behind car 0 (rear axle to rear axle)
    min_spawn_s: float = 0.7             # m from the lane start (a box exit), so no car starts in a box
    spawn_gap_m: float = 1.2             # m between any two spawns
    mission_margin_m: float = 0.8        # destinations keep this far from lane ends

    def options(self, city_map, drivers) -> list:
        """Every feasible (intersection, car 0 approach, car 1 approach, green start, turns)."""
        from intersection_manager.signal_plan import FixedTimeSignal
        from minicity_experiments.batch_city import expected_travel_time

        ids = list(self.intersections) or [iid for iid, it in city_map.intersections.items() if it.signalized]
        out = []
        for iid in ids:
            it = city_map.intersections[iid]
            if not it.signalized:
                raise ValueError(f"SignalCrossingScenario: intersection {iid!r} of map {city_map.name!r} "
                                 f"has no signal plan")
            signal = FixedTimeSignal.from_map(city_map, iid)
            for ap_n in it.approaches:
                for ap_f in it.approaches:
                    turn_diff = abs(abs(math.remainder(it.arms[ap_f.arm] - it.arms[ap_n.arm], 2 * math.pi))
                                    - math.pi / 2)
                    if turn_diff > 0.1:
                        continue                              # not perpendicular
                    turns = _conflicting_turns(city_map, ap_n, ap_f)
                    if not turns:
                        continue
                    lane_f = city_map.lanes[ap_f.lane_id]
                    budget = expected_travel_time(city_map, ap_f.lane_id, self.min_spawn_s, lane_f.length,
                                                  drivers[1])
                    for g in _green_starts(signal, ap_n.arm, *self.green_window_s):
                        latest = max(g + self.nominal_arrival_s[1], g + self.startup_s) + self.failing_offset_s[1]
                        # car 1's light must be red over its whole arrival window
                        if budget >= latest and all(
                                signal.approach_state(ap_f.arm, t).colour == "red"
                                for t in np.linspace(g + self.startup_s, latest, 8)):
                            out.append((iid, ap_n, ap_f, g, turns))
        return out

    def __call__(self, city_map, drivers, rng):
        """-> (spawns [(lane_id, s)], routes [[lane ids] or None], info dict)."""
        from minicity_autonomy.missions import LaneRouter, Mission
        from minicity_experiments.batch_city import CrossingScenario, expected_travel_time

        n = len(drivers)
        if n < 2:
            raise ValueError("SignalCrossingScenario needs at least two cars")
        options = self.options(city_map, drivers)
        if not options:
            raise ValueError(f"SignalCrossingScenario: no signalized approach of map {city_map.name!r} lets car 1 "
                             f"({drivers[1].mode}) arrive on red while the cross traffic's green starts in "
                             f"{self.green_window_s} s")
        iid, ap_n, ap_f, g, turns = options[int(rng.integers(len(options)))]
        turn_n, turn_f = turns[int(rng.integers(len(turns)))]
        placer = CrossingScenario(intersection_id=iid, min_spawn_s=self.min_spawn_s)
        t_arrive_n = g + float(rng.uniform(*self.nominal_arrival_s))
        s_n = placer._station_for_time(city_map, ap_n.lane_id, t_arrive_n, drivers[0])
        # when car 0 will enter the box: on arrival if green, else when its green has started
        lane_n = city_map.lanes[ap_n.lane_id]
        t_arrive_n = expected_travel_time(city_map, ap_n.lane_id, s_n, lane_n.length, drivers[0])
        t_enter_n = max(t_arrive_n, g + self.startup_s)
        t_arrive_f = t_enter_n + float(rng.uniform(*self.failing_offset_s))
        s_f = placer._station_for_time(city_map, ap_f.lane_id, t_arrive_f, drivers[1])
        spawns = [(ap_n.lane_id, s_n), (ap_f.lane_id, s_f)]
        routes = [[ap_n.lane_id, ap_n.turns[turn_n], ap_n.exit_lanes[turn_n]],
                  [ap_f.lane_id, ap_f.turns[turn_f], ap_f.exit_lanes[turn_f]]]
        roles = ["cross_traffic", "red_light_runner"]
        follower = None
        if n >= 3:
            gap = float(rng.uniform(*self.follower_gap_m))
            if s_n - gap >= self.min_spawn_s:
                follower = (ap_n.lane_id, s_n - gap)
                spawns.append(follower)
                follow_turn = list(ap_n.turns)[int(rng.integers(len(ap_n.turns)))]
                routes.append([ap_n.lane_id, ap_n.turns[follow_turn], ap_n.exit_lanes[follow_turn]])
                roles.append("queued_behind_cross_traffic")
        n_mission = n - len(spawns)
        if n_mission:
            router = LaneRouter(city_map)
            taken = [np.asarray(city_map.pose_at(lid, s)[:2]) for lid, s in spawns]
            avoid = {ap_n.lane_id, ap_f.lane_id}
            candidates = [c for c in city_map.spawn_poses(8 * n_mission + 8, rng, min_gap_m=self.min_spawn_s)
                          if c[0] not in avoid]
            rng.shuffle(candidates)
            for lid, s in candidates:
                if len(spawns) == n:
                    break
                xy = np.asarray(city_map.pose_at(lid, s)[:2])
                if all(np.hypot(*(xy - p)) >= self.spawn_gap_m for p in taken):
                    spawns.append((lid, s))
                    taken.append(xy)
                    routes.append(None)
                    roles.append("mission")
            if len(spawns) < n:
                raise ValueError(f"SignalCrossingScenario: no room for {n} cars on map {city_map.name!r}")
            for drv, role in zip(drivers, roles):
                if role == "mission":
                    drv.planner.mission = Mission(city_map, "endless", rng=np.random.default_rng(int(rng.integers(2 ** 63))),
                                                  router=router, margin=self.mission_margin_m)
        info = {"intersection": iid, "approaches": [ap_n.lane_id, ap_f.lane_id], "arms": [ap_n.arm, ap_f.arm],
                "turns": [turn_n, turn_f], "green_start_s": round(g, 3), "roles": roles,
                "target_arrival_s": [round(t_arrive_n, 3), round(t_arrive_f, 3)],
                "options": len(options)}
        return spawns, routes, info


def _box_of(city_map, xy) -> str:
    """Id of the intersection whose centre is nearest (the box a car inside some box is in)."""
    ids = list(city_map.intersections)
    centres = np.array([city_map.intersections[i].center for i in ids])
    return ids[int(np.argmin(np.hypot(*(centres - np.asarray(xy)[None]).T)))]


def threat_summary(res, city_map, failing: int = 1, approach_lanes: dict = None) -> dict:
    """What a failing car did at the boxes of one :class:`BatchCityResult` (record ticks).

    -> {"threatened": the failing car was inside a box while a nominal car was inside the same box,
    "shared_box_s": how long, "failing_entry_colour": colour of its approach's light when it first
    entered a box (None: it never did or came from no signalized approach), "nominal_red_entries":
    [(car, intersection, t)] box entries of nominal cars on red}.
    """
    from intersection_manager.signal_plan import FixedTimeSignal

    t, poses, in_box = res.t, res.poses, res.in_box
    names = res.names
    signals = {iid: FixedTimeSignal.from_map(city_map, iid) for iid, it in city_map.intersections.items()
               if it.signalized}
    approach_arm = {(iid, a.lane_id): a.arm for iid, it in city_map.intersections.items() for a in it.approaches}
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    box = np.full(in_box.shape, "", dtype=object)
    for k, i in zip(*np.nonzero(in_box)):
        box[k, i] = _box_of(city_map, poses[k, i, :2])
    shared = 0
    for k in np.flatnonzero(in_box[:, failing]):
        if any(box[k, j] == box[k, failing] and not res.unsafe[j] for j in range(len(names)) if j != failing):
            shared += 1
    entries = []     # (car index, intersection, t, colour or None)
    for i in range(len(names)):
        for k in np.flatnonzero(in_box[1:, i] & ~in_box[:-1, i]) + 1:
            iid = box[k, i]
            colour = None
            if iid in signals:
                lane_id, _, _ = city_map.nearest_lane(*poses[k - 1, i, :3])
                arm = approach_arm.get((iid, lane_id))
                if arm is not None:
                    colour = signals[iid].approach_state(arm, float(t[k])).colour
            entries.append((i, iid, float(t[k]), colour))
    first_failing = next((e for e in entries if e[0] == failing), None)
    return {"threatened": shared > 0, "shared_box_s": round(shared * dt, 3),
            "failing_entry_colour": first_failing[3] if first_failing else None,
            "failing_entry_box": first_failing[1] if first_failing else None,
            "nominal_red_entries": [(names[i], iid, round(tk, 3)) for i, iid, tk, c in entries
                                    if c == "red" and not res.unsafe[i]]}
