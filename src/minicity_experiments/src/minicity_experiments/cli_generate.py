"""``minicity generate``: headless batch SIL data generation into ROS 1 bags (see minicity_experiments.generate)."""
import os
import sys

from failure_injection.modes import MODES


def add_arguments(parser):
    parser.add_argument("--hours", type=float, default=3.0, help="car-hours of driving to generate (default 3)")
    parser.add_argument("--modes", default=",".join(MODES),
                        help=f"comma-separated modes/profiles, runs balanced over them (default {','.join(MODES)})")
    parser.add_argument("--cars", type=int, default=1, help="cars per run (default 1, as the paper trains)")
    parser.add_argument("--seed", type=int, default=0, help="root seed; run i is seeded from (seed, i)")
    parser.add_argument("--out", required=True, help="output directory for the bags and generate_manifest.json")
    parser.add_argument("--workers", type=int, default=None, help=f"processes (default os.cpu_count() = {os.cpu_count()})")
    parser.add_argument("--run-minutes", type=float, default=None, help="simulated minutes per run/bag (default from generate.yaml: 5)")
    parser.add_argument("--camera", action="store_true",
                        help="camera in the loop: render + real lane detector per car per frame (slow)")
    parser.add_argument("--compression", choices=("none", "lz4", "bz2"), default=None, help="bag compression (default none)")
    parser.add_argument("--handover", choices=("respawn", "end", "none"), default=None,
                        help="off-road / stuck car: put back on the lane, end the run, or only record (default respawn)")
    parser.add_argument("--scenario", choices=("free", "city_traffic"), default=None,
                        help="free: one mode per car per run, no intersection computers; city_traffic: the batch "
                             "city with lights, missions and failures that start mid-run (default from generate.yaml: free)")
    parser.add_argument("--map", dest="map_name", default=None,
                        help="HD map name or yaml path (default from generate.yaml: minicity, the figure-eight)")
    parser.add_argument("--severity", type=float, nargs=2, metavar=("LOW", "HIGH"), default=None,
                        help="severity range [0, 1] of the failing profiles (default each profile's own range)")
    parser.add_argument("--config", default=None, help="generate yaml (default the package's config/generate.yaml)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    from minicity_experiments.generate import DEFAULT_CONFIG, MANIFEST_NAME, GenerateParams, generate

    try:
        params = GenerateParams.from_yaml(args.config or DEFAULT_CONFIG, run_minutes=args.run_minutes,
                                          compression=args.compression, handover=args.handover,
                                          scenario=args.scenario, severity=args.severity, map_name=args.map_name)
        modes = [m.strip() for m in args.modes.split(",") if m.strip()]
        manifest = generate(args.out, args.hours, modes, args.cars, args.seed, args.workers, params,
                            camera=args.camera, progress=not args.no_progress)
    except (ValueError, FileNotFoundError) as exc:
        print(f"minicity generate: {exc}", file=sys.stderr)
        return 2
    m = manifest
    print(f"generate: {m['runs_ok']}/{m['runs_total']} runs, {m['car_hours']:.3f} car-hours in {m['wall_s']:.1f} s "
          f"wall = x{m['x_real_time']} real time ({m['workers']} worker(s); x{m['x_real_time_per_core']} per busy core) "
          f"-> {args.out}/{MANIFEST_NAME}")
    for mode, s in m["per_mode"].items():
        print(f"  {mode:10s} runs {s['runs']:3d}  hours {s['hours']:.3f}  handovers {s['handovers']}  "
              f"road departures {s['road_departures']}  collisions {s['collisions']}")
    if m["runs_failed"]:
        for r in m["runs"]:
            if r["status"] != "ok":
                print(f"  FAILED run {r['index']} {r['bag']}: {r['error']}", file=sys.stderr)
        return 1
    return 0
