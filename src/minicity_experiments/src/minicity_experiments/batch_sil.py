"""The batch SIL, composed once: every headless session of the city is one :class:`BatchSil`.

``minicity generate`` (both scenarios), :class:`minicity_experiments.batch_city.BatchCity` (drive-,
safety- and deploy-eval, the benchmark's closed loop) and ``cli_plot_modes`` build their session
here; ``nodes/sim`` builds the same world side with :func:`minicity_sim.sil.build_sil_world`.

A session is, wired the way the nodes wire them:

* the SIL world (:class:`minicity_sim.sil.SilWorld`: the world, its motion capture and obstacle
  sensor, what the sim node publishes);
* the fleet (:class:`minicity_experiments.driver.FleetDriver`: per car the car step, noisy driver
  and mux, fed the session's mocap frames and stamped perception reports, never the ground truth)
  with the lane observation model or the camera in the loop;
* one intersection computer per intersection of the map
  (:class:`intersection_manager.intersection_step.IntersectionStep`, the step the nodes of its
  intersection.launch call): every delivered noisy mocap pose -> the detector's tick -> warnings
  to the clients in its entrance zones, flags to its controller (reservation manager or light);
  the controllers' 2 Hz signal timer and the detectors' heartbeats reach every client;
* the clock: :meth:`BatchSil.step` advances all of it by one world step.

The in-process hops have no latency of their own (the ROS hops take a few ms); the mocap frames
arrive ``latency_s`` (mocap.yaml) after the capture stamp they carry, as the sim node publishes them.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

LANE_SOURCES = ("model", "camera", None)


def load_client_params(path=None):
    """IntersectionClient parameters from the autonomy node's yaml (``intersection:`` section)."""
    from minicity_autonomy.car_step import AUTONOMY_CONFIG
    from minicity_autonomy.intersection_client import ClientParams
    from minicity_common.params import load_params_yaml

    return load_params_yaml(ClientParams, path if path is not None else AUTONOMY_CONFIG, "autonomy",
                            section="intersection")


def _one_torch_thread():
    """torch's kernels on the calling thread only, as in the failure_detector node: with a thread
    pool the second thread spins at every small batch's barrier (closed loop, 4 cars, 300 s, the
    same estimates: 15.9 CPU s on two threads, 13.6 s on one)."""
    import sys

    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


@dataclass
class SessionSeeds:
    """The independent random streams of a session (numpy SeedSequences)."""

    world: np.random.SeedSequence      # spawn placement
    mocap: np.random.SeedSequence      # motion-capture noise and artefacts
    fleet: np.random.SeedSequence      # every car's profile draws, routes and noise
    lanes: np.random.SeedSequence      # lane observation errors (or camera noise)


@dataclass
class SessionLogs:
    """What the session's ROS hops carried, as the tests and evaluations read them (lists of dicts;
    times are sim seconds): ``estimates`` of every detector tick, ``warnings`` sent, reservation
    ``requests`` and ``releases``, grants ``revoked``; ``first_flag_t``: vehicle -> first flag."""

    estimates: list
    warnings: list
    requests: list
    releases: list
    revoked: list
    first_flag_t: dict


class BatchSil:
    """A headless SIL session of N cars (see the module doc).

    Args:
        city_map: a CityMap.
        cars: [(name, mode_or_profile)].
        seeds: :class:`SessionSeeds`.
        detector: a Detector, a shipped model name or checkpoint path, or None (no detector).
        warnings: deliver warnings and unsafe flags (False: the detectors only observe).
        reservations: run the reservation managers of intersections under reservation control
            (False: the planners' all-way stop there); signalized intersections keep their light.
        intersections: False: no intersection computer at all (every car on the all-way stop).
        lanes: "model" (:class:`LaneObservationModel`), "camera" (render + real detector) or None
            (the HD-map lane-line stand-in).
        spawn: list of (lane_id, s) per car, None (seeded spread over the map) or False (the caller
            spawns later with ``self.world.spawn``, e.g. after a scenario looked at the drivers).
        autonomy_params: the autonomy node's parameters (default its yaml; ``client_params`` and
            ``planner_params`` replace sections).
        before_control, after_control: optional ``(t)`` callbacks around each control tick of the
            fleet (inside the world step, before the dynamics).
        visible_at: optional ``stamp -> bool[N]``, the cars inside the mocap volume.
    """

    def __init__(self, city_map, cars, seeds: SessionSeeds, *, detector=None, detector_params=None,
                 reservation_params=None, client_params=None, warnings: bool = True, reservations: bool = True,
                 intersections: bool = True, lanes="model", lane_params=None, world_dt_s: float = 0.01,
                 control_period_s: float = 0.05, planner_params=None, spawn=False, before_control=None,
                 after_control=None, visible_at=None):
        from failure_injection.modes import is_unsafe
        from minicity_autonomy.car_step import load_autonomy_params
        from minicity_experiments.driver import FleetDriver
        from minicity_sim.sil import build_sil_world

        if lanes not in LANE_SOURCES:
            raise ValueError(f"BatchSil: lanes must be one of {LANE_SOURCES}, got {lanes!r}")
        self.map = city_map
        self.names = [str(n) for n, _ in cars]
        self.n = len(self.names)
        self.warnings_enabled = bool(warnings)
        self.reservations_enabled = bool(reservations)
        self.logs = SessionLogs([], [], [], [], [], {})
        self.sil = build_sil_world(city_map, self.names, world_rng=np.random.default_rng(seeds.world),
                                   mocap_rng=np.random.default_rng(seeds.mocap), dt=world_dt_s, spawn=spawn,
                                   visible_at=visible_at)
        self.world = self.sil.world
        self.mocap = self.sil.mocap
        self.hidden = self.sil.hidden       # cars outside the mocap volume (a person carries them)
        self.lanes = self._lane_source(lanes, lane_params, np.random.default_rng(seeds.lanes))
        autonomy = replace(load_autonomy_params(), intersection=client_params or load_client_params())
        if planner_params is not None:
            autonomy = replace(autonomy, planner=planner_params)
        self.fleet = FleetDriver(self.world, [m for _, m in cars], seed=int(seeds.fleet.generate_state(1)[0]),
                                 detections=self.lanes, reserve=self._reserve if intersections else None,
                                 release=self._release if intersections else None, mocap="external",
                                 sensors=self.sil, autonomy_params=autonomy)
        if self.lanes is not None:
            self.lanes.bind(self.fleet)
        self.modes = [d.mode for d in self.fleet.drivers]
        self.unsafe = [bool(is_unsafe(m)) for m in self.modes]
        self.clients = [d.car.client for d in self.fleet.drivers]     # each car step's intersection client
        self.detector = None
        self.intersections, self.controllers = {}, {}
        if intersections:
            self._build_intersections(detector, detector_params, reservation_params)
        self._granted = {}          # (car index, reservation id) -> intersection that granted it
        self.before_control, self.after_control = before_control, after_control
        self.control_period_s = float(control_period_s)
        self.world.add_driver(self._control, self.control_period_s)
        self._next_signal_t = 0.0
        self._signal_period = 0.5    # s, the reservation node's 2 Hz signal timer (ticks the manager)
        self.last_mocap = []         # the mocap frames the last step delivered (MocapSample)

    def _lane_source(self, lanes, lane_params, rng):
        from minicity_experiments.lane_observation import CameraInTheLoop, LaneObservationModel, LaneObservationParams

        if lanes is None:
            return None
        lane_params = lane_params or LaneObservationParams.from_yaml()
        if lanes == "camera":
            return CameraInTheLoop(self.map, self.n, rng, lane_params.camera_rate_hz)
        return LaneObservationModel(lane_params, self.n, rng)

    def _build_intersections(self, detector, detector_params, reservation_params):
        """One intersection computer per intersection of the map (intersection.launch each)."""
        from intersection_manager.intersection_step import (RESERVATION, RESERVATION_CONFIG, DetectorStep,
                                                            IntersectionStep, ReservationNodeParams, controller_for,
                                                            load_detector_params, load_reservation_params)
        from intersection_manager.online import OnlineDetectorParams
        from intersection_manager.reservations import ReservationParams
        from minicity_common.params import load_params_yaml

        dparams = None
        if detector is not None:
            from intersection_manager.checkpoint import load_detector

            if isinstance(detector_params, OnlineDetectorParams):
                dparams = detector_params
            else:
                overrides = dict(detector_params or {})
                if isinstance(detector, (str, Path)):
                    overrides.setdefault("model", str(detector))
                dparams = load_detector_params(**{"map_name": self.map.name, **overrides})
            if isinstance(detector, (str, Path)):
                detector = load_detector(str(detector), expected_L=dparams.L, expected_rate_hz=dparams.rate_hz,
                                         map_name=self.map.name)
        self.detector = detector
        if detector is not None:
            from intersection_manager.intersection_step import MocapPose

            self._mocap_pose = MocapPose.from_yaw
            _one_torch_thread()
        if isinstance(reservation_params, ReservationParams):
            rparams = reservation_params
        else:
            rparams = load_reservation_params(**dict(reservation_params or {}))
        rparams = replace(rparams, known_vehicles=sorted(set(rparams.known_vehicles) | set(self.names)))
        clearance = load_params_yaml(ReservationNodeParams, RESERVATION_CONFIG, "reservation config").clearance_speed_mps
        for iid, it in self.map.intersections.items():
            controller = None
            if it.control != RESERVATION or self.reservations_enabled:
                controller = controller_for(self.map, iid, rparams, clearance, known_vehicles=self.names)
                self.controllers[iid] = controller
            detector_step = (DetectorStep.from_params(detector, replace(dparams, intersection_id=iid), self.names,
                                                      self.map) if detector is not None else None)
            self.intersections[iid] = IntersectionStep(detector_step, controller,
                                                       flags_to_reservations=self.warnings_enabled)

    # ---- the car side: what nodes/autonomy's service call and release topic reach ----------------
    def _reserve(self, i, t, request):
        """A car's reservation request to the intersection it names (that intersection's
        request_reservation service): (granted, id, valid_until) or None when that intersection has
        no reservation manager (the car then uses the all-way stop)."""
        step = self.controllers.get(request.intersection_id)
        if step is None or step.control != "reservation":
            return None
        d = step.request(self.names[i], request.entry_lane, request.turn, request.arrival_time, request.speed, t)
        r = d.reservation
        if r is not None:
            self._granted[(i, r.id)] = request.intersection_id
        self.logs.requests.append({"t": round(t, 3), "vehicle": self.names[i], "intersection": request.intersection_id,
                                   "lane": request.entry_lane, "turn": request.turn,
                                   "arrival": round(request.arrival_time, 3), "granted": bool(d.granted),
                                   "reason": d.reason, "id": r.id if r is not None else 0})
        return d.granted, r.id if r is not None else 0, r.valid_until if r is not None else 0.0

    def _release(self, i, t, reservation_id):
        """The car's release topic of the intersection that granted ``reservation_id``."""
        iid = self._granted.pop((i, int(reservation_id)), None)
        step = self.controllers.get(iid)
        if step is not None:
            freed = step.release(int(reservation_id))
            self.logs.releases.append({"t": round(t, 3), "vehicle": self.names[i], "intersection": iid,
                                       "id": int(reservation_id), "freed": len(freed)})

    # ---- the intersection computer (nodes/failure_detector + nodes/reservation_manager) --------
    def _deliver(self, iid, t, out):
        """Log one tick of intersection ``iid`` and deliver its warnings to the clients."""
        logs = self.logs
        for e in out.estimates:
            flagged = e.vehicle_id in out.flagged
            logs.estimates.append({"t": round(t, 3), "intersection": iid, "vehicle": e.vehicle_id,
                                   "probability": round(e.probability, 5), "flagged": flagged})
            if flagged:
                logs.first_flag_t.setdefault(e.vehicle_id, round(t, 3))
        if not self.warnings_enabled:
            return
        for recipient, w in out.warnings.items():
            if recipient in self.names:
                self.clients[self.names.index(recipient)].on_warning(t, w.active, iid)
            logs.warnings.append({"t": round(t, 3), "intersection": iid, "recipient": recipient,
                                  "active": bool(w.active), "flagged": list(w.flagged)})
        for r, because in out.revoked:
            logs.revoked.append({"t": round(t, 3), "intersection": iid, "vehicle": r.vehicle_id, "id": r.id,
                                 "because": because})

    def _hand_over(self, iid, step):
        """A streaming detector's car states reach the other intersection computers, as each node's
        /intersection/handover/<car> (latched) reaches the others."""
        online = step.detector.online
        if not getattr(online, "handover_max_age_s", 0):
            return
        states = online.handover_states()
        for other_id, other in self.intersections.items():
            if other_id != iid and other.detector is not None:
                for h in states:
                    other.detector.online.receive_handover(h)

    def _heartbeat(self, t):
        """Each controller node's 2 Hz signal timer (ticks the manager or computes the light) and both
        nodes' heartbeats, heard by every client as the autonomy node hears each intersection's
        /intersection/<id>/signal_state (with its lights) and /intersection/<id>/detector_status."""
        for iid, step in self.intersections.items():
            signal = step.reservations.tick(t) if step.reservations is not None else None
            lights = step.reservations.lights(t) if signal is not None and signal.control == "signal" else {}
            ready = step.detector.status(t).ready if step.detector is not None else None
            for client in self.clients:
                if signal is not None:
                    client.on_signal(t, iid, signal.control, lights)
                if ready is not None:
                    client.on_heartbeat(t, "detector", ready, iid)

    # ---- stepping -----------------------------------------------------------------------------
    def _control(self, world):
        t = world.t
        if self.before_control is not None:
            self.before_control(t)
        out = self.fleet(world)
        if self.after_control is not None:
            self.after_control(t)
        return out

    def step(self) -> list:
        """One world step (dt): sensing, the fleet's control tick when due, dynamics, the mocap
        frames delivered now to the cars and the intersection computers, the signal timers; returns
        the world's events of the step."""
        events = self.world.step()
        t = self.world.t
        self.last_mocap = self.sil.mocap_frames()    # delivered now, stamped at capture
        for sample in self.last_mocap:
            self.fleet.on_mocap(sample.stamp, sample.visible, sample.poses)   # the cars' localization
            if self.detector is not None:
                poses = [self._mocap_pose(self.names[j], sample.stamp, *sample.poses[j])
                         for j in np.flatnonzero(sample.visible)]
                for iid, step in self.intersections.items():
                    out = step.step(t, poses)
                    if out is not None:
                        self._deliver(iid, t, out)
                        self._hand_over(iid, step)
        if self.intersections and t + 1e-9 >= self._next_signal_t:
            self._heartbeat(t)
            self._next_signal_t += self._signal_period
        return events
