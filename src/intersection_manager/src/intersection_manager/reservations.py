"""AIM-style reservation manager of one intersection (Dresner & Stone), pure Python + numpy.

The intersection box's bounding square is cut into square tiles of ``tile_size_m`` and time into
slots of ``time_slot_s``. A request (vehicle, approach lane, turn, expected arrival time of the
front bumper at the stop line, crossing speed) is simulated along the turn path's centre line at
constant speed with the car's footprint (grown by ``spatial_buffer_m`` on every side) to get the
(tile, slot) cells it occupies. It is granted iff none of those cells, dilated by
``temporal_buffer_s`` in time, is held by another grant or by the block of a flagged unsafe
vehicle; first come, first served.

Occupancy per path is precomputed once (tiles covered by the footprint at every station, exact
rectangle/square overlap by separating axes), so a request is a few vectorised numpy operations
(well under 1 ms). Grants live in a ring table ``owner[slot % H, tile]`` of reservation ids;
each ring row remembers which absolute slot it holds, so stale rows read as free without clearing.

Times are seconds on one clock (ROS time), positions metres in the world frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "config" / "reservation_manager.yaml"

GREEN, RED, WARNING = "green", "red", "warning"
# rejection reasons
UNKNOWN_VEHICLE = "unknown_vehicle"
FLAGGED_UNSAFE = "flagged_unsafe"
CONFLICT = "conflict"
UNSAFE_BLOCK = "unsafe_block"
INVALID_REQUEST = "invalid_request"
BEYOND_HORIZON = "beyond_horizon"

_EPS = 1e-9


@dataclass
class ReservationParams:
    """Parameters of :class:`ReservationManager` (documented in config/reservation_manager.yaml)."""

    tile_size_m: float = 0.1
    time_slot_s: float = 0.1
    vehicle_length_m: float = 0.50
    vehicle_width_m: float = 0.25
    spatial_buffer_m: float = 0.05
    temporal_buffer_s: float = 0.5
    horizon_s: float = 60.0
    expiry_margin_s: float = 2.0
    unsafe_horizon_s: float = 10.0
    min_speed_mps: float = 0.05
    max_speed_mps: float = 1.5
    arrival_tolerance_s: float = 0.5
    request_memory_s: float = 5.0
    known_vehicles: list = field(default_factory=list)

    def validate(self, source: str = "reservation parameters") -> None:
        positive = ("tile_size_m", "time_slot_s", "vehicle_length_m", "vehicle_width_m",
                    "horizon_s", "unsafe_horizon_s", "min_speed_mps", "max_speed_mps")
        non_negative = ("spatial_buffer_m", "temporal_buffer_s", "expiry_margin_s",
                        "arrival_tolerance_s", "request_memory_s")
        for name in positive + non_negative:
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
                raise ValueError(f"{source}: {name}={val!r} must be a finite number")
            if name in positive and val <= 0:
                raise ValueError(f"{source}: {name}={val!r} must be > 0")
            if val < 0:
                raise ValueError(f"{source}: {name}={val!r} must be >= 0")
        if self.min_speed_mps > self.max_speed_mps:
            raise ValueError(f"{source}: min_speed_mps={self.min_speed_mps} > max_speed_mps={self.max_speed_mps}")
        if not isinstance(self.known_vehicles, (list, tuple)) or not all(
                isinstance(v, str) for v in self.known_vehicles):
            raise ValueError(f"{source}: known_vehicles must be a list of vehicle id strings, "
                             f"got {self.known_vehicles!r}")


@dataclass
class Reservation:
    """A grant: the car may occupy the box from valid_from to valid_until (s)."""

    id: int
    vehicle_id: str
    lane_id: str
    turn: str
    arrival_time: float
    speed: float
    valid_from: float
    valid_until: float
    granted_at: float
    cell_slots: np.ndarray = field(repr=False, default=None)   # [C] absolute slot index
    cell_tiles: np.ndarray = field(repr=False, default=None)   # [C] flat tile index


@dataclass
class Decision:
    """Answer to a request: granted with a reservation, or rejected with a reason."""

    granted: bool
    reservation: Reservation | None = None
    reason: str = ""
    conflicts_with: tuple = ()      # vehicle ids whose grant or unsafe block is in the way
    detail: str = ""


@dataclass
class UnsafeBlock:
    """All paths of one approach kept free for a flagged vehicle from t_from to t_until (s)."""

    vehicle_id: str
    lane_id: str | None
    t_from: float
    t_until: float
    tiles: np.ndarray = field(repr=False, default=None)         # bool [T]


@dataclass
class SignalState:
    """Display state of one approach: green / red / warning, at its stop line."""

    lane_id: str
    state: str
    head_vehicle: str | None
    reservation_id: int | None
    stop_line: np.ndarray = field(repr=False, default=None)     # [2, 2] world m
    heading: float = 0.0                                          # rad, direction of travel


@dataclass
class _PathOccupancy:
    lane_id: str
    turn: str
    turn_lane_id: str
    length: float
    s0: float                 # station of the footprint centre of row 0 (m)
    ds: float
    csum: np.ndarray          # [n+1, T] int32 cumulative row counts of occ
    swept: np.ndarray         # bool [T], tiles covered anywhere along the path


def footprint_tiles(centers, headings, half_length, half_width, tile_centers, tile_half) -> np.ndarray:
    """bool [N, T]: does the rectangle at each pose overlap each axis-aligned square tile.

    Exact separating-axis test between the oriented rectangle (centre ``centers`` [N,2], heading
    ``headings`` [N] rad, half extents m) and the squares of half side ``tile_half`` centred at
    ``tile_centers`` [T,2]. Touching edges do not count as overlap.
    """
    c, s = np.cos(headings)[:, None], np.sin(headings)[:, None]
    ac, as_ = np.abs(c), np.abs(s)
    dx = tile_centers[None, :, 0] - centers[:, 0:1]
    dy = tile_centers[None, :, 1] - centers[:, 1:2]
    return ((np.abs(dx) < tile_half + half_length * ac + half_width * as_)
            & (np.abs(dy) < tile_half + half_length * as_ + half_width * ac)
            & (np.abs(dx * c + dy * s) < half_length + tile_half * (ac + as_))
            & (np.abs(-dx * s + dy * c) < half_width + tile_half * (ac + as_)))


def _poses_along(lane, stations):
    """(xy [N,2], heading [N]) at stations of a lane, extrapolated along the end tangents."""
    s_lane = lane.s
    h = np.unwrap(lane.headings)
    xy = np.column_stack([np.interp(stations, s_lane, lane.centerline[:, 0]),
                          np.interp(stations, s_lane, lane.centerline[:, 1])])
    head = np.interp(stations, s_lane, h)
    for mask, i in ((stations < 0.0, 0), (stations > lane.length, -1)):
        if np.any(mask):
            ds = stations[mask] - s_lane[i]
            xy[mask] = lane.centerline[i] + ds[:, None] * np.array([math.cos(h[i]), math.sin(h[i])])
            head[mask] = h[i]
    return xy, head


class ReservationManager:
    """First-come-first-served tile reservations of one intersection of a :class:`CityMap`."""

    def __init__(self, city_map, intersection_id: str, params: ReservationParams | None = None,
                 known_vehicles=()):
        if intersection_id not in city_map.intersections:
            raise KeyError(f"map {city_map.name!r} has no intersection {intersection_id!r}; it has "
                           f"{', '.join(city_map.intersections)}")
        self.params = params or ReservationParams()
        self.params.validate()
        p = self.params
        self.map = city_map
        self.intersection = city_map.intersections[intersection_id]
        self.intersection_id = intersection_id
        self.known_vehicles = set(p.known_vehicles) | set(known_vehicles)

        lo, hi = self.intersection.box.min(axis=0), self.intersection.box.max(axis=0)
        self.origin = lo
        self.nx = int(math.ceil((hi[0] - lo[0]) / p.tile_size_m - _EPS))
        self.ny = int(math.ceil((hi[1] - lo[1]) / p.tile_size_m - _EPS))
        ix, iy = np.meshgrid(np.arange(self.nx), np.arange(self.ny), indexing="ij")
        self.tile_centers = lo + (np.column_stack([ix.ravel(), iy.ravel()]) + 0.5) * p.tile_size_m
        self.n_tiles = len(self.tile_centers)

        self._half_length = p.vehicle_length_m / 2 + p.spatial_buffer_m
        self._half_width = p.vehicle_width_m / 2 + p.spatial_buffer_m
        self._paths: dict[tuple[str, str], _PathOccupancy] = {}
        for ap in self.intersection.approaches:
            for turn, turn_lane in ap.turns.items():
                self._paths[(ap.lane_id, turn)] = self._path_occupancy(ap.lane_id, turn, turn_lane)

        self._n_buffer = int(math.ceil(p.temporal_buffer_s / p.time_slot_s - _EPS))
        self._H = int(math.ceil(p.horizon_s / p.time_slot_s)) + 2 * self._n_buffer + 1
        self._owner = np.zeros((self._H, self.n_tiles), dtype=np.int32)
        self._row_slot = np.full(self._H, -(1 << 62), dtype=np.int64)
        self.reservations: dict[int, Reservation] = {}
        self._by_vehicle: dict[str, int] = {}
        self.unsafe: dict[str, UnsafeBlock] = {}
        self._last_request: dict[str, tuple] = {}   # vehicle -> (lane, arrival, t_request)
        self._next_id = 1
        self.now = -math.inf

    # ---- geometry ----------------------------------------------------------------------------
    def _path_occupancy(self, lane_id, turn, turn_lane_id) -> _PathOccupancy:
        p = self.params
        lane = self.map.lanes[turn_lane_id]
        ds = p.tile_size_m / 4.0
        s0 = -self._half_length - ds
        n = int(math.ceil((lane.length + 2 * self._half_length + 2 * ds) / ds)) + 1
        stations = s0 + ds * np.arange(n)
        xy, head = _poses_along(lane, stations)
        occ = footprint_tiles(xy, head, self._half_length, self._half_width, self.tile_centers,
                              p.tile_size_m / 2)
        csum = np.zeros((n + 1, self.n_tiles), dtype=np.int32)
        np.cumsum(occ, axis=0, out=csum[1:])
        return _PathOccupancy(lane_id, turn, turn_lane_id, lane.length, s0, ds, csum, occ.any(axis=0))

    def tile_of(self, x: float, y: float) -> int | None:
        """Flat index of the tile containing (x, y), or None outside the grid."""
        i = int(math.floor((x - self.origin[0]) / self.params.tile_size_m))
        j = int(math.floor((y - self.origin[1]) / self.params.tile_size_m))
        if 0 <= i < self.nx and 0 <= j < self.ny:
            return i * self.ny + j
        return None

    def closest_approach(self, x: float, y: float) -> str:
        """Approach lane whose entrance zone contains (x, y), else the one with the nearest stop line."""
        zone = self.map.entrance_zone_of(x, y)
        if zone is not None and zone[0] == self.intersection_id:
            return zone[1]
        mids = np.array([a.stop_line.mean(axis=0) for a in self.intersection.approaches])
        k = int(np.argmin(np.hypot(mids[:, 0] - x, mids[:, 1] - y)))
        return self.intersection.approaches[k].lane_id

    def _slot(self, t: float) -> int:
        return int(math.floor(t / self.params.time_slot_s + _EPS))

    def occupancy(self, lane_id: str, turn: str, arrival_time: float, speed: float):
        """(slots [K] absolute slot indices, mask bool [K, T]) of the cells a crossing occupies.

        The front bumper reaches the stop line at ``arrival_time``; the footprint centre then moves
        along the turn path at ``speed``. No temporal buffer; leading/trailing empty slots trimmed.
        """
        path = self._paths[(lane_id, turn)]
        dt = self.params.time_slot_s
        n = path.csum.shape[0] - 1
        s_end = path.s0 + (n - 1) * path.ds
        offset = self.params.vehicle_length_m / 2
        k0 = self._slot(arrival_time + (path.s0 + offset) / speed)
        k1 = self._slot(arrival_time + (s_end + offset) / speed)
        ks = np.arange(k0, k1 + 1)
        s_lo = speed * (ks * dt - arrival_time) - offset
        s_hi = s_lo + speed * dt
        i_lo = np.clip(np.floor((s_lo - path.s0) / path.ds), 0, n - 1).astype(np.intp)
        i_hi = np.clip(np.ceil((s_hi - path.s0) / path.ds), 0, n - 1).astype(np.intp)
        mask = (path.csum[i_hi + 1] - path.csum[i_lo]) > 0
        rows = np.flatnonzero(mask.any(axis=1))
        if len(rows) == 0:
            return ks[:0], mask[:0]
        return ks[rows[0]:rows[-1] + 1], mask[rows[0]:rows[-1] + 1]

    # ---- vehicles ----------------------------------------------------------------------------
    def register_vehicle(self, vehicle_id: str) -> None:
        self.known_vehicles.add(vehicle_id)

    def unregister_vehicle(self, vehicle_id: str) -> None:
        self.known_vehicles.discard(vehicle_id)
        self.release(vehicle_id)

    # ---- requests ----------------------------------------------------------------------------
    def _reject(self, reason, detail, conflicts=()) -> Decision:
        return Decision(False, None, reason, tuple(conflicts), detail)

    def request(self, vehicle_id: str, lane_id: str, turn: str, arrival_time: float, speed: float,
                now: float | None = None) -> Decision:
        """Ask to cross from approach ``lane_id`` with ``turn``, front bumper at the stop line at
        ``arrival_time`` (s), at constant ``speed`` (m/s). ``now`` defaults to the last tick time.

        A new grant to a vehicle replaces its previous one; a rejection leaves it untouched.
        """
        p = self.params
        if now is not None:
            self.now = max(self.now, float(now))
        now = self.now if math.isfinite(self.now) else float(arrival_time)
        if vehicle_id not in self.known_vehicles:
            return self._reject(UNKNOWN_VEHICLE, f"vehicle {vehicle_id!r} is not a known vehicle")
        if vehicle_id in self.unsafe:
            return self._reject(FLAGGED_UNSAFE, f"vehicle {vehicle_id!r} is flagged unsafe")
        if (lane_id, turn) not in self._paths:
            return self._reject(INVALID_REQUEST, f"intersection {self.intersection_id!r} has no "
                                f"approach {lane_id!r} with turn {turn!r}")
        try:
            arrival_time, speed = float(arrival_time), float(speed)
        except (TypeError, ValueError):
            return self._reject(INVALID_REQUEST, f"arrival_time/speed must be numbers, got "
                                f"{arrival_time!r}, {speed!r}")
        if not (math.isfinite(arrival_time) and math.isfinite(speed)):
            return self._reject(INVALID_REQUEST, "arrival_time and speed must be finite")
        if not p.min_speed_mps <= speed <= p.max_speed_mps:
            return self._reject(INVALID_REQUEST, f"speed {speed} m/s outside "
                                f"[{p.min_speed_mps}, {p.max_speed_mps}] m/s")
        if arrival_time < now - p.arrival_tolerance_s:
            return self._reject(INVALID_REQUEST, f"arrival time {arrival_time:.3f} s is in the past "
                                f"(now {now:.3f} s)")
        self._last_request[vehicle_id] = (lane_id, arrival_time, now)

        slots, mask = self.occupancy(lane_id, turn, arrival_time, speed)
        now_slot = self._slot(now)
        nb = self._n_buffer
        if len(slots) == 0:
            return self._reject(INVALID_REQUEST, "the path does not cross the tile grid")
        if slots[-1] + nb - now_slot >= self._H:
            return self._reject(BEYOND_HORIZON, f"crossing ends {slots[-1] * p.time_slot_s - now:.1f} s "
                                f"from now, beyond the {p.horizon_s} s horizon")
        keep = slots >= now_slot
        slots, mask = slots[keep], mask[keep]
        if len(slots) == 0:
            return self._reject(INVALID_REQUEST, "the whole crossing would be over by now")

        # dilate in time by the temporal buffer, then look up the live cells of the ring table
        ks = np.arange(slots[0] - nb, slots[-1] + nb + 1)
        dil = np.zeros((len(ks), self.n_tiles), dtype=bool)
        for j in range(2 * nb + 1):
            dil[j:j + len(slots)] |= mask
        future = ks >= now_slot
        ks, dil = ks[future], dil[future]
        rows = ks % self._H
        live = self._row_slot[rows] == ks
        hits = self._owner[rows][dil & live[:, None]]
        own = self._by_vehicle.get(vehicle_id)
        ids = {int(i) for i in np.unique(hits) if i != 0 and i != own}
        if ids:
            whom = sorted({self.reservations[i].vehicle_id for i in ids})
            return self._reject(CONFLICT, f"conflicts with the grant(s) of {', '.join(whom)}", whom)
        blockers = []
        for vid, blk in self.unsafe.items():
            sel = (ks >= self._slot(blk.t_from)) & (ks <= self._slot(blk.t_until))
            if np.any(dil[sel] & blk.tiles):
                blockers.append(vid)
        if blockers:
            return self._reject(UNSAFE_BLOCK, f"crosses the paths kept free for flagged vehicle(s) "
                                f"{', '.join(blockers)}", blockers)

        if own is not None:
            self._free(self.reservations.pop(own))
            del self._by_vehicle[vehicle_id]
        rid = self._next_id
        self._next_id += 1
        cell_rows, cell_tiles = np.nonzero(mask)
        cell_slots = slots[cell_rows]
        self._claim(rid, slots, cell_slots, cell_tiles)
        res = Reservation(rid, vehicle_id, lane_id, turn, arrival_time, speed,
                          valid_from=float(slots[0] * p.time_slot_s),
                          valid_until=float((slots[-1] + 1) * p.time_slot_s),
                          granted_at=now, cell_slots=cell_slots, cell_tiles=cell_tiles)
        self.reservations[rid] = res
        self._by_vehicle[vehicle_id] = rid
        return Decision(True, res)

    def _claim(self, rid, slots, cell_slots, cell_tiles) -> None:
        rows = slots % self._H
        stale = self._row_slot[rows] != slots
        if np.any(stale):
            self._owner[rows[stale]] = 0
            self._row_slot[rows[stale]] = slots[stale]
        self._owner[cell_slots % self._H, cell_tiles] = rid

    def _free(self, res: Reservation) -> None:
        rows = res.cell_slots % self._H
        mine = (self._row_slot[rows] == res.cell_slots) & (self._owner[rows, res.cell_tiles] == res.id)
        self._owner[rows[mine], res.cell_tiles[mine]] = 0

    def release(self, key) -> list[Reservation]:
        """Free a reservation by id (int) or all of a vehicle's (str); returns what was freed."""
        if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
            ids = [int(key)] if int(key) in self.reservations else []
        else:
            self._last_request.pop(key, None)
            ids = [self._by_vehicle[key]] if key in self._by_vehicle else []
        freed = []
        for rid in ids:
            res = self.reservations.pop(rid)
            self._free(res)
            if self._by_vehicle.get(res.vehicle_id) == rid:
                del self._by_vehicle[res.vehicle_id]
            freed.append(res)
        return freed

    def grant_of(self, vehicle_id: str) -> Reservation | None:
        rid = self._by_vehicle.get(vehicle_id)
        return self.reservations.get(rid) if rid is not None else None

    def occupant(self, x: float, y: float, t: float) -> str | None:
        """Vehicle holding the tile at (x, y) in the slot of time t, or None."""
        tile = self.tile_of(x, y)
        if tile is None:
            return None
        k = self._slot(t)
        row = k % self._H
        if self._row_slot[row] != k or self._owner[row, tile] == 0:
            return None
        return self.reservations[int(self._owner[row, tile])].vehicle_id

    # ---- unsafe vehicles ---------------------------------------------------------------------
    def flag_unsafe(self, vehicle_id: str, approach_lane_id: str | None, t: float) -> list[Reservation]:
        """Refuse grants to ``vehicle_id`` and keep every path of its approach free until
        t + unsafe_horizon_s (``approach_lane_id`` None: the whole box).

        Revokes the flagged car's own grant and other grants over the blocked tiles that have not
        started yet (valid_from > t); cars already in the box keep theirs. Returns the revoked.
        """
        t = float(t)
        self.now = max(self.now, t)
        if approach_lane_id is None:
            tiles = np.zeros(self.n_tiles, bool)
            for path in self._paths.values():
                tiles |= path.swept
        else:
            paths = [pth for (lane, _), pth in self._paths.items() if lane == approach_lane_id]
            if not paths:
                raise KeyError(f"intersection {self.intersection_id!r} has no approach lane "
                               f"{approach_lane_id!r}; approaches: "
                               f"{', '.join(a.lane_id for a in self.intersection.approaches)}")
            tiles = np.logical_or.reduce([pth.swept for pth in paths])
        prev = self.unsafe.get(vehicle_id)
        t_from = min(prev.t_from, t) if prev is not None and prev.lane_id == approach_lane_id else t
        blk = UnsafeBlock(vehicle_id, approach_lane_id, t_from, t + self.params.unsafe_horizon_s, tiles)
        self.unsafe[vehicle_id] = blk
        k_from = self._slot(blk.t_from) - self._n_buffer
        k_until = self._slot(blk.t_until) + self._n_buffer
        revoked = []
        for res in list(self.reservations.values()):
            if res.vehicle_id != vehicle_id:
                if res.valid_from <= t:
                    continue
                hit = (tiles[res.cell_tiles] & (res.cell_slots >= k_from)
                       & (res.cell_slots <= k_until))
                if not np.any(hit):
                    continue
            revoked.extend(self.release(res.id))
        return revoked

    def clear_unsafe(self, vehicle_id: str) -> bool:
        """Lift the flag and block of a vehicle; True if it was flagged."""
        return self.unsafe.pop(vehicle_id, None) is not None

    @property
    def flagged(self) -> set:
        return set(self.unsafe)

    # ---- time --------------------------------------------------------------------------------
    def tick(self, t: float) -> list[Reservation]:
        """Advance the clock: drop grants past valid_until + expiry_margin_s and unrefreshed
        unsafe blocks past their horizon. Returns the expired grants."""
        self.now = max(self.now, float(t))
        expired = [r for r in self.reservations.values()
                   if r.valid_until + self.params.expiry_margin_s < self.now]
        out = []
        for res in expired:
            out.extend(self.release(res.id))
        for vid in [v for v, b in self.unsafe.items() if b.t_until < self.now]:
            del self.unsafe[vid]
        for vid in [v for v, (_, _, tr) in self._last_request.items()
                    if tr + self.params.request_memory_s < self.now and v not in self._by_vehicle]:
            del self._last_request[vid]
        return out

    def signal_state(self, t: float | None = None, head_vehicles: dict | None = None) -> dict:
        """lane_id -> :class:`SignalState` for every approach.

        The head car of an approach is ``head_vehicles[lane_id]`` if given (the node knows the
        positions), else the car with the earliest expected arrival among those whose latest
        request was for that approach. Green iff the head car holds a live grant from that
        approach; red otherwise; warning on every approach while a flagged vehicle is present.
        """
        t = self.now if t is None else float(t)
        waiting: dict[str, list] = {}
        for vid, (lane, arrival, _) in self._last_request.items():
            waiting.setdefault(lane, []).append((arrival, vid))
        out = {}
        for ap in self.intersection.approaches:
            if head_vehicles is not None:
                head = head_vehicles.get(ap.lane_id)
            else:
                cands = sorted(waiting.get(ap.lane_id, []))
                head = cands[0][1] if cands else None
            res = self.grant_of(head) if head is not None else None
            ok = res is not None and res.lane_id == ap.lane_id and res.valid_until >= t
            state = WARNING if self.unsafe else (GREEN if ok else RED)
            lane = self.map.lanes[ap.lane_id]
            out[ap.lane_id] = SignalState(ap.lane_id, state, head, res.id if ok else None,
                                          ap.stop_line, float(lane.headings[-1]))
        return out
