"""Closed-loop SIL through the real nodes (short versions of the README's evaluation commands), and
the live recording against the batch SIL (issue 6).

One nominal car drives 60 sim seconds through the real nodes (camera rendering and the OpenCV lane
detector in the loop), recorded with the real ``rosbag record`` (record.launch). The same profile
and seed then runs in ``minicity generate`` (lane-observation model instead of camera + detector).
Checked: lane keeping of the live car; the two trajectories' lateral-offset and speed
distributions match; ``minicity dataset`` turns both bags into datasets of the same structure.

The long runs (one car for 10 minutes / 11 laps; three cars for 5 minutes) are
`minicity drive-eval`, recorded in the README.
"""
import json
import subprocess

import numpy as np
import pytest

from minicity_experiments import generate as gen
from minicity_learning.bagio import read_bag
from minicity_experiments.cli_drive_eval import evaluate_bag
from minicity_experiments.ros_session import run_sil_session
from minicity_common.map import load_map
from minicity_sim.trajectory_metrics import lateral_offsets

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.xdist_group("live_sil")]

RUN_S, SEED = 60.0, 1
POSE_TOPIC = "/vrpn_client_node/car1/pose"


@pytest.fixture(scope="module")
def city():
    return load_map("minicity")


@pytest.fixture(scope="module")
def live_bag(tmp_path_factory):
    # the figure-eight and the scripted turns `minicity generate` drives, so both runs are the same profile
    bags = run_sil_session([("car1", "nominal")], RUN_S, tmp_path_factory.mktemp("live") / "one", rtf=1.0, seed=SEED,
                           map_name="minicity", route_mode="scripted")
    assert len(bags) == 1, bags
    return bags[0]


@pytest.fixture(scope="module")
def batch_bag(tmp_path_factory):
    out = tmp_path_factory.mktemp("batch")
    params = gen.GenerateParams.from_yaml(gen.DEFAULT_CONFIG, run_minutes=RUN_S / 60)
    m = gen.generate(out, hours=RUN_S / 3600, modes=["nominal"], seed=SEED, workers=1, params=params, progress=False)
    assert m["runs_ok"] == 1, m
    return out / m["runs"][0]["bag"]


def trajectory(bag, city):
    """|lateral offset| (m, outside the box) and 1 s speeds (m/s) of car1's mocap poses."""
    s = read_bag(bag, pose_topics=[POSE_TOPIC]).streams[POSE_TOPIC]
    t, p = s.t - s.t[0], s.poses
    d = lateral_offsets(city, p, stride=10)
    k = np.unique(np.searchsorted(t, np.arange(5.0, t[-1], 1.0)))   # after the start-up; an occlusion
    dt = np.diff(t[k])                                               # longer than 1 s merges two points
    v = np.hypot(*np.diff(p[k, :2], axis=0).T)[dt < 1.5] / dt[dt < 1.5]   # speeds over ~1 s only
    return d, v


def test_one_nominal_car_keeps_its_lane_through_the_intersection(live_bag, city):
    m = evaluate_bag(live_bag, city, ["car1"])["cars"]["car1"]
    assert m["road_departures"] == 0 and m["off_road_fraction"] == 0.0, m
    assert m["lateral_offset_p99_m"] < 0.05, m
    assert m["passages"] >= 1 and m["distance_m"] > 10.0, m


def test_live_and_batch_trajectories_match_statistically(live_bag, batch_bag, city):
    (d_live, v_live), (d_batch, v_batch) = trajectory(live_bag, city), trajectory(batch_bag, city)
    assert len(d_live) > 300 and len(d_batch) > 300
    # lane keeping: the camera + detector and the observation model give the same offsets (cm)
    assert np.mean(d_live) == pytest.approx(np.mean(d_batch), abs=0.006)
    assert np.percentile(d_live, 90) == pytest.approx(np.percentile(d_batch, 90), abs=0.01)
    # speed: cruise, turns and the stop at the line
    assert np.mean(v_live) == pytest.approx(np.mean(v_batch), rel=0.1)
    assert np.percentile(v_live, 75) == pytest.approx(np.percentile(v_batch, 75), rel=0.1)
    # not trivially equal: a lane-shifted or speeding car would fail the same checks
    assert not np.mean(v_live) == pytest.approx(0.5, rel=0.1)


def dataset(bag, out):
    r = subprocess.run(["minicity", "dataset", str(bag), "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    manifest = json.loads((out / "manifest.json").read_text())
    arrays = {}
    for split in ("train", "val", "test"):
        with np.load(out / f"{split}.npz") as z:
            arrays[split] = {k: (z[k].dtype.str, z[k].shape[1:], len(z[k])) for k in z.files}
    return manifest, arrays


def test_live_and_generated_bags_give_datasets_of_the_same_structure(live_bag, batch_bag, tmp_path):
    (m_live, a_live), (m_gen, a_gen) = dataset(live_bag, tmp_path / "live"), dataset(batch_bag, tmp_path / "gen")
    assert set(m_live) == set(m_gen)
    for key in ("version", "L", "rate_hz", "modes", "params"):
        assert m_live[key] == m_gen[key], key
    for split in ("train", "val", "test"):
        # same arrays with the same dtypes and per-window shapes ([L, 3] poses, labels, run ids...)
        assert {k: v[:2] for k, v in a_live[split].items()} == {k: v[:2] for k, v in a_gen[split].items()}
    # one run each, all of it nominal: the whole run lands in train (split by run, never by window);
    # (an occlusion over 1 s splits the run and costs its windows: seed 1's 1.7 s one leaves 40)
    for arrays in (a_live, a_gen):
        assert arrays["train"]["X"][2] > 30 and arrays["val"]["X"][2] == 0 and arrays["test"]["X"][2] == 0
    for out in (tmp_path / "live", tmp_path / "gen"):
        with np.load(out / "train.npz") as z:
            assert set(np.unique(z["mode"])) == {0} and not z["y"].any()      # nominal, safe
            assert np.isfinite(z["X"]).all() and z["X"].shape[1:] == (20, 3)
