"""Continuous tracks of a dataset split as streaming-detector inputs, and the alarm figures on them.

One row per sample that has a previous sample in its segment (:class:`StepFeatures` needs two), in
the split's order. The figures of an alarm sequence (one bool per row):

- false alarms: alarms raised on a nominal row (a nominal car, or a failing car before its onset),
  per hour of nominal rows (``1 / rate_hz`` s each);
- delay: per failing run, the time from its onset (its first unsafe row) to the first alarmed row
  at or after it; a run never alarmed after its onset is missed and counts as an infinite delay in
  the median and p90;
- per-step accuracy: alarmed == unsafe over labelled rows.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from intersection_manager.streaming import StepFeatures, alarm_onsets
from minicity_learning.dataset_format import track_segments


@dataclass
class TrackRows:
    raw: np.ndarray          # [N, F] unstandardized step features
    t: np.ndarray            # [N] s
    mode: np.ndarray         # [N] int, -1 unlabelled
    run: np.ndarray          # [N]
    bounds: list             # [(start, stop)] rows of each segment
    rate_hz: float
    in_box: np.ndarray | None = None   # [N] bool: inside the box of the computer watching this segment
    chains: list | None = None         # per segment, the chain it continues (hand-over); None: each from zero

    @property
    def unsafe(self) -> np.ndarray:
        return self.mode > 0

    @property
    def labelled(self) -> np.ndarray:
        return self.mode >= 0

    def onsets(self) -> dict:
        """run -> time of its first unsafe row (failing runs only)."""
        out = {}
        for i in np.flatnonzero(self.unsafe):
            out.setdefault(int(self.run[i]), float(self.t[i]))
        return out


def track_rows(tracks: dict, features: StepFeatures) -> TrackRows:
    """The rows of a split's tracks (:func:`minicity_learning.dataset_format.load_tracks`)."""
    raws, keep, bounds, chains, n = [], [], [], [], 0
    for a, b in track_segments(tracks):
        if b - a < 2:
            continue
        raws.append(features.track(tracks["poses"][a:b]))
        keep.append(np.arange(a + 1, b))
        bounds.append((n, n + b - a - 1))
        chains.append(int(tracks["chain"][a]) if "chain" in tracks else None)
        n += b - a - 1
    idx = np.concatenate(keep) if keep else np.empty(0, np.int64)
    raw = np.concatenate(raws) if raws else np.empty((0, 5))
    return TrackRows(raw, tracks["t"][idx], tracks["mode"][idx].astype(np.int64), tracks["run"][idx],
                     bounds, features.rate_hz, tracks["in_box"][idx] if "in_box" in tracks else None,
                     chains if "chain" in tracks else None)


def _chain_groups(rows: TrackRows) -> list:
    groups = {}
    for i, c in enumerate(rows.chains):
        groups.setdefault(c, []).append(i)
    return list(groups.values())


def score_rows(model, features: StepFeatures, rows: TrackRows, batch: int = 256) -> np.ndarray:
    """Logits [N] of the model run over every segment from a zero state (segments batched,
    padded at the end; a padded step never reaches a real one); with ``rows.chains``, the segments
    of a chain one after another, each continuing the previous one's state (the hand-over)."""
    x = features.standardize(rows.raw)
    out = np.empty(len(x), np.float32)
    if rows.chains is not None:
        model.eval()
        with torch.inference_mode():
            for seg in _chain_groups(rows):
                state = None
                for i in seg:
                    a, b = rows.bounds[i]
                    logits, state = model(torch.from_numpy(x[a:b])[None], state)
                    out[a:b] = logits[0].numpy()
        return out
    order = sorted(range(len(rows.bounds)), key=lambda i: rows.bounds[i][1] - rows.bounds[i][0])
    model.eval()
    with torch.inference_mode():
        for j in range(0, len(order), batch):
            group = [rows.bounds[i] for i in order[j:j + batch]]
            T = max(b - a for a, b in group)
            xb = np.zeros((len(group), T, x.shape[1]), np.float32)
            for k, (a, b) in enumerate(group):
                xb[k, :b - a] = x[a:b]
            logits, _ = model(torch.from_numpy(xb))
            logits = logits.numpy()
            for k, (a, b) in enumerate(group):
                out[a:b] = logits[k, :b - a]
    return out


def alarms(rule, logits, rows: TrackRows) -> np.ndarray:
    """bool [N]: the rule's alarm state at every row, each segment from S = 0."""
    out = np.zeros(len(logits), bool)
    if rows.chains is not None:
        for seg in _chain_groups(rows):
            s_, alarmed = 0.0, False
            for i in seg:
                a, b = rows.bounds[i]
                S, A = rule.path(logits[a:b], s_, alarmed)
                out[a:b] = A
                s_, alarmed = (float(S[-1]), bool(A[-1])) if len(S) else (s_, alarmed)
        return out
    for a, b in rows.bounds:
        out[a:b] = rule.path(logits[a:b])[1]
    return out


def alarm_figures(alarmed, rows: TrackRows) -> dict:
    """False alarms per nominal hour, delays from onset, per-step accuracy (module doc)."""
    alarmed = np.asarray(alarmed, bool)
    raised = np.zeros(len(alarmed), bool)
    for a, b in rows.bounds:
        raised[a + alarm_onsets(alarmed[a:b])] = True
    nominal = rows.mode == 0
    nominal_hours = float(nominal.sum()) / rows.rate_hz / 3600.0
    false_alarms = int((raised & nominal).sum())
    delays, missed, by_run = [], 0, {}
    onsets = rows.onsets()
    for run, onset in onsets.items():
        hit = np.flatnonzero((rows.run == run) & (rows.t >= onset) & alarmed)
        if len(hit):
            delays.append(float(rows.t[hit[0]] - onset))
        else:
            missed += 1
        by_run[run] = delays[-1] if len(hit) else math.inf
    lab = rows.labelled
    correct = alarmed[lab] == rows.unsafe[lab]
    per_class = {}
    for m in np.unique(rows.mode[lab]):
        sel = rows.mode[lab] == m
        per_class[int(m)] = float(correct[sel].mean())
    d = np.array(delays + [np.inf] * missed)     # a missed run counts as never flagged
    return {"false_alarms": false_alarms, "nominal_hours": nominal_hours,
            "false_alarms_per_hour": false_alarms / nominal_hours if nominal_hours else float("nan"),
            "failing_runs": len(onsets), "detected": len(delays), "missed": missed,
            "median_delay_s": float(np.median(d)) if len(d) else float("nan"),
            "p90_delay_s": float(np.percentile(d, 90, method="higher")) if len(d) else float("nan"),
            "delays_s": delays, "delay_by_run": by_run, "accuracy": float(correct.mean()) if len(correct) else float("nan"),
            "accuracy_per_mode": per_class}


def _box_masks(xy, box, radius_m: float) -> tuple:
    """(inside the box, within ``radius_m`` of it or inside) per point [N, 2]; the exact tests only
    for the points in the box's bounding square grown by the radius."""
    from minicity_common.map import distance_to_polyline, points_in_polygon

    box = np.asarray(box, float)
    near = np.all((xy >= box.min(axis=0) - radius_m) & (xy <= box.max(axis=0) + radius_m), axis=1)
    inside = np.zeros(len(xy), bool)
    cand = np.flatnonzero(near)
    if len(cand):
        inside[cand] = points_in_polygon(xy[cand], box)
        near[cand] = inside[cand] | (distance_to_polyline(xy[cand], np.vstack([box, box[:1]])) <= radius_m)
    return inside, near


def watched_tracks(tracks: dict, city_map, radius_m: float) -> dict:
    """The tracks as the intersection computers see them: for every intersection box, each stretch
    of consecutive samples within ``radius_m`` of it becomes a segment of its own (a computer
    starts a car's state when it enters its watch radius). A sample near two boxes is in both
    computers' segments. ``radius_m`` 0: the tracks unchanged (one computer watching everywhere)."""
    if radius_m <= 0:
        return tracks
    parts, seg_id = [], 0
    xy = tracks["poses"][:, :2].astype(np.float64)
    for inter in city_map.intersections.values():
        in_box, near = _box_masks(xy, inter.box, radius_m)
        for a, b in track_segments(tracks):
            m = near[a:b]
            edges = np.flatnonzero(np.diff(np.r_[0, m.astype(np.int8), 0]))
            for s, e in zip(edges[::2], edges[1::2]):
                if e - s >= 2:
                    parts.append((a + s, a + e, seg_id, in_box[a + s:a + e]))
                    seg_id += 1
    if not parts:
        return {**{k: v[:0] for k, v in tracks.items()}, "in_box": np.zeros(0, bool)}
    idx = np.concatenate([np.arange(s, e) for s, e, _, _ in parts])
    out = {k: v[idx] for k, v in tracks.items()}
    out["segment"] = np.concatenate([np.full(e - s, i, np.int32) for s, e, i, _ in parts])
    out["in_box"] = np.concatenate([b for _, _, _, b in parts])
    return out


def entries_flagged_ahead(alarmed, rows: TrackRows, lead_s: float = 1.0, runs=None) -> dict:
    """Failing cars' entries into the box of the computer watching them: how many were flagged at
    least ``lead_s`` before the entry (a segment that starts later than that counts as not flagged).
    ``runs``: only these run ids (e.g. severity >= 0.2). Needs :func:`watched_tracks` rows."""
    if rows.in_box is None:
        raise ValueError("entries_flagged_ahead needs watched tracks (rows with in_box)")
    alarmed = np.asarray(alarmed, bool)
    lead = int(round(lead_s * rows.rate_hz))
    n = ahead = 0
    for a, b in rows.bounds:
        inside = rows.in_box[a:b]
        for k in np.flatnonzero(inside[1:] & ~inside[:-1]) + 1:
            i = a + k
            if not rows.unsafe[i] or (runs is not None and int(rows.run[i]) not in runs):
                continue
            n += 1
            ahead += int(k - lead >= 0 and alarmed[i - lead])
    return {"entries": n, "flagged_ahead": ahead, "share": ahead / n if n else float("nan"), "lead_s": lead_s}


def handed_over_tracks(tracks: dict, city_map, radius_m: float, max_age_s: float) -> dict:
    """The tracks as a city of computers that hand a car's state over sees them: the stretches
    within ``radius_m`` of any box (each sample once), and a stretch continues the state of the same
    run's previous stretch when it starts at most ``max_age_s`` after that one ended (key
    ``chain``: one id per continued sequence). In-box flags are those of the nearest box."""
    xy = tracks["poses"][:, :2].astype(np.float64)
    near = np.zeros(len(xy), bool)
    in_box = np.zeros(len(xy), bool)
    for inter in city_map.intersections.values():
        inside, close = _box_masks(xy, inter.box, radius_m)
        in_box |= inside
        near |= close
    parts = []
    for a, b in track_segments(tracks):
        edges = np.flatnonzero(np.diff(np.r_[0, near[a:b].astype(np.int8), 0]))
        parts += [(a + s, a + e) for s, e in zip(edges[::2], edges[1::2]) if e - s >= 2]
    if not parts:
        return {**{k: v[:0] for k, v in tracks.items()}, "in_box": np.zeros(0, bool), "chain": np.zeros(0, np.int32)}
    chain_of, chains, last = [], 0, {}
    for s, e in parts:
        run = int(tracks["run"][s])
        prev = last.get(run)
        if prev is None or tracks["t"][s] - prev[1] > max_age_s:
            prev = (chains, None)
            chains += 1
        chain_of.append(prev[0])
        last[run] = (prev[0], tracks["t"][e - 1])
    idx = np.concatenate([np.arange(s, e) for s, e in parts])
    out = {k: v[idx] for k, v in tracks.items()}
    out["segment"] = np.concatenate([np.full(e - s, i, np.int32) for i, (s, e) in enumerate(parts)])
    out["chain"] = np.concatenate([np.full(e - s, c, np.int32) for c, (s, e) in zip(chain_of, parts)])
    out["in_box"] = in_box[idx]
    return out
