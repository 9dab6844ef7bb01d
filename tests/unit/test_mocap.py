"""Simulated motion capture: noise statistics, dropouts, occlusions (and the map's zones), outliers,
identity swaps, latency, sample rate, determinism, config errors."""
import math

import numpy as np
import pytest

from minicity_common.map import MAPS_DIR, OcclusionZone, load_map
from minicity_sim.mocap import Mocap, MocapParams, quaternion_to_yaw, yaw_to_quaternion

POSE = np.array([[1.0, -2.0, 0.7], [-0.5, 3.0, -3.1]])
# every artefact beyond noise and dropouts off: the model before occlusions, outliers, swaps, latency
ONLY_DROPOUTS = dict(occlusion_rate_per_s=0.0, outlier_rate_per_s=0.0, swap_rate_per_s=0.0, latency_s=(0.0, 0.0))
NOTHING = dict(ONLY_DROPOUTS, dropout_rate_per_s=0.0)


def hidden_runs(visible):
    """Lengths (samples) of the complete runs of False in each column of visible [K, N]."""
    runs = []
    for car in visible.T:
        edges = np.flatnonzero(np.diff(np.concatenate([[1], car.astype(int), [1]])))
        ends, starts = edges[1::2], edges[::2]
        complete = ends < len(car)                               # not cut off by the window end
        runs.extend((ends - starts)[complete].tolist())
    return np.array(runs)


def test_noise_statistics_match_params():
    p = MocapParams(position_noise_std_m=0.001, yaw_noise_std_rad=0.005, **NOTHING)
    mocap = Mocap(p, 2, np.random.default_rng(0))
    samples = np.array([mocap.sample(k * 0.01, POSE)[1] for k in range(20000)])   # [K,2,3]
    truth = mocap.body_poses(POSE)
    assert np.allclose(truth[0, :2], [1.0 + 0.165 * math.cos(0.7), -2.0 + 0.165 * math.sin(0.7)])
    err = samples - truth
    err[..., 2] = (err[..., 2] + np.pi) % (2 * np.pi) - np.pi                       # yaw near +-pi
    std = err.reshape(-1, 3).std(axis=0)
    # std of a 40000-sample std estimate is ~0.35 %: 3 % bounds cannot pass by luck
    assert std[:2] == pytest.approx([0.001, 0.001], rel=0.03)
    assert std[2] == pytest.approx(0.005, rel=0.03)
    assert np.abs(err.reshape(-1, 3).mean(axis=0)).max() < 1e-4


def test_dropouts_rate_and_duration():
    p = MocapParams(dropout_rate_per_s=1.0, dropout_duration_s=(0.1, 0.2), **ONLY_DROPOUTS)
    n_cars = 50
    mocap = Mocap(p, n_cars, np.random.default_rng(1))
    poses = np.zeros((n_cars, 3))
    visible = np.array([mocap.sample(k * 0.01, poses)[0] for k in range(2000)])   # 20 s x 50 cars
    runs = hidden_runs(visible)
    assert runs.min() >= 10 and runs.max() <= 21            # 0.1 .. 0.2 s at 100 Hz
    # renewal process: a dropout starts ~1/s while visible -> 1000 car-s / (1 + 0.15 s) starts
    assert len(runs) == pytest.approx(1000 / 1.15, rel=0.12)
    assert (~visible).mean() == pytest.approx(0.15 / 1.15, rel=0.12)


def test_dropped_samples_are_nan_and_seeded_runs_repeat():
    p = MocapParams(dropout_rate_per_s=5.0, occlusion_rate_per_s=1.0, outlier_rate_per_s=2.0,
                    swap_rate_per_s=5.0, swap_distance_m=10.0)      # every artefact, often
    a = Mocap(p, 2, np.random.default_rng(7))
    b = Mocap(p, 2, np.random.default_rng(7))
    for k in range(300):
        va, pa = a.sample(k * 0.01, POSE)
        vb, pb = b.sample(k * 0.01, POSE)
        assert np.array_equal(va, vb) and np.array_equal(pa, pb, equal_nan=True)
        assert np.isnan(pa[~va]).all() and np.isfinite(pa[va]).all()


@pytest.mark.parametrize("rate, step", [(100.0, 0.01), (100.0, 0.003), (50.0, 0.01)])
def test_poll_rate(rate, step):
    mocap = Mocap(MocapParams(rate_hz=rate), 1, np.random.default_rng(0))
    stamps = []
    for k in range(int(round(2.0 / step))):
        stamps += [s.stamp for s in mocap.poll(k * step, POSE[:1])]
    assert len(stamps) == pytest.approx(2.0 * rate, abs=1)
    assert np.allclose(np.diff(stamps), 1.0 / rate)


def test_quaternion_round_trip():
    yaw = np.array([-3.0, -1.0, 0.0, 0.5, 3.1])
    assert np.allclose(quaternion_to_yaw(*yaw_to_quaternion(yaw)), yaw)


def test_params_yaml_and_errors(tmp_path):
    p = MocapParams.from_yaml()
    assert p.rate_hz == 100.0 and p.topic("car2") == "/vrpn_client_node/car2/pose"
    bad = tmp_path / "mocap.yaml"
    bad.write_text("rate_hz: -5\n")
    with pytest.raises(ValueError, match=r"mocap\.yaml.*rate_hz"):
        MocapParams.from_yaml(bad)
    bad.write_text("dropout_duration_s: [0.3, 0.1]\n")
    with pytest.raises(ValueError, match=r"mocap\.yaml.*dropout_duration_s"):
        MocapParams.from_yaml(bad)
    bad.write_text("noise: 1\n")
    with pytest.raises(ValueError, match=r"mocap\.yaml.*noise"):
        MocapParams.from_yaml(bad)
    for text, key in (("occlusion_duration_s: [2.0, 0.5]", "occlusion_duration_s"),
                      ("occlusion_rate_per_s: -0.1", "occlusion_rate_per_s"),
                      ("outlier_rate_per_s: .nan", "outlier_rate_per_s"),
                      ("outlier_jump_m: 0.5", "outlier_jump_m"),
                      ("swap_rate_per_s: -1", "swap_rate_per_s"),
                      ("swap_distance_m: true", "swap_distance_m"),
                      ("swap_duration_s: [0.1]", "swap_duration_s"),
                      ("latency_s: [-0.001, 0.01]", "latency_s"),
                      ("latency_s: [0.005, .inf]", "latency_s")):
        bad.write_text(text + "\n")
        with pytest.raises(ValueError, match=rf"mocap\.yaml.*{key}"):
            MocapParams.from_yaml(bad)


# ---- artefacts beyond noise and dropouts ------------------------------------------------------
def reference_poll(p, n, rng, t, rear, state):
    """The noise-and-dropouts model as it was before occlusions, outliers, swaps and latency."""
    if t + 1e-9 < state["next"]:
        return None
    stamp = state["next"]
    state["next"] += 1.0 / p.rate_hz
    start = (rng.random(n) < p.dropout_rate_per_s / p.rate_hz) & state["was"] & (stamp >= state["until"])
    if start.any():
        state["until"][start] = stamp + rng.uniform(*p.dropout_duration_s, int(start.sum()))
    visible = stamp >= state["until"]
    state["was"] = visible
    poses = rng.standard_normal((n, 3)) * [p.position_noise_std_m, p.position_noise_std_m, p.yaw_noise_std_rad]
    poses[:, 0] += rear[:, 0] + p.body_offset_x_m * np.cos(rear[:, 2])
    poses[:, 1] += rear[:, 1] + p.body_offset_x_m * np.sin(rear[:, 2])
    poses[:, 2] = (poses[:, 2] + rear[:, 2] + np.pi) % (2 * np.pi) - np.pi
    poses[~visible] = np.nan
    return stamp, visible, poses


def test_new_artefacts_off_is_bit_identical_to_the_noise_and_dropout_model():
    p = MocapParams(dropout_rate_per_s=3.0, **ONLY_DROPOUTS)
    mocap, rng = Mocap(p, 3, np.random.default_rng(11)), np.random.default_rng(11)
    state = {"next": 0.0, "until": np.full(3, -np.inf), "was": np.ones(3, bool)}
    n = 0
    for k in range(600):
        t = k * 0.01
        rear = np.column_stack([0.3 * t + np.arange(3), np.full(3, -1.0), np.full(3, 0.2 * t)])
        got = mocap.poll(t, rear)
        want = reference_poll(p, 3, rng, t, rear, state)
        assert len(got) == 1 and want is not None
        (g,) = got
        assert g.stamp == want[0] == g.delivery
        assert np.array_equal(g.visible, want[1]) and np.array_equal(g.poses, want[2], equal_nan=True)
        n += int((~g.visible).sum())
    assert n > 50                                   # the dropouts were compared too


def test_occlusions_rate_and_duration():
    p = MocapParams(**dict(NOTHING, occlusion_rate_per_s=0.5, occlusion_duration_s=(0.5, 1.5)))
    n_cars = 50
    mocap = Mocap(p, n_cars, np.random.default_rng(2))
    visible = np.array([mocap.sample(k * 0.01, np.zeros((n_cars, 3)))[0] for k in range(4000)])   # 40 s
    runs = hidden_runs(visible)
    assert runs.min() >= 50 and runs.max() <= 151               # 0.5 .. 1.5 s at 100 Hz
    assert runs.mean() == pytest.approx(100, rel=0.05)
    # renewal: a start ~0.5/s while seen, then 1.0 s hidden on average -> 2000 car-s / 3 s
    assert mocap.counts["occlusions"] == pytest.approx(2000 / 3.0, rel=0.12)
    assert len(runs) == pytest.approx(2000 / 3.0, rel=0.12)
    assert (~visible).mean() == pytest.approx(1 / 3.0, rel=0.12)
    assert mocap.counts["dropouts"] == 0


def test_a_zone_multiplies_the_occlusion_rate_inside_it():
    zone = OcclusionZone("house", [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]], 5.0)
    p = MocapParams(**dict(NOTHING, occlusion_rate_per_s=0.05, occlusion_duration_s=(0.3, 0.3)))
    n_cars = 80                                                  # rigid bodies at x = 0.165 / 5.165 m
    rear = np.zeros((n_cars, 3))
    rear[n_cars // 2:, 0] = 5.0                                  # half of the cars outside the zone
    mocap = Mocap(p, n_cars, np.random.default_rng(3), occlusion_zones=[zone])
    assert np.allclose(mocap.occlusion_rates(mocap.body_poses(rear)[:, :2]), [0.25] * 40 + [0.05] * 40)
    visible = np.array([mocap.sample(k * 0.01, rear)[0] for k in range(12000)])   # 120 s
    starts = np.diff(visible.astype(int), axis=0) == -1
    inside, outside = starts[:, :40].sum(), starts[:, 40:].sum()
    # 40 cars x 120 s at 0.25/s (resp. 0.05/s), renewal with 0.3 s hidden per occlusion (~4 sigma)
    assert inside == pytest.approx(4800 * 0.25 / (1 + 0.25 * 0.3), rel=0.12)
    assert outside == pytest.approx(4800 * 0.05 / (1 + 0.05 * 0.3), rel=0.25)
    assert inside / outside == pytest.approx(5 * (1 + 0.015) / (1 + 0.075), rel=0.3)


def test_city_map_zones_reach_the_mocap_and_lie_on_its_roads():
    city = load_map("city")
    zones = city.mocap_occlusion_zones
    assert [z.id for z in zones] == ["block_sw_south", "block_sw_west"]
    for z in zones:
        assert z.rate_multiplier > 1
        lanes = [lid for lid, lane in city.lanes.items() if z.contains(lane.centerline).any()]
        assert lanes, f"zone {z.id} covers no lane"
    assert load_map("minicity").mocap_occlusion_zones == []      # optional: none by default
    mocap = Mocap(MocapParams.from_yaml(), 2, np.random.default_rng(0), occlusion_zones=zones)
    rear = np.array([[3.0 - 0.165, -0.18, 0.0], [6.0, -0.18, 0.0]])   # body in block_sw_south / past it
    base = MocapParams.from_yaml().occlusion_rate_per_s
    assert np.allclose(mocap.occlusion_rates(mocap.body_poses(rear)[:, :2]), [10 * base, base])


@pytest.mark.parametrize("zone, message", [
    ("{id: z, polygon: [[0, 0], [1, 0]], occlusion_rate_multiplier: 2}", "polygon"),
    ("{id: z, polygon: [[0, 0], [1, 0], [1, 1]], occlusion_rate_multiplier: -2}", "occlusion_rate_multiplier"),
    ("{id: z, polygon: [[0, 0], [1, 0], [1, 1]]}", "occlusion_rate_multiplier"),
    ("{id: z, polygon: [[0, 0], [1, 0], [1, 1]], occlusion_rate_multiplier: 2, height: 3}", "height"),
])
def test_bad_occlusion_zones_are_refused_naming_the_file_and_key(tmp_path, zone, message):
    bad = tmp_path / "zones.yaml"
    bad.write_text((MAPS_DIR / "minicity.yaml").read_text() + f"\nmocap_occlusion_zones:\n  - {zone}\n")
    with pytest.raises(ValueError, match=rf"zones\.yaml.*{message}"):
        load_map(str(bad))


def test_outliers_are_single_frames_at_the_rate_with_the_jump_size():
    p = MocapParams(**dict(NOTHING, outlier_rate_per_s=0.5, outlier_jump_m=(0.2, 1.0)))
    n_cars = 50
    mocap = Mocap(p, n_cars, np.random.default_rng(4))
    rear = np.zeros((n_cars, 3))
    poses = np.array([mocap.sample(k * 0.01, rear)[1] for k in range(4000)])    # 40 s
    err = poses[..., :2] - mocap.body_poses(rear)[:, :2]
    jump = np.hypot(err[..., 0], err[..., 1])
    hit = jump > 0.1
    assert hit.sum() == pytest.approx(2000 * 0.5, rel=0.1) and hit.sum() == mocap.counts["outliers"]
    assert jump[hit].min() >= 0.2 - 0.005 and jump[hit].max() <= 1.0 + 0.005
    assert np.median(jump[hit]) == pytest.approx(0.6, abs=0.05)          # uniform in [0.2, 1.0]
    assert np.abs(err[hit].mean(axis=0)).max() < 0.05                      # random direction
    assert (hit[1:] & hit[:-1]).sum() <= 0.02 * hit.sum()                 # one frame, then clean again
    assert jump[~hit].max() < 0.01


def test_swaps_only_between_nearby_cars_at_the_rate_and_for_their_duration():
    p = MocapParams(**dict(NOTHING, position_noise_std_m=0.0, yaw_noise_std_rad=0.0, swap_rate_per_s=1.0,
                           swap_distance_m=0.5, swap_duration_s=(0.1, 0.2)))
    # A and B 0.3 m apart (may swap), C and D 0.6 m apart (never), A/B far from C/D
    rear = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [5.0, 0.0, 0.0], [5.6, 0.0, 0.0]])
    mocap = Mocap(p, 4, np.random.default_rng(5))
    truth = mocap.body_poses(rear)
    poses = np.array([mocap.sample(k * 0.01, rear)[1] for k in range(24000)])   # 240 s
    own = np.isclose(poses[..., 0], truth[:, 0])                                # [K, 4]
    assert own[:, 2:].all()                                     # C and D: always their own body
    swapped = ~own[:, :2]
    assert (swapped[:, 0] == swapped[:, 1]).all()               # A and B report each other's together
    assert np.allclose(poses[swapped[:, 0], 0, 0], truth[1, 0]) and np.allclose(poses[swapped[:, 1], 1, 0], truth[0, 0])
    runs = hidden_runs(~swapped[:, :1])                          # runs of swapped frames
    assert runs.min() >= 10 and runs.max() <= 21                 # 0.1 .. 0.2 s
    # renewal at 1/s while free, 0.15 s swapped + one free frame: 240 / 1.16 starts (std ~18)
    assert len(runs) == pytest.approx(240 / 1.16, rel=0.25) and mocap.counts["swaps"] >= len(runs)


def test_latency_delays_delivery_but_not_the_stamp_and_keeps_the_order():
    p = MocapParams(**dict(NOTHING, position_noise_std_m=0.0, yaw_noise_std_rad=0.0, latency_s=(0.005, 0.010)))
    mocap = Mocap(p, 1, np.random.default_rng(6))

    def truth(t):
        return np.array([[0.5 * t, 0.0, 0.0]])

    got = []
    for k in range(3001):                                        # 3 s, polled every millisecond
        t = k * 0.001
        got += [(t, s) for s in mocap.poll(t, truth(t))]
    stamps = np.array([s.stamp for _, s in got])
    delay = np.array([s.delivery - s.stamp for _, s in got])
    received = np.array([t for t, _ in got])
    assert np.allclose(stamps, 0.01 * np.arange(len(stamps)))   # the capture grid, nothing skipped
    assert len(stamps) >= 299
    assert delay.min() >= 0.005 - 1e-12 and delay.max() <= 0.010 + 1e-12
    assert delay.mean() == pytest.approx(0.0075, abs=0.0005) and delay.std() == pytest.approx(0.005 / 12 ** 0.5, rel=0.15)
    assert (received >= stamps + delay - 1e-9).all() and (received < stamps + delay + 0.001 + 1e-9).all()
    assert (np.diff([s.delivery for _, s in got]) >= 0).all()
    # the pose is the one at the capture stamp, not at delivery
    x = np.array([s.poses[0, 0] for _, s in got])
    assert np.allclose(x, 0.5 * stamps + p.body_offset_x_m)


def test_fixed_latency_of_one_step_delivers_each_frame_one_world_step_later():
    p = MocapParams(**dict(NOTHING, latency_s=(0.01, 0.01)))
    mocap = Mocap(p, 1, np.random.default_rng(0))
    assert mocap.poll(0.0, POSE[:1]) == []
    for k in range(1, 50):
        (s,) = mocap.poll(k * 0.01, POSE[:1])
        assert s.stamp == pytest.approx((k - 1) * 0.01) and s.delivery == pytest.approx(k * 0.01)


def test_yaml_defaults_have_the_realistic_artefacts_on():
    p = MocapParams.from_yaml()
    assert p == MocapParams()
    assert p.latency_s == (0.005, 0.010) and p.occlusion_duration_s[1] == 2.0
    assert 0 < p.outlier_rate_per_s <= 0.05 and 0 < p.occlusion_rate_per_s and 0 < p.swap_rate_per_s


def test_a_late_poll_captures_the_grid_point_at_its_time_not_a_missed_one():
    mocap = Mocap(MocapParams(**NOTHING), 1, np.random.default_rng(0))
    (first,) = mocap.poll(0.01, POSE[:1])          # the world's first step: its pose is the one at 0.01 s
    assert first.stamp == pytest.approx(0.01)
    (late,) = mocap.poll(0.05, POSE[:1])           # 0.02 .. 0.04 missed
    assert late.stamp == pytest.approx(0.05)
    assert mocap.poll(0.055, POSE[:1]) == [] and mocap.poll(0.06, POSE[:1])[0].stamp == pytest.approx(0.06)
