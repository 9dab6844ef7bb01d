"""Noisy driver statistics, reckless driver model, and the composed driver per failure mode."""
import math

import numpy as np
import pytest

from failure_injection.noisy_driver import NoisyDriver, NoisyDriverParams, load_noisy_driver_params
from failure_injection.reckless_driver import RecklessDriver, RecklessDriverParams

DT = 0.05


def run_noise(params, seed=0, duration=120.0, steer=0.0, speed=0.3):
    nd = NoisyDriver(params, np.random.default_rng(seed))
    t = np.arange(0.0, duration, DT)
    out = np.array([nd.apply(tk, steer, speed) for tk in t])
    return t, out


def test_steering_spectrum_peaks_at_one_over_period():
    params = NoisyDriverParams(steering_amplitude=0.2, steering_period=3.0)
    t, out = run_noise(params, duration=120.0, steer=0.05)
    noise = out[:, 0] - 0.05
    freqs = np.fft.rfftfreq(len(noise), DT)
    power = np.abs(np.fft.rfft(noise - noise.mean())) ** 2
    assert freqs[np.argmax(power)] == pytest.approx(1 / 3.0, abs=1 / 120.0)
    assert np.max(np.abs(noise)) == pytest.approx(0.2, abs=1e-3)


def test_speed_noise_held_for_hold_time_and_uniform_bounds():
    params = NoisyDriverParams(speed_noise_low=-0.1, speed_noise_high=0.2, speed_hold=2.0)
    t, out = run_noise(params, duration=400.0)
    offset = out[:, 1] - 0.3
    change = np.flatnonzero(np.abs(np.diff(offset)) > 1e-12) + 1
    assert np.allclose(np.diff(t[change]), 2.0, atol=1e-6)  # one new value every T_v
    held = offset[change]
    assert held.min() >= -0.1 and held.max() <= 0.2
    assert held.mean() == pytest.approx(0.05, abs=0.03)  # U[-0.1, 0.2] has mean 0.05, std 0.087
    assert held.std() == pytest.approx(0.3 / math.sqrt(12), rel=0.25)


def test_seeded_and_different_seeds_differ():
    params = NoisyDriverParams()
    _, a = run_noise(params, seed=5, duration=10)
    _, b = run_noise(params, seed=5, duration=10)
    _, c = run_noise(params, seed=6, duration=10)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_stop_stays_stop():
    nd = NoisyDriver(NoisyDriverParams(speed_noise_low=0.1, speed_noise_high=0.2), np.random.default_rng(0))
    assert nd.apply(0.0, 0.0, 0.0)[1] == 0.0
    assert nd.apply(0.1, 0.0, 0.05)[1] >= 0.0


def test_noisy_driver_yaml_and_errors(tmp_path):
    p = load_noisy_driver_params()
    assert 0.15 <= p.steering_amplitude <= 0.25 and 2 <= p.steering_period <= 4
    bad = tmp_path / "noisy.yaml"
    bad.write_text("noise:\n  speed_noise_low: 0.3\n  speed_noise_high: 0.1\n")
    with pytest.raises(ValueError, match="speed_noise_low"):
        load_noisy_driver_params(str(bad))


def test_steering_bias_shifts_the_mean_steering_by_the_bias():
    weave = dict(steering_amplitude=0.2, steering_period=3.0, steering_noise_std=0.01)
    _, plain = run_noise(NoisyDriverParams(**weave), seed=3, steer=0.05)
    _, biased = run_noise(NoisyDriverParams(**weave, steering_bias=-0.07), seed=3, steer=0.05)
    assert np.allclose(biased[:, 0] - plain[:, 0], -0.07) and np.array_equal(biased[:, 1], plain[:, 1])
    assert np.mean(biased[:, 0] - 0.05) == pytest.approx(-0.07, abs=0.003)   # 40 whole periods of the sine
    _, bias_only = run_noise(NoisyDriverParams(steering_amplitude=0.0, steering_bias=0.12), steer=0.05)
    assert np.allclose(bias_only[:, 0], 0.17)


def test_steering_bias_profile_through_active_failure_and_status():
    from types import SimpleNamespace

    from failure_injection.injection import ActiveFailure

    failure = ActiveFailure.draw("car1", "steering_bias", np.random.default_rng(0), severity=1.0)
    assert failure.mode == "periodic" and failure.profile == "steering_bias" and failure.unsafe
    names, values = failure.flat()
    assert dict(zip(names, values))["severity"] == 1.0
    # the live noisy_driver node's path: the FailureStatus message, its yaml noise as the base
    msg = SimpleNamespace(vehicle_id="car1", mode=failure.mode, profile=failure.profile,
                          param_names=names, param_values=values)
    noise = ActiveFailure.from_status(msg).make_noisy_driver(np.random.default_rng(1), load_noisy_driver_params())
    p = noise.params
    assert (p.steering_bias, p.steering_amplitude, p.speed_noise_low, p.speed_noise_high) == \
        pytest.approx((0.12, 0.0, 0.0, 0.0))
    assert noise.apply(0.0, 0.05, 0.3) == pytest.approx((0.17, 0.3))
    # a base bias never leaks into a run whose mode adds only white noise
    nominal = ActiveFailure("car1", "nominal", "nominal", {"steering_noise_std": 0.01})
    jitter = nominal.make_noisy_driver(np.random.default_rng(0), NoisyDriverParams(steering_bias=0.1))
    assert jitter.params.steering_bias == 0.0 and jitter.params.steering_noise_std == 0.01


def test_noisy_driver_node_parameters_load_the_yaml_with_the_bias():
    from failure_injection.noisy_driver import DEFAULT_NOISY_DRIVER_PATH, NoisyDriverNodeParams
    from minicity_common.params import params_from_dict, read_yaml_mapping

    node = params_from_dict(NoisyDriverNodeParams, read_yaml_mapping(DEFAULT_NOISY_DRIVER_PATH), "noisy_driver")
    assert node.noise.steering_bias == 0.0 and load_noisy_driver_params().steering_bias == 0.0
    with pytest.raises(ValueError, match="/car1/noisy_driver.*steering_bias"):
        params_from_dict(NoisyDriverNodeParams, {"noise": {"steering_bias": float("nan")}}, "/car1/noisy_driver")


def test_reckless_driver_delays_and_saturates():
    params = RecklessDriverParams(reaction_delay=0.3, steering_update_period=0.1, steering_jitter=0.0,
                                  steering_gain=3.0, burst_rate=0.0, lift_amplitude=0.0)
    rd = RecklessDriver(params, np.random.default_rng(0))
    path_left = np.column_stack((np.linspace(0, 2, 41), np.full(41, 0.3)))  # lane 0.3 m to the left
    steers = [rd.step(k * DT, (0.0, 0.0, 0.0), path_left)[0] for k in range(20)]
    first_nonzero = next(k for k, s in enumerate(steers) if s != 0.0)
    assert first_nonzero * DT == pytest.approx(0.3, abs=DT + 1e-9)  # late by reaction_delay
    assert max(steers) == pytest.approx(0.42)  # over-large gain, saturated at the steering limit


def test_reckless_throttle_bursts_vary_speed():
    rd = RecklessDriver(RecklessDriverParams(burst_rate=0.5, burst_amplitude=0.3), np.random.default_rng(1))
    path = np.column_stack((np.linspace(0, 2, 41), np.zeros(41)))
    speeds = np.array([rd.step(k * DT, (0.0, 0.0, 0.0), path)[1] for k in range(2000)])
    assert speeds.min() >= 0.0 and speeds.max() <= 0.42 + 0.3 + 1e-9
    assert speeds.std() > 0.05
    assert np.mean(speeds > 0.42 + 1e-6) > 0.1  # time spent in bursts


# ---- closed loop on the SIL world, measured from the poses (not internal state) --------------
def drive(mode, seconds=40.0, seed=2, severity=None):
    """One car in the batch SIL; returns what the motion capture saw, as the paper's observer does:
    20 Hz samples of the 100 Hz mocap body pose (x, y, yaw, speed from the poses), lateral offsets
    from the lane centre outside the intersection, events, and the car's driver."""
    from minicity_experiments.driver import FleetDriver
    from minicity_sim.mocap import Mocap
    from minicity_sim.world import World

    world = World("minicity", n_cars=1, rng=np.random.default_rng(seed), dt=0.01)
    fleet = FleetDriver(world, mode, seed=seed, severity=severity)
    world.add_driver(fleet, period_s=0.05)
    mocap = Mocap(n_cars=1, rng=np.random.default_rng(seed + 1))
    samples, events = [], []
    for _ in range(int(seconds / 0.01)):
        events += world.step(1)
        for got in mocap.poll(world.t, world.poses):
            if got.visible[0] and round(got.stamp / 0.01) % 5 == 0:
                samples.append((got.stamp, *got.poses[0]))
    samples = np.array(samples)
    # the observer drops the mocap's outliers with the gate of the dataset builder and the detector
    from intersection_manager.online import OnlineDetectorParams
    from intersection_manager.windows import gate_stream

    gp = OnlineDetectorParams()
    samples = samples[gate_stream(samples[:, 0], samples[:, 1:3], gp.max_gap_s, gp.bridge_gap_s,
                                  gp.max_plausible_speed_mps)]
    t, xy = samples[:, 0], samples[:, 1:3]
    k = 5   # speed over 0.25 s: 1 mm of mocap noise on 5 cm steps would swamp a 0.05 s difference
    speed = np.r_[np.zeros(k), np.hypot(*(xy[k:] - xy[:-k]).T) / (t[k:] - t[:-k])]
    poses = np.column_stack([xy, samples[:, 3], speed])   # x, y, yaw, speed
    d = []
    for x, y, yaw, _ in poses:
        lane, s, dd = world.map.nearest_lane(x, y, yaw)
        if world.map.lanes[lane].kind == "road" and world.map.in_intersection(x, y) is None:
            d.append(dd)
    return poses, np.array(d), events, fleet.drivers[0]


@pytest.fixture(scope="module")
def nominal_run():
    return drive("nominal")


def test_nominal_stays_centred(nominal_run):
    poses, d, events, drv = nominal_run
    assert not [e for e in events if e.kind == "road_departure"]
    assert np.percentile(np.abs(d), 99) < 0.04
    assert 0.2 < poses[:, 3].mean() < 0.35


def test_lane_shift_mean_offset_half_s_bar(nominal_run):
    poses, d, events, drv = drive("lane_shift")
    s_bar = drv.parameters["lane_offset"]
    assert np.mean(d) == pytest.approx(s_bar / 2, abs=0.02)
    assert abs(np.mean(nominal_run[1])) < 0.01
    assert 0.2 < poses[:, 3].mean() < 0.35


def test_speeding_faster_than_nominal_and_oscillates_more(nominal_run):
    poses, d, _, _ = drive("speeding")
    assert poses[:, 3].mean() > 0.38 and poses[:, 3].mean() > nominal_run[0][:, 3].mean() + 0.08
    assert np.percentile(poses[:, 3], 90) == pytest.approx(0.5, abs=0.06)   # on the straights
    assert np.std(d) > 1.2 * np.std(nominal_run[1])                        # overshoot from the dynamics


def test_periodic_yaw_rate_peak(nominal_run):
    poses, d, _, drv = drive("periodic", seconds=60.0)
    yaw_rate = np.diff(np.unwrap(poses[:, 2])) / 0.05
    yaw_rate = np.convolve(yaw_rate, np.ones(5) / 5, mode="same")          # mocap yaw noise
    yaw_rate -= np.convolve(yaw_rate, np.ones(41) / 41, mode="same")  # remove the road's own curvature
    freqs = np.fft.rfftfreq(len(yaw_rate), 0.05)
    power = np.abs(np.fft.rfft(yaw_rate)) ** 2
    band = freqs > 0.15
    peak = freqs[band][np.argmax(power[band])]
    assert peak == pytest.approx(1 / drv.parameters["steering_period"], abs=0.05)


def test_steering_bias_drives_off_centre_to_the_left(nominal_run):
    poses, d, events, drv = drive("steering_bias", severity=1.0)
    assert drv.parameters["steering_bias"] == pytest.approx(0.12) and drv.mode == "periodic"
    assert np.mean(d) > np.mean(nominal_run[1]) + 0.03      # 0.12 rad: ~4 cm left of the nominal track
    assert 0.2 < poses[:, 3].mean() < 0.35


def test_manual_more_speed_variance_than_nominal(nominal_run):
    poses, d, _, _ = drive("manual")
    nominal = nominal_run[0][100:]  # after the 5 s start-up
    reckless = poses[100:]
    moving = nominal[:, 3] > 0.15  # nominal stops at the stop line; reckless never does
    assert reckless[:, 3].std() > 2 * nominal[moving, 3].std()
    yaw_rate = lambda p: (np.unwrap(p[:, 2])[5:] - np.unwrap(p[:, 2])[:-5]) / 0.25   # over 0.25 s: mocap yaw noise
    assert yaw_rate(reckless).std() > 1.2 * yaw_rate(nominal).std()


def test_runtime_mode_switch_changes_ground_truth():
    from minicity_experiments.driver import AutonomyDriver
    from minicity_common.map import load_map

    drv = AutonomyDriver(load_map("minicity"), "nominal", np.random.default_rng(0))
    assert drv.status()["mode"] == "nominal" and not drv.status()["unsafe"]
    drv.set_profile("speeding")
    st = drv.status()
    assert st["mode"] == "speeding" and st["unsafe"] and st["profile"] == "speeding"
    assert drv.planner.params.desired_speed > 0.45 and drv.planner.params.ignore_traffic_rules
    assert not drv.planner.params.collision_avoidance
    assert len(st["param_names"]) == len(st["param_values"])


def test_failure_manager_guard():
    from failure_injection.injection import status_rejection
    from failure_injection.manager import FailureManager, FailureManagerParams
    from failure_injection.profiles import PROFILES_DIR
    from minicity_common.params import ParameterError, params_from_dict

    sim = FailureManager(FailureManagerParams(seed=1), "car1")
    assert sim.start().mode == "nominal" and sim.active.vehicle_id == "car1"
    assert sim.request("speeding", "speeding").desired_speed > 0.45
    with pytest.raises(ValueError, match="never a path"):
        sim.request("speeding", str(PROFILES_DIR / "speeding.yaml"))
    with pytest.raises(ValueError, match="never a path"):
        sim.request("speeding", "../../../tmp/x")
    real = FailureManager(FailureManagerParams(allow_failure_injection=False), "car1")
    assert real.start().mode == "nominal"
    with pytest.raises(ValueError, match="disabled"):
        real.request("speeding", "speeding")
    with pytest.raises(ParameterError, match="/car1/failure_manager.*disabled"):
        params_from_dict(FailureManagerParams, {"mode": "speeding", "allow_failure_injection": False},
                         "/car1/failure_manager")
    assert status_rejection("/car1/failure_manager", "/car1/failure_manager", True) == ""
    assert "not by this car's" in status_rejection("/intruder", "/car1/failure_manager", True)
    assert "disabled" in status_rejection("/car1/failure_manager", "/car1/failure_manager", False)


def test_status_gate_applies_only_its_own_failure_manager():
    from types import SimpleNamespace

    from failure_injection.injection import StatusGate

    warnings = []
    gate = StatusGate("/car1/autonomy", "/car1/failure_manager", True, warnings.append)
    own = SimpleNamespace(mode="speeding", _connection_header={"callerid": "/car1/failure_manager"})
    spoof = SimpleNamespace(mode="speeding", _connection_header={"callerid": "/intruder"})
    assert gate.accepts(own) and not warnings
    assert not gate.accepts(spoof) and "/intruder" in warnings[-1] and "/car1/autonomy" in warnings[-1]
    assert not gate.accepts(SimpleNamespace(mode="manual"))          # no connection header: unknown publisher
    off = StatusGate("/car1/autonomy", "/car1/failure_manager", False, warnings.append)
    assert not off.accepts(own) and "disabled" in warnings[-1]


def test_status_gate_apply_configures_good_messages_and_keeps_the_old_on_bad_ones():
    from types import SimpleNamespace

    from failure_injection.injection import StatusGate

    warnings, errors, applied = [], [], []
    gate = StatusGate("/car1/noisy_driver", "/car1/failure_manager", True, warnings.append)
    header = {"callerid": "/car1/failure_manager"}
    good = SimpleNamespace(vehicle_id="car1", mode="periodic", profile="periodic", param_names=["steering_amplitude"],
                           param_values=[0.2], _connection_header=header)
    assert gate.apply(good, applied.append, errors.append)
    assert applied[-1].mode == "periodic" and applied[-1].params == {"steering_amplitude": 0.2}
    bad = SimpleNamespace(vehicle_id="car1", mode="periodic", profile="periodic", param_names=["a", "b"],
                          param_values=[0.2], _connection_header=header)
    assert not gate.apply(bad, applied.append, errors.append) and len(applied) == 1
    assert "/car1/noisy_driver" in errors[-1] and "bad failure_status" in errors[-1]

    def refuses(failure):
        raise ValueError("unknown key 'x'")
    assert not gate.apply(good, refuses, errors.append) and "unknown key 'x'" in errors[-1]
    spoof = SimpleNamespace(**{**vars(good), "_connection_header": {"callerid": "/intruder"}})
    assert not gate.apply(spoof, applied.append, errors.append) and len(applied) == 1 and "/intruder" in warnings[-1]
