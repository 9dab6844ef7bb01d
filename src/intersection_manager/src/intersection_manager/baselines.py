"""Non-learned baselines of the FailureNet paper ("Results / Baselines"), each a score + threshold.

Every baseline computes a per-window score where higher means "more likely failing" and predicts
unsafe iff ``score >= threshold``. ``fit(X_val, y_val)`` grid-searches the threshold (and the
choice of reduction, mean or max over the window) that maximizes overall validation accuracy.

- ``speed-threshold``: speed s_t at each pose (``np.gradient`` of x, y), mean or max over the window.
- ``fft-threshold``: yaw unwrapped along the window, its one-dimensional ``rfft``; power
  P_k = |w_k|^2 of the higher-order modes k = 2..L//2 (0-indexed: the DC mode k=0 and the
  slowest mode k=1, which a single road curve already excites, are skipped); max or mean power.
- ``kalman``: a 6-state constant-velocity Kalman filter, state (x, y, theta, vx, vy, vtheta),
  measuring (x, y, unwrapped theta); the score is the mean or max over the window of the
  post-fit position residual ||(x, y)_measured - (x, y)_filtered|| (m). The filter is
  initialized from the first two poses (velocity by finite difference) and scored from the third.

Fitted parameters serialise to json (:meth:`ThresholdBaseline.to_dict`).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from intersection_manager.preprocessing import check_windows, speeds

BASELINE_KINDS = ("speed-threshold", "fft-threshold", "kalman")
DISPLAY_NAMES = {"speed-threshold": "Speed Threshold", "fft-threshold": "FFT Threshold",
                 "kalman": "Kalman Filter"}
REDUCTIONS = ("mean", "max")
BASELINE_FORMAT = "minicity-baseline"
BASELINE_VERSION = 1
DEFAULT_OPTIONS = {
    "speed-threshold": {},
    "fft-threshold": {"first_mode": 2},
    "kalman": {"q_xy": 0.01, "q_theta": 0.1, "r_xy": 0.01, "r_theta": 0.01},
}


def grid_search_threshold(scores, y) -> tuple[float, float]:
    """Threshold t maximizing accuracy of ``scores >= t`` against labels ``y`` (1 = unsafe).

    Candidates are every midpoint between consecutive distinct scores, plus one below the minimum
    (everything unsafe) and one above the maximum (everything safe). Ties between equally
    accurate thresholds go to the lowest. Returns (threshold, accuracy in [0, 1]).
    """
    scores = np.asarray(scores, dtype=np.float64).ravel()
    y = np.asarray(y).ravel().astype(bool)
    if len(scores) == 0 or len(scores) != len(y):
        raise ValueError(f"grid_search_threshold: need equally many scores and labels, got {len(scores)} and {len(y)}")
    if not np.isfinite(scores).all():
        raise ValueError("grid_search_threshold: scores contain NaN or inf")
    values = np.unique(scores)
    spacing = max(1e-9, float(values[-1] - values[0]))
    candidates = np.concatenate(([values[0] - spacing], (values[:-1] + values[1:]) / 2,
                                 [values[-1] + spacing]))
    unsafe_sorted = np.sort(scores[y])
    safe_sorted = np.sort(scores[~y])
    # correct = unsafe with score >= t + safe with score < t
    unsafe_hit = len(unsafe_sorted) - np.searchsorted(unsafe_sorted, candidates, side="left")
    safe_hit = np.searchsorted(safe_sorted, candidates, side="left")
    accuracy = (unsafe_hit + safe_hit) / len(scores)
    best = int(np.argmax(accuracy))
    return float(candidates[best]), float(accuracy[best])


def speed_scores(X, rate_hz: float, reduce: str) -> np.ndarray:
    s = speeds(X, rate_hz)
    return s.mean(axis=1) if reduce == "mean" else s.max(axis=1)


def fft_power_scores(X, reduce: str, first_mode: int = 2) -> np.ndarray:
    yaw = np.unwrap(check_windows(X)[:, :, 2], axis=1)
    power = np.abs(np.fft.rfft(yaw, axis=1)[:, first_mode:yaw.shape[1] // 2 + 1]) ** 2
    if power.shape[1] == 0:
        raise ValueError(f"fft-threshold: no FFT modes {first_mode}..L//2 for L={yaw.shape[1]}")
    return power.mean(axis=1) if reduce == "mean" else power.max(axis=1)


def kalman_residuals(X, rate_hz: float, q_xy: float, q_theta: float, r_xy: float,
                     r_theta: float) -> np.ndarray:
    """Post-fit position residuals (m) [N, L-2] of the constant-velocity Kalman filter."""
    X = check_windows(X)
    n, L, _ = X.shape
    if L < 3:
        raise ValueError("kalman: need at least 3 poses per window")
    z = X.copy()
    z[:, :, 2] = np.unwrap(z[:, :, 2], axis=1)
    dt = 1.0 / float(rate_hz)
    F = np.eye(6)
    F[:3, 3:] = dt * np.eye(3)
    H = np.hstack([np.eye(3), np.zeros((3, 3))])
    q = np.array([q_xy, q_xy, q_theta])
    # discretized white-noise-acceleration process noise
    Q = np.block([[np.diag(q) * dt ** 3 / 3, np.diag(q) * dt ** 2 / 2],
                  [np.diag(q) * dt ** 2 / 2, np.diag(q) * dt]])
    R = np.diag([r_xy, r_xy, r_theta])
    # The covariance recursion does not depend on the data, so the gains are shared by the batch.
    P = np.block([[R, R / dt], [R / dt, 2 * R / dt ** 2]])
    state = np.concatenate([z[:, 1], (z[:, 1] - z[:, 0]) / dt], axis=1)  # [N, 6]
    residuals = np.empty((n, L - 2))
    for t in range(2, L):
        state = state @ F.T
        P = F @ P @ F.T + Q
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T  # P H^T S^-1 (S, P symmetric)
        state = state + (z[:, t] - state[:, :3]) @ K.T
        P = (np.eye(6) - K @ H) @ P
        residuals[:, t - 2] = np.hypot(z[:, t, 0] - state[:, 0], z[:, t, 1] - state[:, 1])
    return residuals


class ThresholdBaseline:
    """One baseline; ``params`` holds ``reduce`` and ``threshold`` once fitted."""

    def __init__(self, kind: str, L: int = 20, rate_hz: float = 2.0, options: dict | None = None,
                 params: dict | None = None, meta: dict | None = None):
        if kind not in BASELINE_KINDS:
            raise ValueError(f"unknown baseline {kind!r}; expected one of {', '.join(BASELINE_KINDS)}")
        self.kind = kind
        self.name = DISPLAY_NAMES[kind]
        self.L = int(L)
        self.rate_hz = float(rate_hz)
        self.options = {**DEFAULT_OPTIONS[kind], **(options or {})}
        unknown = set(self.options) - set(DEFAULT_OPTIONS[kind])
        if unknown:
            raise ValueError(f"{kind}: unknown options {sorted(unknown)}")
        self.params = dict(params or {})
        self.meta = dict(meta or {})
        self.n_params = 0  # nothing learned by gradient descent

    @property
    def fitted(self) -> bool:
        return "threshold" in self.params and "reduce" in self.params

    @property
    def threshold(self) -> float:
        self._require_fitted()
        return float(self.params["threshold"])

    def _require_fitted(self):
        if not self.fitted:
            raise RuntimeError(f"{self.name}: no fitted threshold (call fit on the validation split)")

    def scores_for(self, X, reduce: str) -> np.ndarray:
        X = check_windows(X, self.L)
        if reduce not in REDUCTIONS:
            raise ValueError(f"{self.kind}: reduce must be one of {REDUCTIONS}, got {reduce!r}")
        if self.kind == "speed-threshold":
            return speed_scores(X, self.rate_hz, reduce)
        if self.kind == "fft-threshold":
            return fft_power_scores(X, reduce, int(self.options["first_mode"]))
        r = kalman_residuals(X, self.rate_hz, **{k: float(v) for k, v in self.options.items()})
        return r.mean(axis=1) if reduce == "mean" else r.max(axis=1)

    def fit(self, X_val, y_val, reductions=REDUCTIONS) -> dict:
        """Grid-search reduction and threshold on validation windows; returns the fitted params."""
        best = None
        for reduce in reductions:
            threshold, acc = grid_search_threshold(self.scores_for(X_val, reduce), y_val)
            if best is None or acc > best[2]:
                best = (reduce, threshold, acc)
        self.params = {"reduce": best[0], "threshold": best[1], "val_accuracy": best[2]}
        return dict(self.params)

    def score(self, X) -> np.ndarray:
        """Continuous score [N] (higher = more likely failing), for ROC curves."""
        self._require_fitted()
        return self.scores_for(X, self.params["reduce"])

    def predict(self, X) -> np.ndarray:
        """Hard decision [N] uint8 (1 = unsafe)."""
        return (self.score(X) >= self.threshold).astype(np.uint8)

    def predict_proba(self, X) -> np.ndarray:
        """The :class:`Detector` interface: the hard decision as 0.0 / 1.0 (float32 [N])."""
        return self.predict(X).astype(np.float32)

    def to_dict(self) -> dict:
        return {"format": BASELINE_FORMAT, "version": BASELINE_VERSION, "kind": self.kind,
                "L": self.L, "rate_hz": self.rate_hz, "options": self.options,
                "params": self.params, "meta": self.meta}

    @classmethod
    def from_dict(cls, d: dict, source: str = "baseline") -> "ThresholdBaseline":
        if not isinstance(d, dict) or d.get("format") != BASELINE_FORMAT:
            raise ValueError(f"{source}: not a {BASELINE_FORMAT} json file")
        if d.get("version") != BASELINE_VERSION:
            raise ValueError(f"{source}: baseline format version {d.get('version')!r} is not "
                             f"supported (expected {BASELINE_VERSION})")
        try:
            obj = cls(d["kind"], d["L"], d["rate_hz"], d.get("options"), d.get("params"), d.get("meta"))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{source}: invalid baseline: {exc}") from None
        if obj.fitted and (obj.params["reduce"] not in REDUCTIONS
                           or not math.isfinite(float(obj.params["threshold"]))):
            raise ValueError(f"{source}: invalid fitted parameters {obj.params}")
        return obj

    def save(self, path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        return path

    @classmethod
    def load(cls, path) -> "ThresholdBaseline":
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except FileNotFoundError:
            raise FileNotFoundError(f"baseline file not found: {path}") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: corrupt baseline json ({exc})") from None
        return cls.from_dict(d, str(path))
