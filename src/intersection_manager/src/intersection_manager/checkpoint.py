"""Safe model files and the :class:`Detector` interface used online by the intersection node.

A network checkpoint is ONE safetensors file: the weights as tensors, and in the safetensors
header metadata under the key ``"minicity"`` a json document::

    {"format": "minicity-checkpoint", "version": 1, "kind": "lstm", "architecture": {...},
     "preprocessing": {...Preprocessor.to_dict()}, "L": 20, "rate_hz": 2.0,
     "data_sha256": "<manifest sha256 of the training dataset>", "n_params": 26049,
     "torch_version": "...", "training": {...summary...}}

Nothing is ever unpickled. A file that is missing, truncated/corrupt, of another format version,
of an unknown model type, with architecture keys the model type does not have, whose weights do
not match the declared architecture, with NaN/inf weights or normalization statistics (every
probability would be NaN, which compares as "safe"), or whose L / rate does not match what the
caller expects, is refused with a :class:`CheckpointError` naming it.
A streaming network (:mod:`intersection_manager.streaming`) has ``"features"`` (step-feature
statistics) and ``"alarm"`` (its calibrated CUSUM rule) instead of ``preprocessing`` and ``L``.
Baselines are json files (:mod:`intersection_manager.baselines`).
"""
from __future__ import annotations

import json
import math
import os
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Protocol

import numpy as np
import torch

from intersection_manager.baselines import BASELINE_KINDS, ThresholdBaseline
from intersection_manager.models import (ARCH_KEYS, DISPLAY_NAMES, FEATURIZER_OF, MODEL_KINDS, build_model,
                                         count_parameters)
from intersection_manager.preprocessing import Preprocessor, check_windows
from intersection_manager.streaming import STREAM_KINDS

CHECKPOINT_FORMAT = "minicity-checkpoint"
CHECKPOINT_VERSION = 1
METADATA_KEY = "minicity"
SHIPPED_MODELS_DIR = Path(__file__).resolve().parents[2] / "models"


class CheckpointError(ValueError):
    """A model file that cannot be used; the message names the file and the problem."""


class Detector(Protocol):
    """What the intersection node needs from a failure detector (network or baseline)."""

    name: str
    L: int
    rate_hz: float
    n_params: int
    threshold: float  # decision threshold on ``score``

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """[B, L, 3] world-frame windows -> [B] probability of "unsafe" (0/1 for baselines)."""

    def score(self, X: np.ndarray) -> np.ndarray:
        """[B, L, 3] -> [B] continuous score, higher = more likely failing (for ROC curves)."""


def save_checkpoint(path, model: torch.nn.Module, kind: str, architecture: dict,
                    preprocessor: Preprocessor, data_sha256: str, training: dict | None = None) -> Path:
    """Write ``model`` and its metadata to the safetensors file ``path`` (atomically)."""
    if kind not in MODEL_KINDS:
        raise ValueError(f"unknown model type {kind!r}")
    if not preprocessor.fitted:
        raise ValueError("save_checkpoint: the preprocessor has no fitted normalization statistics")
    meta = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "kind": kind,
            "architecture": architecture, "preprocessing": preprocessor.to_dict(),
            "L": preprocessor.L, "rate_hz": preprocessor.rate_hz, "data_sha256": str(data_sha256),
            "n_params": count_parameters(model), "torch_version": torch.__version__,
            "training": training or {}}
    return _write(path, model, meta)


def save_stream_checkpoint(path, model: torch.nn.Module, kind: str, architecture: dict, features,
                           alarm, data_sha256: str, training: dict | None = None) -> Path:
    """Write a streaming network (:mod:`intersection_manager.streaming`) with its step-feature
    statistics and its calibrated CUSUM alarm."""
    if kind not in STREAM_KINDS:
        raise ValueError(f"unknown streaming model type {kind!r}")
    if not features.fitted:
        raise ValueError("save_stream_checkpoint: the step features have no fitted statistics")
    meta = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "kind": kind,
            "architecture": architecture, "features": features.to_dict(), "alarm": alarm.to_dict(),
            "rate_hz": features.rate_hz, "data_sha256": str(data_sha256), "n_params": count_parameters(model),
            "torch_version": torch.__version__, "training": training or {}}
    return _write(path, model, meta)


@dataclass
class LoadedStreamCheckpoint:
    model: torch.nn.Module
    features: object      # streaming.StepFeatures
    alarm: object         # streaming.CusumRule
    meta: dict


def load_stream_checkpoint(path, expected_rate_hz: float | None = None) -> LoadedStreamCheckpoint:
    """Load a checkpoint written by :func:`save_stream_checkpoint`; refuse anything inconsistent."""
    from intersection_manager.streaming import CusumRule, StepFeatures, build_stream_model

    path = Path(path)
    meta = read_checkpoint_metadata(path)
    kind = meta.get("kind")
    if kind not in STREAM_KINDS:
        raise CheckpointError(f"{path}: not a streaming model (kind {kind!r}; expected one of {', '.join(STREAM_KINDS)})")
    try:
        features = StepFeatures.from_dict(meta["features"], f"{path}: features")
        alarm = CusumRule(**meta["alarm"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: invalid feature or alarm metadata: {exc}") from None
    if not features.fitted:
        raise CheckpointError(f"{path}: step features have no statistics")
    if expected_rate_hz is not None and abs(features.rate_hz - float(expected_rate_hz)) > 1e-9:
        raise CheckpointError(f"{path}: model expects poses at {features.rate_hz} Hz, caller uses {expected_rate_hz} Hz")
    architecture = meta.get("architecture", {})
    try:
        model = build_stream_model(kind, **(architecture if isinstance(architecture, dict) else {}))
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: invalid architecture {architecture!r}: {exc}") from None
    _load_weights(path, model, kind, architecture, meta)
    return LoadedStreamCheckpoint(model.eval(), features, alarm, meta)


@dataclass
class LoadedCheckpoint:
    model: torch.nn.Module
    preprocessor: Preprocessor
    meta: dict


def read_checkpoint_metadata(path) -> dict:
    """The metadata document of a checkpoint (validated format and version)."""
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    try:
        with safe_open(str(path), framework="pt") as f:
            header = f.metadata() or {}
    except Exception as exc:  # safetensors raises its own error types for corrupt headers
        raise CheckpointError(f"{path}: not a readable safetensors checkpoint (truncated or corrupt?): {exc}") from None
    if METADATA_KEY not in header:
        raise CheckpointError(f"{path}: safetensors file without MiniCity metadata (not a FailureNet checkpoint)")
    try:
        meta = json.loads(header[METADATA_KEY])
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"{path}: corrupt checkpoint metadata ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path}: metadata is not a {CHECKPOINT_FORMAT} document")
    if meta.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"{path}: checkpoint format version {meta.get('version')!r} is not "
                              f"supported by this code (expected {CHECKPOINT_VERSION})")
    return meta


def _finite_weights(path: Path) -> dict:
    """The tensors of a safetensors file, refused if unreadable or not finite."""
    from safetensors.torch import load_file

    try:
        state = load_file(str(path))
    except Exception as exc:
        raise CheckpointError(f"{path}: cannot read the weights (truncated or corrupt?): {exc}") from None
    non_finite = sorted(k for k, t in state.items() if t.is_floating_point() and not torch.isfinite(t).all())
    if non_finite:
        raise CheckpointError(f"{path}: non-finite (NaN/inf) weights in {non_finite}; refusing a model whose "
                              f"probabilities would be NaN")
    return state


def _load_weights(path: Path, model: torch.nn.Module, kind: str, architecture, meta: dict) -> None:
    """The file's finite weights into ``model``, which must match them and the declared parameter count."""
    try:
        model.load_state_dict(_finite_weights(path), strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not match a {kind} model with architecture {architecture}: "
                              f"{exc}") from None
    n_params = count_parameters(model)
    if meta.get("n_params") != n_params:
        raise CheckpointError(f"{path}: declares {meta.get('n_params')} parameters, model has {n_params}")


def _write(path, model: torch.nn.Module, meta: dict) -> Path:
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    tmp = path.with_name(path.name + ".tmp")
    save_file(tensors, str(tmp), metadata={METADATA_KEY: json.dumps(meta)})
    os.replace(tmp, path)
    return path


def load_checkpoint(path, expected_L: int | None = None,
                    expected_rate_hz: float | None = None) -> LoadedCheckpoint:
    """Load a checkpoint written by :func:`save_checkpoint`; refuse anything inconsistent."""
    path = Path(path)
    meta = read_checkpoint_metadata(path)
    kind = meta.get("kind")
    if kind not in MODEL_KINDS:
        raise CheckpointError(f"{path}: unknown model type {kind!r} (expected one of {', '.join(MODEL_KINDS)})")
    try:
        pre = Preprocessor.from_dict(meta["preprocessing"])
        L, rate_hz = int(meta["L"]), float(meta["rate_hz"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: invalid preprocessing metadata: {exc}") from None
    if not pre.fitted:
        raise CheckpointError(f"{path}: preprocessing has no normalization statistics")
    if pre.L != L or pre.rate_hz != rate_hz:
        raise CheckpointError(f"{path}: metadata L={L}/rate {rate_hz} Hz disagrees with its "
                              f"preprocessing (L={pre.L}, {pre.rate_hz} Hz)")
    if pre.featurizer != FEATURIZER_OF[kind]:
        raise CheckpointError(f"{path}: a {kind} model needs {FEATURIZER_OF[kind]!r} features, "
                              f"the file declares {pre.featurizer!r}")
    if expected_L is not None and L != int(expected_L):
        raise CheckpointError(f"{path}: model expects windows of L={L} poses, caller uses L={expected_L}")
    if expected_rate_hz is not None and abs(rate_hz - float(expected_rate_hz)) > 1e-9:
        raise CheckpointError(f"{path}: model expects poses at {rate_hz} Hz, caller uses {expected_rate_hz} Hz")
    architecture = meta.get("architecture", {})
    if not isinstance(architecture, dict):
        raise CheckpointError(f"{path}: architecture metadata must be a mapping, got {architecture!r}")
    unknown = sorted(set(architecture) - set(ARCH_KEYS[kind]))
    if unknown:
        raise CheckpointError(f"{path}: unknown architecture key(s) {unknown} for a {kind} model "
                              f"(known: {list(ARCH_KEYS[kind])})")
    try:
        model = build_model(kind, L, **architecture)
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: invalid architecture {architecture}: {exc}") from None
    _load_weights(path, model, kind, architecture, meta)
    model.eval()
    return LoadedCheckpoint(model, pre, meta)


class NetworkDetector:
    """A trained network behind the :class:`Detector` interface (threshold 0.5)."""

    threshold = 0.5

    def __init__(self, model: torch.nn.Module, preprocessor: Preprocessor, kind: str,
                 meta: dict | None = None, name: str | None = None):
        self.model = model.eval()
        self.preprocessor = preprocessor
        self.kind = kind
        self.meta = meta or {}
        self.name = name or DISPLAY_NAMES[kind]
        self.L = preprocessor.L
        self.rate_hz = preprocessor.rate_hz
        self.trained_map_name = preprocessor.map_name   # load_detector keeps the checkpoint's here
        self.n_params = count_parameters(model)
        self._traced = None     # None: not tried yet; False: eager only
        # saturated recurrent units (far out-of-distribution poses) produce subnormal floats,
        # which make the CPU's LSTM several times slower; flushing them to zero changes nothing
        # a probability can show
        torch.set_flush_denormal(True)

    def _inference_model(self, features: torch.Tensor):
        """The model traced to a TorchScript graph on first use (built here from the loaded
        weights, never read from a file): the CfC's 20 steps x 3 wired layers of small ops run
        several times faster without Python in between. The trace is checked against the eager
        model on the first batch; any difference or failure keeps the eager model."""
        if self._traced is None:
            self._traced = False
            example = features[:8] if len(features) >= 2 else torch.cat([features, features])
            try:
                with warnings.catch_warnings(), torch.no_grad():
                    warnings.simplefilter("ignore")
                    traced = torch.jit.trace(self.model, example, check_trace=False)
                    ok = all(torch.allclose(traced(x), self.model(x), rtol=1e-5, atol=1e-6)
                             for x in (features, example[:1]))
                self._traced = traced if ok else False
            except Exception:          # noqa: BLE001 - any tracing problem: stay eager
                self._traced = False
        return self._traced or self.model

    def predict_proba(self, X) -> np.ndarray:
        X = check_windows(X, self.L)
        if len(X) == 0:
            return np.zeros(0, dtype=np.float32)
        features = torch.from_numpy(self.preprocessor.transform(X))
        with torch.inference_mode():
            return torch.sigmoid(self._inference_model(features)(features)).numpy().astype(np.float32, copy=False)

    score = predict_proba

    def predict(self, X) -> np.ndarray:
        return (self.predict_proba(X) >= self.threshold).astype(np.uint8)


def shipped_model_files(models_dir=None) -> list[Path]:
    """Shipped windowed network checkpoints and fitted baselines (``*.safetensors``, ``*.json``),
    sorted; the streaming ones (``stream-*``, ``residual-cusum``) are :func:`shipped_stream_model_files`."""
    d = Path(models_dir) if models_dir else SHIPPED_MODELS_DIR
    if not d.is_dir():
        return []
    baselines = [p for p in d.glob("*.json") if not p.name.endswith(".history.json")]   # not training logs
    return sorted(p for p in [*d.glob("*.safetensors"), *baselines] if p.stem not in STREAM_KINDS)


def shipped_stream_model_files(models_dir=None) -> list[Path]:
    """Shipped streaming checkpoints (``<stream kind>.safetensors``: the networks and the residual
    CUSUM), sorted."""
    d = Path(models_dir) if models_dir else SHIPPED_MODELS_DIR
    return sorted(d / f"{k}.safetensors" for k in STREAM_KINDS if (d / f"{k}.safetensors").is_file())


def load_detector(path_or_name, expected_L: int | None = None, expected_rate_hz: float | None = None,
                  models_dir=None, map_name: str | None = None):
    """A :class:`Detector` from a checkpoint/baseline file, or a shipped model's name (e.g. "lstm").

    Names are looked up as ``<models_dir>/<name>.safetensors`` then ``<name>.json`` (default
    models_dir: the package's ``models/`` directory).

    ``map_name``: the map the detector runs on (the intersection computer's). A lane-frame network
    (preprocessing anchor ``lane``) computes its features on that map's lanes; the map the
    checkpoint was trained on is information only, kept as ``trained_map_name``. None: the
    checkpoint's map. Other anchors and the baselines use no map.
    """
    path = Path(path_or_name)
    if not path.is_file():
        d = Path(models_dir) if models_dir else SHIPPED_MODELS_DIR
        candidates = [d / f"{path_or_name}.safetensors", d / f"{path_or_name}.json"]
        found = [c for c in candidates if c.is_file()]
        if not found:
            available = ", ".join(p.stem for p in shipped_model_files(d)) or "none"
            hint = (" (a baseline must be fitted first: `minicity evaluate` fits it on the val split)"
                    if str(path_or_name) in BASELINE_KINDS else "")
            raise FileNotFoundError(f"no model file or shipped model named {str(path_or_name)!r}"
                                    f"{hint}; shipped models in {d}: {available}")
        path = found[0]
    if path.suffix == ".json":
        try:
            detector = ThresholdBaseline.load(path)
        except ValueError as exc:
            raise CheckpointError(str(exc)) from None
        if not detector.fitted:
            raise CheckpointError(f"{path}: baseline has no fitted threshold")
        if not math.isfinite(detector.threshold):
            raise CheckpointError(f"{path}: baseline threshold {detector.threshold!r} is not finite")
        if expected_L is not None and detector.L != int(expected_L):
            raise CheckpointError(f"{path}: baseline expects L={detector.L}, caller uses L={expected_L}")
        if expected_rate_hz is not None and abs(detector.rate_hz - float(expected_rate_hz)) > 1e-9:
            raise CheckpointError(f"{path}: baseline expects {detector.rate_hz} Hz, caller uses {expected_rate_hz} Hz")
        return detector
    if read_checkpoint_metadata(path).get("kind") in STREAM_KINDS:
        from intersection_manager.streaming import StreamingDetector

        loaded = load_stream_checkpoint(path, expected_rate_hz)
        if map_name is not None and str(map_name) != loaded.features.map_name:
            from minicity_common.map import load_map

            load_map(str(map_name))
            loaded.features = replace(loaded.features, map_name=str(map_name))
        return StreamingDetector(loaded.model, loaded.features, loaded.alarm, loaded.meta["kind"], loaded.meta)
    loaded = load_checkpoint(path, expected_L, expected_rate_hz)
    preprocessor = loaded.preprocessor
    trained_map_name = preprocessor.map_name
    if map_name is not None and preprocessor.anchor == "lane" and str(map_name) != trained_map_name:
        from minicity_common.map import load_map

        load_map(str(map_name))          # an unknown map fails here, not at the first window
        preprocessor = replace(preprocessor, map_name=str(map_name))
    detector = NetworkDetector(loaded.model, preprocessor, loaded.meta["kind"], loaded.meta)
    detector.trained_map_name = trained_map_name
    return detector
