"""The lane-observation model stands in for render + detector: trajectories must match statistically.

Same profile and seed, once with camera in the loop (CameraRenderer + the real LaneDetector, the
lane-offset hook in the detector) and once with the lane-observation model (map lines + measured
errors, the hook in simulated_detection): the mocap trajectories' lateral offset from the lane
centre and speed distributions agree.
"""
import numpy as np
import pytest

from minicity_experiments import generate as gen
from minicity_learning.bagio import read_bag
from minicity_common.map import load_map

RUN_S = 45.0


def lateral_and_speed(bag):
    city = load_map("minicity")
    s = read_bag(bag).streams["/vrpn_client_node/car1/pose"]
    t, p = s.t, s.poses
    d = []
    for x, y, yaw in p[::10]:                                  # 10 Hz is plenty
        if city.in_intersection(x, y) is None:
            d.append(city.nearest_lane(x, y, yaw)[2])
    k = slice(None, None, 20)
    v = np.hypot(*np.diff(p[k, :2], axis=0).T) / np.diff(t[k])
    return np.array(d), v


@pytest.mark.parametrize("mode", ["lane_shift"])
def test_camera_and_observation_model_trajectories_match(tmp_path, mode):
    params = gen.GenerateParams.from_yaml(gen.DEFAULT_CONFIG, run_minutes=RUN_S / 60)
    runs = {}
    for camera in (False, True):
        out = tmp_path / ("camera" if camera else "model")
        m = gen.generate(out, hours=RUN_S / 3600, modes=[mode], seed=3, workers=1, params=params,
                         camera=camera, progress=False)
        assert m["runs_ok"] == 1
        runs[camera] = lateral_and_speed(out / m["runs"][0]["bag"])
    (d_model, v_model), (d_cam, v_cam) = runs[False], runs[True]
    # lane_shift: the shifted outer line moves the car left of the centreline by ~s_bar/2 in both
    assert np.mean(d_model) > 0.02 and np.mean(d_cam) > 0.02
    assert np.mean(d_model) == pytest.approx(np.mean(d_cam), abs=0.02)
    assert np.std(d_model) == pytest.approx(np.std(d_cam), rel=0.5, abs=0.01)
    assert np.mean(v_model) == pytest.approx(np.mean(v_cam), rel=0.1)
