"""``minicity deploy-eval``: the paper's deployment table, measured in closed-loop SIL.

For each failure mode one session runs through the real ROS nodes (SIL + a nominal car1 + car2
with the mode + ``--cars`` - 2 more nominal cars + one intersection computer per intersection of
the map) on sim time; every method's detector runs online side by side (the first method runs in
the intersection computers and sends the warnings). The recorded estimates are scored at 1 Hz
against the ground truth, with the intersection exclusion (see minicity_experiments.deploy_eval).

On a map with one intersection (the figure-eight) the extra detectors watch it as its computer
does. With several, the first method is scored on every intersection computer's estimates
(``/intersection/<id>/failure_estimates``, merged per car and second by the largest probability:
a car is scored by the computers watching it), and each extra method runs one detector watching
every car everywhere (``watch_radius_m`` 0, at the first intersection: one node per method instead
of one per method and intersection, which two cores cannot carry); every method is scored only
where some computer watches the car (within failure_detector.yaml's ``watch_radius_m`` of a box).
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
    parser.add_argument("--map", default="city", help="map name or yaml path (default city; the paper's "
                        "two-car figure-eight sessions: minicity)")
    parser.add_argument("--cars", type=int, default=None,
                        help="cars per session: car1 nominal, car2 in the mode, the rest nominal "
                             "(default 4 on the city, 2 on the figure-eight minicity)")
    parser.add_argument("--out", default=None, help="directory for bags, plots and tables (default: temp dir)")
    parser.add_argument("--json", default=None)
    parser.add_argument("--markdown", default=None)
    parser.add_argument("--plots", default=None, help="directory for one timeline PNG per session")


def _label(spec: str) -> str:
    return Path(spec).stem.replace(".", "_").replace("-", "_")


def run(args) -> int:
    from intersection_manager.checkpoint import load_detector
    from intersection_manager.intersection_step import load_detector_params
    from minicity_experiments.deploy_eval import deployment_accuracy, deployment_table, plot_timeline, score_session
    from minicity_experiments.ros_session import run_sil_session
    from minicity_common.map import load_map

    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    bad = [m for m in modes if m not in FAILURE_MODES]
    if bad:
        raise SystemExit(f"minicity deploy-eval: {bad} are not failure modes ({', '.join(FAILURE_MODES)})")
    if args.cars is None:
        args.cars = 2 if args.map == "minicity" else 4
    if args.cars < 2:
        raise SystemExit(f"minicity deploy-eval: --cars must be >= 2 (car1 nominal, car2 failing), got {args.cars}")
    try:
        city = load_map(args.map)
    except (OSError, ValueError) as exc:
        raise SystemExit(f"minicity deploy-eval: --map {args.map!r}: {exc}")
    detectors = {}
    for spec in args.models:
        try:
            detectors[_label(spec)] = load_detector(spec)
        except (OSError, ValueError) as exc:
            raise SystemExit(f"minicity deploy-eval: cannot load model {spec!r}: {exc}")
    labels = list(detectors)
    several = len(city.intersections) > 1
    # the first model runs in the intersection computers (all of them scored, merged per car and second)
    topics = {labels[0]: [f"/intersection/{iid}/failure_estimates" for iid in city.intersections]}
    topics.update({lab: f"/intersection/{lab}/failure_estimates" for lab in labels[1:]})
    extra_params = {"watch_radius_m": 0} if several else {}
    watch_radius = load_detector_params().watch_radius_m if several else None
    names = [f"car{k + 1}" for k in range(args.cars)]
    out = Path(args.out or tempfile.mkdtemp(prefix="minicity-deploy-"))
    sessions = []
    for k, mode in enumerate(modes):
        cars = [(nm, mode if nm == "car2" else "nominal") for nm in names]
        print(f"[deploy-eval] session {k + 1}/{len(modes)}: {args.cars} cars on {args.map} (car2 {mode}, the others "
              f"nominal), {args.minutes:g} sim min, methods {', '.join(labels)}", flush=True)
        bags = run_sil_session(cars, args.minutes * 60.0, out / f"deploy_{mode}",
                               rtf=args.rtf, seed=args.seed + k, map_name=args.map,
                               intersection={"model": args.models[0], "vehicles": "[" + ",".join(names) + "]"},
                               extra_detectors=[(lab, spec, extra_params)
                                                for lab, spec in zip(labels[1:], args.models[1:])])
        sessions.append(score_session(bags[0], city, topics, watch_radius_m=watch_radius))
    results = {}
    for lab in labels:
        det = detectors[lab]
        results[det.name] = {"params": int(det.n_params), "accuracy": deployment_accuracy(sessions, lab)}
    where = "" if args.map == "minicity" and args.cars == 2 else f"map {args.map}, {args.cars} cars, "
    table = deployment_table(results, f"Deployed accuracy [%] in closed-loop SIL ({where}{args.minutes:g} min per mode, "
                                      "scored at 1 Hz, intersection excluded)")
    print(table)
    if args.json:
        Path(args.json).write_text(json.dumps({"methods": results, "sessions": [recorded_path(s.bag) for s in sessions],
                                               "map": args.map, "cars": args.cars, "minutes": args.minutes,
                                               "rtf": args.rtf, "collisions": {m: s.collisions for m, s in
                                                                               zip(modes, sessions)}}, indent=2))
    if args.markdown:
        Path(args.markdown).write_text(table)
    if args.plots:
        plots = Path(args.plots)
        plots.mkdir(parents=True, exist_ok=True)
        for s, mode in zip(sessions, modes):
            print("wrote", plot_timeline(s, labels[0], plots / f"timeline_{mode}.png",
                                         f"{detectors[labels[0]].name}: car2 {mode}, the others nominal"))
    return 0
