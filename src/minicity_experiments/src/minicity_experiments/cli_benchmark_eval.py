"""``minicity benchmark-eval``: the detection benchmark's metrics (issue 16) on a dataset split.

Per method: accuracy per class, on the unseen variant and below the training severity, overall,
ROC AUC (each with a 95 % bootstrap CI over runs), detection delay at the deployed threshold,
false flags per nominal car-hour, detection rate against severity (see
:mod:`minicity_learning.benchmark`); optionally false flags in the closed-loop nominal city.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path


def add_arguments(parser):
    parser.add_argument("--data", required=True, help="dataset directory (`minicity dataset` of the benchmark bags)")
    parser.add_argument("--bags", required=True, help="directory with the dataset's bags (label timelines, "
                        "profiles) and their generate_manifest.json (severities)")
    parser.add_argument("--split", default="test", choices=("test", "val", "train", "all"),
                        help="windows to score (default test; `all`: every split, for a data set no model "
                             "was trained on)")
    parser.add_argument("--models", nargs="*", default=None,
                        help="as `minicity evaluate --models`; default every shipped model and baseline")
    parser.add_argument("--models-dir", default=None, help="where shipped models are looked up")
    parser.add_argument("--config", default=None, help="train.yaml with the baselines' options")
    parser.add_argument("--map", dest="map_name", default=None,
                        help="map of the lane-frame features (default: the dataset's map_name)")
    parser.add_argument("--threshold", type=float, default=None,
                        help="deployed threshold on predict_proba (default failure_detector.yaml `threshold`)")
    parser.add_argument("--train-severity", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                        help="training severity range for the below-range column (default: each "
                             "profile's own yaml range, the shipped models' training data)")
    parser.add_argument("--unseen", nargs="+", default=["steering_bias"],
                        help="profiles never seen in training, reported in their own column (default steering_bias)")
    parser.add_argument("--severity-bins", type=int, default=5, help="bins over [0, 1] for detection vs severity")
    parser.add_argument("--bootstrap", type=int, default=1000, help="bootstrap resamples of the runs (0: no CIs)")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed (and the closed-loop city's)")
    parser.add_argument("--json", default=None, help="write every metric here")
    parser.add_argument("--markdown", default=None, help="write the table here")
    parser.add_argument("--plots", default=None, help="directory for detection_vs_severity.png, roc.png, ...")
    parser.add_argument("--closed-loop-minutes", type=float, default=0.0,
                        help="also run each method online in a nominal batch city for this long (0: off)")
    parser.add_argument("--closed-loop-cars", type=int, default=4, help="nominal cars of the closed-loop city")
    parser.add_argument("--closed-loop-car-hours", type=float, default=None,
                        help="nominal car-hours per method in closed loop: sessions of --closed-loop-minutes with "
                             "--closed-loop-cars (seeds --seed, --seed + 1, ...) until this exposure (default: one "
                             "session)")
    parser.add_argument("--workers", type=int, default=None,
                        help="processes for the closed-loop sessions (default: one per core)")
    parser.add_argument("--compare", default=None, metavar="REPORT.json",
                        help="another run's --json report (e.g. results/benchmark/benchmark.json): say which "
                             "figures fall inside its 95 %% intervals")


def _check_outputs(args):
    for name in ("json", "markdown"):
        p = getattr(args, name)
        if p and Path(p).is_dir():
            raise ValueError(f"--{name} {p}: is a directory, expected a file")
    if args.plots and Path(args.plots).exists() and not Path(args.plots).is_dir():
        raise ValueError(f"--plots {args.plots}: exists and is not a directory")
    if args.closed_loop_minutes < 0:
        raise ValueError(f"--closed-loop-minutes: must be >= 0 (0: off), got {args.closed_loop_minutes}")
    if args.closed_loop_minutes > 0 and args.closed_loop_cars < 1:
        raise ValueError(f"--closed-loop-cars: must be >= 1, got {args.closed_loop_cars}")
    if args.closed_loop_car_hours is not None:
        if not args.closed_loop_car_hours > 0:
            raise ValueError(f"--closed-loop-car-hours: must be > 0, got {args.closed_loop_car_hours}")
        if not args.closed_loop_minutes > 0:
            raise ValueError("--closed-loop-car-hours: needs --closed-loop-minutes > 0 (the length of a session)")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers: must be >= 1, got {args.workers}")


def _load_reference(path):
    """The --compare report, checked before any work (None without --compare)."""
    if not path:
        return None
    try:
        reference = json.loads(Path(path).read_text())
        reference["methods"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"--compare {path}: not a benchmark-eval --json report ({exc})") from None
    return reference


def run(args) -> int:
    from minicity_learning import benchmark, evaluation
    from minicity_learning.recorded_paths import recorded_path

    try:
        _check_outputs(args)
        reference = _load_reference(args.compare)
        threshold = args.threshold
        if threshold is None:
            from intersection_manager.intersection_step import load_detector_params

            threshold = load_detector_params().threshold
        cfg = benchmark.BenchmarkConfig(tuple(args.unseen), tuple(args.train_severity) if args.train_severity else None,
                                        args.severity_bins, args.bootstrap, args.seed)
        cfg.validate()
        report, results, arrays, detectors = benchmark.run_benchmark(
            args.data, args.bags, args.models or None, split=args.split, models_dir=args.models_dir,
            config_path=args.config, map_name=args.map_name, threshold=threshold, cfg=cfg)
    except (FileNotFoundError, ValueError, RuntimeError) as exc:
        print(f"minicity benchmark-eval: {exc}", file=sys.stderr)
        return 1
    report["data"], report["bags"] = recorded_path(args.data), recorded_path(args.bags)
    if args.closed_loop_minutes > 0:
        from minicity_experiments.benchmark_city import closed_loop_false_flags

        import os

        dets = {d.name: d for d in detectors}
        workers = args.workers or os.cpu_count() or 1
        for name, m in report["methods"].items():
            print(f"[benchmark] closed loop: {name}, {args.closed_loop_cars} nominal cars, "
                  f"{args.closed_loop_minutes:g} min sessions"
                  + (f" up to {args.closed_loop_car_hours:g} car-h on {workers} workers"
                     if args.closed_loop_car_hours else ""), flush=True)
            m["closed_loop"] = cl = closed_loop_false_flags(
                dets[name], args.closed_loop_cars, args.closed_loop_minutes, args.seed, report["map_name"] or "city",
                car_hours=args.closed_loop_car_hours, workers=workers)
            print(f"[benchmark] closed loop: {name}: {cl['episodes']} false-flag episodes in {cl['car_hours']:g} "
                  f"car-h = {cl['per_car_hour']:.2f}/car-h [95 % {cl['per_car_hour_95ci'][0]:.2f}, "
                  f"{cl['per_car_hour_95ci'][1]:.2f}] ({cl['wall_s']:.0f} s)", flush=True)
    notes = list(report["notes"]) + [
        f"{report['runs']} runs, {report['windows']['all']} windows ({args.split} split); 95 % CIs: bootstrap "
        f"over runs ({cfg.bootstrap} resamples, seed {cfg.seed})",
        "windows per column: " + ", ".join(f"{benchmark.TITLES[k]} {v}" for k, v in report["windows"].items()),
        f"unseen variant: {', '.join(cfg.unseen_profiles)} (in no class column); below train severity: seen "
        f"profiles' failing windows of runs below " + (
            f"{cfg.train_severity[0]:g}" if cfg.train_severity else "their profile's yaml severity range")
        + " (also in their class column)",
        f"decision: predict_proba >= {report['threshold']:g} (a baseline's is score >= its fitted threshold); "
        "delay: first flagged window's t_end - onset; the dataset has no window spanning a label change or near "
        "an intersection, so the earliest possible delay is (L - 1) / rate_hz; online delay: the same on every "
        "window of the raw stream from the onset on, as the online detector sees them (spanning the onset, near "
        "the boxes; its hold rules near a box and for standing cars not applied)",
        "false flags: nominal -> flagged transitions on nominal windows per hour of nominal windows "
        "(windows x stride / rate_hz)",
    ]
    if any("closed_loop" in m for m in report["methods"].values()):
        notes.append("closed loop (nominal batch city, warnings on; false-flag episodes / nominal car-hours = rate "
                     "[exact Poisson 95 %]): " + ", ".join(
                         f"{n} {c['episodes']}/{c['car_hours']:g} = {c['per_car_hour']:.2f}/car-h "
                         f"[{c['per_car_hour_95ci'][0]:.2f}, {c['per_car_hour_95ci'][1]:.2f}]"
                         for n, c in ((n, m["closed_loop"]) for n, m in report["methods"].items())))
    if reference is not None:
        report["comparison"] = benchmark.compare_reports(report, reference)
        report["comparison"]["reference"] = recorded_path(args.compare)
        notes += benchmark.comparison_text(report["comparison"], recorded_path(args.compare))
    table = benchmark.markdown_table(report["methods"], f"Detection benchmark on {recorded_path(args.data)} "
                                     f"({args.split}); accuracy [%] [95 % CI]", notes)
    print(table)
    if args.json:
        text = json.dumps(report, indent=1) + "\n"
        print(f"wrote {evaluation.write_text(text, args.json)}")
    if args.markdown:
        print(f"wrote {evaluation.write_text(table, args.markdown)}")
    if args.plots:
        print(f"wrote {benchmark.plot_detection_vs_severity(report['methods'], Path(args.plots) / 'detection_vs_severity.png')}")
        for p in evaluation.write_plots(results, arrays["y"], arrays["mode"], args.plots):
            print(f"wrote {p}")
    return 0
