"""The car's side of the intelligent intersection: reservations and cross-traffic warnings.

Approaching a stop line the car asks for a reservation (entry lane, turn, expected arrival, speed)
and retries while rejected; the planner holds at the line without a grant. The grant is released
when the car leaves the box. A warning (another car judged unsafe) makes the car stop through the
mux's safety input unless it is already inside the box; a warning not refreshed for
``warning_timeout`` seconds counts as cleared, so a lost "cleared" message cannot strand a car.
Without an intersection manager (no answer), permission is None: the planner's all-way stop.

Fail safe, not fail open: the intersection computer's heartbeat is ``/intersection/signal_state``
(reservation manager) and ``/intersection/detector_status`` (failure detector); the node passes
each to :meth:`IntersectionClient.on_heartbeat`. Once a source has been heard it is required:
when one is silent for ``heartbeat_timeout`` s (or after such a loss the detector is back but not
ready yet although it was before: its windows refill), the intersection is "lost": the car drops its grant, holds at
the stop line (permission False; a car already inside the box drives on) and a car warned
within ``warning_timeout`` before the loss keeps its safety stop. Only once the intersection has
been lost for ``manager_gone_s`` s is it "gone" for good, and the car proceeds under the
planner's all-way-stop rule (permission None). A car that never heard a heartbeat (a city without
intersection computer) uses the all-way stop as before. :meth:`take_log` returns the reasons to log.
"""
import math
from dataclasses import dataclass


NEVER_HEARD, OK, LOST, GONE = "never_heard", "ok", "lost", "gone"


@dataclass
class ClientParams:
    request_distance: float = 1.5    # m before the stop line at which the car starts asking
    retry_period: float = 0.5        # s between requests while rejected
    warning_timeout: float = 1.5     # s, an active warning older than this is treated as cleared
    min_request_speed: float = 0.1   # m/s, arrival estimates use at least this speed
    heartbeat_timeout: float = 1.5   # s, a heard heartbeat source silent this long = intersection lost
    manager_gone_s: float = 30.0     # s, lost this long = gone for good: all-way stop

    def __post_init__(self):
        for name in ("request_distance", "retry_period", "warning_timeout", "min_request_speed",
                     "heartbeat_timeout", "manager_gone_s"):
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
        self._inside = False
        self._lost_warned = False
        self._warning_t = None
        self.to_release = None
        self._heard = {}             # heartbeat source -> (t last heard, ready)
        self._lost_since = None      # t the intersection was found lost, None while healthy
        self._ever_lost = False
        self._ever_ready = set()     # sources that reported ready at least once
        self._log = []
        self._logged_state = OK

    # ---- heartbeat ---------------------------------------------------------------------------
    def on_heartbeat(self, t: float, source: str, ready: bool = True):
        """A heartbeat of one part of the intersection computer ("reservations": signal_state,
        "detector": detector_status with ``ready`` False while its windows warm up)."""
        if not t > 0:
            return          # the node's clock has not started (sim time before /clock): no evidence
        self._heard[str(source)] = (float(t), bool(ready))
        if ready:
            self._ever_ready.add(str(source))

    def _unhealthy(self, t: float):
        """('', None) while every heard source is fresh (and, after a loss, ready), else (why, since
        when: the last beat of the silent source)."""
        for source, (t_heard, ready) in sorted(self._heard.items()):
            if t - t_heard > self.params.heartbeat_timeout:
                return f"no heartbeat from the intersection {source} for {t - t_heard:.1f} s", t_heard
            if self._ever_lost and not ready and source in self._ever_ready:
                return f"the intersection {source} is back but not ready", t
        return "", None

    def intersection_state(self, t: float) -> str:
        """NEVER_HEARD, OK, LOST (hold at the stop line) or GONE (all-way stop)."""
        if not self._heard:
            return NEVER_HEARD
        why, since = self._unhealthy(t)
        if not why:
            if self._lost_since is not None:
                # recovered (ready again): later warm-ups of single cars' windows do not hold anyone
                self._lost_since, self._ever_lost = None, False
                self._note(t, OK, "intersection heartbeat back")
            return OK
        if self._lost_since is None:
            self._lost_since, self._ever_lost = since, True
            self._lost_warned = (self._warning_t is not None
                                 and since - self._warning_t <= self.params.warning_timeout)
            if not self._inside:
                self.grant = None             # a grant of a manager that may be gone protects nobody
        if t - self._lost_since >= self.params.manager_gone_s:
            self._note(t, GONE, f"{why}: intersection gone for good, proceeding under the all-way-stop rule")
            return GONE
        self._note(t, LOST, f"{why}: holding at the stop line" + (" (warned before the loss)" if self._lost_warned else ""))
        return LOST

    def _note(self, t, state, message):
        if state != self._logged_state:
            self._logged_state = state
            self._log.append(message)

    def take_log(self) -> list:
        """Messages about heartbeat loss and recovery since the last call (for the node to log)."""
        out, self._log = self._log, []
        return out

    # ---- reservations ----------------------------------------------------------------------
    def step(self, t: float, plan, desired_speed: float):
        """Call once per planning tick with the last PlanOutput; returns a Request to send or None.
        After a grant or rejection call :meth:`on_reply`; :attr:`to_release` holds a reservation
        id to release (set when the car leaves the box)."""
        inside = plan is not None and plan.intersection_id is not None
        self._inside = inside
        if self._was_inside and not inside and self.grant is not None:
            self.to_release, self.grant = self.grant[0], None
        self._was_inside = inside
        if self.grant is not None and t > self.grant[2] and not inside:
            self.grant = None                                   # expired before we got in: ask again
        if plan is None or inside or self.grant is not None or plan.next_turn is None:
            return None
        if self.intersection_state(t) in (LOST, GONE):
            return None                                         # nobody to ask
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
        state = self.intersection_state(t)
        if state == LOST:
            return False
        if state == GONE:
            return None
        if not self.available:
            # the manager's heartbeat is heard but it did not answer: hold and ask again
            return False if self.available is False and "reservations" in self._heard else None
        return self.grant is not None

    # ---- warnings -----------------------------------------------------------------------------
    def on_warning(self, t: float, active: bool):
        self._warning_t = t if active else None

    def warned(self, t: float) -> bool:
        """An active warning, refreshed within warning_timeout; one active when the intersection was
        lost stays on (no "cleared" can come) until the intersection is back or gone for good."""
        if self._warning_t is None:
            return False
        if t - self._warning_t <= self.params.warning_timeout:
            return True
        state = self.intersection_state(t)
        if state != OK:
            return state == LOST and self._lost_warned
        # timed out: a lost "cleared" only if the detector went on beating without refreshing it;
        # a detector falling silent is the heartbeat timeout's to judge, not a clear
        beat = self._heard.get("detector")
        return beat is not None and beat[0] - self._warning_t <= self.params.warning_timeout

    def safety_stop(self, t: float, plan, ignore_traffic_rules: bool = False) -> bool:
        """Stop through the mux's safety input: warned and not already inside the box. A car with
        traffic-rule compliance off (a failing car, as in the paper) ignores warnings too."""
        if ignore_traffic_rules:
            return False
        return self.warned(t) and not (plan is not None and plan.intersection_id is not None)
