"""Input preprocessing for FailureNet and the MLP baselines: a documented part of every model.

Every network sees its window of L world-frame poses (x m, y m, theta rad; oldest first) through
the same first step, :func:`to_local_frame`:

1. yaw is unwrapped along the window (``np.unwrap``), so a car driving across theta = +-pi shows
   a smooth heading instead of a 2*pi jump that would look like a wild swerve;
2. positions are translated and rotated into the frame of the anchor pose (the NEWEST pose by
   default: x forward, y left of the car now) and yaw is made relative to the anchor heading.

With ``anchor="last"`` or ``"first"`` absolute position and heading in the city are not visible
to the model; only the shape of the motion is, which transfers to another city but cannot see a
lane-detection offset: a car driving 5 cm beside the lane centre has the same shape as one on
it. ``anchor="world"`` (the paper's FailureNet input, and the default in config/train.yaml) keeps
x, y in the world frame, so the network learns where this city's lanes are and sees the offset;
yaw is still made relative to the newest pose (unwrapped), so the +-pi seam never shows. A
world-anchored model belongs to the map it was trained on (the checkpoint records the dataset).
``anchor="lane"`` describes each pose relative to the HD map's lanes (:mod:`lane_frame`): the
distance travelled (m, relative to the newest pose), the signed lateral offset from the nearest
lane centre (m) and the heading error (rad): what a lane-detection offset or a weaving car changes,
independent of where in the city the window was taken. It needs the map (``map_name``).

On top, a featurization per model kind (see :data:`FEATURIZERS`):

- ``sequence`` [L, 3]: local (x, y, yaw) per step (LSTM / GRU / CfC);
- ``flat`` [3L]: the same, concatenated (MLP, 60 inputs for L = 20);
- ``speed`` [L]: speed (m/s) at each pose from ``np.gradient`` of x, y over time (Speed+MLP, 20
  inputs; central differences inside, one-sided at both ends);
- ``fft`` [3 * (L // 2)]: magnitudes of ``rfft`` modes 1..L//2 of the local x, y and yaw
  sequences (FFT+MLP, 30 inputs; the DC mode is dropped: it only encodes the anchor choice).

Finally a standardization with mean/std fitted on the TRAIN split and stored in the checkpoint
(per channel for sequences, per feature otherwise; a zero std is stored as 1).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from minicity_common.params import params_from_dict

FEATURIZERS = ("sequence", "flat", "speed", "fft")
ANCHORS = ("last", "first", "world", "lane")


def check_windows(X, L: int | None = None, where: str = "X") -> np.ndarray:
    """``X`` as float64 [N, L, 3]; ValueError naming ``where`` if the shape or values are wrong."""
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 3 or X.shape[2] != 3:
        raise ValueError(f"{where}: expected pose windows [N, L, 3], got shape {X.shape}")
    if L is not None and X.shape[1] != L:
        raise ValueError(f"{where}: expected windows of L={L} poses, got L={X.shape[1]}")
    if not np.isfinite(X).all():
        raise ValueError(f"{where}: pose windows contain NaN or inf")
    return X


def to_lane_frame(X, map_name: str) -> np.ndarray:
    """World-frame windows [N, L, 3] -> (distance travelled rel. to the newest pose m, lateral
    offset d m, heading error rad) per pose [N, L, 3]."""
    from intersection_manager.lane_frame import lane_frame_for

    X = check_windows(X)
    n, L, _ = X.shape
    d, err = lane_frame_for(map_name).project(X[:, :, :2].reshape(-1, 2), X[:, :, 2].reshape(-1))
    step = np.hypot(np.diff(X[:, :, 0], axis=1), np.diff(X[:, :, 1], axis=1))
    travelled = np.concatenate([np.zeros((n, 1)), np.cumsum(step, axis=1)], axis=1)
    out = np.empty_like(X)
    out[:, :, 0] = travelled - travelled[:, -1:]
    out[:, :, 1] = d.reshape(n, L)
    out[:, :, 2] = err.reshape(n, L)
    return out


def to_local_frame(X, anchor: str = "last", map_name: str = "minicity") -> np.ndarray:
    """World-frame windows [N, L, 3] -> anchor-pose frame (x, y, unwrapped relative yaw) [N, L, 3]
    (or the lane frame for ``anchor="lane"``)."""
    if anchor not in ANCHORS:
        raise ValueError(f"anchor must be one of {ANCHORS}, got {anchor!r}")
    if anchor == "lane":
        return to_lane_frame(X, map_name)
    X = check_windows(X)
    idx = 0 if anchor == "first" else -1
    yaw = np.unwrap(X[:, :, 2], axis=1)
    if anchor == "world":
        out = X.copy()
        out[:, :, 2] = yaw - yaw[:, -1:]
        return out
    ref = X[:, idx, :2]
    ref_yaw = yaw[:, idx]
    cos, sin = np.cos(ref_yaw)[:, None], np.sin(ref_yaw)[:, None]
    dx = X[:, :, 0] - ref[:, 0:1]
    dy = X[:, :, 1] - ref[:, 1:2]
    out = np.empty_like(X)
    out[:, :, 0] = cos * dx + sin * dy
    out[:, :, 1] = -sin * dx + cos * dy
    out[:, :, 2] = yaw - ref_yaw[:, None]
    return out


def speeds(X, rate_hz: float) -> np.ndarray:
    """Speed (m/s) at each pose of world- or local-frame windows [N, L, 3] -> [N, L]."""
    X = check_windows(X)
    if X.shape[1] < 2:
        raise ValueError("speeds: need at least 2 poses per window")
    dt = 1.0 / float(rate_hz)
    vx = np.gradient(X[:, :, 0], dt, axis=1)
    vy = np.gradient(X[:, :, 1], dt, axis=1)
    return np.hypot(vx, vy)


def fft_magnitudes(local, first_mode: int = 1) -> np.ndarray:
    """|rfft| of each channel of local windows [N, L, 3], modes first_mode..L//2 -> [N, 3 * n_modes]."""
    spectrum = np.abs(np.fft.rfft(local, axis=1))[:, first_mode:local.shape[1] // 2 + 1, :]
    return spectrum.transpose(0, 2, 1).reshape(len(local), -1)


def featurize(X, featurizer: str, rate_hz: float, anchor: str = "last", map_name: str = "minicity") -> np.ndarray:
    """Un-normalized features of world-frame windows for one featurizer (see module doc)."""
    if featurizer not in FEATURIZERS:
        raise ValueError(f"featurizer must be one of {FEATURIZERS}, got {featurizer!r}")
    local = to_local_frame(X, anchor, map_name)
    if featurizer == "sequence":
        return local
    if featurizer == "flat":
        return local.reshape(len(local), -1)
    if featurizer == "speed":
        return speeds(local, rate_hz)
    return fft_magnitudes(local)


def feature_shape(featurizer: str, L: int) -> tuple[int, ...]:
    """Shape of one window's features."""
    return {"sequence": (L, 3), "flat": (3 * L,), "speed": (L,), "fft": (3 * (L // 2),)}[featurizer]


@dataclass
class Preprocessor:
    """Featurization + train-fitted standardization; serialisable with :meth:`to_dict`."""

    featurizer: str
    L: int = 20
    rate_hz: float = 2.0
    anchor: str = "last"
    map_name: str = "minicity"
    mean: list = field(default_factory=list)
    std: list = field(default_factory=list)

    def __post_init__(self):
        if self.featurizer not in FEATURIZERS:
            raise ValueError(f"preprocessing featurizer must be one of {FEATURIZERS}, got {self.featurizer!r}")
        if self.anchor not in ANCHORS:
            raise ValueError(f"preprocessing anchor must be one of {ANCHORS}, got {self.anchor!r}")
        self.L = int(self.L)
        self.rate_hz = float(self.rate_hz)
        self._set_stats(self.mean, self.std)

    def _stats_shape(self) -> tuple[int, ...]:
        shape = feature_shape(self.featurizer, self.L)
        return (shape[-1],) if self.featurizer == "sequence" else shape

    def _set_stats(self, mean, std) -> None:
        if len(mean) == 0 and len(std) == 0:
            self._mean = self._std = None
            return
        shape = self._stats_shape()
        mean = np.asarray(mean, dtype=np.float64)
        std = np.asarray(std, dtype=np.float64)
        if mean.shape != shape or std.shape != shape:
            raise ValueError(f"preprocessing statistics: expected shape {shape} for featurizer "
                             f"{self.featurizer!r} with L={self.L}, got mean {mean.shape}, std {std.shape}")
        if not (np.isfinite(mean).all() and np.isfinite(std).all() and (std > 0).all()):
            raise ValueError("preprocessing statistics must be finite with std > 0")
        self.mean, self.std = mean.tolist(), std.tolist()
        self._mean, self._std = mean, std

    @property
    def fitted(self) -> bool:
        return self._mean is not None

    def fit(self, X_train) -> "Preprocessor":
        """Fit the standardization on training windows [N, L, 3]; returns self."""
        feats = featurize(check_windows(X_train, self.L, "training windows"), self.featurizer,
                          self.rate_hz, self.anchor, self.map_name)
        axes = (0, 1) if self.featurizer == "sequence" else (0,)
        std = feats.std(axis=axes)
        self._set_stats(feats.mean(axis=axes), np.where(std > 1e-9, std, 1.0))
        return self

    def transform(self, X) -> np.ndarray:
        """World-frame windows [N, L, 3] -> standardized float32 features [N, *feature_shape]."""
        if not self.fitted:
            raise RuntimeError("Preprocessor.transform before fit (no normalization statistics)")
        feats = featurize(check_windows(X, self.L), self.featurizer, self.rate_hz, self.anchor, self.map_name)
        return ((feats - self._mean) / self._std).astype(np.float32)

    def to_dict(self) -> dict:
        return {"featurizer": self.featurizer, "L": self.L, "rate_hz": self.rate_hz,
                "anchor": self.anchor, "map_name": self.map_name, "mean": list(self.mean), "std": list(self.std)}

    @classmethod
    def from_dict(cls, d: dict, origin: str = "preprocessing") -> "Preprocessor":
        """The inverse of :meth:`to_dict`; unknown keys are refused naming ``origin`` and the key."""
        return params_from_dict(cls, d, origin)
