"""Top-down map plot and the ``minicity plot-map`` subcommand."""
import argparse

import numpy as np
import pytest

from minicity_sim import cli_plot
from minicity_common.map import load_map
from minicity_sim.plotting import plot_map


def test_plot_map_with_trajectories(tmp_path):
    city = load_map("minicity_small")
    out = tmp_path / "plot.png"
    lane = city.lanes["south_to_east"]
    plot_map(city, {"nominal": [lane.centerline], "speeding": [lane.centerline + 0.05]}, out,
             title="t")
    assert out.stat().st_size > 10_000 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="label 'bad'"):
        plot_map(city, {"bad": [np.zeros(5)]}, tmp_path / "x.png")


def _args(argv):
    parser = argparse.ArgumentParser()
    cli_plot.add_arguments(parser)
    return parser.parse_args(argv)


def test_cli_plot_map(tmp_path, capsys):
    traj = tmp_path / "t.csv"
    np.savetxt(traj, [[1.2, -0.18], [2.0, -0.18]], delimiter=",")
    out = tmp_path / "m.png"
    assert cli_plot.run(_args(["--out", str(out), "--trajectory", f"car1={traj}"])) == 0
    assert out.is_file()
    assert cli_plot.run(_args(["--map", "nosuchmap", "--out", str(out)])) == 2
    assert "nosuchmap.yaml" in capsys.readouterr().err
