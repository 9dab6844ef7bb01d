"""Replay: the real ``rosbag play --clock`` of a recorded SIL session into a fresh failure_detector node
gives the same per-window estimates as the offline evaluation of the same bag (issue 8).

The session is recorded through the real nodes (SIL, two cars, the intersection computer) with
``record.launch``; offline, the mocap streams are read from the bag with ``bagio`` and windowed
with ``windows.resample`` + ``sliding_windows`` exactly as the dataset builder does; online, the
bag's mocap topics are replayed on sim time into a failure_detector on the session master.
"""
import math
import time

import numpy as np
import pytest

from minicity_learning.bagio import read_messages, read_pose_streams
from intersection_manager.checkpoint import load_detector
from intersection_manager.windows import resample, sliding_windows, window_end_indices
from minicity_msgs.msg import FailureEstimate
from minicity_experiments.ros_session import TopicProbe, run_sil_session

pytestmark = [pytest.mark.ros, pytest.mark.xdist_group("live_sil")]

CARS = [("car1", "nominal"), ("car2", "speeding")]
MODEL, L, RATE_HZ, MAX_GAP_S = "lstm", 20, 2.0, 0.5     # L, rate and gap: the failure_detector defaults (failure_detector.yaml)
SESSION_S = 40.0          # sim seconds recorded
PROB_TOL = 1e-4           # FailureEstimate.probability is float32 (~6e-8 at 0.5); batching is not bit-exact
MIN_COVERAGE = 0.9        # share of offline windows the replay must reproduce
PLAY_RATE = 1             # rosbag play -r; at 2 a loaded machine's detector fell behind the 400 poses/s
                          # (dropped poses, other windows): replayed as recorded


def grid_index(t: float) -> int:
    """Index k of the 2 Hz grid time k / RATE_HZ (window end stamps are grid times)."""
    k = round(t * RATE_HZ)
    assert abs(t - k / RATE_HZ) < 1e-6, f"window end {t!r} is not on the {RATE_HZ} Hz grid"
    return k


def offline_estimates(bag, detector) -> dict:
    """(vehicle, grid index of the window end) -> probability, from the bag alone."""
    streams = read_pose_streams(bag)
    out = {}
    for car, _ in CARS:
        stream = streams[f"/vrpn_client_node/{car}/pose"]
        assert len(stream) > 100 * SESSION_S * 0.8, f"{car}: only {len(stream)} mocap poses in {bag}"
        for t2, p2 in resample(stream.t, stream.poses, RATE_HZ, MAX_GAP_S):
            if len(t2) < L:
                continue
            X = sliding_windows(p2, L)
            ends = t2[window_end_indices(len(t2), L)]
            for t_end, p in zip(ends, detector.predict_proba(X)):
                out[(car, grid_index(t_end))] = float(p)
    return out


@pytest.fixture(scope="module")
def recorded_session(tmp_path_factory):
    """A short closed-loop SIL session (real nodes on sim time) recorded with the real rosbag record."""
    bags = run_sil_session(CARS, SESSION_S, tmp_path_factory.mktemp("replay") / "session", rtf=2.0, seed=3, map_name="minicity",
                           route_mode="scripted",
                           camera=False, intersection={"model": MODEL, "vehicles": "[car1,car2]"})
    assert len(bags) == 1, bags
    return bags[0]


def test_rosbag_play_matches_offline_evaluation(recorded_session, ros, rospy_node, ros_procs):
    bag = recorded_session
    # the lane-frame features on the map the node runs on (the recorded figure-eight), as the node computes them
    offline = offline_estimates(bag, load_detector(MODEL, expected_L=L, expected_rate_hz=RATE_HZ, map_name="minicity"))
    n_expected = 2 * (SESSION_S * RATE_HZ - (L - 1))
    assert len(offline) > 0.8 * n_expected, f"only {len(offline)} offline windows in {bag}"

    topic = "/replay/failure_estimates"
    probe = TopicProbe(topic, FailureEstimate, keep=100000)
    assert ros.run(["rosparam", "set", "/use_sim_time", "true"]).returncode == 0
    ros_procs.rosrun("intersection_manager", "failure_detector", "__name:=replay_detector", f"_model:={MODEL}",
                     "_vehicles:=[car1,car2]", "_send_warnings:=false", f"_estimates_topic:={topic}",
                     "_map_name:=minicity", "_intersection_id:=I0")     # the recorded figure-eight, not the default city
    ros.wait_for_topic(topic, timeout=60)
    # the bag also holds the live session's /intersection/I0/failure_estimates: only the mocap is replayed
    mocap = [f"/vrpn_client_node/{car}/pose" for car, _ in CARS]
    t0 = time.monotonic()
    play = ros.run(["rosbag", "play", "--clock", "-q", "-r", str(PLAY_RATE), "--wait-for-subscribers", str(bag),
                    "--topics", *mocap], timeout=60 + SESSION_S)
    assert play.returncode == 0, play.stdout + play.stderr
    replay_wall_s = time.monotonic() - t0
    time.sleep(1.0)   # the last tick (a few ms after the last sample)
    ros.check_alive()
    probe.close()
    assert probe.total == len(probe.msgs) and probe.total > 0, ros.log_tail()

    online = {}
    for msg in probe.msgs:
        key = (msg.vehicle_id, grid_index(msg.header.stamp.to_sec()))
        assert msg.window_length == L and msg.model
        # a tick triggered by the other car repeats an unchanged window: it must repeat its estimate
        assert abs(online.setdefault(key, msg.probability) - msg.probability) < PROB_TOL, key
    unmatched = sorted(set(online) - set(offline))
    assert not unmatched, f"replayed windows the offline evaluation does not have: {unmatched[:10]}"
    errors = np.array([abs(online[k] - offline[k]) for k in online])
    worst = max(online, key=lambda k: abs(online[k] - offline[k]))
    assert errors.max() < PROB_TOL, (f"{worst}: online {online[worst]:.6f} vs offline {offline[worst]:.6f}; "
                                     f"{int((errors >= PROB_TOL).sum())} of {len(errors)} windows differ")
    for car, _ in CARS:
        mine = [k for k in offline if k[0] == car]
        covered = sum(k in online for k in mine) / len(mine)
        missing = sorted(k[1] for k in mine if k not in online)
        assert covered >= MIN_COVERAGE, (f"{car}: replay reproduced {covered:.0%} of {len(mine)} offline windows; "
                                         f"missing grid indices {missing}; rosbag play {replay_wall_s:.1f} s; "
                                         f"detector log:\n{ros.log_tail(3000)}")
    # the speeding car must look different from the nominal one, or the comparison would be vacuous
    spread = np.ptp(list(offline.values()))
    assert spread > 0.05, f"all offline probabilities within {spread:.3f}: a degenerate comparison"

    # the live session's own estimates (recorded in the same bag) agree with the offline ones as well
    live = [(m.vehicle_id, m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.probability)
            for _, m in read_messages(bag, "/intersection/I0/failure_estimates")]
    assert live, "the recorded session has no /intersection/I0/failure_estimates"
    live_errors = [abs(p - offline[(v, grid_index(t))]) for v, t, p in live if (v, grid_index(t)) in offline]
    assert len(live_errors) >= 0.9 * len(live) and max(live_errors) < PROB_TOL, \
        f"live estimates: {len(live_errors)} of {len(live)} matched, max error {max(live_errors, default=math.nan)}"
    live_keys = {(v, grid_index(t)) for v, t, _ in live}
    missed = sorted(set(offline) - live_keys)
    print(f"replay: {len(online)} windows ({len(errors)} matched, max |dp| {errors.max():.2e}), offline "
          f"{len(offline)}, live {len(live)} (max |dp| {max(live_errors):.2e}), rosbag play {replay_wall_s:.1f} s; "
          f"the live detector missed {len(missed)} offline windows: {missed[:12]}")
