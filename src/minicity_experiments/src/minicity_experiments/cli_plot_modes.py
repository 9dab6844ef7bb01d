"""``minicity plot-modes --out PNG``: simulate one car per failure mode headless and plot the trajectories.

Each mode drives alone on the map (as the paper's training runs) from the same start, with
parameters drawn from its profile; the poses are the simulated mocap ground truth of the rear
axle. Like the paper's trajectory figure: one colour per mode on the HD map.
"""
import numpy as np

from failure_injection.modes import MODES


def add_arguments(parser):
    parser.add_argument("--out", required=True, help="output PNG path")
    parser.add_argument("--map", default="minicity", help="map name or yaml path (default minicity)")
    parser.add_argument("--duration", type=float, default=90.0, help="simulated seconds per mode (default 90)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the parameter draws and routes (default 0)")
    parser.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES, help="modes to plot (default all)")


def simulate_mode(city_map, mode: str, duration: float, seed: int) -> np.ndarray:
    """[N,2] rear-axle positions of one car driving ``duration`` s in ``mode``."""
    from minicity_experiments.batch_sil import BatchSil, SessionSeeds

    session = BatchSil(city_map, [("car1", mode)], SessionSeeds(*np.random.SeedSequence(seed).spawn(4)),
                       intersections=False, lanes=None, spawn=None)
    xy = []
    for k in range(int(duration / 0.01)):
        session.step()
        if k % 10 == 9:
            xy.append(session.world.poses[0, :2].copy())
    return np.array(xy)


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from minicity_common.map import load_map
    from minicity_sim.plotting import plot_map

    if args.duration <= 0:
        print("minicity plot-modes: --duration must be > 0 s")
        return 2
    import matplotlib.pyplot as plt

    city_map = load_map(args.map)
    trajectories = {mode: simulate_mode(city_map, mode, args.duration, args.seed) for mode in args.modes}
    n = len(trajectories) + 1
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 5 * rows), squeeze=False)
    panels = [("all modes", trajectories)] + [(m, {m: xy}) for m, xy in trajectories.items()]
    for ax, (title, trajs) in zip(axes.flat, panels):
        plot_map(city_map, trajs, title=title, ax=ax, show_zones=False)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_axis_off()
    fig.suptitle(f"one car per failure mode, {args.duration:g} s each (seed {args.seed})")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    plt.close(fig)
    print(f"wrote {args.out}")
    return 0
