"""Training of the FailureNet networks and MLP baselines (a plain, readable loop).

Datasets are read with :mod:`minicity_learning.dataset_format` (the one definition of the format).

Training: Adam on BCE-with-logits, minibatches in a seeded random order, early stopping on the
validation loss (or accuracy) with the best weights restored, deterministic on CPU; optionally
several restarts from consecutive seeds, the best on the val split kept.
"""
from __future__ import annotations

import copy
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import yaml

from intersection_manager.baselines import BASELINE_KINDS
from intersection_manager.checkpoint import save_checkpoint
from intersection_manager.models import ARCH_KEYS, FEATURIZER_OF, MODEL_KINDS, architecture_of, build_model
from intersection_manager.preprocessing import ANCHORS, Preprocessor
from minicity_common.params import ParameterError, params_from_dict, read_yaml_mapping, require_finite
from minicity_learning.dataset_format import load_manifest, load_split
from minicity_learning.recorded_paths import recorded_path

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "config" / "train.yaml"


# ----------------------------------------------------------------------------- configuration

TOP_SECTIONS = ("common", "models", "baselines")
NUMBER_FIELDS = ("lr", "weight_decay", "grad_clip")
INTEGER_FIELDS = {"seed": 0, "restarts": 1, "epochs": 1, "batch_size": 1, "patience": 1, "num_threads": 1}


@dataclass
class TrainParams:
    """A model's resolved training config: ``common`` overlaid with ``models[kind]`` (units and
    meaning in config/train.yaml). The architecture keys (``ARCH_KEYS[kind]``) are None unless set."""

    seed: int
    epochs: int
    batch_size: int
    lr: float
    weight_decay: float
    grad_clip: float
    patience: int
    early_stopping: str
    num_threads: int
    deterministic: bool
    class_balance: bool
    anchor: str
    progress: bool
    restarts: int = 1
    kind: str = ""
    hidden_size: int | None = None
    decoder: list | None = None
    dropout: float | None = None
    units: int | None = None
    motor_neurons: int | None = None
    wiring_seed: int | None = None
    hidden: list | None = None

    def validate(self, origin: str = "training config") -> None:
        for name, low in INTEGER_FIELDS.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ParameterError(f"{origin}: '{name}' must be an integer >= {low}, got {v!r}")
        for name in NUMBER_FIELDS:
            require_finite(origin, **{name: getattr(self, name)})
            if getattr(self, name) < 0:
                raise ParameterError(f"{origin}: '{name}' must be >= 0, got {getattr(self, name)!r}")
            setattr(self, name, float(getattr(self, name)))
        if not self.lr > 0:
            raise ParameterError(f"{origin}: 'lr' must be > 0, got {self.lr!r}")
        for name in ("deterministic", "class_balance", "progress"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{origin}: '{name}' must be true or false, got {getattr(self, name)!r}")
        if self.early_stopping not in ("val_loss", "val_accuracy"):
            raise ParameterError(f"{origin}: early_stopping must be val_loss or val_accuracy, "
                                 f"got {self.early_stopping!r}")
        if self.anchor not in ANCHORS:
            raise ParameterError(f"{origin}: anchor must be one of {ANCHORS}, got {self.anchor!r}")
        if self.kind:
            stray = sorted(k for k in ARCH_FIELDS if getattr(self, k) is not None and k not in ARCH_KEYS[self.kind])
            if stray:
                raise ParameterError(f"{origin}: {stray} are not architecture keys of a {self.kind} model "
                                     f"(those are {list(ARCH_KEYS[self.kind])})")

    def as_config(self) -> dict:
        """The plain dict the training loop reads and ``<kind>.train.yaml`` records (unset
        architecture keys left out)."""
        return {k: v for k, v in asdict(self).items() if not (k in ARCH_FIELDS and v is None)}


ARCH_FIELDS = tuple(sorted({k for keys in ARCH_KEYS.values() for k in keys}))


def load_train_config(path=None) -> dict:
    """The train.yaml document (default: the package's config/train.yaml), every section checked:
    ``common`` + each ``models`` entry resolve to a valid :class:`TrainParams`, ``baselines`` name
    known baselines. Unknown keys anywhere are an error naming the file and key."""
    path = Path(path) if path else DEFAULT_CONFIG
    doc = read_yaml_mapping(path, "training config")
    unknown = sorted(set(doc) - set(TOP_SECTIONS))
    if unknown:
        raise ParameterError(f"{path}: unknown section(s) {unknown}; known: {list(TOP_SECTIONS)}")
    if not isinstance(doc.get("common"), dict) or not isinstance(doc.get("models"), dict):
        raise ParameterError(f"{path}: expected mappings `common` and `models`")
    stray = sorted(set(doc["models"]) - set(MODEL_KINDS))
    if stray:
        raise ParameterError(f"{path}:models: unknown model type(s) {stray}; known: {list(MODEL_KINDS)}")
    stray = sorted(set(doc.get("baselines") or {}) - set(BASELINE_KINDS))
    if stray:
        raise ParameterError(f"{path}:baselines: unknown baseline(s) {stray}; known: {list(BASELINE_KINDS)}")
    for kind in doc["models"]:
        _resolve(doc, path, kind)
    return doc


def _resolve(doc: dict, path, kind: str, overrides: dict | None = None) -> TrainParams:
    values = {**doc["common"], **(doc["models"].get(kind) or {}), "kind": kind}
    return params_from_dict(TrainParams, values, f"{path}:models/{kind}", overrides=overrides)


def resolve_config(kind: str, config_path=None, overrides: dict | None = None) -> dict:
    """``common`` overlaid with ``models[kind]`` and then ``overrides`` (e.g. seed/epochs from the
    CLI; None values keep the file's), as the dict the training loop reads."""
    if kind not in MODEL_KINDS:
        raise ValueError(f"unknown model type {kind!r}; expected one of {', '.join(MODEL_KINDS)}")
    path = Path(config_path) if config_path else DEFAULT_CONFIG
    return _resolve(load_train_config(path), path, kind, overrides).as_config()


def set_determinism(seed: int, num_threads: int, deterministic: bool = True) -> None:
    """Seed torch and numpy, fix the CPU thread count, and request deterministic kernels.

    Subnormal floats are flushed to zero: once a network fits its training set its saturated
    gates produce them, and they make CPU kernels several times slower."""
    torch.set_flush_denormal(True)
    torch.manual_seed(int(seed))
    np.random.seed(int(seed) % 2 ** 32)
    torch.set_num_threads(int(num_threads))
    torch.use_deterministic_algorithms(bool(deterministic))


# ----------------------------------------------------------------------------- training loop

def class_weights(labels: torch.Tensor, balance: bool) -> torch.Tensor:
    """Per-sample BCE weights. With ``balance`` the safe and unsafe classes weigh the same in
    total (four failure modes against one nominal class would otherwise teach "always unsafe")."""
    if not balance:
        return torch.ones_like(labels)
    n, n_pos = len(labels), float(labels.sum())
    if n_pos in (0.0, float(n)):
        return torch.ones_like(labels)
    return torch.where(labels > 0.5, n / (2.0 * n_pos), n / (2.0 * (n - n_pos)))


def _loss_and_accuracy(model, features, labels, weights=None, batch_size: int = 4096) -> tuple[float, float]:
    model.eval()
    weights = torch.ones_like(labels) if weights is None else weights
    loss_sum, correct = 0.0, 0
    with torch.inference_mode():
        for i in range(0, len(labels), batch_size):
            logits = model(features[i:i + batch_size])
            yb = labels[i:i + batch_size]
            loss_sum += torch.nn.functional.binary_cross_entropy_with_logits(
                logits, yb, weight=weights[i:i + batch_size], reduction="sum").item()
            correct += ((logits >= 0).float() == yb).sum().item()
    return loss_sum / len(labels), correct / len(labels)


def _fit(kind: str, cfg: dict, seed: int, L: int, data: dict) -> dict:
    """One training run from ``seed``: the best epoch's weights (by the early-stopping criterion)
    and the per-epoch history."""
    from tqdm import tqdm

    set_determinism(seed, cfg["num_threads"], cfg["deterministic"])
    f_train, t_train, w_train = data["f_train"], data["t_train"], data["w_train"]
    arch = architecture_of(kind, cfg)
    model = build_model(kind, L, **arch)
    optimizer = torch.optim.Adam(model.parameters(), lr=float(cfg["lr"]), weight_decay=float(cfg["weight_decay"]))
    generator = torch.Generator().manual_seed(int(seed))
    batch_size, n = int(cfg["batch_size"]), len(t_train)
    by_accuracy = cfg["early_stopping"] == "val_accuracy"

    best_key, best_state, best_epoch, history = None, None, -1, []
    start = time.perf_counter()
    bar = tqdm(range(int(cfg["epochs"])), desc=f"train {kind} (seed {seed})", disable=not cfg["progress"],
               dynamic_ncols=True, leave=True)
    for epoch in bar:
        model.train()
        loss_sum, correct = 0.0, 0
        for idx in torch.randperm(n, generator=generator).split(batch_size):
            xb, yb = f_train[idx], t_train[idx]
            logits = model(xb)
            loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, yb, weight=w_train[idx])
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if cfg["grad_clip"]:
                torch.nn.utils.clip_grad_norm_(model.parameters(), float(cfg["grad_clip"]))
            optimizer.step()
            loss_sum += loss.item() * len(idx)
            correct += ((logits.detach() >= 0).float() == yb).sum().item()
        val_loss, val_acc = _loss_and_accuracy(model, data["f_val"], data["t_val"], data["w_val"])
        row = {"epoch": epoch, "train_loss": loss_sum / n, "train_accuracy": correct / n,
               "val_loss": val_loss, "val_accuracy": val_acc}
        history.append(row)
        key = (-val_acc, val_loss) if by_accuracy else (val_loss,)
        if best_key is None or key < best_key:
            best_key, best_epoch = key, epoch
            best_state = copy.deepcopy(model.state_dict())
        bar.set_postfix(loss=f"{row['train_loss']:.3f}", acc=f"{row['train_accuracy']:.3f}",
                        val_loss=f"{val_loss:.3f}", val_acc=f"{val_acc:.3f}")
        if epoch - best_epoch >= int(cfg["patience"]):
            break
    bar.close()
    model.load_state_dict(best_state)
    return {"seed": int(seed), "key": best_key, "model": model, "arch": arch, "best_epoch": best_epoch,
            "history": history, "seconds": time.perf_counter() - start}


def train_model(kind: str, dataset_dir, out_dir, config: dict | None = None) -> Path:
    """Train ``kind`` on ``dataset_dir`` and write ``out_dir/<kind>.safetensors``; returns its path.

    With ``restarts`` = k > 1 the model is trained from seeds ``seed .. seed + k - 1`` and the run
    with the best validation score (the early-stopping criterion) is kept: model selection on the
    val split only, never on test. Also writes ``<kind>.train.yaml`` (the resolved config) and
    ``<kind>.history.json`` (per-epoch losses and accuracies of the kept run, every run's score).
    ``config`` is a resolved config (:func:`resolve_config`); default: the package's train.yaml.
    """
    cfg = dict(config) if config is not None else resolve_config(kind)
    cfg["kind"] = kind
    restarts = int(cfg.get("restarts", 1))
    if restarts < 1:
        raise ValueError(f"restarts must be an integer >= 1, got {cfg.get('restarts')!r}")
    manifest = load_manifest(dataset_dir)
    L, rate_hz = int(manifest["L"]), float(manifest["rate_hz"])
    X_train, y_train, _ = load_split(dataset_dir, "train")
    X_val, y_val, _ = load_split(dataset_dir, "val")
    if len(X_train) == 0 or len(X_val) == 0:
        raise ValueError(f"{dataset_dir}: training needs non-empty train and val splits "
                         f"(got {len(X_train)} and {len(X_val)} windows)")

    prev_deterministic = torch.are_deterministic_algorithms_enabled()
    try:
        map_name = manifest.get("params", {}).get("map_name", "minicity")
        pre = Preprocessor(FEATURIZER_OF[kind], L, rate_hz, cfg["anchor"], map_name).fit(X_train)
        t_train = torch.from_numpy(y_train.astype(np.float32))
        t_val = torch.from_numpy(y_val.astype(np.float32))
        data = {"f_train": torch.from_numpy(pre.transform(X_train)), "t_train": t_train,
                "w_train": class_weights(t_train, bool(cfg["class_balance"])),
                "f_val": torch.from_numpy(pre.transform(X_val)), "t_val": t_val,
                "w_val": class_weights(t_val, bool(cfg["class_balance"]))}
        runs = [_fit(kind, cfg, int(cfg["seed"]) + k, L, data) for k in range(restarts)]
        best = min(runs, key=lambda r: r["key"])
        model = best["model"]
        train_loss, train_acc = _loss_and_accuracy(model, data["f_train"], t_train)
        val_loss, val_acc = _loss_and_accuracy(model, data["f_val"], t_val)
    finally:
        torch.use_deterministic_algorithms(prev_deterministic)

    summary = {"best_epoch": best["best_epoch"], "epochs_run": len(best["history"]),
               "seconds": round(sum(r["seconds"] for r in runs), 3),
               "train_loss": train_loss, "train_accuracy": train_acc, "val_loss": val_loss,
               "val_accuracy": val_acc, "seed": best["seed"], "n_train": len(t_train), "n_val": len(t_val),
               "dataset": recorded_path(dataset_dir),
               "restarts": [{"seed": r["seed"], "best_epoch": r["best_epoch"], "val_score": list(r["key"])}
                            for r in runs]}
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = save_checkpoint(out_dir / f"{kind}.safetensors", model, kind, best["arch"], pre,
                           manifest["sha256"], summary)
    (out_dir / f"{kind}.train.yaml").write_text(
        f"# resolved training config of {path.name} (data sha256 {manifest['sha256']})\n"
        + yaml.safe_dump(cfg, sort_keys=False))
    (out_dir / f"{kind}.history.json").write_text(
        json.dumps({"summary": summary, "epochs": best["history"]}, indent=1) + "\n")
    return path


def accuracy(pred, y) -> float:
    """Fraction of ``pred == y`` (NaN for empty input)."""
    pred, y = np.asarray(pred), np.asarray(y)
    return float((pred == y).mean()) if len(y) else math.nan
