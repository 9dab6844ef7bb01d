"""The car's side of the intelligent intersection: reservations and cross-traffic warnings.

Approaching a stop line the car asks for a reservation (entry lane, turn, expected arrival, speed)
and retries while rejected; the planner holds at the line without a grant. The grant is released
when the car leaves the box. A warning (another car judged unsafe) makes the car stop through the
mux's safety input unless it is already inside the box; a warning not refreshed for
``warning_timeout`` seconds counts as cleared, so a lost "cleared" message cannot strand a car.
Without an intersection manager (no answer), permission is None: the planner's all-way stop.
"""
import math
from dataclasses import dataclass


@dataclass
class ClientParams:
    request_distance: float = 1.5    # m before the stop line at which the car starts asking
    retry_period: float = 0.5        # s between requests while rejected
    warning_timeout: float = 1.5     # s, an active warning older than this is treated as cleared
    min_request_speed: float = 0.1   # m/s, arrival estimates use at least this speed

    def __post_init__(self):
        for name in ("request_distance", "retry_period", "warning_timeout", "min_request_speed"):
            if not getattr(self, name) > 0:
                raise ValueError(f"intersection client: {name} must be > 0, got {getattr(self, name)!r}")


@dataclass
class Request:
    entry_lane: str
    turn: str
    arrival_time: float   # s
    speed: float          # m/s


class IntersectionClient:
    def __init__(self, params: ClientParams = None):
        self.params = params or ClientParams()
        self.grant = None            # (reservation_id, lane_id, valid_until)
        self.available = None        # None: unknown, False: no manager answered
        self._next_request = -math.inf
        self._was_inside = False
        self._warning_t = None
        self.to_release = None

    # ---- reservations ----------------------------------------------------------------------
    def step(self, t: float, plan, desired_speed: float):
        """Call once per planning tick with the last PlanOutput; returns a Request to send or None.
        After a grant or rejection call :meth:`on_reply`; :attr:`to_release` holds a reservation
        id to release (set when the car leaves the box)."""
        inside = plan is not None and plan.intersection_id is not None
        if self._was_inside and not inside and self.grant is not None:
            self.to_release, self.grant = self.grant[0], None
        self._was_inside = inside
        if self.grant is not None and t > self.grant[2] and not inside:
            self.grant = None                                   # expired before we got in: ask again
        if plan is None or inside or self.grant is not None or plan.next_turn is None:
            return None
        if not plan.distance_to_stop_line <= self.params.request_distance or t < self._next_request:
            return None
        self._next_request = t + self.params.retry_period
        speed = max(desired_speed, self.params.min_request_speed)
        return Request(plan.lane_id, plan.next_turn, t + max(plan.distance_to_stop_line, 0.0) / speed, speed)

    def on_reply(self, request: Request, granted: bool, reservation_id: int = 0, valid_until: float = 0.0):
        self.available = True
        if granted:
            self.grant = (reservation_id, request.entry_lane, valid_until)

    def on_unavailable(self):
        self.available = False

    def permission(self, t: float):
        """True (admitted), False (hold at the stop line) or None (no manager: all-way stop)."""
        if not self.available:
            return None
        return self.grant is not None

    # ---- warnings -----------------------------------------------------------------------------
    def on_warning(self, t: float, active: bool):
        self._warning_t = t if active else None

    def warned(self, t: float) -> bool:
        return self._warning_t is not None and t - self._warning_t <= self.params.warning_timeout

    def safety_stop(self, t: float, plan, ignore_traffic_rules: bool = False) -> bool:
        """Stop through the mux's safety input: warned and not already inside the box. A car with
        traffic-rule compliance off (a failing car, as in the paper) ignores warnings too."""
        if ignore_traffic_rules:
            return False
        return self.warned(t) and not (plan is not None and plan.intersection_id is not None)
