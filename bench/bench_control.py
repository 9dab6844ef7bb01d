"""Control loop rate: planner + controller steps per second (one car), and batch steps for 16 cars."""
import time

import numpy as np


def _rate(fn, min_time=1.0):
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < min_time:
        fn(n)
        n += 1
    return n / (time.perf_counter() - t0)


def bench() -> list:
    from minicity_experiments.driver import FleetDriver
    from minicity_sim.world import World

    rows = []
    world = World("minicity", n_cars=1, rng=np.random.default_rng(0), dt=0.01)
    drv = FleetDriver(world, "nominal", seed=0).drivers[0]
    pose = world.poses[0]
    x, y, yaw = pose
    def tick(n):
        t = n * 0.05
        drv.car.on_pose(t, x + 0.0125 * n * np.cos(yaw), y + 0.0125 * n * np.sin(yaw), yaw)   # the mocap pose
        drv.car.on_perceived(t, np.zeros((0, 3)))
        return drv.step(t, drv.simulated_detection((x + 0.0125 * n * np.cos(yaw), y + 0.0125 * n * np.sin(yaw), yaw)))
    rate = _rate(tick)
    rows.append({"benchmark": "control", "metric": "planner+controller steps/s, 1 car (map lane lines)",
                 "value": round(rate, 1), "unit": "steps/s", "target": ">= 200"})

    world16 = World("minicity", n_cars=16, rng=np.random.default_rng(0), dt=0.01)
    fleet = FleetDriver(world16, "nominal", seed=0)
    world16.add_driver(fleet, period_s=0.05)
    world16.step(20)                          # the cars have mocap poses and perception reports
    rate16 = _rate(lambda n: fleet(world16))
    rows.append({"benchmark": "control", "metric": "batch driver ticks/s, 16 cars (perception + plan + control)",
                 "value": round(rate16, 1), "unit": "ticks/s", "target": ">= 20"})
    sim = _rate(lambda n: world16.step(5))
    rows.append({"benchmark": "control", "metric": "SIL 16 cars, 20 Hz driver + 100 Hz world: sim s per wall s",
                 "value": round(sim * 0.05, 2), "unit": "x realtime", "target": ">= 1"})
    return rows


if __name__ == "__main__":
    for r in bench():
        print(r)
