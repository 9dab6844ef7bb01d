"""Top-down matplotlib plots of the HD map with trajectories overlaid (one colour per label)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

ROAD_COLOUR = "#4a4a4a"
MARKING_COLOURS = {"white": "#f4f4f4", "yellow": "#f2c200", "stop": "#ffffff"}


def _figure(city_map, ax=None, show_lanes=True, show_zones=True):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    if ax is None:
        fig, ax = plt.subplots(figsize=(9, 9), dpi=120)
    else:
        fig = ax.figure
    ax.set_facecolor("#7fa36b")             # grass
    # paved area: every road lane as a strip, every intersection box
    for lane in city_map.lanes.values():
        if lane.kind != "road":
            continue
        n = np.column_stack([-np.sin(lane.headings), np.cos(lane.headings)]) * lane.width / 2
        strip = np.vstack([lane.centerline - n, (lane.centerline + n)[::-1]])
        ax.add_patch(Polygon(strip, closed=True, fc=ROAD_COLOUR, ec=ROAD_COLOUR, lw=0.5, zorder=1))
    for it in city_map.intersections.values():
        ax.add_patch(Polygon(it.box, closed=True, fc=ROAD_COLOUR, ec="none", zorder=1))
    if show_zones:
        for it in city_map.intersections.values():
            ax.add_patch(Polygon(it.box, closed=True, fc="none", ec="#ff8c00", lw=1.0, ls="--",
                                 zorder=4, label=None))
            for a in it.approaches:
                ax.add_patch(Polygon(a.entrance_zone, closed=True, fc="#3d7dd8", alpha=0.25,
                                     ec="#3d7dd8", lw=0.8, zorder=2))
    # markings, drawn with their real width in data units
    pts_per_m = _points_per_metre(fig, ax, city_map)
    for m in city_map.markings:
        ax.plot(m.points[:, 0], m.points[:, 1], color=MARKING_COLOURS[m.kind],
                lw=max(m.width_m * pts_per_m, 0.6), ls=(0, (4, 4)) if m.dashed else "-",
                solid_capstyle="butt", zorder=3)
    if show_lanes:
        for lane in city_map.lanes.values():
            c = "#9ad0ff" if lane.kind == "road" else "#d7a8ff"
            ax.plot(lane.centerline[:, 0], lane.centerline[:, 1], color=c, lw=0.6, ls=":",
                    zorder=3)
            mid = len(lane.s) // 2
            if lane.kind == "road":
                x, y = lane.centerline[mid]
                h = lane.headings[mid]
                ax.annotate("", xy=(x + 0.15 * np.cos(h), y + 0.15 * np.sin(h)), xytext=(x, y),
                            arrowprops=dict(arrowstyle="->", color=c, lw=1.0), zorder=3)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (world)")
    ax.set_ylabel("y [m] (world)")
    return fig, ax


def _extent(city_map, margin=0.5):
    pts = np.vstack([m.points for m in city_map.markings])
    return pts.min(axis=0) - margin, pts.max(axis=0) + margin


def _points_per_metre(fig, ax, city_map):
    lo, hi = _extent(city_map)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    span = max(hi - lo)
    width_in = fig.get_size_inches()[0] * ax.get_position().width
    return width_in * 72.0 / span


def plot_map(city_map, trajectories: dict | None = None, out_png=None, title=None,
             show_lanes=True, show_zones=True, ax=None):
    """Draw the map top-down with trajectories {label: [xy [N,2], ...]} in one colour per label.

    Writes ``out_png`` if given and returns the matplotlib figure.
    """
    import matplotlib.pyplot as plt

    fig, ax = _figure(city_map, ax, show_lanes, show_zones)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (label, trajs) in enumerate((trajectories or {}).items()):
        c = colours[k % len(colours)]
        if isinstance(trajs, np.ndarray):
            trajs = [trajs]
        for j, xy in enumerate(trajs):
            xy = np.asarray(xy, float)
            if xy.ndim != 2 or xy.shape[1] < 2 or len(xy) == 0:
                raise ValueError(f"trajectory {j} of label {label!r}: expected an [N,2] array, "
                                 f"got shape {xy.shape}")
            ax.plot(xy[:, 0], xy[:, 1], color=c, lw=1.2, alpha=0.85, zorder=5,
                    label=str(label) if j == 0 else None)
            ax.plot(xy[0, 0], xy[0, 1], "o", color=c, ms=3, zorder=6)
    if trajectories:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
    ax.set_title(title or f"MiniCity map {city_map.name!r}")
    if out_png is not None:
        Path(out_png).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out_png, bbox_inches="tight")
        plt.close(fig)
    return fig
