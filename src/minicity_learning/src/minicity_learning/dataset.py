"""Bags -> labelled pose windows split by run: the FailureNet training dataset.

Pipeline (each step prints and saves a summary in the output dir):
  ingest   bags -> per-vehicle pose streams + ground-truth label timelines (bagio)
  windows  resample at ``rate_hz``, sliding windows of ``L`` (windows), label each window
           (dropped: unlabelled, spanning a label change, any pose near an intersection)
  split    train/val/test BY RUN (one bag x one vehicle), stratified by the run's mode, seeded
  write    manifest.json + train/val/test.npz (+ the runs' continuous tracks), cached by inputs' hashes + params

The on-disk format (arrays, manifest, hashes, readers) is :mod:`minicity_learning.dataset_format`.
"""
from __future__ import annotations

import hashlib
import json
import math
import re
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from failure_injection.modes import MODES, is_unsafe
from intersection_manager.windows import resample, sliding_windows, window_end_indices
from minicity_common.params import load_params_yaml
from minicity_learning.bagio import BagReadError, normalize_topic, read_bag
from minicity_learning.dataset_format import (SPLITS, VERSION, empty_split, empty_tracks, sha256_file,
                                              verified_manifest, write_dataset)

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "config" / "dataset.yaml"


@dataclass
class DatasetParams:
    """Everything that changes the dataset's content (hashed into the cache key)."""

    L: int = 20
    rate_hz: float = 2.0
    stride: int = 1
    max_gap_s: float = 0.5
    bridge_gap_s: float = 1.0
    max_plausible_speed_mps: float = 3.0
    pose_topic: str = "/vrpn_client_node/{car}/pose"
    label_topic: str = "/{car}/failure_status"
    time_source: str = "header"
    intersection_filter: bool = True
    map_name: str = "minicity"
    intersection_margin_m: float = 0.3
    split_fractions: dict = field(default_factory=lambda: {"train": 0.7, "val": 0.15, "test": 0.15})
    seed: int = 0

    def validate(self, origin: str = "dataset parameters") -> None:
        def bad(name, why):
            raise ValueError(f"{origin}: {name}={getattr(self, name)!r}: {why}")
        if int(self.L) != self.L or self.L < 2:
            bad("L", "must be an integer >= 2")
        if int(self.stride) != self.stride or self.stride < 1:
            bad("stride", "must be a positive integer")
        if not self.rate_hz > 0:
            bad("rate_hz", "must be > 0 Hz")
        for name in ("max_gap_s", "bridge_gap_s", "max_plausible_speed_mps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
                bad(name, "must be a number")
        if not (math.isfinite(self.max_gap_s) and self.max_gap_s > 0):
            bad("max_gap_s", "must be > 0 s")
        if not (math.isfinite(self.bridge_gap_s) and self.bridge_gap_s >= self.max_gap_s):
            bad("bridge_gap_s", f"must be a finite number of s >= max_gap_s ({self.max_gap_s})")
        if not self.max_plausible_speed_mps > 0:
            bad("max_plausible_speed_mps", "must be > 0 m/s (.inf: no gate)")
        if "{car}" not in self.pose_topic:
            bad("pose_topic", "must contain the {car} placeholder")
        if "{car}" not in self.label_topic:
            bad("label_topic", "must contain the {car} placeholder")
        if self.time_source not in ("header", "bag"):
            bad("time_source", "must be 'header' or 'bag'")
        if not self.intersection_margin_m >= 0:
            bad("intersection_margin_m", "must be >= 0 m")
        fr = self.split_fractions
        if set(fr) != set(SPLITS) or any(v < 0 for v in fr.values()) or not math.isclose(sum(fr.values()), 1.0):
            bad("split_fractions", "needs train/val/test fractions >= 0 summing to 1")

    @classmethod
    def from_yaml(cls, path=DEFAULT_CONFIG, **overrides) -> "DatasetParams":
        return load_params_yaml(cls, path, "dataset config", overrides=overrides)


def _topic_regex(template: str) -> re.Pattern:
    parts = normalize_topic(template).split("{car}")
    return re.compile("^" + "([^/]+)".join(re.escape(p) for p in parts) + "$")


@dataclass
class Run:
    """One bag x one vehicle and the windows it produced."""

    file: str
    sha256: str
    vehicle: str
    X: np.ndarray
    mode: np.ndarray
    t_end: np.ndarray
    hours: float
    id: int = -1
    segments: list = field(default_factory=list)   # [(t [M], poses [M, 3], mode [M])]: the continuous tracks

    @property
    def dominant_mode(self) -> int:
        return int(np.bincount(self.mode, minlength=len(MODES)).argmax()) if len(self.mode) else -1


def load_intersection_filter(map_name: str, margin_m: float):
    """``xy [N,2] -> bool[N]`` from ``minicity_common.map.load_map(map_name).near_intersection_many``."""
    try:
        from minicity_common.map import load_map
    except ImportError as exc:
        raise RuntimeError(f"intersection filter needs minicity_common.map.load_map ({exc}); pass "
                           f"--no-intersection-filter to build without it") from exc
    city = load_map(map_name)
    return lambda xy: np.asarray(city.near_intersection_many(np.asarray(xy, float), margin_m), bool)


class Summary:
    """Step-by-step summary, printed and rewritten to summary.json/summary.md after each step."""

    def __init__(self, out_dir: Path, echo=print):
        self.out_dir, self.echo, self.steps = out_dir, echo, {}

    def step(self, name: str, info: dict) -> None:
        self.steps[name] = info
        self.echo(f"[dataset] {name}: " + ", ".join(f"{k}={v}" for k, v in info.items()
                                                   if not isinstance(v, (list, dict))))
        for k, v in info.items():
            if isinstance(v, (list, dict)) and v:
                self.echo(f"[dataset]   {k}: {json.dumps(v)}")
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / "summary.json").write_text(json.dumps(self.steps, indent=2) + "\n")
        lines = ["# Dataset summary", ""]
        for step, data in self.steps.items():
            lines += [f"## {step}", ""]
            lines += [f"- **{k}**: {json.dumps(v) if isinstance(v, (list, dict)) else v}" for k, v in data.items()]
            lines.append("")
        (self.out_dir / "summary.md").write_text("\n".join(lines))


def ingest(bags, params: DatasetParams, skipped: list, dropped: Counter, echo=print) -> list:
    """Read every bag; returns [(file, sha256, vehicle, PoseStream, LabelTimeline | None)]."""
    pose_re = _topic_regex(params.pose_topic)
    found = []
    for bag in bags:
        bag = str(bag)
        try:
            digest = sha256_file(bag)
            contents = read_bag(bag, pose_topics=lambda tp: bool(pose_re.match(tp)), label_topics=None,
                                time_source=params.time_source)
        except (BagReadError, OSError) as exc:
            skipped.append({"file": bag, "reason": str(exc)})
            echo(f"[dataset] SKIP {exc}")
            continue
        for note in contents.notes:
            echo(f"[dataset] note: {note}")
        if not contents.streams:
            skipped.append({"file": bag, "reason": f"no pose topic matching {params.pose_topic!r} "
                                                   f"(topics: {sorted(contents.topics)})"})
            echo(f"[dataset] SKIP {bag}: no pose topic matching {params.pose_topic!r}")
            continue
        labels_by_topic = {normalize_topic(tl.topic): tl for tl in contents.labels.values()}
        for topic, stream in sorted(contents.streams.items()):
            car = pose_re.match(normalize_topic(topic)).group(1)
            for reason, n in stream.dropped.items():
                dropped[f"poses_{reason}"] += n
            label_topic = normalize_topic(params.label_topic.format(car=car))
            timeline = contents.labels.get(car) or labels_by_topic.get(label_topic)
            if timeline is None:
                skipped.append({"file": bag, "vehicle": car,
                                "reason": f"no label topic {label_topic} (minicity_msgs/FailureStatus) for {car}"})
                echo(f"[dataset] SKIP {bag} {car}: no label topic {label_topic}")
                continue
            found.append((bag, digest, car, stream, timeline))
    return found


def make_windows(bag, digest, car, stream, timeline, params: DatasetParams, near_intersection,
                 dropped: Counter) -> Run:
    """Resample, window and label one run; counts every dropped window by reason."""
    L = int(params.L)
    xs, modes, ends = [], [], []
    hours = 0.0
    gate = Counter()
    segments = (resample(stream.t, stream.poses, params.rate_hz, params.max_gap_s, params.bridge_gap_s,
                         params.max_plausible_speed_mps, counts=gate) if len(stream) else [])
    dropped["poses_implausible_jump"] += gate["implausible_jump"]
    dropped["dropouts"] += gate["bridged"] + gate["gaps"]        # every step > max_gap_s
    dropped["dropouts_bridged"] += gate["bridged"]
    tracks = []
    for t2, p2 in segments:
        hours += (t2[-1] - t2[0]) / 3600.0
        tracks.append((t2, p2, timeline.mode_at(t2)))
        if len(t2) < L:
            dropped["samples_in_short_segments"] += len(t2)
            continue
        X = sliding_windows(p2, L, params.stride)
        end_idx = window_end_indices(len(t2), L, params.stride)
        t_end, t_start = t2[end_idx], t2[end_idx - (L - 1)]
        mode_start = timeline.mode_at(t_start)
        keep = mode_start >= 0
        dropped["windows_unlabelled"] += int((~keep).sum())
        change = timeline.changes_between(t_start, t_end) & keep
        dropped["windows_label_change"] += int(change.sum())
        keep &= ~change
        if near_intersection is not None and keep.any():
            near = np.asarray(near_intersection(X[:, :, :2].reshape(-1, 2)), bool).reshape(len(X), L).any(axis=1)
            near &= keep
            dropped["windows_near_intersection"] += int(near.sum())
            keep &= ~near
        xs.append(X[keep].astype(np.float32))
        modes.append(mode_start[keep].astype(np.uint8))
        ends.append(t_end[keep])
    X = np.concatenate(xs) if xs else np.empty((0, L, 3), np.float32)
    mode = np.concatenate(modes) if modes else np.empty(0, np.uint8)
    t_end = np.concatenate(ends) if ends else np.empty(0)
    return Run(bag, digest, car, X, mode, t_end, hours, segments=tracks)


def split_runs(runs: list, fractions: dict, seed: int) -> dict:
    """{split: [Run]}: runs (never windows) assigned per stratum (dominant mode), seeded; with a
    fraction of 1 every run goes to that split.

    A stratum with n >= 3 runs gives val and test at least one run each (when their fraction is
    > 0); n == 2 gives one to train and one to test; a single run goes to train.
    """
    rng = np.random.default_rng(seed)
    out = {s: [] for s in SPLITS}
    whole = [s for s in SPLITS if fractions[s] == 1.0]
    if whole:                    # e.g. a test-only data set: every run in that split
        out[whole[0]] = sorted(runs, key=lambda r: (r.sha256, r.vehicle))
        return out
    strata: dict = {}
    for run in sorted(runs, key=lambda r: (r.sha256, r.vehicle)):
        strata.setdefault(run.dominant_mode, []).append(run)
    for mode in sorted(strata):
        group = strata[mode]
        order = rng.permutation(len(group))
        n = len(group)
        if n >= 3:
            n_val = max(1, round(n * fractions["val"])) if fractions["val"] > 0 else 0
            n_test = max(1, round(n * fractions["test"])) if fractions["test"] > 0 else 0
            if n_val + n_test >= n:
                n_val, n_test = min(n_val, 1), min(n_test, 1)
        elif n == 2:
            n_val, n_test = 0, (1 if fractions["test"] > 0 else 0)
        else:
            n_val = n_test = 0
        for rank, i in enumerate(order):
            split = "test" if rank < n_test else "val" if rank < n_test + n_val else "train"
            out[split].append(group[i])
    return out


def _stack(runs: list, L: int) -> dict:
    if not runs:
        return empty_split(L)
    mode = np.concatenate([r.mode for r in runs]).astype(np.uint8)
    unsafe = np.array([is_unsafe(m) for m in MODES], dtype=np.uint8)
    return {
        "X": np.concatenate([r.X for r in runs]).astype(np.float32),
        "y": unsafe[mode],
        "mode": mode,
        "run": np.concatenate([np.full(len(r.mode), r.id, np.int32) for r in runs]),
        "t_end": np.concatenate([r.t_end for r in runs]).astype(np.float64),
    }


def _stack_tracks(runs: list) -> dict:
    parts = [(r.id, t, p, m) for r in runs for t, p, m in r.segments]
    if not parts:
        return empty_tracks()
    return {
        "poses": np.concatenate([p for _, _, p, _ in parts]).astype(np.float32),
        "t": np.concatenate([t for _, t, _, _ in parts]),
        "mode": np.concatenate([m for _, _, _, m in parts]).astype(np.int8),
        "run": np.concatenate([np.full(len(t), rid, np.int32) for rid, t, _, _ in parts]),
        "segment": np.concatenate([np.full(len(t), i, np.int32) for i, (_, t, _, _) in enumerate(parts)]),
    }


def _cache_key(inputs: list, params: dict) -> str:
    blob = json.dumps({"version": VERSION, "tracks": True, "inputs": sorted(i["sha256"] for i in inputs),
                       "params": params}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def _cached_manifest(out_dir: Path, key: str):
    manifest = verified_manifest(out_dir) if (out_dir / "manifest.json").is_file() else None
    return manifest if manifest is not None and manifest.get("cache_key") == key else None


def build_dataset(bags, out_dir, params: DatasetParams | None = None, near_intersection=None,
                  force: bool = False, echo=print) -> dict:
    """Build (or reuse from cache) the dataset in ``out_dir``; returns the manifest dict.

    ``near_intersection``: ``xy [N,2] -> bool[N]`` (e.g. :func:`load_intersection_filter`);
    required when ``params.intersection_filter`` is true, must be None otherwise.
    """
    params = params or DatasetParams()
    params.validate()
    if params.intersection_filter and near_intersection is None:
        raise ValueError("params.intersection_filter is true but no near_intersection function was given")
    if not params.intersection_filter:
        near_intersection = None
    out_dir = Path(out_dir)
    summary = Summary(out_dir, echo)
    t0 = time.perf_counter()
    skipped: list = []
    dropped: Counter = Counter()
    bags = [str(b) for b in bags]
    if not bags:
        raise ValueError("no bag files given")

    # cache check needs only the hashes
    inputs = []
    for bag in bags:
        try:
            inputs.append({"path": bag, "sha256": sha256_file(bag)})
        except OSError as exc:
            inputs.append({"path": bag, "sha256": f"unreadable: {exc.strerror}"})
    params_dict = asdict(params)
    key = _cache_key(inputs, params_dict)
    if not force and (cached := _cached_manifest(out_dir, key)) is not None:
        summary.step("cache", {"status": "reused", "dir": str(out_dir), "sha256": cached["sha256"]})
        return cached

    found = ingest(bags, params, skipped, dropped, echo)
    summary.step("ingest", {
        "bags": len(bags), "bags_skipped": len({s["file"] for s in skipped if "vehicle" not in s}),
        "runs": len(found), "raw_poses": int(sum(len(f[3]) for f in found)),
        "skipped": skipped[:], "dropped": dict(dropped)})

    runs = [make_windows(*f, params, near_intersection, dropped) for f in found]
    empty = [r for r in runs if len(r.mode) == 0]
    for r in empty:
        skipped.append({"file": r.file, "vehicle": r.vehicle, "reason": "no window left after filtering"})
    runs = [r for r in runs if len(r.mode)]
    for i, r in enumerate(sorted(runs, key=lambda r: (r.sha256, r.vehicle))):
        r.id = i
    per_mode = Counter()
    for r in runs:
        per_mode.update(MODES[m] for m in r.mode.tolist())
    summary.step("windows", {
        "runs_with_windows": len(runs), "hours": round(sum(r.hours for r in runs), 4),
        "windows": int(sum(len(r.mode) for r in runs)), "windows_per_mode": dict(per_mode),
        "dropped": dict(dropped)})

    splits = split_runs(runs, params.split_fractions, params.seed)
    arrays = {s: _stack(splits[s], int(params.L)) for s in SPLITS}
    tracks = {s: _stack_tracks(sorted(splits[s], key=lambda r: r.id)) for s in SPLITS}
    counts = {s: {m: int((arrays[s]["mode"] == i).sum()) for i, m in enumerate(MODES)} for s in SPLITS}
    runs_info = {s: [{"run": r.id, "file": r.file, "vehicle": r.vehicle, "mode": MODES[r.dominant_mode],
                      "windows": int(len(r.mode)), "hours": round(r.hours, 5)}
                     for r in sorted(splits[s], key=lambda r: r.id)] for s in SPLITS}
    summary.step("split", {"seed": params.seed, "runs_per_split": {s: len(splits[s]) for s in SPLITS},
                           "hours_per_split": {s: round(sum(r.hours for r in splits[s]), 4) for s in SPLITS},
                           "windows_per_split": counts})

    manifest = write_dataset(out_dir, arrays, params.L, params.rate_hz, {
        "inputs": inputs, "params": params_dict, "counts": counts, "runs": runs_info, "skipped": skipped,
        "dropped": dict(dropped), "cache_key": key}, tracks=tracks)
    summary.step("write", {"dir": str(out_dir), "sha256": manifest["sha256"],
                           "windows": int(sum(len(a["y"]) for a in arrays.values())),
                           "seconds": round(time.perf_counter() - t0, 2), "skipped": len(skipped)})
    return manifest
