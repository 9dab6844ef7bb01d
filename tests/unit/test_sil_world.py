"""The SIL world's one composition (minicity_sim.sil): mocap frames, hidden cars, perception rate."""
import numpy as np
import pytest

from minicity_common.map import load_map
from minicity_sim.sil import PerceptionParams, build_sil_world


@pytest.fixture(scope="module")
def city_map():
    return load_map("city")


def _sil(city_map, **kw):
    return build_sil_world(city_map, ["car1", "car2", "car3"], world_rng=np.random.default_rng(0),
                           mocap_rng=np.random.default_rng(1), **kw)


def test_perception_reports_come_at_the_sensor_rate(city_map):
    sil = _sil(city_map, perception=PerceptionParams(range_m=3.5, fov_rad=2.1, rate=10.0))
    due = []
    for _ in range(100):                                  # 1 s of 10 ms steps
        sil.step()
        seen = sil.perceive()
        if seen is not None:
            due.append(round(sil.world.t, 2))
            assert len(seen) == 3 and all(s.shape[1] == 3 for s in seen)
    assert due == pytest.approx([0.01] + [0.1 * k for k in range(1, 11)])   # the first at once, then on the grid


def test_a_late_caller_gets_the_next_report_one_period_later(city_map):
    sil = _sil(city_map)
    for _ in range(35):                                   # 0.35 s without asking
        sil.step()
    assert sil.perceive() is not None and sil.perceive() is None
    for _ in range(9):
        sil.step()
    assert sil.perceive() is None                         # 0.44 s: the next one is due at 0.45 s
    sil.step()
    assert sil.perceive() is not None


def test_mocap_frames_leave_out_hidden_and_carried_cars(city_map):
    carried = np.array([False, True, False])
    sil = _sil(city_map, visible_at=lambda stamp: ~carried)
    sil.hidden[2] = True
    frames = []
    for _ in range(50):
        sil.step()
        frames += sil.mocap_frames()
    assert len(frames) >= 45
    assert all(not f.visible[1] and not f.visible[2] for f in frames)
    assert sum(bool(f.visible[0]) for f in frames) >= 40
    assert all(f.stamp <= f.delivery for f in frames)


def test_a_world_without_mocap_and_a_single_car_sees_nobody(city_map):
    sil = build_sil_world(city_map, ["car1"], world_rng=np.random.default_rng(0))
    assert sil.mocap is None
    sil.step()
    seen = sil.perceive()
    assert len(seen) == 1 and seen[0].shape == (0, 3)
