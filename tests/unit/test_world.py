"""World: stepping N cars on the map, drivers, collision and road-departure events."""
import math

import numpy as np
import pytest

from minicity_common.map import load_map
from minicity_sim.vehicle import VehicleParams
from minicity_sim.world import World


@pytest.fixture(scope="module")
def city():
    return load_map("minicity")


def test_spawn_names_and_initial_state(city):
    world = World(city, 16, rng=np.random.default_rng(0))
    assert world.names[:2] == ["car1", "car2"] and len(world.names) == 16
    assert world.state.shape == (16, 5) and world.poses.shape == (16, 3)
    assert not world.colliding and not world.off_road.any()
    assert city.on_road_many(world.poses[:, :2]).all()


def test_straight_drive_matches_the_model(city):
    world = World(city, 1, rng=np.random.default_rng(0))
    world.place(0, 1.2, -0.18, 0.0, speed=0.3)
    world.set_commands([0.0], [0.3])
    events = world.run(4.0)
    assert events == []
    x, y, yaw = world.poses[0]
    assert world.t == pytest.approx(4.0)
    assert (x, y, yaw) == pytest.approx((1.2 + 0.3 * 4.0, -0.18, 0.0), abs=1e-9)


def test_nan_command_rejected_car_keeps_safe_state(city):
    world = World(city, 2, rng=np.random.default_rng(0))
    world.set_commands([0.0, 0.0], [0.3, 0.3])
    ok = world.set_commands([math.nan, 0.0], [0.3, 0.3])
    assert ok.tolist() == [False, True]
    assert world.set_command(1, 0.0, math.inf) is False
    world.run(1.0)
    assert np.isfinite(world.state).all()
    assert world.state[:, 3] == pytest.approx([0.3, 0.3], abs=0.02)


def test_driver_hook_runs_at_its_period(city):
    world = World(city, 3, rng=np.random.default_rng(0))
    calls = []

    def driver(w):
        calls.append(w.t)
        return np.full(w.n, 0.05), np.full(w.n, 0.2)

    world.add_driver(driver, period_s=0.05)
    world.run(1.0)
    assert len(calls) == 20
    assert np.allclose(np.diff(calls), 0.05)
    assert world.fleet.cmd_speed.tolist() == [0.2] * 3


def test_head_on_collision_event(city):
    world = World(city, 2, rng=np.random.default_rng(0), freeze_on_collision=True)
    world.place(0, 1.5, -0.18, 0.0, speed=0.5)               # same lane, facing each other
    world.place(1, 3.0, -0.18, math.pi, speed=0.5)
    world.set_commands([0.0, 0.0], [0.5, 0.5])
    events = world.run(3.0)
    coll = [e for e in events if e.kind == "collision"]
    assert len(coll) == 1 and coll[0].cars == (0, 1) and coll[0].names(world) == ("car1", "car2")
    # noses meet when the rear axles are 2 * 0.415 m apart: gap 1.5 - 0.83 closes at 1 m/s after
    # the 0.15 s delay -> ~0.67 s (+ one 0.05 s check period)
    assert 0.6 <= coll[0].t <= 0.8
    assert world.state[:, 3] == pytest.approx([0.0, 0.0])
    assert world.frozen.all()


def test_road_departure_event(city):
    world = World(city, 1, rng=np.random.default_rng(0))
    world.place(0, 1.5, 0.10, -math.pi / 2, speed=0.3)      # across the road, heading south
    world.set_commands([0.0], [0.3])
    events = world.run(2.0)
    assert [e.kind for e in events] == ["road_departure"]
    assert world.off_road[0]
    # the nose starts at y = 0.10 - 0.415 = -0.315 and passes the edge (-0.36) plus the 5 cm
    # margin after 0.095 m at 0.3 m/s = 0.32 s; checks run every 0.05 s
    assert events[0].t == pytest.approx(0.35, abs=1e-9)


def test_world_accepts_map_name_and_custom_params():
    world = World("minicity_small", 2, VehicleParams(max_speed=1.0), rng=np.random.default_rng(1))
    assert world.map.name == "minicity_small" and world.params.max_speed == 1.0
    with pytest.raises(ValueError, match="dt"):
        World("minicity", 1, dt=0.0)
