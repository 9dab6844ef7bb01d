"""The evaluation table: per-class accuracy by hand, ROC by hand, and `minicity evaluate` end to end."""
import argparse
import json

import numpy as np
import pytest
import torch

from failure_injection.modes import MODES
from minicity_learning import cli_evaluate
from minicity_learning.evaluation import accuracy_by_class, roc_curve
from minicity_learning.synthetic import make_synthetic_dataset
from minicity_learning.training import resolve_config, train_model

torch.set_num_threads(1)


def test_accuracy_by_class_by_hand():
    mode = np.array([MODES.index(m) for m in ["nominal", "nominal", "periodic", "periodic", "speeding",
                                              "manual", "lane_shift", "lane_shift"]])
    y = (mode != 0).astype(np.uint8)
    pred = np.array([0, 1, 1, 0, 1, 1, 1, 1])
    acc = accuracy_by_class(pred, y, mode)
    assert acc == {"all": 75.0, "periodic": 50.0, "lane_shift": 100.0, "manual": 100.0,
                   "speeding": 100.0, "nominal": 50.0}
    assert accuracy_by_class(pred[:2], y[:2], mode[:2])["manual"] is None


def test_roc_by_hand():
    fpr, tpr, auc = roc_curve([0.9, 0.8, 0.7, 0.1], [1, 0, 1, 0])
    np.testing.assert_allclose(fpr, [0, 0, 0.5, 0.5, 1])
    np.testing.assert_allclose(tpr, [0, 0.5, 0.5, 1, 1])
    assert auc == pytest.approx(0.75)


def test_evaluate_cli_writes_the_table(tmp_path, capsys):
    data = make_synthetic_dataset(tmp_path / "data", {"train": 1, "val": 1, "test": 1}, duration_s=15, seed=3)
    cfg = resolve_config("mlp", overrides={"epochs": 3, "progress": False, "num_threads": 1})
    ckpt = train_model("mlp", data, tmp_path / "models", cfg)
    parser = argparse.ArgumentParser()
    cli_evaluate.add_arguments(parser)
    args = parser.parse_args(["--data", str(data), "--models", str(ckpt), "speed-threshold", "fft-threshold",
                              "kalman", "--json", str(tmp_path / "t.json"), "--markdown", str(tmp_path / "t.md"),
                              "--plots", str(tmp_path / "plots"), "--save-baselines", str(tmp_path / "bl"),
                              "--models-dir", str(tmp_path / "no-shipped-models")])   # fit the baselines here
    assert cli_evaluate.run(args) == 0
    table = json.loads((tmp_path / "t.json").read_text())
    assert list(table) == ["methods"]
    assert list(table["methods"]) == ["Speed Threshold", "Kalman Filter", "FFT Threshold", "MLP"]
    assert table["methods"]["MLP"]["params"] == 8129 and table["methods"]["Kalman Filter"]["params"] == 0
    for entry in table["methods"].values():
        assert set(entry["accuracy"]) == {"all", "periodic", "lane_shift", "manual", "speeding", "nominal"}
        assert all(0 <= v <= 100 for v in entry["accuracy"].values())
    md = (tmp_path / "t.md").read_text()
    assert "| MLP | 8,129 |" in md and "fitted on this dataset's val split" in md
    for png in ("roc.png", "confusion_matrices.png", "per_class_accuracy.png"):
        assert (tmp_path / "plots" / png).read_bytes()[:4] == b"\x89PNG"
    # the saved baselines are used as they are (no refit): same table row
    args = parser.parse_args(["--data", str(data), "--models", str(tmp_path / "bl" / "kalman.json"),
                              "--json", str(tmp_path / "k.json")])
    assert cli_evaluate.run(args) == 0
    again = json.loads((tmp_path / "k.json").read_text())["methods"]["Kalman Filter"]
    assert again == table["methods"]["Kalman Filter"]


def test_evaluate_cli_reports_a_missing_dataset(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    cli_evaluate.add_arguments(parser)
    assert cli_evaluate.run(parser.parse_args(["--data", str(tmp_path / "none")])) == 1
    assert "dataset directory not found" in capsys.readouterr().err
