"""The car step shared by nodes/autonomy and the batch SIL: the batch car's planner gets the mocap
pose (noise, dropouts, stamps) and stamped perception reports, never the ground truth."""
import math

import numpy as np
import pytest

from minicity_autonomy.car_step import AutonomyParams, CarStep, load_autonomy_params
from minicity_autonomy.planner import Planner
from minicity_common.map import load_map
from minicity_common.params import ParameterError, params_from_dict
from minicity_experiments.driver import FleetDriver
from minicity_sim.mocap import Mocap, MocapParams
from minicity_sim.world import World


@pytest.fixture(scope="module")
def city():
    return load_map("minicity")


def test_batch_planner_sees_mocap_and_stamped_perception_not_ground_truth(city, monkeypatch):
    calls = []
    plan = Planner.plan

    def spy(self, t, pose, lane_detection=None, perceived_cars=(), intersection_permission=None, **kw):
        calls.append((t, None if pose is None else tuple(pose), np.array(perceived_cars, float).reshape(-1, 3),
                      kw["pose_stamp"], kw["perception_stamp"], kw["measured_speed"]))
        return plan(self, t, pose, lane_detection, perceived_cars, intersection_permission, **kw)

    monkeypatch.setattr(Planner, "plan", spy)
    world = World(city, 2, rng=np.random.default_rng(4), dt=0.01, spawn=False)
    lane = city.road_lane_ids()[0]
    world.spawn([(lane, 0.8), (lane, 2.0)])                 # car 0 follows car 1 in the same lane
    # noisy mocap with many, long dropouts (some longer than the 0.5 s localization timeout)
    # (3x the configured noise; outliers and swaps off: the localization's outlier gate drops them,
    # test_localization checks that, and this test checks every pose fed is the one planned on)
    mp = MocapParams(position_noise_std_m=0.003, yaw_noise_std_rad=0.02, dropout_rate_per_s=1.0,
                     dropout_duration_s=(0.1, 0.8), outlier_rate_per_s=0.0, swap_rate_per_s=0.0)
    mocap = Mocap(mp, 2, np.random.default_rng(5))
    fleet = FleetDriver(world, "nominal", seed=1, mocap="external")
    world.add_driver(fleet, 0.05)
    fed = []            # (delivery t, capture stamp, visible, body pose) as fed to the cars
    truth = {}          # t -> rear-axle ground truth at that control tick
    truth_ahead = {}    # t -> the car ahead's
    perception_t = []
    orig_perceived = fleet.drivers[0].car.on_perceived

    def on_perceived(stamp, cars):
        perception_t.append(stamp)
        return orig_perceived(stamp, cars)

    fleet.drivers[0].car.on_perceived = on_perceived
    for _ in range(int(12.0 / world.dt)):
        truth[round(world.t, 6)] = world.poses[0].copy()
        truth_ahead[round(world.t, 6)] = world.poses[1].copy()
        world.step()
        for sample in mocap.poll(world.t, world.poses):
            fleet.on_mocap(sample.stamp, sample.visible, sample.poses)
            fed.append((world.t, sample.stamp, bool(sample.visible[0]), sample.poses[0].copy()))
    mine = calls[0::2]                                       # car 0 plans first in each tick
    assert len(mine) == pytest.approx(12.0 / 0.05, abs=2)
    off = mp.body_offset_x_m
    blind = errors = 0
    for t, pose, cars, pose_stamp, perception_stamp, speed in mine:
        seen = [f for f in fed if f[0] <= t + 1e-9 and f[2]]             # delivered by the tick
        _, last_t, _, (bx, by, byaw) = seen[-1] if seen else (None, None, None, (0, 0, 0))
        if pose is None:
            blind += 1
            assert last_t is None or t - last_t > 0.5 - 1e-9     # only when the mocap has been silent
            continue
        # exactly the last visible mocap body pose, moved to the rear axle, with its stamp
        assert pose_stamp == pytest.approx(last_t)
        np.testing.assert_allclose(pose, (bx - off * math.cos(byaw), by - off * math.sin(byaw), byaw), atol=1e-12)
        gt = truth[round(t, 6)]
        errors += np.hypot(pose[0] - gt[0], pose[1] - gt[1]) > 1e-4   # the noise, not the truth
        # perception: the last 10 Hz report's stamp (the sim node's rate), the car ahead compensated
        assert perception_stamp in perception_t or perception_stamp == -math.inf
        assert perception_stamp <= t + 1e-9
        assert speed is None or math.isfinite(speed)
    assert blind > 0                                  # dropouts longer than the timeout were felt
    assert errors > 0.9 * (len(mine) - blind)         # practically never the ground truth
    gaps = np.diff([f[1] for f in fed if f[2]])
    assert gaps.max() > 0.5                           # the dropouts were in the fed stream
    assert np.allclose(np.diff(sorted(set(perception_t)))[:5], 0.1)
    # the car ahead is seen through the stamped reports: placed with the localized pose at the
    # report's stamp, it is where the car ahead really was then, up to the mocap noise and how far
    # the car drove since its last pose before the stamp (dropouts)
    ahead = [(p, c, ps) for _, p, c, _, ps, _ in mine if p is not None and len(c)]
    assert len(ahead) > 50
    visible_t = np.array([f[1] for f in fed if f[2]])
    for (x, y, yaw), c, stamp in ahead:
        wx, wy = x + math.cos(yaw) * c[0, 0] - math.sin(yaw) * c[0, 1], y + math.sin(yaw) * c[0, 0] + math.cos(yaw) * c[0, 1]
        gt = truth_ahead[round(stamp, 6)]
        age = stamp - visible_t[visible_t <= stamp + 1e-9].max()
        assert np.hypot(wx - gt[0], wy - gt[1]) < 0.12 + 0.35 * age   # 3 sigma of 1 cm, 0.02 rad at ~1.3 m


def test_node_and_batch_load_the_same_parameters():
    params = load_autonomy_params()
    assert params.rate == 20.0 and params.planner.desired_speed == pytest.approx(0.3)
    assert params.intersection.request_distance == pytest.approx(1.5)
    with pytest.raises(ParameterError, match=r"/car1/autonomy/localization: unknown key.*speed_windw"):
        params_from_dict(AutonomyParams, {"localization": {"speed_windw": 0.1}}, "/car1/autonomy")
    with pytest.raises(ParameterError, match=r"/car1/autonomy: unknown key.*lane_width"):
        params_from_dict(AutonomyParams, {"lane_width": 0.37}, "/car1/autonomy")


def test_car_step_stops_without_localization_and_reserves(city):
    car = CarStep(city, load_autonomy_params(), np.random.default_rng(0))
    out = car.step(0.0)
    assert out.plan.stop_reason == "localization" and out.speed == 0.0 and out.status == "localization"
    lane = city.approach_lane_ids()[0] if hasattr(city, "approach_lane_ids") else next(
        a.lane_id for it in city.intersections.values() for a in it.approaches)
    length = city.lanes[lane].length
    x, y, yaw = city.pose_at(lane, length - 1.2, 0.0)
    off = car.params.localization.body_offset_x
    requests = []
    for k in range(20):
        t = 1.0 + 0.05 * k
        car.on_pose(t, x + off * math.cos(yaw), y + off * math.sin(yaw), yaw)
        car.on_perceived(t, [])
        out = car.step(t, reserve=lambda r: requests.append(r) or (True, 7, t + 10.0))
    assert requests and requests[0].entry_lane == lane
    assert car.client.permission(t) is True
    assert out.plan.path is not None and out.speed > 0.0
