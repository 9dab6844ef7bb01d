"""``minicity drive-eval``: closed-loop SIL driving through the real nodes, scored from the recording.

Starts the SIL city, one car.launch per car (on missions), one intersection computer per
intersection (its light; detector ``--intersection MODEL``, default gru) and rosbag record on a
private ROS master (sim time). On a map with signalized intersections (the city, default) the bag
is scored by :func:`minicity_experiments.city_eval.score_bag` with the batch city's definitions
(passages per intersection and roundabout, collisions, deadlock/stuck, red/yellow violations, lane
keeping, destinations from each car's plan/destinations_reached; ``--json``, ``--markdown``). On the
figure-eight (``--map minicity``) it reports as before, per car, intersection passages and the
turns taken, lane keeping (|lateral offset| p50/p99 outside the intersection box), mean speed and
road departures, plus car-car collisions (the intersection computer only with ``--intersection``).

``--batch`` runs the headless batch city instead (:mod:`minicity_experiments.city_eval`: the nodes'
step functions in one process, every car on an endless seeded mission, one intersection computer
per intersection) and scores missions, passages through every intersection and roundabout,
collisions, deadlocks, red-light violations and lane keeping (``--json``, ``--markdown``).
"""
import json
import tempfile
from collections import Counter
from pathlib import Path

from failure_injection.modes import MODES
from minicity_learning.recorded_paths import recorded_path


def add_arguments(parser):
    parser.add_argument("--cars", type=int, default=1, help="number of cars (default 1)")
    parser.add_argument("--modes", default="nominal",
                        help="comma-separated mode per car (the last one repeats); default nominal")
    parser.add_argument("--minutes", type=float, default=5.0, help="sim minutes to drive (default 5)")
    parser.add_argument("--rtf", type=float, default=None, help="sim seconds per wall second (default 1; live only)")
    parser.add_argument("--camera-rate", type=float, default=None,
                        help="live only: Hz of each car's SIL camera (default 15, the camera_sim default)")
    parser.add_argument("--mocap-rate", type=float, default=None,
                        help="live only: Hz of each car's simulated mocap pose, a divisor of 100 (default 100, "
                             "mocap.yaml's rate_hz)")
    parser.add_argument("--sim-priority", type=int, default=None,
                        help="live only: nice of the simulator's scheduling group (-20..19, default 0); -10 keeps the "
                             "world from lagging the wall clock on a saturated machine (needs root)")
    parser.add_argument("--wall-clock", action="store_true",
                        help="live only: run every node on the wall clock, as the cars do on hardware (no /clock, "
                             "no lockstep; --rtf 1 only). Default: sim time, with the clock held for lagging cars")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--map", default="city", help="map name (default city; minicity: the figure-eight)")
    parser.add_argument("--no-camera", action="store_true",
                        help="skip camera rendering and lane detection (the planner uses the HD map only)")
    parser.add_argument("--intersection", default=None, metavar="MODEL",
                        help="the intersection computers' detector (reservations, warnings); on a map with lights "
                             "they always run, with the deployed model (failure_detector.yaml's) unless this is given; "
                             "on the figure-eight only with this")
    parser.add_argument("--out", default=None, help="directory for the bag and results (default: a temp dir)")
    parser.add_argument("--json", default=None, help="write the results as json here")
    parser.add_argument("--batch", action="store_true",
                        help="headless batch city (no ROS): cars on endless seeded missions, lights, roundabout, "
                             "one intersection computer per intersection; scored from the ground truth")
    parser.add_argument("--markdown", default=None,
                        help="--batch or a live city: write a markdown summary here")
    parser.add_argument("--deadlock-s", type=float, default=30.0,
                        help="--batch or a live city: no car moving and none held by a light for longer than this "
                             "is a deadlock (s, default 30)")
    parser.add_argument("--stuck-s", type=float, default=200.0,
                        help="--batch or a live city: a car standing still longer than this in one go is stuck "
                             "(s, default 200)")


def read_bag_topics(bag) -> set:
    from minicity_learning.bagio import read_bag
    return set(read_bag(bag, pose_topics=[]).topics)


def evaluate_bag(bag, city_map, names) -> dict:
    from minicity_learning.bagio import read_bag, read_messages
    from minicity_sim.trajectory_metrics import drive_metrics

    contents = read_bag(bag, pose_topics=[f"/{n}/ground_truth/pose" for n in names])
    cars = {}
    for n in names:
        stream = contents.streams.get(f"/{n}/ground_truth/pose")
        if stream is None or len(stream.t) < 2:
            raise ValueError(f"{bag}: no ground-truth poses of {n}")
        cars[n] = drive_metrics(city_map, stream.t, stream.poses)
        cars[n]["road_departures"] = 0
    collisions = []
    events = read_messages(bag, "/sim/collisions") if "/sim/collisions" in contents.topics else []
    for _, msg in events:
        if msg.kind == "road_departure" and msg.vehicle_a in cars:
            cars[msg.vehicle_a]["road_departures"] += 1
        elif msg.kind == "car_car":
            stamp = msg.header.stamp
            collisions.append({"t": stamp.sec + 1e-9 * stamp.nanosec, "cars": [msg.vehicle_a, msg.vehicle_b],
                               "x": msg.location.x, "y": msg.location.y})
    return {"cars": cars, "collisions": collisions}


def run_batch(args) -> int:
    """``--batch``: check every argument, run the batch city, print and write the summary."""
    import sys

    from minicity_experiments.city_eval import CityEvalConfig, markdown, run_city_eval

    live_only = [flag for flag, given in (("--rtf", args.rtf is not None), ("--no-camera", args.no_camera),
                                          ("--out", args.out is not None), ("--wall-clock", args.wall_clock),
                                          ("--camera-rate", args.camera_rate is not None),
                                          ("--mocap-rate", args.mocap_rate is not None),
                                          ("--sim-priority", args.sim_priority is not None)) if given]
    if live_only:
        raise SystemExit(f"minicity drive-eval: {', '.join(live_only)} only apply to the live SIL, not to --batch")
    _check_outputs(args)
    modes = tuple(m.strip() for m in args.modes.split(",") if m.strip())
    config = CityEvalConfig(map_name=args.map, cars=args.cars, minutes=args.minutes, seed=args.seed, modes=modes,
                            detector=args.intersection, deadlock_s=args.deadlock_s, stuck_s=args.stuck_s)
    try:
        config.check()
    except ValueError as exc:
        raise SystemExit(f"minicity drive-eval: {exc}") from None
    result = run_city_eval(config, progress=lambda line: print(line, file=sys.stderr, flush=True))
    text = markdown(result)
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    if args.markdown:
        Path(args.markdown).write_text(text)
    return 0 if result["passed"] else 1


def _check_outputs(args):
    for flag, path in (("--json", args.json), ("--markdown", args.markdown)):
        if path is not None and not Path(path).resolve().parent.is_dir():
            raise SystemExit(f"minicity drive-eval: {flag} {path}: directory {Path(path).parent} does not exist")


def _has_lights(map_name) -> bool:
    from minicity_common.map import load_map

    try:
        city_map = load_map(map_name)
    except (OSError, ValueError, KeyError) as exc:
        raise SystemExit(f"minicity drive-eval: --map {map_name!r}: {exc}") from None
    return any(it.control == "signal" for it in city_map.intersections.values())


def run_live_city(args) -> int:
    """A live SIL session on a map with lights, scored from its bag like the batch city."""
    import sys
    import time

    from minicity_experiments.city_eval import CityEvalConfig, markdown, score_bag
    from minicity_experiments.ros_session import run_sil_session

    _check_outputs(args)
    modes = tuple(m.strip() for m in args.modes.split(",") if m.strip())
    from intersection_manager.intersection_step import load_detector_params

    model = args.intersection or load_detector_params().model
    config = CityEvalConfig(map_name=args.map, cars=args.cars, minutes=args.minutes, seed=args.seed, modes=modes,
                            detector=model, deadlock_s=args.deadlock_s, stuck_s=args.stuck_s, live=True,
                            rtf=1.0 if args.rtf is None else args.rtf, camera=not args.no_camera,
                            wall_clock=args.wall_clock, camera_rate=15.0 if args.camera_rate is None else args.camera_rate,
                            mocap_rate=100.0 if args.mocap_rate is None else args.mocap_rate,
                            sim_priority=0 if args.sim_priority is None else args.sim_priority)
    try:
        city_map = config.check()
    except ValueError as exc:
        raise SystemExit(f"minicity drive-eval: {exc}") from None
    cars = [(f"car{i + 1}", m) for i, m in enumerate(config.car_modes())]
    out = Path(args.out or tempfile.mkdtemp(prefix="minicity-drive-"))
    started = time.perf_counter()
    next_line = [started + 60.0]

    def progress(_session):
        if time.perf_counter() >= next_line[0]:
            next_line[0] += 60.0
            print(f"wall {time.perf_counter() - started:6.0f} s", file=sys.stderr, flush=True)

    errors = []
    bags = run_sil_session(cars, config.minutes * 60.0, out / "drive", rtf=config.rtf, seed=config.seed,
                           map_name=config.map_name, camera=config.camera, intersection={"model": model},
                           progress=progress, callback_errors=errors, sim_time=not config.wall_clock,
                           camera_rate=config.camera_rate, mocap_rate=config.mocap_rate,
                           sim_cpu_priority=config.sim_priority)
    wall_s = time.perf_counter() - started
    result = score_bag(bags, city_map, cars, config, run_wall_s=wall_s)
    result["callback_errors"] = errors
    if errors:
        print(f"minicity drive-eval: {len(errors)} node callbacks raised during the session: {errors[:3]}",
              file=sys.stderr)
    result["bags"] = [recorded_path(b) for b in bags]
    text = markdown(result)
    print(text)
    print(f"bag: {', '.join(map(str, bags))}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    if args.markdown:
        Path(args.markdown).write_text(text)
    return 0 if result["passed"] else 1


def run(args) -> int:
    if args.batch:
        return run_batch(args)
    if _has_lights(args.map):
        return run_live_city(args)
    if args.markdown is not None:
        raise SystemExit("minicity drive-eval: --markdown needs --batch or a map with lights")
    from minicity_experiments.ros_session import run_sil_session
    from minicity_common.map import load_map

    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    bad = [m for m in modes if m not in MODES]
    if bad or not modes:
        raise SystemExit(f"minicity drive-eval: unknown mode(s) {bad}; expected {', '.join(MODES)}")
    modes = (modes + [modes[-1]] * args.cars)[:args.cars]
    cars = [(f"car{i + 1}", m) for i, m in enumerate(modes)]
    out = Path(args.out or tempfile.mkdtemp(prefix="minicity-drive-"))
    intersection = None
    if args.intersection:
        intersection = {"model": args.intersection, "vehicles": "[" + ",".join(n for n, _ in cars) + "]"}
    rtf = 1.0 if args.rtf is None else args.rtf
    if args.wall_clock and rtf != 1.0:
        raise SystemExit(f"minicity drive-eval: --wall-clock runs at --rtf 1, got --rtf {rtf:g}")
    bags = run_sil_session(cars, args.minutes * 60.0, out / "drive", rtf=rtf, seed=args.seed,
                           map_name=args.map, camera=not args.no_camera, intersection=intersection,
                           sim_time=not args.wall_clock, mocap_rate=100.0 if args.mocap_rate is None else args.mocap_rate)
    result = evaluate_bag(bags[0], load_map(args.map), [n for n, _ in cars])
    result.update(bag=recorded_path(bags[0]), minutes=args.minutes, modes=dict(cars), intersection=args.intersection)
    if args.intersection:
        from minicity_learning.bagio import read_messages
        recorded = read_bag_topics(bags[0])
        releases = [m for iid in load_map(args.map).intersections if f"/intersection/{iid}/release" in recorded
                    for m in read_messages(bags[0], f"/intersection/{iid}/release")]
        result["reservations_released"] = len(releases)
    for name, m in result["cars"].items():
        print(f"{name} ({dict(cars)[name]}): {m['passages']} passages {dict(Counter(m['turns']))}, "
              f"|d| p50 {100 * m['lateral_offset_p50_m']:.1f} cm p99 {100 * m['lateral_offset_p99_m']:.1f} cm, "
              f"mean speed {m['mean_speed']:.3f} m/s, road departures {m['road_departures']}")
    print(f"car-car collisions: {len(result['collisions'])}; bag: {bags[0]}")
    if args.intersection:
        print(f"reservations released after crossing: {result['reservations_released']}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0
