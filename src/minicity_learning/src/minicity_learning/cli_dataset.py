"""``minicity dataset BAGS... --out DIR``: bags -> resampled pose windows with labels and splits."""
from __future__ import annotations

import sys
from pathlib import Path

from minicity_learning.dataset import DEFAULT_CONFIG, DatasetParams, build_dataset, load_intersection_filter


def add_arguments(parser) -> None:
    parser.add_argument("bags", nargs="+", help="ROS 1 bag files (from rosbag record or minicity generate)")
    parser.add_argument("--out", required=True, help="output dataset directory")
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="dataset yaml (default: %(default)s)")
    parser.add_argument("--map", dest="map_name", default=None, help="map name for the intersection filter")
    parser.add_argument("--no-intersection-filter", action="store_true",
                        help="keep windows near intersections (recorded in the manifest params)")
    parser.add_argument("--seed", type=int, default=None, help="split seed (overrides the config)")
    parser.add_argument("--L", type=int, default=None, help="window length (overrides the config)")
    parser.add_argument("--stride", type=int, default=None, help="window stride (overrides the config)")
    parser.add_argument("--rate", dest="rate_hz", type=float, default=None, help="resampling rate, Hz")
    parser.add_argument("--force", action="store_true", help="rebuild even if the cache matches")
    parser.add_argument("--skip-bad", action="store_true",
                        help="build from the readable inputs and exit 0 even if some bags/runs were skipped "
                             "(default: any skipped input makes the exit status 1)")


def run(args) -> int:
    overrides = {"map_name": args.map_name, "seed": args.seed, "L": args.L, "stride": args.stride,
                 "rate_hz": args.rate_hz}
    if args.no_intersection_filter:
        overrides["intersection_filter"] = False
    try:
        params = DatasetParams.from_yaml(args.config, **overrides)
        near = (load_intersection_filter(params.map_name, params.intersection_margin_m)
                if params.intersection_filter else None)
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"minicity dataset: {exc}", file=sys.stderr)
        return 2
    missing = [b for b in args.bags if not Path(b).is_file()]
    if missing and not args.skip_bad:
        for b in missing:
            print(f"minicity dataset: {b}: no such file", file=sys.stderr)
        print("minicity dataset: nothing built (--skip-bad builds from the other inputs)", file=sys.stderr)
        return 2
    manifest = build_dataset(args.bags, args.out, params, near_intersection=near, force=args.force)
    for s in manifest["skipped"]:
        what = s["file"] + (f" {s['vehicle']}" if "vehicle" in s else "")
        print(f"minicity dataset: skipped {what}: {s['reason']}", file=sys.stderr)
    total = sum(sum(c.values()) for c in manifest["counts"].values())
    if total == 0:
        print(f"minicity dataset: no windows produced (see {args.out}/summary.md)", file=sys.stderr)
        return 1
    if manifest["skipped"] and not args.skip_bad:
        print(f"minicity dataset: {len(manifest['skipped'])} input(s) skipped (listed above and in "
              f"{args.out}/manifest.json); the dataset was built without them. Exit status 1; "
              f"--skip-bad accepts this", file=sys.stderr)
        return 1
    return 0
