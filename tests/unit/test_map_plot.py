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


def test_city_plot_draws_signal_heads_and_give_way_signs(tmp_path):
    from matplotlib.patches import Circle, RegularPolygon

    city = load_map("city")
    fig = plot_map(city)
    ax = fig.axes[0]
    heads = [p for p in ax.patches if isinstance(p, Circle)]
    signs = [p for p in ax.patches if isinstance(p, RegularPolygon)]
    approaches = [a for it in city.intersections.values() if it.signalized for a in it.approaches]
    assert len(heads) == len(approaches) == 10
    assert len(signs) == sum(len(rb.entries) for rb in city.roundabouts.values()) == 4
    # each head sits beside its own stop line, on the kerb side, and is numbered with its phase
    for ap in approaches:
        mid = ap.stop_line.mean(axis=0)
        assert min(np.linalg.norm(np.asarray(h.center) - mid) for h in heads) < 0.6
    texts = {t.get_text() for t in ax.texts}
    assert {"1", "2", "3", "4"} <= texts
    labels = " ".join(t.get_text() for t in ax.texts)
    assert "I1 signal" in labels and "cycle 84 s" in labels and "roundabout" in labels
    out = tmp_path / "city.png"
    assert cli_plot.run(_args(["--map", "city", "--out", str(out)])) == 0
    assert out.stat().st_size > 50_000
