"""``minicity``: the command-line front door of the MiniCity FailureNet stack's offline tools.

Each subcommand lives in the package that owns its logic; a subcommand module defines
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported only when their
subcommand runs, so ``minicity --help`` stays fast.
"""
import argparse
import importlib
import sys

SUBCOMMANDS = {
    # name: (module, one-line help)
    "plot-map": ("minicity_sim.cli_plot", "draw the HD map (and trajectories from bags) as a PNG"),
    "detect-lanes": ("minicity_autonomy.cli_detect_lanes", "detect lane lines in images or videos"),
    "drive-eval": ("minicity_experiments.cli_drive_eval", "closed-loop SIL driving: laps, turns, lane keeping, collisions"),
    "plot-modes": ("minicity_experiments.cli_plot_modes", "simulate and plot one trajectory per failure mode"),
    "generate": ("minicity_experiments.cli_generate", "batch SIL data generation into ROS 1 bags"),
    "reindex": ("minicity_learning.cli_reindex", "recover .bag.active files of a crashed rosbag record"),
    "dataset": ("minicity_learning.cli_dataset", "bags -> resampled pose windows with labels and splits"),
    "train": ("minicity_learning.cli_train", "train a FailureNet model or an MLP baseline"),
    "evaluate": ("minicity_learning.cli_evaluate", "the paper's accuracy table on a dataset's test split"),
    "stream-eval": ("minicity_experiments.cli_stream_eval",
                    "delay against false alarms of streaming and windowed detectors on a split's tracks"),
    "benchmark-eval": ("minicity_experiments.cli_benchmark_eval",
                       "detection benchmark: per-class accuracy with run-bootstrap CIs, AUC, delay, false flags"),
    "deploy-eval": ("minicity_experiments.cli_deploy_eval", "closed-loop SIL deployment table"),
    "safety-eval": ("minicity_experiments.cli_safety_eval", "collisions with warnings off vs on"),
    "calibrate": ("minicity_experiments.cli_calibrate", "a real car's steering/speed calibration from mocap bags, camera intrinsics"),
}


def build_parser(names=None):
    parser = argparse.ArgumentParser(prog="minicity", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if names is not None and name in names:
            importlib.import_module(module).add_arguments(p)
    return parser


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    wanted = [a for a in argv if a in SUBCOMMANDS][:1]
    for name in wanted:
        try:
            importlib.import_module(SUBCOMMANDS[name][0])
        except ModuleNotFoundError as exc:
            print(f"minicity {name}: not available in this build ({exc})", file=sys.stderr)
            return 2
    args = build_parser(wanted).parse_args(argv)
    if not args.command:
        build_parser().print_help()
        return 0
    return int(importlib.import_module(SUBCOMMANDS[args.command][0]).run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
