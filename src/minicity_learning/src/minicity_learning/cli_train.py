"""``minicity train``: train a FailureNet network, an MLP baseline or a streaming FailureNet
(``stream-*``: continuous tracks, calibrated alarm) on a dataset directory."""
from __future__ import annotations

import sys

from intersection_manager.models import MODEL_KINDS
from intersection_manager.streaming import STREAM_KINDS


def add_arguments(parser):
    parser.add_argument("--model", required=True, choices=MODEL_KINDS + STREAM_KINDS, help="model type to train")
    parser.add_argument("--data", required=True, help="dataset directory (manifest.json + train/val/test.npz)")
    parser.add_argument("--out", required=True, help="output directory for <model>.safetensors, "
                        "<model>.train.yaml (resolved config) and <model>.history.json")
    parser.add_argument("--config", default=None, help="training config yaml (default: minicity_learning's "
                        "config/train.yaml, config/stream_train.yaml for stream-* models)")
    parser.add_argument("--seed", type=int, default=None, help="override the config's seed")
    parser.add_argument("--epochs", type=int, default=None, help="override the config's maximum epochs")
    parser.add_argument("--restarts", type=int, default=None,
                        help="override the config's restarts (seeds tried; the best on the val split is kept)")
    parser.add_argument("--calibration-data", default=None,
                        help="streaming models (stream-*, residual-cusum): dataset whose val split calibrates the alarm (default: --data's val split)")
    parser.add_argument("--no-progress", action="store_true", help="no tqdm progress bar")


def _run_stream(args) -> int:
    from minicity_learning.stream_training import load_stream_config, train_stream_model

    if args.restarts is not None:
        print("minicity train: --restarts does not apply to streaming models", file=sys.stderr)
        return 2
    try:
        params = load_stream_config(args.config, seed=args.seed, epochs=args.epochs,
                                    progress=False if args.no_progress else None)
        path = train_stream_model(args.model, args.data, args.out, params, args.calibration_data)
    except (FileNotFoundError, ValueError) as exc:
        print(f"minicity train: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {path}")
    return 0


def run(args) -> int:
    from minicity_learning.training import resolve_config, train_model

    if args.model in STREAM_KINDS:
        return _run_stream(args)
    if args.calibration_data is not None:
        print("minicity train: --calibration-data applies to streaming models (stream-*, residual-cusum) only", file=sys.stderr)
        return 2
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
