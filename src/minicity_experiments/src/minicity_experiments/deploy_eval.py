"""Scoring of closed-loop deployments (the paper's deployment table) from recorded sessions.

Each session has a nominal car and a car with one failure mode; every method's detector ran
online and its estimates are in the bag. Estimates are scored at ``rate_hz`` (1 Hz, as the
paper) against the cars' ground-truth failure status, leaving out estimates whose window came
within ``margin_m`` of the intersection box (the paper excludes detections immediately before and
after the intersection) and those within ``collision_exclusion_s`` of a car-car collision
(where a person would take over).

In a city each intersection computer estimates the cars within its watch radius, on its own
topic. A method given several topics is merged per (car, scoring second): the largest probability
of the intersections that estimated the car then (the car counts as flagged when any computer
watching it flags it, as the warnings do). With ``watch_radius_m``, only estimates of a car then
within that distance of some box are scored (the others: "not watched"), so a detector that
watched every car everywhere is scored on the same ground as the intersection computers.
"""
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from failure_injection.modes import MODES
from minicity_learning.bagio import read_bag, read_messages
from minicity_learning.evaluation import CLASS_KEYS, CLASS_TITLES, TABLE_ORDER


@dataclass
class ScoredEstimate:
    t: float
    vehicle: str
    mode: str
    probability: float
    predicted_unsafe: bool
    excluded: str = ""          # "" when scored, else why not


@dataclass
class Session:
    bag: str
    modes: dict                  # vehicle -> mode
    estimates: dict = field(default_factory=dict)   # method label -> [ScoredEstimate]
    warnings: list = field(default_factory=list)    # (t, recipient, active)
    passages: dict = field(default_factory=dict)    # vehicle -> [(t_enter, t_exit)]
    collisions: list = field(default_factory=list)  # (t, a, b)


def _stamp(msg) -> float:
    s = msg.header.stamp
    return s.sec + 1e-9 * s.nanosec


def score_session(bag, city_map, estimate_topics: dict, L: int = 20, window_rate_hz: float = 2.0,
                  rate_hz: float = 1.0, margin_m: float = 0.3, collision_exclusion_s: float = 5.0,
                  watch_radius_m: float | None = None) -> Session:
    """``estimate_topics``: method label -> FailureEstimate topic in the bag, or a list of topics
    (one per intersection computer) merged by the largest probability per (car, second)."""
    from minicity_sim.trajectory_metrics import intersection_passages

    contents = read_bag(bag, pose_topics=lambda topic: topic.startswith("/vrpn_client_node/")
                        or topic.endswith("/ground_truth/pose"))
    labels = contents.labels
    session = Session(str(bag), {vid: MODES[int(tl.mode[-1])] for vid, tl in labels.items()})
    mocap = {}
    for topic, stream in contents.streams.items():
        parts = topic.strip("/").split("/")
        if topic.startswith("/vrpn_client_node/"):
            mocap[parts[1]] = stream
        elif topic.endswith("/ground_truth/pose"):
            session.passages[parts[0]] = [(p["t_enter"], p["t_exit"])
                                          for p in intersection_passages(city_map, stream.t, stream.poses)]
    if "/sim/collisions" in contents.topics:
        for _, msg in read_messages(bag, "/sim/collisions"):
            if msg.kind == "car_car":
                session.collisions.append((_stamp(msg), msg.vehicle_a, msg.vehicle_b))
    for topic in contents.topics:
        if topic.endswith("/intersection_warning"):
            for _, msg in read_messages(bag, topic):
                session.warnings.append((_stamp(msg), msg.recipient, bool(msg.active)))
    span = (L - 1) / window_rate_hz
    near_cache = {vid: city_map.near_intersection_many(s.poses[:, :2], margin_m) for vid, s in mocap.items()}
    for label, topics in estimate_topics.items():
        merged = {}                              # (vehicle, scoring tick) -> (t, largest probability, any unsafe)
        for topic in [topics] if isinstance(topics, str) else list(topics):
            if topic not in contents.topics:
                continue
            for _, msg in read_messages(bag, topic):
                t = _stamp(msg)
                if abs(t * rate_hz - round(t * rate_hz)) > 1e-3:
                    continue                     # keep the estimates on the scoring grid
                key = (msg.vehicle_id, int(round(t * rate_hz)))
                # a streaming detector (window_length 0) decides by its alarm, not by P >= threshold
                decided = bool(msg.unsafe) if msg.window_length == 0 else msg.probability >= msg.threshold
                if key not in merged or msg.probability > merged[key][1]:
                    merged[key] = (t, float(msg.probability), merged.get(key, (0, 0, False))[2] or decided)
                else:
                    merged[key] = (*merged[key][:2], merged[key][2] or decided)
        scored = []
        for (vid, _), (t, probability, decided) in sorted(merged.items(), key=lambda kv: (kv[1][0], kv[0][0])):
            if vid not in labels or labels[vid].mode_at(t) < 0:
                continue                         # no ground truth for this vehicle at t
            mode = MODES[int(labels[vid].mode_at(t))]
            why = ""
            s = mocap.get(vid)
            if s is not None:
                sel = (s.t >= t - span - 1e-6) & (s.t <= t + 1e-6)
                if np.any(near_cache[vid][sel]):
                    why = "near intersection"
                elif watch_radius_m is not None and len(s.t):
                    k = min(int(np.searchsorted(s.t, t)), len(s.t) - 1)
                    if not city_map.near_intersection_many(s.poses[k:k + 1, :2], watch_radius_m)[0]:
                        why = "not watched"
            if not why and any(abs(t - tc) <= collision_exclusion_s and vid in (a, b)
                               for tc, a, b in session.collisions):
                why = "collision"
            scored.append(ScoredEstimate(t, vid, mode, probability, bool(decided), why))
        session.estimates[label] = scored
    return session


def deployment_accuracy(sessions, label) -> dict:
    """{"all": %, <class>: %} over the scored estimates of one method across sessions."""
    rows = [e for s in sessions for e in s.estimates.get(label, []) if not e.excluded]
    correct = np.array([e.predicted_unsafe == (e.mode != "nominal") for e in rows], bool)
    mode = np.array([e.mode for e in rows])
    out = {"all": round(100.0 * float(correct.mean()), 2) if len(rows) else None}
    for key in CLASS_KEYS:
        sel = mode == key
        out[key] = round(100.0 * float(correct[sel].mean()), 2) if sel.any() else None
    out["n_scored"] = len(rows)
    return out


def deployment_table(results: dict, title: str) -> str:
    """``results``: method name -> {"params", "accuracy"}; markdown like the paper's Table II."""
    def fmt(v):
        return "n/a" if v is None else f"{v:.0f}"
    rank = {n: i for i, n in enumerate(TABLE_ORDER)}
    lines = [f"**{title}**", "", "| Method | All | " + " | ".join(CLASS_TITLES[k] for k in CLASS_KEYS)
             + " | scored estimates |", "|---|---:|" + "---:|" * len(CLASS_KEYS) + "---:|"]
    for name in sorted(results, key=lambda n: (rank.get(n, len(rank)), n)):
        acc = results[name]["accuracy"]
        lines.append(f"| {name} | {fmt(acc['all'])} | " + " | ".join(fmt(acc[k]) for k in CLASS_KEYS)
                     + f" | {acc['n_scored']} |")
    return "\n".join(lines) + "\n"


def plot_timeline(session: Session, label: str, out_png, title=None):
    """Probability per vehicle over time, ground truth, warnings and intersection passages."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vehicles = sorted(session.modes)
    fig, axes = plt.subplots(len(vehicles), 1, figsize=(10, 2.4 * len(vehicles)), sharex=True, squeeze=False)
    for ax, vid in zip(axes[:, 0], vehicles):
        est = [e for e in session.estimates.get(label, []) if e.vehicle == vid]
        if est:
            t = np.array([e.t for e in est])
            t0 = t.min()
        for t_in, t_out in session.passages.get(vid, []):
            ax.axvspan(t_in, t_out, color="0.85", lw=0)
        truth = 1.0 if session.modes[vid] != "nominal" else 0.0
        ax.axhline(truth, color="k", ls="--", lw=1, label=f"ground truth ({session.modes[vid]})")
        if est:
            p = np.array([e.probability for e in est])
            excl = np.array([bool(e.excluded) for e in est])
            ax.plot(t, p, "-", color="tab:blue", lw=1)
            ax.plot(t[~excl], p[~excl], "o", ms=3, color="tab:blue", label="P(unsafe), scored")
            ax.plot(t[excl], p[excl], "x", ms=3, color="tab:gray", label="excluded (intersection)")
        warn = [w for w in session.warnings if w[1] == vid and w[2]]
        if warn:
            ax.plot([w[0] for w in warn], [1.05] * len(warn), "v", color="tab:red", ms=4, label="warning received")
        for tc, a, b in session.collisions:
            if vid in (a, b):
                ax.axvline(tc, color="tab:red", lw=2)
        ax.set_ylim(-0.05, 1.12)
        ax.set_ylabel(vid)
        ax.legend(loc="center right", fontsize=7)
    axes[-1, 0].set_xlabel("time [s] (grey: inside the intersection box)")
    fig.suptitle(title or f"{label}: {Path(session.bag).name}")
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


def flag_report(bag, estimate_topics) -> dict:
    """Per car of a recorded session: its mode, flag episodes (a car is flagged at an estimate time
    when any intersection computer's estimate says so; every flagged time after an unflagged one,
    or the car's first, starts an episode), the active warnings its flag caused (messages, and
    their recipients), and for a failing car the delay from its failure's onset to its first flag
    (None: never flagged after the onset) and from the first estimate after the onset (a car is
    only watched near an intersection)."""
    contents = read_bag(bag, pose_topics=lambda topic: False)
    labels = contents.labels
    flagged = {}                                   # vehicle -> {stamp: flagged by any computer}
    for topic in estimate_topics:
        if topic not in contents.topics:
            continue
        for _, msg in read_messages(bag, topic):
            ticks = flagged.setdefault(msg.vehicle_id, {})
            t = round(_stamp(msg), 3)
            ticks[t] = ticks.get(t, False) or bool(msg.unsafe)
    caused = {}
    for topic in sorted(t for t in contents.topics if t.endswith("/intersection_warning")):
        for _, msg in read_messages(bag, topic):
            if msg.active:
                for vid in msg.flagged_vehicles:
                    caused.setdefault(vid, []).append(msg.recipient)
    out = {}
    for vid in sorted(set(labels) | set(flagged)):
        ticks = flagged.get(vid, {})
        times = sorted(ticks)
        f = np.array([ticks[t] for t in times], bool)
        episodes = int((f & ~np.r_[False, f[:-1]]).sum()) if len(f) else 0
        tl = labels.get(vid)
        unsafe_t = tl.t[tl.unsafe] if tl is not None else np.empty(0)
        onset = float(unsafe_t[0]) if len(unsafe_t) else None
        first = next((t for t, v in zip(times, f) if v and onset is not None and t >= onset), None)
        seen = next((t for t in times if onset is not None and t >= onset), None)
        out[vid] = {"mode": MODES[int(tl.mode[-1])] if tl is not None else "?", "flag_episodes": episodes,
                    "estimates": len(times), "warnings_caused": len(caused.get(vid, [])),
                    "warned": sorted(set(caused.get(vid, []))), "onset_t": onset,
                    "delay_s": None if first is None else round(first - onset, 2),
                    "delay_watched_s": None if first is None or seen is None else round(first - seen, 2)}
    return out

