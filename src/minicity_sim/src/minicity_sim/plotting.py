"""Top-down matplotlib plots of the HD map with trajectories overlaid (one colour per label).

Signalized intersections show a signal head at each stop line with the number of its phase in the
fixed-time plan, and a label with the control mode and the plan's timing; roundabouts show their
circulation and a yield triangle at each entry.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from minicity_common.map import PAVED_LANE_KINDS

ROAD_COLOUR = "#4a4a4a"
MARKING_COLOURS = {"white": "#f4f4f4", "yellow": "#f2c200", "stop": "#ffffff"}
PHASE_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")
HEAD_RADIUS_M = 0.2                        # radius of the signal head symbol
LABEL_HALF_SIZE_M = (2.4, 0.9)             # half width, half height of a 4-line plan label at 8 pt


def _figure(city_map, ax=None, show_lanes=True, show_zones=True):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    if ax is None:
        lo, hi = _extent(city_map)
        side = float(np.clip(max(hi - lo) / 2.0, 9.0, 14.0))     # inches: ~0.5 in per map metre
        fig, ax = plt.subplots(figsize=(side, side), dpi=120)
    else:
        fig = ax.figure
    ax.set_facecolor("#7fa36b")             # grass
    # paved area: every road, ring, entry and exit lane as a strip, every intersection box
    for lane in city_map.lanes.values():
        if lane.kind not in PAVED_LANE_KINDS:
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
        for rb in city_map.roundabouts.values():
            for e in rb.entries:
                ax.add_patch(Polygon(e.entrance_zone, closed=True, fc="#3d7dd8", alpha=0.25,
                                     ec="#3d7dd8", lw=0.8, zorder=2))
    # markings, drawn with their real width in data units
    pts_per_m = _points_per_metre(fig, ax, city_map)
    for m in city_map.markings:
        ax.plot(m.points[:, 0], m.points[:, 1], color=MARKING_COLOURS[m.kind],
                lw=max(m.width_m * pts_per_m, 0.6), ls=(0, (4, 4)) if m.dashed else "-",
                solid_capstyle="butt", zorder=3)
    if show_lanes:
        for lane in city_map.lanes.values():
            c = "#9ad0ff" if lane.kind in PAVED_LANE_KINDS else "#d7a8ff"
            ax.plot(lane.centerline[:, 0], lane.centerline[:, 1], color=c, lw=0.6, ls=":",
                    zorder=3)
            mid = len(lane.s) // 2
            if lane.kind in ("road", "ring") and lane.length > 0.5:
                x, y = lane.centerline[mid]
                h = lane.headings[mid]
                ax.annotate("", xy=(x + 0.15 * np.cos(h), y + 0.15 * np.sin(h)), xytext=(x, y),
                            arrowprops=dict(arrowstyle="->", color=c, lw=1.0), zorder=3)
    _draw_signals(ax, city_map)
    _draw_roundabouts(ax, city_map)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (world)")
    ax.set_ylabel("y [m] (world)")
    return fig, ax


def _label(ax, xy, text):
    ax.annotate(text, xy=xy, ha="center", va="center", fontsize=8, zorder=8,
                bbox=dict(boxstyle="round,pad=0.3", fc="white", ec="#333333", lw=0.6, alpha=0.9))


def _plan_text(it) -> str:
    plan = it.signal_plan
    mode = "signal" if it.control == "signal" else f"{it.control} (plan on standby)"
    lines = [f"{it.id} {mode}", f"cycle {plan.cycle_s:g} s, offset {plan.offset_s:g} s"]
    timings = {(p.green_s, p.yellow_s, p.all_red_s) for p in plan.phases}
    if len(timings) == 1:
        lines.append(" ".join(f"P{k + 1} {'+'.join(p.approaches)}" for k, p in enumerate(plan.phases)))
        lines.append("green / yellow / all-red %g / %g / %g s" % timings.pop())
    else:
        lines += [f"P{k + 1} {'+'.join(p.approaches)}: {p.green_s:g} / {p.yellow_s:g} / {p.all_red_s:g} s"
                  for k, p in enumerate(plan.phases)]
    return "\n".join(lines)


def _draw_signals(ax, city_map):
    """A signal head per approach (numbered by its phase) beside the stop line, on the kerb side."""
    from matplotlib.patches import Circle

    taken = []
    for it in city_map.intersections.values():
        plan = it.signal_plan
        if plan is None:
            _label(ax, it.center, f"{it.id}\n{it.control}")
            continue
        phase_of = {arm: k for k, ph in enumerate(plan.phases) for arm in ph.approaches}
        for ap in it.approaches:
            lane = city_map.lanes[ap.lane_id]
            h = float(lane.headings[-1])
            right = np.array([math.sin(h), -math.cos(h)])
            back = -np.array([math.cos(h), math.sin(h)])
            pos = lane.centerline[-1] + right * (lane.width / 2 + city_map.lane_width / 2 + HEAD_RADIUS_M) \
                + back * HEAD_RADIUS_M
            k = phase_of[ap.arm]
            colour = PHASE_COLOURS[k % len(PHASE_COLOURS)]
            ax.add_patch(Circle(pos, HEAD_RADIUS_M, fc="#111111", ec=colour, lw=2.0, zorder=7))
            ax.text(pos[0], pos[1], str(k + 1), color="white", fontsize=7, fontweight="bold",
                    ha="center", va="center", zorder=8)
        taken.append(_free_spot(city_map, it.center, taken))
        _label(ax, taken[-1], _plan_text(it))


def _free_spot(city_map, center, taken=()):
    """Centre for a label box (LABEL_HALF_SIZE_M) near ``center``, as far as the search allows
    from every lane and from the label boxes already placed, inside the axes."""
    lanes = np.vstack([lane.centerline for lane in city_map.lanes.values()])
    lo, hi = _extent(city_map)
    half = np.array(LABEL_HALF_SIZE_M)
    center = np.asarray(center, float)
    best, best_score = center, -math.inf
    for dx in np.arange(-4.0, 4.01, 0.5):
        for dy in np.arange(-4.0, 4.01, 0.5):
            xy = center + (dx, dy)
            if np.any(xy - half < lo) or np.any(xy + half > hi):
                continue
            gap = np.maximum(np.abs(lanes - xy) - half, 0.0)
            clearance = float(np.min(np.hypot(gap[:, 0], gap[:, 1])))
            for other in taken:
                g = np.maximum(np.abs(xy - other) - 2 * half, 0.0)
                clearance = min(clearance, float(np.hypot(*g)))
            score = min(clearance, 0.6) - 0.05 * math.hypot(dx, dy)   # clear enough, then close
            if score > best_score:
                best, best_score = xy, score
    return best


def _symbol_legend(city_map) -> list:
    from matplotlib.lines import Line2D

    out = []
    if any(it.signal_plan is not None for it in city_map.intersections.values()):
        out.append(Line2D([], [], ls="none", marker="o", ms=9, mfc="#111111", mec=PHASE_COLOURS[0], mew=2,
                          label="signal head (number = its phase)"))
    if city_map.roundabouts:
        out.append(Line2D([], [], ls="none", marker="v", ms=9, mfc="white", mec="#d62728", mew=2,
                          label="give way (roundabout entry)"))
    return out


def _draw_roundabouts(ax, city_map):
    from matplotlib.patches import RegularPolygon

    for rb in city_map.roundabouts.values():
        for entry in rb.entries:
            lane = city_map.lanes[entry.lane_id]
            h = float(lane.headings[-1])
            right = np.array([math.sin(h), -math.cos(h)])
            pos = lane.centerline[-1] + right * (lane.width + HEAD_RADIUS_M) \
                - HEAD_RADIUS_M * np.array([math.cos(h), math.sin(h)])
            # give-way sign: a triangle pointing against the direction of travel
            ax.add_patch(RegularPolygon(pos, 3, radius=HEAD_RADIUS_M * 1.2, orientation=h + math.pi / 2,
                                        fc="white", ec="#d62728", lw=2.0, zorder=7))
        _label(ax, rb.center, f"{rb.id}\nroundabout\n(entries yield)")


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
    handles = _symbol_legend(city_map)
    if trajectories or handles:
        ax.legend(handles=ax.get_legend_handles_labels()[0] + handles, loc="upper right", fontsize=8,
                  framealpha=0.9)
    ax.set_title(title or f"MiniCity map {city_map.name!r}")
    if out_png is not None:
        Path(out_png).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out_png, bbox_inches="tight")
        plt.close(fig)
    return fig
