"""Training of the streaming FailureNet networks on continuous tracks, and the alarm's calibration.

Each split's tracks (:func:`minicity_learning.dataset_format.load_tracks`), cut to what the
intersection computers watch (:func:`minicity_learning.tracks.watched_tracks`: a car's state starts
when it enters a computer's watch radius), become rows of step features with a label per step (unsafe from the failure's onset on, from the FailureStatus
timeline). Training is truncated backpropagation through time: every epoch cuts each segment into
chunks of ``chunk_s`` at a random offset, runs each chunk from a zero state (the intersection
computer starts a car's state from zero too) and minimizes a per-step weighted BCE:

- the two classes weigh the same in total;
- a failing step weighs ``1 + earliness_gain * exp(-tau / earliness_tau_s)`` (tau: time since
  onset), so flagging early is worth more than flagging late;
- plus ``smoothness`` times the mean |p_k - p_k-1| between steps of the same label: a score that
  flip-flops costs, one that rises at the onset and stays does not.

Early stopping on the val loss (best weights kept). Then the CUSUM alarm is calibrated on a val
split (the training data's, or a selection data set drawn like the test data): for each drift, the smallest threshold whose alarms on nominal rows stay within
``target_false_alarms_per_hour``; of those, the drift with the fewest missed failing runs and then
the shortest median delay. Model, feature statistics and alarm go into one checkpoint.
"""
from __future__ import annotations

import copy
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from intersection_manager.checkpoint import save_stream_checkpoint
from intersection_manager.streaming import ARCH_KEYS, STREAM_KINDS, CusumRule, StepFeatures, build_stream_model
from minicity_common.params import load_params_yaml
from minicity_learning.dataset_format import load_manifest, load_tracks
from minicity_learning.recorded_paths import recorded_path
from minicity_learning.tracks import TrackRows, alarm_figures, alarms, score_rows, track_rows, watched_tracks

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "config" / "stream_train.yaml"


@dataclass
class StreamTrainParams:
    """Settings of streaming training and calibration (units in config/stream_train.yaml)."""

    seed: int = 0
    epochs: int = 60
    patience: int = 8
    chunk_s: float = 60.0
    batch_size: int = 32
    lr: float = 3e-3
    grad_clip: float = 1.0
    num_threads: int = 2
    earliness_gain: float = 2.0
    earliness_tau_s: float = 10.0
    smoothness: float = 0.5
    hidden_size: int = 64
    units: int = 28
    motor_neurons: int = 16
    wiring_seed: int = 22222
    target_false_alarms_per_hour: float = 0.5
    watch_radius_m: float | None = None
    drifts: list = field(default_factory=lambda: [-1.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    progress: bool = True

    def validate(self, origin: str = "streaming training config") -> None:
        for name in ("seed", "epochs", "patience", "batch_size", "num_threads", "hidden_size", "units",
                     "motor_neurons", "wiring_seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if name in ("seed", "wiring_seed") else 1):
                raise ValueError(f"{origin}: {name} must be a positive integer, got {v!r}")
        for name in ("chunk_s", "lr", "grad_clip", "earliness_gain", "earliness_tau_s", "smoothness",
                     "target_false_alarms_per_hour"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{origin}: {name} must be a finite number >= 0, got {v!r}")
        if not (self.chunk_s > 0 and self.lr > 0 and self.earliness_tau_s > 0):
            raise ValueError(f"{origin}: chunk_s, lr and earliness_tau_s must be > 0")
        if not self.drifts or not all(isinstance(d, (int, float)) and math.isfinite(d) for d in self.drifts):
            raise ValueError(f"{origin}: drifts must be a non-empty list of finite numbers, got {self.drifts!r}")
        w = self.watch_radius_m
        if w is not None and (isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w < 0):
            raise ValueError(f"{origin}: watch_radius_m must be null or a number >= 0 m, got {w!r}")
        if self.motor_neurons >= self.units - 2:
            raise ValueError(f"{origin}: motor_neurons must be < units - 2 (AutoNCP), got {self.motor_neurons}")

    def architecture(self, kind: str) -> dict:
        return {k: getattr(self, k) for k in ARCH_KEYS[kind]}


def load_stream_config(path=None, **overrides) -> StreamTrainParams:
    return load_params_yaml(StreamTrainParams, path or DEFAULT_CONFIG, "streaming training config",
                            overrides={k: v for k, v in overrides.items() if v is not None})


def deployed_watch_radius(value: float | None) -> float:
    """``value``, or the deployed intersection computer's ``watch_radius_m`` (failure_detector.yaml)."""
    if value is not None:
        return float(value)
    from intersection_manager.intersection_step import load_detector_params

    return float(load_detector_params().watch_radius_m)


def load_watched_rows(dataset_dir, split: str, features: StepFeatures, watch_radius_m: float) -> TrackRows:
    """The split's rows as the intersection computers watch them (:func:`watched_tracks`)."""
    from minicity_common.map import load_map

    tracks = load_tracks(dataset_dir, split)
    return track_rows(watched_tracks(tracks, load_map(features.map_name), watch_radius_m), features)


# ----------------------------------------------------------------------------- data


def step_weights(rows: TrackRows, p: StreamTrainParams) -> np.ndarray:
    """Per-row BCE weight: class balance x earliness (module doc); 0 for unlabelled rows."""
    lab, unsafe = rows.labelled, rows.unsafe
    n, n_pos = int(lab.sum()), int(unsafe.sum())
    w = np.zeros(len(rows.t))
    if n == 0:
        return w
    w_pos = n / (2.0 * n_pos) if 0 < n_pos < n else 1.0
    w_neg = n / (2.0 * (n - n_pos)) if 0 < n_pos < n else 1.0
    w[lab & ~unsafe] = w_neg
    onset = rows.onsets()
    tau = np.array([rows.t[i] - onset.get(int(rows.run[i]), rows.t[i]) for i in np.flatnonzero(unsafe)])
    w[unsafe] = w_pos * (1.0 + p.earliness_gain * np.exp(-np.maximum(tau, 0.0) / p.earliness_tau_s))
    return w


def chunks(bounds: list, T: int, rng: np.random.Generator | None) -> list:
    """(start, stop) row ranges of at most T rows covering every segment; with ``rng`` each segment
    starts at a random offset (its head is a shorter chunk), otherwise at 0."""
    out = []
    for a, b in bounds:
        o = int(rng.integers(0, T)) if rng is not None and b - a > T else 0
        if o:
            out.append((a, a + o))
        out.extend((s, min(s + T, b)) for s in range(a + o, b, T))
    return out


def _batch(x, y, w, ranges, T):
    xb = np.zeros((len(ranges), T, x.shape[1]), np.float32)
    yb = np.zeros((len(ranges), T), np.float32)
    wb = np.zeros((len(ranges), T), np.float32)
    for k, (a, b) in enumerate(ranges):
        xb[k, :b - a], yb[k, :b - a], wb[k, :b - a] = x[a:b], y[a:b], w[a:b]
    return torch.from_numpy(xb), torch.from_numpy(yb), torch.from_numpy(wb)


def chunk_loss(model, xb, yb, wb, smoothness: float) -> torch.Tensor:
    logits, _ = model(xb)
    bce = torch.nn.functional.binary_cross_entropy_with_logits(logits, yb, weight=wb, reduction="sum")
    loss = bce / wb.sum().clamp(min=1.0)
    if smoothness > 0 and logits.shape[1] > 1:
        p = torch.sigmoid(logits)
        same = ((yb[:, 1:] == yb[:, :-1]) & (wb[:, 1:] > 0) & (wb[:, :-1] > 0)).float()
        loss = loss + smoothness * ((p[:, 1:] - p[:, :-1]).abs() * same).sum() / same.sum().clamp(min=1.0)
    return loss


def _eval_loss(model, data, T, smoothness) -> float:
    model.eval()
    ranges = chunks(data["bounds"], T, None)
    total, weight = 0.0, 0.0
    with torch.inference_mode():
        for j in range(0, len(ranges), 256):
            xb, yb, wb = _batch(data["x"], data["y"], data["w"], ranges[j:j + 256], T)
            total += chunk_loss(model, xb, yb, wb, smoothness).item() * float(wb.sum())
            weight += float(wb.sum())
    return total / max(weight, 1e-9)


# ----------------------------------------------------------------------------- calibration


def calibrate_alarm(logits, rows: TrackRows, target_per_hour: float, drifts, cap: float = 2.0) -> dict:
    """The CUSUM rule of the module doc, with what it gives on ``rows`` (the val split)."""
    nominal_hours = float((rows.mode == 0).sum()) / rows.rate_hz / 3600.0
    if nominal_hours <= 0:
        raise ValueError("calibration needs nominal driving in the val split")
    budget = target_per_hour * nominal_hours
    grid = np.geomspace(0.1, 400.0, 72)
    tried = []
    for drift in drifts:
        chosen = None
        for h in grid:     # the smallest threshold within the budget
            rule = CusumRule(float(drift), float(h), cap)
            fig = alarm_figures(alarms(rule, logits, rows), rows)
            if fig["false_alarms"] <= budget:
                chosen = (rule, fig)
                break
        if chosen is not None:
            rule, fig = chosen
            tried.append({"drift": rule.drift, "threshold": rule.threshold, "missed": fig["missed"],
                          "median_delay_s": fig["median_delay_s"], "false_alarms": fig["false_alarms"],
                          "rule": rule})
    if not tried:
        raise ValueError(f"no CUSUM threshold up to {grid[-1]:.0f} keeps the val split's nominal alarms within "
                         f"{target_per_hour} per hour")
    best = min(tried, key=lambda r: (r["missed"], r["median_delay_s"], r["threshold"]))
    return {"rule": best["rule"], "nominal_hours": nominal_hours, "target_false_alarms_per_hour": target_per_hour,
            "tried": [{k: v for k, v in r.items() if k != "rule"} for r in tried]}


# ----------------------------------------------------------------------------- training


def fit_residuals(model, features: StepFeatures, rows: TrackRows, data: dict) -> None:
    """The residual baseline's statistics: the features' (to undo the input standardization), the
    map's lane speed limit, and each residual's mean and std over the nominal training rows."""
    from minicity_common.map import load_map

    with torch.no_grad():
        model.feature_mean.copy_(torch.tensor(features.mean, dtype=torch.float32))
        model.feature_std.copy_(torch.tensor(features.std, dtype=torch.float32))
        model.speed_limit.fill_(max(lane.speed_limit for lane in load_map(features.map_name).lanes.values()))
        parts = []
        for a, b in rows.bounds:
            r, _ = model.residuals(torch.from_numpy(data["x"][a:b])[None])
            parts.append(r[0][torch.from_numpy(rows.mode[a:b] == 0)])
        r = torch.cat(parts)
        model.residual_mean.copy_(r.mean(dim=0))
        model.residual_std.copy_(torch.clamp(r.std(dim=0), min=1e-6))


def train_stream_model(kind: str, dataset_dir, out_dir, params: StreamTrainParams | None = None,
                       calibration_dir=None, echo=print) -> Path:
    """Train ``kind`` (stream-lstm / stream-gru / stream-cfc) on the dataset's tracks (early
    stopping on its val split), calibrate its alarm on the val split of ``calibration_dir``
    (default: the same dataset) and write ``out_dir/<kind>.safetensors`` (+ ``<kind>.history.json``)."""
    from tqdm import tqdm

    if kind not in STREAM_KINDS:
        raise ValueError(f"unknown streaming model type {kind!r}; expected one of {', '.join(STREAM_KINDS)}")
    p = params or load_stream_config()
    p.validate()
    manifest = load_manifest(dataset_dir)
    rate_hz = float(manifest["rate_hz"])
    map_name = manifest.get("params", {}).get("map_name", "minicity")
    features = StepFeatures(map_name, rate_hz)
    radius = deployed_watch_radius(p.watch_radius_m)
    train = load_watched_rows(dataset_dir, "train", features, radius)
    val = load_watched_rows(dataset_dir, "val", features, radius)
    calibration_dir = dataset_dir if calibration_dir is None else calibration_dir
    cal_manifest = load_manifest(calibration_dir)
    if float(cal_manifest["rate_hz"]) != rate_hz:
        raise ValueError(f"{calibration_dir}: samples at {cal_manifest['rate_hz']} Hz, the training data at {rate_hz} Hz")
    cal = val if calibration_dir == dataset_dir else load_watched_rows(calibration_dir, "val", features, radius)
    if len(train.t) == 0 or len(val.t) == 0:
        raise ValueError(f"{dataset_dir}: streaming training needs tracks in the train and val splits "
                         f"(got {len(train.t)} and {len(val.t)} rows)")
    features.fit(train.raw[train.labelled])
    data = {name: {"x": features.standardize(r.raw), "y": r.unsafe.astype(np.float32),
                   "w": step_weights(r, p).astype(np.float32), "bounds": r.bounds}
            for name, r in (("train", train), ("val", val))}

    prev_threads = torch.get_num_threads()
    torch.set_num_threads(p.num_threads)
    torch.set_flush_denormal(True)
    torch.manual_seed(p.seed)
    rng = np.random.default_rng(p.seed)
    arch = p.architecture(kind)
    model = build_stream_model(kind, **arch)
    T = max(2, int(round(p.chunk_s * rate_hz)))
    best_loss, best_state, best_epoch, history = math.inf, None, -1, []
    start = time.perf_counter()
    if kind == "residual-cusum":           # a classical detector: statistics, no training
        fit_residuals(model, features, train, data["train"])
        best_state, best_epoch = copy.deepcopy(model.state_dict()), 0
        best_loss = _eval_loss(model, data["val"], T, p.smoothness)
    optimizer = torch.optim.Adam(model.parameters(), lr=p.lr) if kind != "residual-cusum" else None
    try:
        epochs = range(p.epochs) if optimizer is not None else range(0)
        bar = tqdm(epochs, desc=f"train {kind}", disable=not p.progress, dynamic_ncols=True)
        for epoch in bar:
            model.train()
            ranges = chunks(data["train"]["bounds"], T, rng)
            order = rng.permutation(len(ranges))
            loss_sum, n_batches = 0.0, 0
            for j in range(0, len(order), p.batch_size):
                xb, yb, wb = _batch(data["train"]["x"], data["train"]["y"], data["train"]["w"],
                                    [ranges[i] for i in order[j:j + p.batch_size]], T)
                loss = chunk_loss(model, xb, yb, wb, p.smoothness)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if p.grad_clip:
                    torch.nn.utils.clip_grad_norm_(model.parameters(), p.grad_clip)
                optimizer.step()
                loss_sum, n_batches = loss_sum + loss.item(), n_batches + 1
            val_loss = _eval_loss(model, data["val"], T, p.smoothness)
            history.append({"epoch": epoch, "train_loss": loss_sum / max(n_batches, 1), "val_loss": val_loss})
            bar.set_postfix(loss=f"{history[-1]['train_loss']:.3f}", val_loss=f"{val_loss:.3f}")
            if val_loss < best_loss:
                best_loss, best_epoch, best_state = val_loss, epoch, copy.deepcopy(model.state_dict())
            if epoch - best_epoch >= p.patience:
                break
        bar.close()
        model.load_state_dict(best_state)
        model.eval()
        cal_logits = score_rows(model, features, cal)
        calibration = calibrate_alarm(cal_logits, cal, p.target_false_alarms_per_hour, p.drifts)
        calibration["data"] = recorded_path(calibration_dir)
        val_figures = alarm_figures(alarms(calibration["rule"], cal_logits, cal), cal)
    finally:
        torch.set_num_threads(prev_threads)
    seconds = time.perf_counter() - start
    summary = {"best_epoch": best_epoch, "epochs_run": len(history), "seconds": round(seconds, 1),
               "watch_radius_m": radius,
               "val_loss": best_loss, "train_rows": int(len(train.t)), "val_rows": int(len(val.t)),
               "dataset": recorded_path(dataset_dir), "config": asdict(p),
               "calibration": {k: v for k, v in calibration.items() if k != "rule"},
               "val": {k: v for k, v in val_figures.items() if k != "delays_s"}}
    echo(f"[train-stream] {kind}: best epoch {best_epoch} of {len(history)}, val loss {best_loss:.4f}, "
         f"alarm drift {calibration['rule'].drift:g} threshold {calibration['rule'].threshold:.3g}; calibration data: "
         f"{val_figures['false_alarms']} false alarms in {val_figures['nominal_hours']:.2f} nominal h, "
         f"median delay {val_figures['median_delay_s']:.1f} s, missed {val_figures['missed']}/"
         f"{val_figures['failing_runs']} ({seconds:.0f} s)")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = save_stream_checkpoint(out_dir / f"{kind}.safetensors", model, kind, arch, features,
                                  calibration["rule"], manifest["sha256"], summary)
    (out_dir / f"{kind}.history.json").write_text(json.dumps({"summary": summary, "epochs": history}, indent=1) + "\n")
    return path
