"""The all-way stop carries the batch city without an intersection computer: 4 and 8 nominal cars
spread over the figure-eight (as the sim node spawns them), each with its own motion capture,
obstacle sensor and lane observation, no reservation manager. No collision, never two cars in the
box, and every car keeps crossing (issue 14, hole 7: before, four such cars collided in the box).
"""
import numpy as np
import pytest

from minicity_common.map import load_map
from minicity_experiments.batch_city import BatchCity


def run_city(n_cars, seed, duration_s):
    city = load_map("minicity")
    spawns = city.spawn_poses(n_cars, np.random.default_rng(seed))   # what nodes/sim does with ~seed
    batch = BatchCity([(f"car{i + 1}", "nominal") for i in range(n_cars)], detector=None, seed=seed,
                      warnings=False, reservations=False, scenario=spawns, city_map=city)
    return batch.run(duration_s, stop_when=None)


def check(result, min_crossings, max_wait_s):
    collisions = [e for e in result.events if e["kind"] == "collision"]
    assert collisions == []
    assert [e for e in result.events if e["kind"] == "road_departure"] == []
    # one car in the box at a time (a footprint corner inside it counts)
    assert int(result.in_box.sum(axis=1).max()) == 1
    crossings = {name: sum(1 for _, exit_t in p if exit_t is not None) for name, p in result.passages.items()}
    assert min(crossings.values()) >= min_crossings, crossings
    # no deadlock: no car stands near its stop line for long (standing = slower than 2 cm/s)
    near_line = np.isfinite(result.stop_line_margin)
    standing = near_line & (result.speeds < 0.02)
    dt = float(np.median(np.diff(result.t)))
    longest = {}
    for i, name in enumerate(result.names):
        run = best = 0
        for s in standing[:, i]:
            run = run + 1 if s else 0
            best = max(best, run)
        longest[name] = best * dt
    assert max(longest.values()) < max_wait_s, longest
    return crossings, longest


@pytest.mark.parametrize("seed", [1])
def test_four_nominal_cars_all_way_stop(seed):
    check(run_city(4, seed, 150.0), min_crossings=2, max_wait_s=45.0)


@pytest.mark.parametrize("seed", [2])
def test_eight_nominal_cars_all_way_stop(seed):
    check(run_city(8, seed, 120.0), min_crossings=1, max_wait_s=60.0)
