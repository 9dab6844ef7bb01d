"""Missions of a MiniCity car (pure Python, no ROS): seeded destinations and shortest routes.

* :class:`LaneRouter` - shortest lane sequences through the map's successor graph (road lanes,
  the turn lanes of every intersection box, the roundabouts' entry, ring and exit lanes), by
  Dijkstra over lane lengths (:func:`scipy.sparse.csgraph.dijkstra`, all pairs once per map).
* :class:`Mission` - a sequence of destinations ``(lane_id, s)`` on road lanes: ``sequence`` (a
  fixed number, then the car parks at the last one) or ``endless`` (a new random destination each
  time one is reached), drawn from a seeded generator. The planner extends its route lane by lane
  with :meth:`Mission.next_lane`: the lanes of the shortest route to the current destination, and,
  when the route horizon reaches the destination lane, the route on to the next destination
  (planned from the destination point). :meth:`Mission.replan` plans again from wherever the car
  is (it was re-localized or left the route); :meth:`Mission.arrive` counts a destination reached.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MISSION_KINDS = ("endless", "sequence")


@dataclass(frozen=True)
class Destination:
    lane_id: str
    s: float          # m along the lane


class LaneRouter:
    """All-pairs shortest lane routes of a map: the cost of a route is the length of the lanes it
    drives after the first one (every lane has a positive length)."""

    def __init__(self, city_map):
        from scipy.sparse import csr_matrix          # here: the planner imports this module, few cars route
        from scipy.sparse.csgraph import dijkstra

        self.map = city_map
        self.ids = list(city_map.lanes)
        self.index = {lid: k for k, lid in enumerate(self.ids)}
        rows, cols, cost = [], [], []
        for lid, lane in city_map.lanes.items():
            for nxt in lane.successors:
                rows.append(self.index[lid])
                cols.append(self.index[nxt])
                cost.append(max(city_map.lanes[nxt].length, 1e-6))
        n = len(self.ids)
        graph = csr_matrix((cost, (rows, cols)), shape=(n, n))
        self.dist, self.pred = dijkstra(graph, directed=True, return_predecessors=True)

    def _chain(self, a: int, b: int) -> list:
        """Lane ids from index a to index b, both included (b reachable from a)."""
        out = [b]
        while out[-1] != a:
            out.append(int(self.pred[a, out[-1]]))
        return [self.ids[k] for k in reversed(out)]

    def route(self, from_lane: str, from_s: float, to_lane: str, to_s: float) -> list:
        """Shortest lane sequence from station ``from_s`` of ``from_lane`` to station ``to_s`` of
        ``to_lane`` (both lanes included); a destination behind the car on its own lane is reached
        round a loop. ValueError if it cannot be reached."""
        for lid in (from_lane, to_lane):
            if lid not in self.index:
                raise ValueError(f"map {self.map.name!r} has no lane {lid!r}")
        a, b = self.index[from_lane], self.index[to_lane]
        if a == b and to_s >= from_s:
            return [from_lane]
        if a != b:
            if not np.isfinite(self.dist[a, b]):
                raise ValueError(f"map {self.map.name!r}: lane {to_lane!r} is not reachable from {from_lane!r}")
            return self._chain(a, b)
        # round a loop back onto the same lane: through the successor with the shortest way back
        best = None
        for nxt in self.map.lanes[from_lane].successors:
            k = self.index[nxt]
            cost = self.map.lanes[nxt].length + self.dist[k, b]
            if np.isfinite(cost) and (best is None or cost < best[0]):
                best = (cost, k)
        if best is None:
            raise ValueError(f"map {self.map.name!r}: no loop leads back to lane {from_lane!r}")
        return [from_lane] + self._chain(best[1], b)

    def length(self, lanes: list, from_s: float, to_s: float) -> float:
        """m driven along ``lanes`` from station from_s of the first to station to_s of the last."""
        return float(sum(self.map.lanes[lid].length for lid in lanes[:-1]) - from_s + to_s)


class Mission:
    """A car's destinations and the lanes planned to reach them.

    Args:
        city_map: the map; ``router``: its :class:`LaneRouter` (built if not given).
        kind: ``endless`` or ``sequence``; ``count``: destinations of a sequence.
        rng: numpy Generator the destinations are drawn from (seeded: the same mission each run).
        destinations: explicit [(lane_id, s)] instead of drawn ones (a ``sequence`` of them).
        margin: m, drawn destinations keep this far from both ends of their road lane (never on a
            stop line or at a box).
    """

    def __init__(self, city_map, kind: str = "endless", count: int = 3, rng=None, destinations=None,
                 router: LaneRouter = None, margin: float = 0.8):
        if kind not in MISSION_KINDS:
            raise ValueError(f"Mission: kind must be one of {MISSION_KINDS}, got {kind!r}")
        self.map = city_map
        self.router = router if router is not None else LaneRouter(city_map)
        self.kind = kind
        self.rng = rng if rng is not None else np.random.default_rng()
        self.margin = float(margin)
        self._candidates = [lid for lid in city_map.road_lane_ids()
                            if city_map.lanes[lid].length > 2 * self.margin]
        if destinations is not None:
            self.destinations = [Destination(str(lid), float(s)) for lid, s in destinations]
            for d in self.destinations:
                if d.lane_id not in city_map.lanes or not 0 <= d.s <= city_map.lanes[d.lane_id].length:
                    raise ValueError(f"Mission: destination {d} is not on a lane of map {city_map.name!r}")
            self.kind = "sequence"
            if not self.destinations:
                raise ValueError("Mission: an explicit mission needs at least one destination")
        else:
            if not self._candidates:
                raise ValueError(f"Mission: map {city_map.name!r} has no road lane longer than {2 * margin} m")
            if int(count) < 1:
                raise ValueError(f"Mission: count must be >= 1, got {count!r}")
            self.destinations = [self._draw(None)]
            for _ in range(int(count) - 1 if kind == "sequence" else 0):
                self.destinations.append(self._draw(self.destinations[-1]))
        self.index = 0                 # the destination the car drives to now
        self.reached = []              # (t, Destination) in the order reached
        self.lanes = []                # planned lanes, legs concatenated
        self._cursor = -1              # index in self.lanes of the last lane handed to the route
        self._planned = 0              # destinations whose leg is in self.lanes

    def _draw(self, previous) -> Destination:
        choices = [lid for lid in self._candidates if previous is None or lid != previous.lane_id]
        lid = choices[int(self.rng.integers(len(choices)))] if choices else self._candidates[0]
        length = self.map.lanes[lid].length
        return Destination(lid, float(self.rng.uniform(self.margin, length - self.margin)))

    @property
    def done(self) -> bool:
        return self.index >= len(self.destinations)

    @property
    def current(self):
        """The destination the car drives to, or None when a sequence is complete."""
        return None if self.done else self.destinations[self.index]

    @property
    def is_last(self) -> bool:
        return self.kind == "sequence" and self.index == len(self.destinations) - 1

    def _destination(self, k: int):
        while self.kind == "endless" and k >= len(self.destinations):
            self.destinations.append(self._draw(self.destinations[-1]))
        return self.destinations[k] if k < len(self.destinations) else None

    def replan(self, lane_id: str, s: float):
        """Plan from station ``s`` of ``lane_id`` (where the car is) to the current destination."""
        self.lanes, self._cursor, self._planned = [lane_id], 0, self.index
        self._plan_next_leg(lane_id, s)

    def _plan_next_leg(self, from_lane: str, from_s: float) -> bool:
        """Append the legs from (from_lane, from_s) until a lane is added; False when the mission
        has no further destination."""
        while True:
            dest = self._destination(self._planned)
            if dest is None:
                return False
            leg = self.router.route(from_lane, from_s, dest.lane_id, dest.s)
            self._planned += 1
            self.lanes.extend(leg[1:])
            if len(leg) > 1:
                return True
            from_lane, from_s = dest.lane_id, dest.s

    def next_lane(self, lane_id: str):
        """The lane after ``lane_id`` on the mission's route (the planner asks for the lanes in
        order); a lane off the planned route starts a new plan from its start. None when a
        sequence ends there."""
        if not (0 <= self._cursor < len(self.lanes) and self.lanes[self._cursor] == lane_id):
            self.replan(lane_id, 0.0)
        if self._cursor + 1 >= len(self.lanes):
            last = self.destinations[self._planned - 1] if self._planned > 0 else None
            if last is None or last.lane_id != lane_id or not self._plan_next_leg(last.lane_id, last.s):
                return None
        self._cursor += 1
        return self.lanes[self._cursor]

    def arrive(self, t: float):
        """The car reached the current destination at time t (s)."""
        if not self.done:
            self.reached.append((float(t), self.destinations[self.index]))
            self.index += 1
