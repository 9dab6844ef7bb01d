"""Batch SIL speed: simulated seconds per wall second for 1 and 16 cars (no camera, one process).

The driver is a fixed command per car (the autonomy library's cost is benchmarked by its owner);
contact checks (collisions, road departure) and, in the "+ mocap" rows, 100 Hz mocap sampling run
as they would in batch data generation.
"""
import time

import numpy as np

from minicity_common.map import load_map
from minicity_sim.mocap import Mocap, MocapParams
from minicity_sim.world import World

SIM_SECONDS = 60.0


def _speed(city, n_cars, with_mocap):
    world = World(city, n_cars, rng=np.random.default_rng(0))
    world.set_commands(np.full(n_cars, 0.1), np.full(n_cars, 0.3))
    mocap = Mocap(MocapParams(), n_cars, np.random.default_rng(1)) if with_mocap else None
    steps = int(round(SIM_SECONDS / world.dt))
    start = time.perf_counter()
    for _ in range(steps):
        world.step()
        if mocap is not None:
            mocap.poll(world.t, world.poses)
    return SIM_SECONDS / (time.perf_counter() - start)


def bench():
    city = load_map("minicity")
    rows = []
    for n in (1, 16):
        rows.append({"benchmark": "sim_batch", "metric": f"sim s per wall s, {n} car(s)",
                     "value": round(_speed(city, n, False), 1), "unit": "x real time",
                     "target": ">= 200" if n == 1 else ""})
        rows.append({"benchmark": "sim_batch", "metric": f"sim s per wall s, {n} car(s) + mocap",
                     "value": round(_speed(city, n, True), 1), "unit": "x real time", "target": ""})
    rng = np.random.default_rng(2)
    pts = rng.uniform(-4.5, 4.5, (200, 2))
    start = time.perf_counter()
    for x, y in pts:
        city.nearest_lane(x, y, heading=0.0)
    rows.append({"benchmark": "sim_map", "metric": "nearest_lane queries per s",
                 "value": round(len(pts) / (time.perf_counter() - start)), "unit": "1/s",
                 "target": ""})
    many = rng.uniform(-4.5, 4.5, (100000, 2))
    start = time.perf_counter()
    city.on_road_many(many)
    rows.append({"benchmark": "sim_map", "metric": "on_road_many points per s",
                 "value": round(len(many) / (time.perf_counter() - start)), "unit": "1/s",
                 "target": ""})
    return rows


if __name__ == "__main__":
    for row in bench():
        print(row)
