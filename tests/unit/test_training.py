"""Training: every network overfits a tiny synthetic dataset; dataset loading errors; determinism."""
import shutil

import numpy as np
import pytest
import torch

from intersection_manager.checkpoint import load_detector, read_checkpoint_metadata
from minicity_learning.synthetic import make_synthetic_dataset
from intersection_manager.models import ARCH_KEYS
from minicity_common.params import ParameterError
from minicity_learning.dataset_format import load_split
from minicity_learning.training import load_train_config, resolve_config, train_model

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
    no_dropout = {"dropout": 0.0} if "dropout" in ARCH_KEYS[kind] else {}
    return resolve_config(kind, overrides={"epochs": epochs, "lr": lr, "batch_size": 32, "patience": 1000,
                                           "num_threads": 1, "progress": False, "restarts": 1,
                                           **no_dropout, **extra})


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


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["common"].update(learning_rate=0.1), r"train\.yaml:models/\w+: unknown key.*learning_rate"),
    (lambda d: d["models"]["gru"].update(units=8), r"train\.yaml:models/gru: \['units'\] are not architecture keys"),
    (lambda d: d["models"].update(transformer={}), r"train\.yaml:models: unknown model type.*transformer"),
    (lambda d: d.update(optimiser={}), r"train\.yaml: unknown section.*optimiser"),
    (lambda d: d["common"].pop("epochs"), r"train\.yaml:models/\w+: missing required parameter 'epochs'"),
    (lambda d: d["common"].update(early_stopping="val_auc"), r"train\.yaml:models/\w+: early_stopping"),
])
def test_train_config_refuses_unknown_keys_naming_file_and_key(tmp_path, edit, message):
    import yaml
    from minicity_learning.training import DEFAULT_CONFIG

    doc = yaml.safe_load(DEFAULT_CONFIG.read_text())
    edit(doc)
    path = tmp_path / "train.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ParameterError, match=message):
        load_train_config(path)


def test_shipped_train_config_resolves_for_every_model():
    doc = load_train_config()
    for kind in doc["models"]:
        cfg = resolve_config(kind)
        assert cfg["kind"] == kind and set(cfg) >= {"seed", "epochs", "lr", "anchor"}
        assert {k for k in cfg if k in ARCH_KEYS[kind]} == set(doc["models"][kind]) & set(ARCH_KEYS[kind])
