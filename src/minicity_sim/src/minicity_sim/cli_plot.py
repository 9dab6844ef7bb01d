"""``minicity plot-map``: draw the HD map (optionally with trajectories from .npy/.csv files) as a PNG."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def add_arguments(parser):
    parser.add_argument("--map", default="city",
                        help="map name (config/maps/<name>.yaml) or path to a map yaml (default: city; the figure-eight: minicity)")
    parser.add_argument("--out", required=True, help="output PNG path")
    parser.add_argument("--title", default=None, help="plot title (default: the map name)")
    parser.add_argument("--trajectory", action="append", default=[], metavar="LABEL=FILE",
                        help="overlay an [N,2+] x,y trajectory from a .npy or .csv file (repeatable)")
    parser.add_argument("--no-lanes", action="store_true", help="hide lane centre lines")


def _load_xy(path: Path) -> np.ndarray:
    if path.suffix == ".npy":
        arr = np.load(path)
    else:
        arr = np.loadtxt(path, delimiter=",", ndmin=2)
    if arr.ndim != 2 or arr.shape[1] < 2:
        raise ValueError(f"{path}: expected an [N,2+] array of x, y, got shape {arr.shape}")
    return arr[:, :2]


def run(args) -> int:
    from minicity_common.map import load_map
    from minicity_sim.plotting import plot_map

    try:
        city_map = load_map(args.map)
        trajectories = {}
        for item in args.trajectory:
            label, sep, file = item.partition("=")
            if not sep:
                raise ValueError(f"--trajectory {item!r}: expected LABEL=FILE")
            trajectories.setdefault(label, []).append(_load_xy(Path(file)))
    except (FileNotFoundError, ValueError) as exc:
        print(f"minicity plot-map: {exc}", file=sys.stderr)
        return 2
    plot_map(city_map, trajectories, args.out, title=args.title, show_lanes=not args.no_lanes)
    print(f"wrote {args.out}")
    return 0
