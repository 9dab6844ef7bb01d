"""Streaming FailureNet: a recurrent state per vehicle, updated at every pose sample, and a CUSUM alarm.

The windowed FailureNet classifies a fresh window of L poses at every tick and throws its recurrent
state away. Here the network runs over the car's whole track instead: every 2 Hz sample adds one
row of step features (:class:`StepFeatures`) and moves the state one step; the network emits a
logit per sample. Scores become alarms through a one-sided CUSUM (:class:`CusumRule`, Page 1954):

    S_k = min(max(0, S_k-1 + logit_k - drift), cap * threshold)

An alarm is raised when S reaches ``threshold`` and cleared when S falls back to 0, so a single
confident sample does not flag a car and a failing car, whose logits stay above the drift, stays
flagged. ``drift`` and ``threshold`` are chosen on nominal validation driving for a target false-
alarm rate and stored with the model (:func:`intersection_manager.checkpoint.save_stream_checkpoint`).

Step features of sample k (from samples k-1 and k, so the first sample of a segment gives none):
speed (m/s), yaw rate (rad/s), the signed lateral offset from the nearest lane centre (m) and the
heading error to it (rad) in the map's lane frame (:mod:`intersection_manager.lane_frame`), and
whether the car is within ``NEAR_BOX_MARGIN_M`` of an intersection box (0/1), where turning and
waiting are normal. Standardized with train-split statistics stored in the checkpoint.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from minicity_common.geometry import wrap_angle
from minicity_common.params import params_from_dict

STREAM_KINDS = ("stream-lstm", "stream-gru", "stream-cfc", "residual-cusum")
STREAM_DISPLAY_NAMES = {"stream-lstm": "Streaming FailureNet-LSTM", "stream-gru": "Streaming FailureNet-GRU",
                        "stream-cfc": "Streaming FailureNet-CfC", "residual-cusum": "Residual CUSUM"}
RESIDUALS = ("lateral_offset_abs_m", "speed_above_limit_mps", "yaw_rate_hp_energy")
FEATURE_NAMES = ("speed_mps", "yaw_rate_radps", "lateral_offset_m", "heading_error_rad", "near_box")
NEAR_BOX_MARGIN_M = 0.3     # m, the dataset builder's intersection margin


@dataclass
class StepFeatures:
    """Step features of resampled poses (module doc) and their train-fitted standardization."""

    map_name: str = "city"
    rate_hz: float = 2.0
    mean: list = field(default_factory=list)
    std: list = field(default_factory=list)

    def __post_init__(self):
        self.rate_hz = float(self.rate_hz)
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"step features: rate_hz must be > 0 Hz, got {self.rate_hz!r}")
        n = len(FEATURE_NAMES)
        if self.mean or self.std:
            mean, std = np.asarray(self.mean, float), np.asarray(self.std, float)
            if mean.shape != (n,) or std.shape != (n,):
                raise ValueError(f"step features: mean and std need {n} values ({', '.join(FEATURE_NAMES)})")
            if not (np.isfinite(mean).all() and np.isfinite(std).all() and (std > 0).all()):
                raise ValueError("step features: statistics must be finite with std > 0")
        self._lanes = self._map = None

    def _geometry(self):
        if self._lanes is None:
            from intersection_manager.lane_frame import lane_frame_for
            from minicity_common.map import load_map

            self._lanes, self._map = lane_frame_for(self.map_name), load_map(self.map_name)
        return self._lanes, self._map

    def raw(self, prev, cur) -> np.ndarray:
        """Unstandardized features [N, F] of the steps from samples ``prev`` [N, 3] to ``cur`` [N, 3]."""
        prev, cur = np.asarray(prev, float).reshape(-1, 3), np.asarray(cur, float).reshape(-1, 3)
        lanes, city = self._geometry()
        out = np.empty((len(cur), len(FEATURE_NAMES)))
        out[:, 0] = np.hypot(cur[:, 0] - prev[:, 0], cur[:, 1] - prev[:, 1]) * self.rate_hz
        out[:, 1] = wrap_angle(cur[:, 2] - prev[:, 2]) * self.rate_hz
        out[:, 2], out[:, 3] = lanes.project(cur[:, :2], cur[:, 2])
        out[:, 4] = city.near_intersection_many(cur[:, :2], NEAR_BOX_MARGIN_M)
        return out

    def track(self, poses) -> np.ndarray:
        """Unstandardized features [M - 1, F] of a segment of M consecutive samples."""
        poses = np.asarray(poses, float)
        return self.raw(poses[:-1], poses[1:]) if len(poses) > 1 else np.empty((0, len(FEATURE_NAMES)))

    @property
    def fitted(self) -> bool:
        return len(self.mean) == len(FEATURE_NAMES)

    def fit(self, raw_rows) -> "StepFeatures":
        raw_rows = np.asarray(raw_rows, float)
        std = raw_rows.std(axis=0)
        self.mean, self.std = raw_rows.mean(axis=0).tolist(), np.where(std > 1e-9, std, 1.0).tolist()
        return self

    def standardize(self, raw_rows) -> np.ndarray:
        if not self.fitted:
            raise RuntimeError("StepFeatures.standardize before fit (no statistics)")
        return ((np.asarray(raw_rows, float) - np.asarray(self.mean)) / np.asarray(self.std)).astype(np.float32)

    def to_dict(self) -> dict:
        return {"map_name": self.map_name, "rate_hz": self.rate_hz, "mean": list(self.mean), "std": list(self.std)}

    @classmethod
    def from_dict(cls, d: dict, origin: str = "step features") -> "StepFeatures":
        return params_from_dict(cls, d, origin)


class StreamingNet(nn.Module):
    """LSTM, GRU or CfC over step features with a logit per step; the state is one tensor [B, S]
    per batch of vehicles so that it can be kept per vehicle and stacked again."""

    def __init__(self, cell: str = "gru", n_features: int = len(FEATURE_NAMES), hidden_size: int = 64,
                 units: int = 28, motor_neurons: int = 16, wiring_seed: int = 22222):
        super().__init__()
        if cell not in ("lstm", "gru", "cfc"):
            raise ValueError(f"unknown streaming cell {cell!r}; expected lstm, gru or cfc")
        self.cell = cell
        if cell == "cfc":
            from ncps.torch import CfC
            from ncps.wirings import AutoNCP

            self.rnn = CfC(n_features, AutoNCP(units, motor_neurons, seed=wiring_seed), batch_first=True,
                           return_sequences=True)
            self.readout = nn.Linear(motor_neurons, 1)
            self.state_size = units
        else:
            self.rnn = {"lstm": nn.LSTM, "gru": nn.GRU}[cell](n_features, hidden_size, batch_first=True)
            self.readout = nn.Sequential(nn.Linear(hidden_size, 32), nn.ReLU(), nn.Linear(32, 1))
            self.hidden_size = hidden_size
            self.state_size = 2 * hidden_size if cell == "lstm" else hidden_size

    def zero_state(self, batch: int) -> torch.Tensor:
        return torch.zeros(batch, self.state_size)

    def forward(self, x: torch.Tensor, state: torch.Tensor | None = None):
        """x [B, T, F] -> (logits [B, T], state [B, S] after the last step)."""
        if state is None:
            state = self.zero_state(x.shape[0])
        if self.cell == "cfc":
            out, h = self.rnn(x, hx=state, timespans=None)   # one sample period per step
            return self.readout(out).squeeze(-1), h
        if self.cell == "lstm":
            h0, c0 = state[:, :self.hidden_size], state[:, self.hidden_size:]
            out, (h, c) = self.rnn(x, (h0.unsqueeze(0).contiguous(), c0.unsqueeze(0).contiguous()))
            return self.readout(out).squeeze(-1), torch.cat([h[0], c[0]], dim=1)
        out, h = self.rnn(x, state.unsqueeze(0).contiguous())
        return self.readout(out).squeeze(-1), h[0]


class ResidualCusumNet(nn.Module):
    """The classical baseline: hand-made residuals of each step, standardized on nominal training
    driving, their largest as the "logit" the CUSUM accumulates. Residuals: the lateral offset from
    the lane centre |d| (m), the speed above ``speed_limit_mps`` (m/s; the map's lanes' limit), and
    the energy of the yaw rate in 0.2-1 Hz (the 2 Hz samples' band above 0.2 Hz: the yaw rate minus
    its exponential average of time constant 1 / (2 pi 0.2 Hz), squared; the average is the state).
    No learnt weights: ``fit`` sets the statistics (buffers), the features' statistics undo the
    input standardization."""

    state_size = 1

    def __init__(self, speed_limit_mps: float = 0.5, rate_hz: float = 2.0):
        super().__init__()
        n = len(FEATURE_NAMES)
        self.register_buffer("feature_mean", torch.zeros(n))
        self.register_buffer("feature_std", torch.ones(n))
        self.register_buffer("residual_mean", torch.zeros(len(RESIDUALS)))
        self.register_buffer("residual_std", torch.ones(len(RESIDUALS)))
        self.register_buffer("speed_limit", torch.tensor(float(speed_limit_mps)))
        tau = 1.0 / (2.0 * math.pi * 0.2)
        self.register_buffer("alpha", torch.tensor(1.0 - math.exp(-1.0 / (rate_hz * tau))))

    def zero_state(self, batch: int) -> torch.Tensor:
        return torch.zeros(batch, 1)

    def residuals(self, x: torch.Tensor, state: torch.Tensor | None = None):
        """x [B, T, F] standardized features -> (residuals [B, T, 3], state [B, 1])."""
        raw = x * self.feature_std + self.feature_mean
        ema = self.zero_state(x.shape[0]) if state is None else state
        out = []
        for k in range(x.shape[1]):
            w = raw[:, k, 1:2]
            ema = ema + self.alpha * (w - ema)
            out.append(torch.cat([raw[:, k, 2:3].abs(), torch.relu(raw[:, k, 0:1] - self.speed_limit),
                                  (w - ema) ** 2], dim=1))
        return torch.stack(out, dim=1), ema

    def forward(self, x: torch.Tensor, state: torch.Tensor | None = None):
        r, state = self.residuals(x, state)
        z = (r - self.residual_mean) / self.residual_std
        return z.max(dim=-1).values, state


ARCH_KEYS = {"stream-lstm": ("hidden_size",), "stream-gru": ("hidden_size",),
             "stream-cfc": ("units", "motor_neurons", "wiring_seed"), "residual-cusum": ()}


def build_stream_model(kind: str, **arch) -> nn.Module:
    if kind not in STREAM_KINDS:
        raise ValueError(f"unknown streaming model type {kind!r}; expected one of {', '.join(STREAM_KINDS)}")
    unknown = sorted(set(arch) - set(ARCH_KEYS[kind]))
    if unknown:
        raise ValueError(f"unknown architecture key(s) {unknown} for {kind} (known: {list(ARCH_KEYS[kind])})")
    if kind == "residual-cusum":
        return ResidualCusumNet()
    return StreamingNet(kind.split("-", 1)[1], **{k: int(v) for k, v in arch.items()})


# ----------------------------------------------------------------------------- the alarm


@dataclass
class CusumRule:
    """One-sided CUSUM on the network's logits (module doc)."""

    drift: float = 0.0
    threshold: float = 5.0
    cap: float = 2.0          # S never exceeds cap * threshold, so a flag clears in bounded time

    def __post_init__(self):
        for name in ("drift", "threshold", "cap"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"CUSUM {name} must be a finite number, got {v!r}")
        if self.threshold <= 0 or self.cap < 1:
            raise ValueError(f"CUSUM needs threshold > 0 and cap >= 1, got {self.threshold!r}, {self.cap!r}")
        self.drift, self.threshold, self.cap = float(self.drift), float(self.threshold), float(self.cap)

    def step(self, s: float, alarmed: bool, logit: float) -> tuple:
        """(S, alarmed) after one more logit."""
        s = min(max(0.0, s + logit - self.drift), self.cap * self.threshold)
        return s, (s > 0.0) if alarmed else (s >= self.threshold)

    def path(self, logits, s: float = 0.0, alarmed: bool = False) -> tuple:
        """(S [T], alarmed bool [T]) over a sequence of logits from the state (s, alarmed)."""
        logits = np.asarray(logits, float).reshape(-1)
        out_s, out_a = np.empty(len(logits)), np.empty(len(logits), bool)
        top, h, drift = self.cap * self.threshold, self.threshold, self.drift
        for k, z in enumerate(logits.tolist()):
            s = s + z - drift
            s = 0.0 if s < 0.0 else (top if s > top else s)
            alarmed = (s > 0.0) if alarmed else (s >= h)
            out_s[k], out_a[k] = s, alarmed
        return out_s, out_a

    def to_dict(self) -> dict:
        return {"drift": self.drift, "threshold": self.threshold, "cap": self.cap}


def alarm_onsets(alarmed) -> np.ndarray:
    """Indices where an alarm is raised (rising edges, a sequence starting alarmed counts at 0)."""
    a = np.asarray(alarmed, bool)
    if len(a) == 0:
        return np.empty(0, np.int64)
    return np.flatnonzero(a & ~np.concatenate([[False], a[:-1]]))


class StreamingDetector:
    """A trained streaming network with its step features and alarm: what the intersection
    computer runs per vehicle (:class:`intersection_manager.online.StreamingOnlineDetector`)."""

    streaming = True
    L = 4          # samples the online buffer keeps: up to L - 1 new samples per tick are scored

    def __init__(self, model: StreamingNet, features: StepFeatures, alarm: CusumRule, kind: str,
                 meta: dict | None = None, name: str | None = None):
        self.model = model.eval()
        self.features = features
        self.alarm = alarm
        self.kind = kind
        self.meta = meta or {}
        self.name = name or STREAM_DISPLAY_NAMES.get(kind, kind)
        self.rate_hz = features.rate_hz
        self.n_params = sum(p.numel() for p in model.parameters() if p.requires_grad)
        self.threshold = 0.5          # of the probability shown beside the alarm; flags come from the alarm
        # a state handed over between computers is only adopted by the same trained network
        self.identity = f"{kind}:{str(self.meta.get('data_sha256', ''))[:12]}:{self.n_params}"
        torch.set_flush_denormal(True)

    def zero_state(self, batch: int) -> torch.Tensor:
        return self.model.zero_state(batch)

    def step(self, prev, cur, state: torch.Tensor) -> tuple:
        """One sample for each of B vehicles: samples ``prev`` [B, 3] -> ``cur`` [B, 3], states
        [B, S] -> (logits [B] float64, new states [B, S])."""
        x = torch.from_numpy(self.features.standardize(self.features.raw(prev, cur)))[:, None, :]
        with torch.inference_mode():
            logits, state = self.model(x, state)
        return logits[:, 0].double().numpy(), state
