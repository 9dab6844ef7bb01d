"""FailureNet / MLP baselines: inference time per batch and training time per epoch on 2 cores.

Data: the dataset in $MINICITY_BENCH_DATA if set (e.g. the real default dataset), otherwise a
synthetic dataset of default size (20 train / 5 val / 5 test runs of 60 s per mode, stride 1).
Run: PYTHONPATH=... python bench/bench_models.py
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from intersection_manager.checkpoint import NetworkDetector, load_detector
from intersection_manager.models import MODEL_KINDS, FEATURIZER_OF, build_model
from intersection_manager.preprocessing import Preprocessor
from minicity_learning.synthetic import make_synthetic_dataset
from minicity_learning.training import load_manifest, load_split, resolve_config, train_model

BATCHES = (1, 32, 256)
TRAIN_EPOCHS = 2


def _dataset(tmp: Path) -> tuple[Path, str]:
    env = os.environ.get("MINICITY_BENCH_DATA")
    if env:
        return Path(env), "dataset"
    return make_synthetic_dataset(tmp / "synthetic", {"train": 20, "val": 5, "test": 5},
                                  duration_s=60, stride=1, seed=0), "synthetic"


def _inference_ms(detector, X, repeats: int) -> float:
    detector.predict_proba(X)  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        detector.predict_proba(X)
        times.append(time.perf_counter() - t0)
    return 1000 * float(np.median(times))


def bench() -> list[dict]:
    torch.set_num_threads(2)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        data, label = _dataset(Path(tmp))
        manifest = load_manifest(data)
        L, rate_hz = int(manifest["L"]), float(manifest["rate_hz"])
        X_train, _, _ = load_split(data, "train")
        X_test, _, _ = load_split(data, "test")
        pool = X_test if len(X_test) >= max(BATCHES) else np.resize(X_test, (max(BATCHES), L, 3))
        for kind in MODEL_KINDS:
            try:   # the shipped model, with its real preprocessing (lane frame on the HD map)
                det = load_detector(kind)
            except (OSError, ValueError):
                pre = Preprocessor(FEATURIZER_OF[kind], L, rate_hz).fit(X_train)
                torch.manual_seed(0)
                det = NetworkDetector(build_model(kind, L), pre, kind)
            for b in BATCHES:
                rows.append({"benchmark": f"models/{kind}", "metric": f"inference batch {b}",
                             "value": round(_inference_ms(det, pool[:b], 20 if b < 256 else 10), 3),
                             "unit": "ms", "target": "<= 50" if b <= 256 else ""})
        for kind in MODEL_KINDS:
            cfg = resolve_config(kind, overrides={"epochs": TRAIN_EPOCHS, "patience": 1000, "progress": False,
                                                  "num_threads": 2})
            path = train_model(kind, data, Path(tmp) / "out", cfg)
            import json
            hist = json.loads(path.with_name(f"{kind}.history.json").read_text())["summary"]
            rows.append({"benchmark": f"models/{kind}",
                         "metric": f"train s/epoch ({label}, {hist['n_train']} windows, batch {cfg['batch_size']})",
                         "value": round(hist["seconds"] / hist["epochs_run"], 3), "unit": "s", "target": ""})
    return rows


if __name__ == "__main__":
    for row in bench():
        print(f"{row['benchmark']:<18} {row['metric']:<60} {row['value']:>10} {row['unit']} {row['target']}")
