"""``minicity evaluate``: the paper's accuracy table on a dataset's test (or ``--split``) split (+ json, markdown, plots)."""
from __future__ import annotations

import sys
from pathlib import Path


def add_arguments(parser):
    parser.add_argument("--data", required=True, help="dataset directory (manifest.json + train/val/test.npz)")
    parser.add_argument("--models", nargs="*", default=None,
                        help="checkpoints (.safetensors), fitted baselines (.json), shipped model names, "
                             "or baseline kinds (speed-threshold, fft-threshold, kalman: fitted on the val "
                             "split if no file). Default: every shipped model and every baseline")
    parser.add_argument("--models-dir", default=None, help="where shipped models are looked up "
                        "(default: intersection_manager/models/)")
    parser.add_argument("--config", default=None, help="train.yaml with the baselines' options")
    parser.add_argument("--json", default=None, help="write {\"methods\": {...}} here")
    parser.add_argument("--markdown", default=None, help="write the markdown table here")
    parser.add_argument("--plots", default=None, help="directory for ROC / confusion / per-class PNGs")
    parser.add_argument("--split", choices=("train", "val", "test"), default="test",
                        help="the split to score (default test; val to choose a method without the test data)")
    parser.add_argument("--save-baselines", default=None,
                        help="directory to write the baselines fitted on the val split (<kind>.json)")


def run(args) -> int:
    from minicity_learning import evaluation
    from minicity_learning.recorded_paths import recorded_path
    from intersection_manager.baselines import ThresholdBaseline

    try:
        results, notes, (X, y, mode) = evaluation.evaluate(args.data, args.models or None, args.config,
                                                           args.models_dir, split=args.split)
    except (FileNotFoundError, ValueError, RuntimeError) as exc:
        print(f"minicity evaluate: {exc}", file=sys.stderr)
        return 1
    table = evaluation.markdown_table(results, notes, f"FailureNet accuracy [%] on the {args.split} split of {recorded_path(args.data)}")
    print(table)
    if args.json:
        print(f"wrote {evaluation.write_json(results, args.json)}")
    if args.markdown:
        print(f"wrote {evaluation.write_text(table, args.markdown)}")
    if args.plots:
        for p in evaluation.write_plots(results, y, mode, args.plots):
            print(f"wrote {p}")
    if args.save_baselines:
        from minicity_learning.dataset_format import load_manifest, load_split
        from minicity_learning.training import load_train_config

        manifest = load_manifest(args.data)
        X_val, y_val, _ = load_split(args.data, "val")
        options = load_train_config(args.config).get("baselines") or {}
        for kind in ("speed-threshold", "fft-threshold", "kalman"):
            baseline = ThresholdBaseline(kind, manifest["L"], manifest["rate_hz"], options.get(kind) or {},
                                         meta={"fitted_on": manifest["sha256"], "split": "val"})
            baseline.fit(X_val, y_val)
            print(f"wrote {baseline.save(Path(args.save_baselines) / f'{kind}.json')}")
    return 0
