"""``minicity stream-eval``: delay against false alarms of streaming and windowed detectors on a
dataset split's continuous tracks (minicity_learning.stream_eval) and, with
``--closed-loop-car-hours``, each streaming model's false alarms in the closed-loop batch city
(minicity_experiments.benchmark_city)."""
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
    parser.add_argument("--bags", default=None,
                        help="the split's bags with their generate_manifest.json: the entries figure counts runs of "
                             "severity >= --min-severity only")
    parser.add_argument("--min-severity", type=float, default=0.2, help="with --bags (default 0.2)")
    parser.add_argument("--closed-loop-car-hours", type=float, default=0.0,
                        help="also run each streaming model in the nominal batch city (warnings on, every "
                             "intersection computer) for this many car-hours and count its false alarms (0: no)")
    parser.add_argument("--closed-loop-cars", type=int, default=4, help="cars per closed-loop session (default 4)")
    parser.add_argument("--closed-loop-minutes", type=float, default=30.0, help="minutes per closed-loop session (default 30)")
    parser.add_argument("--handover-sessions", type=int, default=0,
                        help="also run this many batch-city sessions (--closed-loop-cars cars, half failing, "
                             "--closed-loop-minutes each) with and without the hand-over between intersection "
                             "computers, for the first streaming model (0: no)")
    parser.add_argument("--workers", type=int, default=1, help="processes for the closed-loop sessions")
    parser.add_argument("--offline-handover", action="store_true",
                        help="score the tracks as a city that hands a car's state over sees them (each watched "
                             "stretch continues the previous one within failure_detector.yaml's handover_max_age_s)")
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
    if not (math.isfinite(args.closed_loop_car_hours) and args.closed_loop_car_hours >= 0):
        print(f"minicity stream-eval: --closed-loop-car-hours must be >= 0, got {args.closed_loop_car_hours}",
              file=sys.stderr)
        return 2
    if args.handover_sessions < 0:
        print(f"minicity stream-eval: --handover-sessions must be >= 0, got {args.handover_sessions}", file=sys.stderr)
        return 2
    if args.bootstrap < 0:
        print(f"minicity stream-eval: --bootstrap must be >= 0, got {args.bootstrap}", file=sys.stderr)
        return 2
    try:
        age = None
        if args.offline_handover:
            from intersection_manager.intersection_step import load_detector_params

            age = load_detector_params().handover_max_age_s
        report = evaluate_streams(args.data, args.models, args.split, args.fa_per_hour, args.bootstrap,
                                  args.models_dir, args.seed, args.watch_radius, args.bags, args.min_severity, age)
    except (FileNotFoundError, ValueError) as exc:
        print(f"minicity stream-eval: {exc}", file=sys.stderr)
        return 2
    if args.closed_loop_car_hours:
        from intersection_manager.checkpoint import load_detector
        from minicity_experiments.benchmark_city import closed_loop_false_flags

        for spec, m in zip(args.models, report["methods"]):
            det = load_detector(spec, models_dir=args.models_dir, map_name="city")
            if not getattr(det, "streaming", False):
                continue
            try:
                m["closed_loop"] = closed_loop_false_flags(det, args.closed_loop_cars, args.closed_loop_minutes,
                                                           args.seed, "city", args.closed_loop_car_hours, args.workers)
            except ValueError as exc:
                print(f"minicity stream-eval: {exc}", file=sys.stderr)
                return 2
    if args.handover_sessions:
        from intersection_manager.checkpoint import load_detector
        from intersection_manager.intersection_step import load_detector_params
        from minicity_experiments.benchmark_city import handover_effect

        first = next((spec for spec in args.models
                      if getattr(load_detector(spec, models_dir=args.models_dir), "streaming", False)), None)
        if first is None:
            print("minicity stream-eval: --handover-sessions needs a streaming model in --models", file=sys.stderr)
            return 2
        age = load_detector_params().handover_max_age_s or 30.0
        report["handover"] = {"model": first, **handover_effect(
            load_detector(first, models_dir=args.models_dir, map_name="city"), args.closed_loop_cars,
            args.closed_loop_minutes, args.seed, args.handover_sessions, age, args.workers)}
    print(markdown(report))
    if args.out:
        for path in write_report(report, args.out):
            print(f"wrote {path}")
    return 0
