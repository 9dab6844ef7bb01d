"""``minicity stream-eval``: delay against false alarms of streaming and windowed detectors on a
dataset split's continuous tracks (minicity_learning.stream_eval)."""
from __future__ import annotations

import sys


def add_arguments(parser):
    parser.add_argument("--data", required=True, help="dataset directory with tracks (made by `minicity dataset`)")
    parser.add_argument("--split", default="test", choices=("train", "val", "test"), help="split to score (default test)")
    parser.add_argument("--models", nargs="+", required=True,
                        help="model files or shipped names: stream-* checkpoints, windowed networks, baselines")
    parser.add_argument("--models-dir", default=None, help="where shipped names are looked up (default: the package's models/)")
    parser.add_argument("--fa-per-hour", type=float, default=1.0,
                        help="false alarms per nominal car-hour of the headline delay (default 1)")
    parser.add_argument("--bootstrap", type=int, default=1000, help="run-bootstrap resamples of the accuracy CI (0: none)")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    parser.add_argument("--watch-radius", type=float, default=None,
                        help="m; score the stretches within this distance of each box, as the intersection computers "
                             "watch them (default: failure_detector.yaml's watch_radius_m; 0: whole tracks)")
    parser.add_argument("--out", default=None, help="directory for stream_eval.{json,md} and the curve plot")


def run(args) -> int:
    import math

    from minicity_learning.stream_eval import evaluate_streams, markdown, write_report

    if not (math.isfinite(args.fa_per_hour) and args.fa_per_hour > 0):
        print(f"minicity stream-eval: --fa-per-hour must be > 0, got {args.fa_per_hour}", file=sys.stderr)
        return 2
    if args.watch_radius is not None and not (math.isfinite(args.watch_radius) and args.watch_radius >= 0):
        print(f"minicity stream-eval: --watch-radius must be >= 0 m, got {args.watch_radius}", file=sys.stderr)
        return 2
    if args.bootstrap < 0:
        print(f"minicity stream-eval: --bootstrap must be >= 0, got {args.bootstrap}", file=sys.stderr)
        return 2
    try:
        report = evaluate_streams(args.data, args.models, args.split, args.fa_per_hour, args.bootstrap,
                                  args.models_dir, args.seed, args.watch_radius)
    except (FileNotFoundError, ValueError) as exc:
        print(f"minicity stream-eval: {exc}", file=sys.stderr)
        return 2
    print(markdown(report))
    if args.out:
        for path in write_report(report, args.out):
            print(f"wrote {path}")
    return 0
