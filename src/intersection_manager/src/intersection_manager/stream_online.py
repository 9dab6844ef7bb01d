"""The online detector of a streaming FailureNet: per-vehicle recurrent state and CUSUM alarm.

Same inputs, gap rules and warnings as :class:`~intersection_manager.online.OnlineDetector` (it is
one): raw poses feed each vehicle's resampling buffer, and every new 2 Hz sample moves that
vehicle's recurrent state one step (:meth:`StreamingDetector.step`, batched over the vehicles with
a new sample) and its CUSUM alarm. A vehicle is flagged exactly while its alarm is raised; the
windowed detector's hold rules (standing, near the box, clearing after k ticks) do not apply: the
network was trained on the whole track, near boxes and standing included, and the alarm has its
own hysteresis.

State rules, the windows' rules: a dropout up to ``bridge_gap_s`` is interpolated across (the
state goes on); a vehicle silent for ``stale_s`` gets no estimate, and after ``forget_s`` it is
forgotten, state and alarm with it. A flagged vehicle without estimates keeps its flag for
``absent_hold_ticks`` ticks.

Hand-over (``handover_max_age_s`` > 0): when a car's stretch starts (first seen, or after a gap
longer than ``bridge_gap_s``), its state (recurrent state, CUSUM S, alarm) continues from the newest
of this computer's own last state and the states other computers published for it
(:meth:`StreamingOnlineDetector.handover_states` / :meth:`receive_handover`), if that is at most
``handover_max_age_s`` older than the stretch's first sample; samples it already covered are not
scored again. Otherwise (or with hand-over off) the recurrent state starts from zero and the
alarm's evidence S stays (a flagged car that was occluded is still flagged).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from intersection_manager.online import Estimate, OnlineDetector, _Flag


@dataclass(frozen=True)
class HandoverState:
    """A car's detector state as one intersection computer publishes it for the next."""

    vehicle_id: str
    stamp: float                   # s, grid time of the last sample the state includes
    state: tuple                   # the recurrent state (floats)
    s: float                       # CUSUM statistic
    alarmed: bool
    source: str = ""               # intersection id of the publishing computer
    model: str = ""                # the model it belongs to (StreamingDetector.identity)


@dataclass
class _Stream:
    track: object                  # the OnlineDetector track this state belongs to
    state: torch.Tensor            # [1, S]
    seen_n: int                    # buffer.n_samples already scored
    seen_gaps: int                 # buffer.gaps at the last look
    s: float = 0.0                 # CUSUM statistic
    alarmed: bool = False
    logit: float | None = None     # latest logit (None: no sample scored in this life yet)
    steps: int = 0                 # samples scored since the last state reset
    stamp: float | None = None     # grid time of the last sample scored
    vid: str = ""
    pending: bool = True           # a new stretch whose start has not looked for a state to continue
    before: object = None          # this computer's own state before the stretch (HandoverState)


def _sigmoid(z: float) -> float:
    return 1.0 / (1.0 + math.exp(-z)) if z >= 0 else math.exp(z) / (1.0 + math.exp(z))


class StreamingOnlineDetector(OnlineDetector):
    """:class:`OnlineDetector` for a :class:`~intersection_manager.streaming.StreamingDetector`."""

    def __init__(self, detector, L: int | None = None, rate_hz: float | None = None, *args, **kwargs):
        if not getattr(detector, "streaming", False):
            raise ValueError(f"StreamingOnlineDetector needs a streaming detector, got {detector!r}")
        # the buffer only has to hold the samples between two ticks; the window length of the
        # windowed models' configuration does not apply
        super().__init__(detector, detector.L, rate_hz, *args, **kwargs)
        self.alarm = detector.alarm
        self._streams: dict[str, _Stream] = {}
        self._offers: dict[str, HandoverState] = {}
        self._scored: set = set()
        self.handover_max_age_s = 0.0
        self.handovers = {"adopted": 0, "refused": 0}
        self.skipped_samples = 0      # samples that arrived faster than ticks could score them

    @classmethod
    def from_params(cls, detector, params, city_map=None) -> "StreamingOnlineDetector":
        online = super().from_params(detector, params, city_map)
        online.handover_max_age_s = float(params.handover_max_age_s)
        return online

    # ---- hand-over ---------------------------------------------------------------------------
    def _own(self, st: _Stream, vid: str) -> HandoverState | None:
        if st.stamp is None:
            return None
        return HandoverState(vid, st.stamp, tuple(st.state[0].tolist()), st.s, st.alarmed,
                             self.intersection_id or "", self.detector.identity)

    def handover_states(self) -> list:
        """The states of the vehicles scored in the last tick (what the node publishes)."""
        return [h for h in (self._own(self._streams[v], v) for v in sorted(self._scored) if v in self._streams)
                if h is not None]

    def receive_handover(self, h: HandoverState) -> bool:
        """Keep another computer's state of a car for when this computer starts its stretch; False
        (counted) for one that cannot be used: another model, the wrong size, non-finite values."""
        try:
            ok = (isinstance(h.vehicle_id, str) and h.model == self.detector.identity
                  and len(h.state) == self.detector.model.state_size and math.isfinite(float(h.stamp))
                  and all(math.isfinite(float(v)) for v in h.state) and math.isfinite(float(h.s))
                  and float(h.s) >= 0.0)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            self.handovers["refused"] += 1
            return False
        if h.source and h.source == (self.intersection_id or ""):
            return True                      # our own, heard back
        old = self._offers.get(h.vehicle_id)
        if old is None or h.stamp > old.stamp:
            self._offers[h.vehicle_id] = h
        return True

    def _adopt(self, vid: str, st: _Stream, own: HandoverState | None) -> None:
        """At the start of a stretch: continue from the newest usable state (module doc)."""
        if self.handover_max_age_s <= 0:
            return
        buf = st.track.buffer
        if buf.last_sample_time is None:
            return
        first_t = buf.last_sample_time - (buf.count - 1) / self.rate_hz
        cands = [h for h in (own, self._offers.get(vid)) if h is not None
                 and first_t - self.handover_max_age_s <= h.stamp <= buf.last_sample_time + 1e-9]
        if not cands:
            return
        h = max(cands, key=lambda c: c.stamp)
        st.state = torch.tensor([h.state], dtype=torch.float32)
        st.s, st.alarmed = float(h.s), bool(h.alarmed)
        covered = int(math.floor((h.stamp - first_t) * self.rate_hz + 1e-6)) + 1 if h.stamp >= first_t else 0
        st.seen_n = max(st.seen_n, buf.n_samples - buf.count + covered)
        st.stamp = h.stamp
        if h is not own:
            self.handovers["adopted"] += 1

    def _stream(self, vid: str, track) -> _Stream:
        st = self._streams.get(vid)
        buf = track.buffer
        if st is None or st.track is not track:
            st = self._streams[vid] = _Stream(track, self.detector.zero_state(1), buf.n_samples - buf.count, buf.gaps,
                                              vid=vid)
        elif buf.gaps != st.seen_gaps:          # a new segment: fresh state, the evidence stays
            st.before, st.pending = self._own(st, vid), True
            st.state, st.steps, st.seen_gaps = self.detector.zero_state(1), 0, buf.gaps
            st.seen_n = max(st.seen_n, buf.n_samples - buf.count)
        if st.pending and buf.count:
            st.pending = False
            self._adopt(vid, st, st.before)
        return st

    def state_of(self, vehicle_id: str):
        """(recurrent state [1, S], CUSUM S, alarmed) of a vehicle, or None."""
        st = self._streams.get(vehicle_id)
        return None if st is None else (st.state.clone(), st.s, st.alarmed)

    def tick(self, t: float) -> list:
        """Score every new sample of every current vehicle; an estimate for each vehicle with a
        scored sample in its current segment, [] while there is none."""
        t = float(t)
        due, current = [], []
        self._scored = set()
        for vid in list(self._tracks):
            track = self._tracks[vid]
            if track.first_tick_t is None:
                track.first_tick_t = t
            last = track.last_t if track.last_t is not None else track.first_tick_t
            if t - last > self.params.forget_s:
                del self._tracks[vid]
                self._streams.pop(vid, None)
                self._flags.pop(vid, None)
                self._judged.discard(vid)
                continue
            if t - last > self.params.stale_s:
                continue
            st = self._stream(vid, track)
            buf = track.buffer
            new = buf.n_samples - st.seen_n
            if new > 0 and buf.count >= 2:
                samples = buf.recent(new + 1)
                self.skipped_samples += max(0, new - len(samples) + (1 if st.steps else 0))
                due.append((st, samples))
            st.seen_n = buf.n_samples
            current.append((vid, st))
        self._score(due)
        out = []
        for vid, st in current:
            if st.steps == 0:        # nothing scored in this segment yet (warm-up, or just reset)
                continue
            p = _sigmoid(st.logit)
            out.append(Estimate(vid, p, st.alarmed, float(st.track.buffer.last_sample_time),
                                st.track.buffer.recent(self.L)))
        return out

    def _score(self, due: list) -> None:
        rows = max((len(samples) - 1 for _, samples in due), default=0)
        for j in range(rows):
            group = [(st, samples) for st, samples in due if len(samples) - 1 > j]
            prev = np.stack([samples[j] for _, samples in group])
            cur = np.stack([samples[j + 1] for _, samples in group])
            state = torch.cat([st.state for st, _ in group])
            logits, state = self.detector.step(prev, cur, state)
            self.n_inference_calls += 1
            for k, (st, _) in enumerate(group):
                z = float(logits[k])
                if not math.isfinite(z):
                    raise RuntimeError(f"detector {self.detector.name!r} returned a non-finite logit")
                st.state, st.logit, st.steps = state[k:k + 1], z, st.steps + 1
                st.s, st.alarmed = self.alarm.step(st.s, st.alarmed, z)
                st.stamp = st.track.buffer.last_sample_time - (len(group[k][1]) - 2 - j) / self.rate_hz
                self._scored.add(st.vid)

    def _update_flags(self, estimates) -> None:
        seen = set()
        for e in estimates:
            seen.add(e.vehicle_id)
            self._judged.add(e.vehicle_id)
            if e.unsafe:
                self._flags[e.vehicle_id] = _Flag(e.probability)
            else:
                self._flags.pop(e.vehicle_id, None)
        for vid in [v for v in self._flags if v not in seen]:
            self._flags[vid].absent += 1
            if self._flags[vid].absent > self.params.absent_hold_ticks:
                del self._flags[vid]
