"""The car's side of the intelligent intersections: reservations, lights and cross-traffic warnings.

Each intersection has its own computer (``/intersection/<id>/``), and the car talks to the one its
route approaches next (the ``intersection_id`` the car step passes to :meth:`IntersectionClient.step`;
None is an unnamed single intersection). Everything the car knows of one computer (heartbeats,
light, warning, whether its reservation service answers) is kept per intersection.

Under reservation control, approaching a stop line the car asks for a reservation (entry lane,
turn, expected arrival, speed) and retries while rejected; the planner holds at the line without a
grant. The grant is released, to the intersection that granted it, when the car leaves the box.
Under signal control the car asks nothing: :meth:`IntersectionClient.light` gives the planner the
light of its approach, only while fresh (received within ``heartbeat_timeout`` and stamped within
it of now); a dead light is None, and the planner holds at a signalized stop line without one.
A warning (another car judged unsafe) makes the car stop through the mux's safety input unless it
is already inside the box; a warning not refreshed for ``warning_timeout`` seconds counts as
cleared, so a lost "cleared" message cannot strand a car. Without an intersection manager (no
answer), permission is None: the planner's all-way stop.

Fail safe, not fail open: an intersection computer's heartbeat is its ``signal_state`` (controller,
source "reservations") and its ``detector_status`` (failure detector, source "detector"); the node
passes each to :meth:`IntersectionClient.on_heartbeat` (signal_state through :meth:`on_signal`).
Once a source of an intersection has been heard it is required: when one is silent for
``heartbeat_timeout`` s (or after such a loss the detector is back but not ready yet although it
was before: its windows refill), that intersection is "lost": the car drops its grant there, holds
at the stop line (permission False; a car already inside the box drives on) and a car warned by it
within ``warning_timeout`` before the loss keeps its safety stop. Only once the intersection has
been lost for ``manager_gone_s`` s is it "gone" for good, and the car proceeds under the planner's
all-way-stop rule (permission None). A car that never heard an intersection's heartbeat (a city
without intersection computer) uses the all-way stop there as before. :meth:`take_log` returns the
reasons to log.
"""
import math
from dataclasses import dataclass, field


NEVER_HEARD, OK, LOST, GONE = "never_heard", "ok", "lost", "gone"
SIGNAL, RESERVATION = "signal", "reservation"     # control modes of an intersection (SignalState.control)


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
    intersection_id: str = None   # the intersection asked (its request_reservation service)


@dataclass
class _Link:
    """What the car knows of one intersection computer."""

    heard: dict = field(default_factory=dict)      # heartbeat source -> (t last heard, ready)
    ever_ready: set = field(default_factory=set)   # sources that reported ready at least once
    lost_since: float = None                       # t the intersection was found lost, None while healthy
    ever_lost: bool = False
    lost_warned: bool = False
    warning_t: float = None                        # t of the last active warning, None when cleared
    available: bool = None                         # None: unknown, False: its reservation service did not answer
    control: str = None                            # SIGNAL | RESERVATION from its signal_state, None before
    lights: dict = field(default_factory=dict)     # approach lane id -> ApproachLight
    lights_t: float = None                         # when those lights were received
    logged_state: str = OK


class IntersectionClient:
    def __init__(self, params: ClientParams = None):
        self.params = params or ClientParams()
        self.grant = None            # (reservation_id, lane_id, valid_until)
        self.grant_intersection = None
        self.target = None           # the intersection the car talks to now
        self._next_request = -math.inf
        self._was_inside = False
        self._inside = False
        self.to_release = None       # reservation id to release, to to_release_intersection
        self.to_release_intersection = None
        self._links = {}
        self._log = []

    def _link(self, intersection_id) -> _Link:
        link = self._links.get(intersection_id)
        if link is None:
            link = self._links[intersection_id] = _Link()
        return link

    @property
    def available(self):
        """Did the target intersection's reservation service answer (None: not asked yet)."""
        link = self._links.get(self.target)
        return link.available if link is not None else None

    # ---- heartbeat ---------------------------------------------------------------------------
    def on_heartbeat(self, t: float, source: str, ready: bool = True, intersection_id: str = None):
        """A heartbeat of one part of an intersection computer ("reservations": signal_state,
        "detector": detector_status with ``ready`` False while its windows warm up)."""
        if not t > 0:
            return          # the node's clock has not started (sim time before /clock): no evidence
        link = self._link(intersection_id)
        link.heard[str(source)] = (float(t), bool(ready))
        if ready:
            link.ever_ready.add(str(source))

    def on_signal(self, t: float, intersection_id: str, control: str, lights: dict):
        """An intersection's signal_state received at ``t``: its heartbeat, control mode and, under
        signal control, approach lane id -> :class:`minicity_common.traffic_light.ApproachLight`."""
        if not t > 0:
            return
        if control not in (SIGNAL, RESERVATION):
            raise ValueError(f"intersection {intersection_id!r}: control must be {SIGNAL!r} or "
                             f"{RESERVATION!r}, got {control!r}")
        self.on_heartbeat(t, "reservations", True, intersection_id)
        link = self._link(intersection_id)
        link.control = control
        link.lights, link.lights_t = (dict(lights), float(t)) if control == SIGNAL else ({}, None)

    def control(self, intersection_id: str = None) -> str:
        """The control mode an intersection announced (None before its first signal_state)."""
        link = self._links.get(intersection_id)
        return link.control if link is not None else None

    def _unhealthy(self, link: _Link, t: float):
        """('', None) while every heard source is fresh (and, after a loss, ready), else (why, since
        when: the last beat of the silent source)."""
        for source, (t_heard, ready) in sorted(link.heard.items()):
            if t - t_heard > self.params.heartbeat_timeout:
                return f"no heartbeat from the intersection {source} for {t - t_heard:.1f} s", t_heard
            if link.ever_lost and not ready and source in link.ever_ready:
                return f"the intersection {source} is back but not ready", t
        return "", None

    def intersection_state(self, t: float, intersection_id=...) -> str:
        """NEVER_HEARD, OK, LOST (hold at the stop line) or GONE (all-way stop) of an intersection
        (default: the one the car talks to now)."""
        iid = self.target if intersection_id is ... else intersection_id
        link = self._links.get(iid)
        if link is None or not link.heard:
            return NEVER_HEARD
        why, since = self._unhealthy(link, t)
        if not why:
            if link.lost_since is not None:
                # recovered (ready again): later warm-ups of single cars' windows do not hold anyone
                link.lost_since, link.ever_lost = None, False
                self._note(link, iid, OK, "intersection heartbeat back")
            return OK
        if link.lost_since is None:
            link.lost_since, link.ever_lost = since, True
            link.lost_warned = (link.warning_t is not None
                                and since - link.warning_t <= self.params.warning_timeout)
            if not self._inside and self.grant is not None and self.grant_intersection == iid:
                self.grant = None             # a grant of a manager that may be gone protects nobody
        if t - link.lost_since >= self.params.manager_gone_s:
            self._note(link, iid, GONE, f"{why}: intersection gone for good, proceeding under the all-way-stop rule")
            return GONE
        self._note(link, iid, LOST, f"{why}: holding at the stop line" + (" (warned before the loss)" if link.lost_warned else ""))
        return LOST

    def _note(self, link, iid, state, message):
        if state != link.logged_state:
            link.logged_state = state
            self._log.append(message if iid is None else f"{iid}: {message}")

    def take_log(self) -> list:
        """Messages about heartbeat loss and recovery since the last call (for the node to log)."""
        out, self._log = self._log, []
        return out

    # ---- lights ------------------------------------------------------------------------------
    def light(self, t: float, approach_lane: str, intersection_id=...):
        """The fresh light of ``approach_lane`` at an intersection under signal control (default
        the target), or None: no signal_state received within ``heartbeat_timeout``, one stamped
        more than that away from ``t`` (a dead or replayed light), the intersection lost or gone,
        not under signal control, or no light for that approach."""
        iid = self.target if intersection_id is ... else intersection_id
        link = self._links.get(iid)
        if link is None or link.control != SIGNAL or link.lights_t is None or approach_lane is None:
            return None
        if not 0.0 <= t - link.lights_t <= self.params.heartbeat_timeout:
            return None
        if self.intersection_state(t, iid) != OK:
            return None
        light = link.lights.get(approach_lane)
        if light is None or not abs(t - light.stamp) <= self.params.heartbeat_timeout:
            return None
        return light

    # ---- reservations ----------------------------------------------------------------------
    def step(self, t: float, plan, desired_speed: float, intersection_id: str = None, approach_lane: str = None):
        """Call once per planning tick with the last PlanOutput and the intersection the route
        approaches (or whose box the car is in) with the approach lane; returns a Request to send
        or None. After a grant or rejection call :meth:`on_reply`; :attr:`to_release` holds a
        reservation id to release to :attr:`to_release_intersection` (set when the car leaves the
        box, or when its route turned away from the intersection that granted it)."""
        inside = plan is not None and plan.intersection_id is not None
        self._inside = inside
        self.target = intersection_id
        if self.grant is not None and ((self._was_inside and not inside)
                                       or (not inside and self.grant_intersection != intersection_id)):
            self.to_release, self.to_release_intersection = self.grant[0], self.grant_intersection
            self.grant = None
        self._was_inside = inside
        if self.grant is not None and t > self.grant[2] and not inside:
            self.grant = None                                   # expired before we got in: ask again
        if plan is None or inside or self.grant is not None or plan.next_turn is None:
            return None
        if self.intersection_state(t) in (LOST, GONE) or self.control(intersection_id) == SIGNAL:
            return None                                         # nobody to ask, or the light decides
        if not plan.distance_to_stop_line <= self.params.request_distance or t < self._next_request:
            return None
        self._next_request = t + self.params.retry_period
        speed = max(desired_speed, self.params.min_request_speed)
        return Request(approach_lane or plan.lane_id, plan.next_turn,
                       t + max(plan.distance_to_stop_line, 0.0) / speed, speed, intersection_id)

    def on_reply(self, request: Request, granted: bool, reservation_id: int = 0, valid_until: float = 0.0):
        self._link(request.intersection_id).available = True
        if granted:
            self.grant = (reservation_id, request.entry_lane, valid_until)
            self.grant_intersection = request.intersection_id

    def on_unavailable(self, intersection_id=...):
        self._link(self.target if intersection_id is ... else intersection_id).available = False

    def permission(self, t: float):
        """True (admitted), False (hold at the stop line) or None (no manager: all-way stop; under
        signal control the light decides) for the target intersection."""
        state = self.intersection_state(t)
        if state == LOST:
            return False
        if state == GONE:
            return None
        link = self._links.get(self.target)
        if link is not None and link.control == SIGNAL:
            return None
        if link is None or not link.available:
            # the manager's heartbeat is heard but it did not answer: hold and ask again
            return False if link is not None and link.available is False and "reservations" in link.heard else None
        return self.grant is not None and self.grant_intersection == self.target

    # ---- warnings -----------------------------------------------------------------------------
    def on_warning(self, t: float, active: bool, intersection_id: str = None):
        """A warning of one intersection (IntersectionWarning.intersection_id)."""
        self._link(intersection_id).warning_t = t if active else None

    def _warned_by(self, iid, link: _Link, t: float) -> bool:
        if link.warning_t is None:
            return False
        if t - link.warning_t <= self.params.warning_timeout:
            return True
        state = self.intersection_state(t, iid)
        if state != OK:
            return state == LOST and link.lost_warned
        # timed out: a lost "cleared" only if the detector went on beating without refreshing it;
        # a detector falling silent is the heartbeat timeout's to judge, not a clear
        beat = link.heard.get("detector")
        return beat is not None and beat[0] - link.warning_t <= self.params.warning_timeout

    def warned(self, t: float) -> bool:
        """An active warning of any intersection, refreshed within warning_timeout; one active when
        its intersection was lost stays on (no "cleared" can come) until that intersection is back
        or gone for good. (Warnings reach only the cars in the sender's entrance zones.)"""
        return any(self._warned_by(iid, link, t) for iid, link in list(self._links.items()))

    def safety_stop(self, t: float, plan, ignore_traffic_rules: bool = False) -> bool:
        """Stop through the mux's safety input: warned and not already inside the box. A car with
        traffic-rule compliance off (a failing car, as in the paper) ignores warnings too."""
        if ignore_traffic_rules:
            return False
        return self.warned(t) and not (plan is not None and plan.intersection_id is not None)
