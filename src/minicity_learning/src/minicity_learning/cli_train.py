"""``minicity train``: train a FailureNet network or an MLP baseline on a dataset directory."""
from __future__ import annotations

import sys

from intersection_manager.models import MODEL_KINDS


def add_arguments(parser):
    parser.add_argument("--model", required=True, choices=MODEL_KINDS, help="model type to train")
    parser.add_argument("--data", required=True, help="dataset directory (manifest.json + train/val/test.npz)")
    parser.add_argument("--out", required=True, help="output directory for <model>.safetensors, "
                        "<model>.train.yaml (resolved config) and <model>.history.json")
    parser.add_argument("--config", default=None, help="training config yaml (default: intersection_manager/config/train.yaml)")
    parser.add_argument("--seed", type=int, default=None, help="override the config's seed")
    parser.add_argument("--epochs", type=int, default=None, help="override the config's maximum epochs")
    parser.add_argument("--restarts", type=int, default=None,
                        help="override the config's restarts (seeds tried; the best on the val split is kept)")
    parser.add_argument("--no-progress", action="store_true", help="no tqdm progress bar")


def run(args) -> int:
    from minicity_learning.training import resolve_config, train_model

    overrides = {"seed": args.seed, "epochs": args.epochs, "restarts": args.restarts}
    if args.no_progress:
        overrides["progress"] = False
    try:
        config = resolve_config(args.model, args.config, overrides)
        path = train_model(args.model, args.data, args.out, config)
    except (FileNotFoundError, ValueError) as exc:
        print(f"minicity train: {exc}", file=sys.stderr)
        return 1
    from intersection_manager.checkpoint import read_checkpoint_metadata

    t = read_checkpoint_metadata(path)["training"]
    print(f"wrote {path} (best epoch {t['best_epoch']}, val accuracy {100 * t['val_accuracy']:.2f}%, "
          f"train accuracy {100 * t['train_accuracy']:.2f}%, {t['seconds']:.1f} s)")
    return 0
