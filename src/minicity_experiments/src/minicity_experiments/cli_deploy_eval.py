"""``minicity deploy-eval``: the paper's deployment table, measured in closed-loop SIL.

For each failure mode one session runs through the real ROS nodes (SIL + a nominal car1 + car2
with the mode + the intersection manager) on sim time; every method's detector runs online side by
side (the first method also sends the warnings). The recorded estimates are scored at 1 Hz
against the ground truth, with the intersection exclusion (see minicity_experiments.deploy_eval).
"""
import json
import tempfile
from pathlib import Path

from failure_injection.modes import FAILURE_MODES
from minicity_learning.recorded_paths import recorded_path

DEFAULT_METHODS = ("lstm", "cfc", "gru", "mlp", "speed-threshold", "fft-threshold", "kalman")


def add_arguments(parser):
    parser.add_argument("--models", nargs="+", default=list(DEFAULT_METHODS),
                        help="shipped model names or checkpoint files; the first one sends the warnings "
                             f"(default: {' '.join(DEFAULT_METHODS)})")
    parser.add_argument("--modes", default=",".join(FAILURE_MODES), help="failure modes of car2, one session each")
    parser.add_argument("--minutes", type=float, default=3.0, help="sim minutes per session (paper: 3)")
    parser.add_argument("--rtf", type=float, default=1.0, help="sim seconds per wall second (default 1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--map", default="minicity")
    parser.add_argument("--out", default=None, help="directory for bags, plots and tables (default: temp dir)")
    parser.add_argument("--json", default=None)
    parser.add_argument("--markdown", default=None)
    parser.add_argument("--plots", default=None, help="directory for one timeline PNG per session")


def _label(spec: str) -> str:
    return Path(spec).stem.replace(".", "_").replace("-", "_")


def run(args) -> int:
    from intersection_manager.checkpoint import load_detector
    from minicity_experiments.deploy_eval import deployment_accuracy, deployment_table, plot_timeline, score_session
    from minicity_experiments.ros_session import run_sil_session
    from minicity_common.map import load_map

    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    bad = [m for m in modes if m not in FAILURE_MODES]
    if bad:
        raise SystemExit(f"minicity deploy-eval: {bad} are not failure modes ({', '.join(FAILURE_MODES)})")
    detectors = {}
    for spec in args.models:
        try:
            detectors[_label(spec)] = load_detector(spec)
        except (OSError, ValueError) as exc:
            raise SystemExit(f"minicity deploy-eval: cannot load model {spec!r}: {exc}")
    labels = list(detectors)
    city = load_map(args.map)
    # the first model runs in the intersection computers; scored: the first intersection's estimates
    topics = {labels[0]: f"/intersection/{next(iter(city.intersections))}/failure_estimates"}
    topics.update({lab: f"/intersection/{lab}/failure_estimates" for lab in labels[1:]})
    out = Path(args.out or tempfile.mkdtemp(prefix="minicity-deploy-"))
    sessions = []
    for k, mode in enumerate(modes):
        print(f"[deploy-eval] session {k + 1}/{len(modes)}: car1 nominal, car2 {mode}, "
              f"{args.minutes:g} sim min, methods {', '.join(labels)}", flush=True)
        bags = run_sil_session([("car1", "nominal"), ("car2", mode)], args.minutes * 60.0, out / f"deploy_{mode}",
                               rtf=args.rtf, seed=args.seed + k, map_name=args.map,
                               intersection={"model": args.models[0], "vehicles": "[car1,car2]"},
                               extra_detectors=[(lab, spec) for lab, spec in zip(labels[1:], args.models[1:])])
        sessions.append(score_session(bags[0], city, topics))
    results = {}
    for lab in labels:
        det = detectors[lab]
        results[det.name] = {"params": int(det.n_params), "accuracy": deployment_accuracy(sessions, lab)}
    table = deployment_table(results, f"Deployed accuracy [%] in closed-loop SIL ({args.minutes:g} min per mode, "
                                      "scored at 1 Hz, intersection excluded)")
    print(table)
    if args.json:
        Path(args.json).write_text(json.dumps({"methods": results, "sessions": [recorded_path(s.bag) for s in sessions]}, indent=2))
    if args.markdown:
        Path(args.markdown).write_text(table)
    if args.plots:
        plots = Path(args.plots)
        plots.mkdir(parents=True, exist_ok=True)
        for s, mode in zip(sessions, modes):
            print("wrote", plot_timeline(s, labels[0], plots / f"timeline_{mode}.png",
                                         f"{detectors[labels[0]].name}: car1 nominal, car2 {mode}"))
    return 0
