"""Training: every network overfits a tiny synthetic dataset; dataset loading errors; determinism."""
import shutil

import numpy as np
import pytest
import torch

from intersection_manager.checkpoint import load_detector, read_checkpoint_metadata
from minicity_learning.synthetic import make_synthetic_dataset
from minicity_learning.training import load_split, resolve_config, train_model

torch.set_num_threads(1)

# (epochs, lr) that overfit the tiny set within a few seconds on one thread
OVERFIT = {"lstm": (60, 5e-3), "gru": (40, 1e-2), "cfc": (40, 1e-2), "mlp": (40, 1e-2),
           "speed-mlp": (60, 1e-2), "fft-mlp": (40, 1e-2)}


def overfit_dataset(root, modes=None):
    """Tiny dataset whose val split is a copy of train, so early stopping tracks the training fit."""
    kwargs = {"modes": modes} if modes else {}
    d = make_synthetic_dataset(root, {"train": 2, "val": 0, "test": 0}, duration_s=20, stride=2, seed=1, **kwargs)
    shutil.copy(d / "train.npz", d / "val.npz")
    return d


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return overfit_dataset(tmp_path_factory.mktemp("tiny"))


@pytest.fixture(scope="module")
def tiny_no_lane_shift(tmp_path_factory):
    # nominal and lane-shift cars drive at the same constant speed: speeds alone cannot tell them
    # apart (the paper's Speed + MLP gets 38% on lane shift), so the speed MLP is checked without it
    return overfit_dataset(tmp_path_factory.mktemp("tiny_speed"), ("nominal", "periodic", "speeding", "manual"))


def config(kind, **extra):
    epochs, lr = OVERFIT[kind]
    return resolve_config(kind, overrides={"epochs": epochs, "lr": lr, "batch_size": 32, "patience": 1000,
                                           "dropout": 0.0, "num_threads": 1, "progress": False, "restarts": 1,
                                           **extra})


@pytest.mark.parametrize("kind", ["lstm", "gru", "cfc", "mlp", "speed-mlp", "fft-mlp"])
def test_each_network_overfits_a_tiny_dataset(kind, tiny, tiny_no_lane_shift, tmp_path):
    data = tiny_no_lane_shift if kind == "speed-mlp" else tiny
    path = train_model(kind, data, tmp_path, config(kind))
    X, y, _ = load_split(data, "train")
    pred = (load_detector(path).predict_proba(X) >= 0.5).astype(np.uint8)
    assert (pred == y).mean() >= 0.95
    assert read_checkpoint_metadata(path)["training"]["train_accuracy"] == pytest.approx((pred == y).mean(), abs=1e-6)
    assert (tmp_path / f"{kind}.train.yaml").is_file() and (tmp_path / f"{kind}.history.json").is_file()


def test_training_is_deterministic(tiny, tmp_path):
    a = train_model("mlp", tiny, tmp_path / "a", config("mlp", epochs=5, dropout=0.1))
    b = train_model("mlp", tiny, tmp_path / "b", config("mlp", epochs=5, dropout=0.1))
    X, _, _ = load_split(tiny, "train")
    np.testing.assert_array_equal(load_detector(a).predict_proba(X), load_detector(b).predict_proba(X))


def test_restarts_keep_the_best_run_on_val(tiny, tmp_path):
    import json

    path = train_model("mlp", tiny, tmp_path, config("mlp", epochs=3, restarts=3, seed=5))
    summary = json.loads((tmp_path / "mlp.history.json").read_text())["summary"]
    runs = summary["restarts"]
    assert [r["seed"] for r in runs] == [5, 6, 7]
    best = min(runs, key=lambda r: r["val_score"])
    assert summary["seed"] == best["seed"]
    assert read_checkpoint_metadata(path)["training"]["seed"] == best["seed"]
    # the kept run is the one trained from that seed alone
    alone = train_model("mlp", tiny, tmp_path / "alone", config("mlp", epochs=3, restarts=1, seed=best["seed"]))
    X, _, _ = load_split(tiny, "train")
    np.testing.assert_array_equal(load_detector(path).predict_proba(X), load_detector(alone).predict_proba(X))


def test_resolved_config_layers_common_model_and_overrides():
    cfg = resolve_config("cfc", overrides={"seed": 7, "epochs": None})
    assert cfg["units"] == 28 and cfg["motor_neurons"] == 16 and cfg["lr"] == 5e-3  # cfc entry
    assert cfg["seed"] == 7 and cfg["epochs"] == resolve_config("lstm")["epochs"]  # None = keep


def test_load_split_errors_name_the_file(tiny, tmp_path):
    X, y, mode = load_split(tiny, "train")
    assert X.dtype == np.float32 and X.shape[1:] == (20, 3) and len(y) == len(mode) == len(X)
    with pytest.raises(FileNotFoundError, match="manifest.json"):
        load_split(tmp_path, "train")
    broken = tmp_path / "broken"
    shutil.copytree(tiny, broken)
    (broken / "test.npz").write_bytes(b"PK\x03\x04garbage")
    with pytest.raises(ValueError, match="test.npz"):
        load_split(broken, "test")
    arrays = dict(np.load(broken / "train.npz"))
    del arrays["mode"]
    np.savez(broken / "val.npz", **arrays)
    with pytest.raises(ValueError, match=r"val.npz: missing arrays \['mode'\]"):
        load_split(broken, "val")
    arrays = dict(np.load(tiny / "train.npz"))
    arrays["X"] = arrays["X"][:, :10]
    np.savez(broken / "val.npz", **arrays)
    with pytest.raises(ValueError, match="expected"):
        load_split(broken, "val")
