"""The paper's accuracy table (Table "FailureNet Accuracy") on a dataset's TEST split, and plots.

Accuracy "All" is the fraction of all test windows classified correctly; the accuracy of a class
(periodic, lane_shift, manual, speeding, nominal) is the fraction of THAT class's windows
classified correctly (for failure classes: the detection rate; for nominal: the true-negative
rate). Networks decide unsafe iff hat z >= 0.5; baselines iff score >= their fitted threshold.
Percentages are rounded to 2 decimals; a class without test windows gets null.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from failure_injection.modes import MODES
from intersection_manager.baselines import BASELINE_KINDS, ThresholdBaseline
from intersection_manager.checkpoint import load_detector, shipped_model_files
from minicity_learning.dataset_format import load_manifest, load_split
from minicity_learning.training import load_train_config

CLASS_KEYS = ("periodic", "lane_shift", "manual", "speeding", "nominal")
CLASS_TITLES = {"periodic": "Periodic", "lane_shift": "Lane Shift", "manual": "Manual",
                "speeding": "Speeding", "nominal": "Nominal"}
# the paper's row order; unknown names go last
TABLE_ORDER = ("Speed Threshold", "Speed + MLP", "Kalman Filter", "FFT Threshold", "FFT + MLP", "MLP",
               "FailureNet-LSTM", "FailureNet-GRU", "FailureNet-CfC")


@dataclass
class MethodResult:
    name: str
    params: int
    accuracy: dict
    scores: np.ndarray = field(repr=False)
    predictions: np.ndarray = field(repr=False)
    threshold: float = 0.5


def accuracy_by_class(pred, y, mode) -> dict:
    """{"all": %, <class>: %} (percent, 2 decimals; None for a class without windows)."""
    correct = np.asarray(pred).astype(np.uint8) == np.asarray(y).astype(np.uint8)
    mode = np.asarray(mode)
    out = {"all": round(100.0 * float(correct.mean()), 2) if len(correct) else None}
    for key in CLASS_KEYS:
        sel = mode == MODES.index(key)
        out[key] = round(100.0 * float(correct[sel].mean()), 2) if sel.any() else None
    return out


def resolve_detectors(specs, dataset_dir, config_path=None, models_dir=None, map_name=None):
    """Detectors for ``specs`` (files, shipped names, or baseline kinds) -> (detectors, notes).

    ``specs=None`` means every shipped model and every baseline. A baseline kind without a
    fitted file is fitted on the dataset's val split (noted in ``notes``). ``map_name``: the map
    a lane-frame network computes its features on (None: the checkpoint's; see ``load_detector``).
    """
    manifest = load_manifest(dataset_dir)
    L, rate_hz = int(manifest["L"]), float(manifest["rate_hz"])
    notes, specs_list = [], list(specs) if specs else []
    if not specs:
        files = shipped_model_files(models_dir)
        specs_list = [str(p) for p in files]
        shipped_baselines = {ThresholdBaseline.load(p).kind for p in files if p.suffix == ".json"}
        specs_list += [k for k in BASELINE_KINDS if k not in shipped_baselines]
    options = (load_train_config(config_path).get("baselines") or {})
    detectors, val = [], None
    for spec in specs_list:
        if spec in BASELINE_KINDS and not Path(spec).is_file():
            try:
                detectors.append(load_detector(spec, L, rate_hz, models_dir, map_name))
                continue
            except FileNotFoundError:
                pass
            if val is None:
                val = load_split(dataset_dir, "val")
            if len(val[0]) == 0:
                raise ValueError(f"{dataset_dir}: cannot fit baseline {spec}: the val split is empty")
            baseline = ThresholdBaseline(spec, L, rate_hz, options.get(spec) or {},
                                         meta={"fitted_on": manifest["sha256"], "split": "val"})
            params = baseline.fit(val[0], val[1])
            notes.append(f"{baseline.name}: no fitted threshold given, fitted on this dataset's val split "
                         f"(reduce={params['reduce']}, threshold={params['threshold']:.6g}, "
                         f"val accuracy {100 * params['val_accuracy']:.2f}%)")
            detectors.append(baseline)
        else:
            detectors.append(load_detector(spec, L, rate_hz, models_dir, map_name))
    seen = {}
    for det in detectors:  # make names unique (two checkpoints of one kind)
        if det.name in seen:
            seen[det.name] += 1
            det.name = f"{det.name} ({seen[det.name]})"
        else:
            seen[det.name] = 1
    return detectors, notes


def evaluate_detectors(detectors, X, y, mode) -> list[MethodResult]:
    """Score every detector on windows X with labels y and modes ``mode``, in the paper's order."""
    results = []
    for det in detectors:
        scores = np.asarray(det.score(X), dtype=np.float64)
        pred = (scores >= det.threshold).astype(np.uint8)
        results.append(MethodResult(det.name, int(det.n_params), accuracy_by_class(pred, y, mode),
                                    scores, pred, float(det.threshold)))
    rank = {n: i for i, n in enumerate(TABLE_ORDER)}
    results.sort(key=lambda r: (rank.get(r.name.split(" (")[0], len(rank)), r.name))
    return results


def results_json(results) -> dict:
    return {"methods": {r.name: {"params": r.params, "accuracy": r.accuracy} for r in results}}


def markdown_table(results, notes=(), title="FailureNet accuracy [%] on the test split") -> str:
    def fmt(v):
        return "n/a" if v is None else f"{v:.2f}"

    lines = [f"**{title}**", "",
             "| Method | parameters | All | " + " | ".join(CLASS_TITLES[k] for k in CLASS_KEYS) + " |",
             "|---|---:|---:|" + "---:|" * len(CLASS_KEYS)]
    for r in results:
        lines.append(f"| {r.name} | {r.params:,} | {fmt(r.accuracy['all'])} | "
                     + " | ".join(fmt(r.accuracy[k]) for k in CLASS_KEYS) + " |")
    if notes:
        lines += [""] + [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"


def roc_curve(scores, y):
    """(false positive rate, true positive rate, AUC) of ``scores`` (higher = unsafe)."""
    scores, y = np.asarray(scores, dtype=np.float64), np.asarray(y).astype(bool)
    order = np.argsort(-scores, kind="stable")
    s, yy = scores[order], y[order]
    last_of_tie = np.r_[np.flatnonzero(np.diff(s)), len(s) - 1]
    tp = np.cumsum(yy)[last_of_tie]
    fp = np.cumsum(~yy)[last_of_tie]
    tpr = np.r_[0.0, tp / max(1, yy.sum())]
    fpr = np.r_[0.0, fp / max(1, (~yy).sum())]
    return fpr, tpr, float(np.trapezoid(tpr, fpr))


def write_plots(results, y, mode, out_dir) -> list[Path]:
    """ROC curves, confusion matrices and a per-class bar chart as PNGs in ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []

    fig, ax = plt.subplots(figsize=(6, 5))
    for r in results:
        fpr, tpr, auc = roc_curve(r.scores, y)
        ax.plot(fpr, tpr, label=f"{r.name} (AUC {auc:.3f})", drawstyle="steps-post")
    ax.plot([0, 1], [0, 1], "k:", lw=0.8)
    ax.set(xlabel="false positive rate", ylabel="true positive rate", title="ROC on the test split")
    ax.legend(fontsize=7, loc="lower right")
    paths.append(out_dir / "roc.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    cols = min(3, len(results)) or 1
    rows = (len(results) + cols - 1) // cols or 1
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.0 * rows), squeeze=False)
    for ax in axes.ravel()[len(results):]:
        ax.axis("off")
    yb = np.asarray(y).astype(int)
    for ax, r in zip(axes.ravel(), results):
        cm = np.zeros((2, 2), dtype=int)
        np.add.at(cm, (yb, r.predictions.astype(int)), 1)
        ax.imshow(cm, cmap="Blues")
        for i in range(2):
            for j in range(2):
                ax.text(j, i, str(cm[i, j]), ha="center", va="center",
                        color="white" if cm[i, j] > cm.max() / 2 else "black")
        ax.set(xticks=[0, 1], yticks=[0, 1], xticklabels=["safe", "unsafe"],
               yticklabels=["safe", "unsafe"], xlabel="predicted", ylabel="true", title=r.name)
        ax.title.set_fontsize(8)
    paths.append(out_dir / "confusion_matrices.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(9, 4))
    keys = ("all", *CLASS_KEYS)
    width = 0.8 / max(1, len(results))
    for i, r in enumerate(results):
        vals = [np.nan if r.accuracy[k] is None else r.accuracy[k] for k in keys]
        ax.bar(np.arange(len(keys)) + (i - (len(results) - 1) / 2) * width, vals, width, label=r.name)
    ax.set_xticks(np.arange(len(keys)), ["All", *(CLASS_TITLES[k] for k in CLASS_KEYS)])
    ax.set(ylabel="accuracy [%]", ylim=(0, 105), title="Accuracy per class on the test split")
    ax.legend(fontsize=7, ncol=3, loc="lower left")
    paths.append(out_dir / "per_class_accuracy.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths


def evaluate(dataset_dir, specs=None, config_path=None, models_dir=None, split: str = "test"):
    """Load detectors, score them on ``split`` -> (results list, notes, (X, y, mode)).

    Lane-frame networks compute their features on the dataset's map (its manifest's
    ``params.map_name``), whatever map they were trained on."""
    map_name = (load_manifest(dataset_dir).get("params") or {}).get("map_name")
    detectors, notes = resolve_detectors(specs, dataset_dir, config_path, models_dir, map_name=map_name)
    if not detectors:
        raise ValueError("no models to evaluate")
    X, y, mode = load_split(dataset_dir, split)
    if len(X) == 0:
        raise ValueError(f"{dataset_dir}: the {split} split is empty")
    return evaluate_detectors(detectors, X, y, mode), notes, (X, y, mode)


def write_text(text: str, path) -> Path:
    """``text`` into ``path``, its directory made first; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def write_json(results, path) -> Path:
    return write_text(json.dumps(results_json(results), indent=2) + "\n", path)
