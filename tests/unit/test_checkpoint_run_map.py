"""A checkpoint trained on the figure-eight runs on the map of its intersection computer: its lane-frame
features are computed on that map's lanes (issue 15), the checkpoint's map name is kept as information."""
import numpy as np
import pytest

from intersection_manager.checkpoint import SHIPPED_MODELS_DIR, load_detector
from intersection_manager.preprocessing import to_lane_frame
from minicity_common.map import load_map

FIGURE_EIGHT_GRU = SHIPPED_MODELS_DIR / "figure8" / "gru.safetensors"     # trained on map minicity


def _windows_along(city_map, lane_id, L=20, rate_hz=2.0, speed=0.3, offset_m=0.0):
    """One window of L poses driving lane ``lane_id`` of ``city_map`` at ``speed`` m/s, offset_m left."""
    lane = city_map.lanes[lane_id]
    s = 0.5 + np.arange(L) * speed / rate_hz
    assert s[-1] < lane.length
    return np.array([[city_map.pose_at(lane_id, si, offset_m) for si in s]])


def test_lane_frame_network_uses_the_map_it_runs_on():
    city = load_map("city")
    trained = load_detector(FIGURE_EIGHT_GRU)
    assert trained.preprocessor.anchor == "lane" and trained.preprocessor.map_name == "minicity"
    on_city = load_detector(FIGURE_EIGHT_GRU, map_name="city")
    assert on_city.preprocessor.map_name == "city" and on_city.trained_map_name == "minicity"
    assert trained.trained_map_name == "minicity"

    X = _windows_along(city, "I1_to_I2", offset_m=0.05)       # 5 cm left of a city lane centre
    feats = to_lane_frame(X, on_city.preprocessor.map_name)
    np.testing.assert_allclose(feats[0, :, 1], 0.05, atol=0.005)     # lateral offset from the city lane
    np.testing.assert_allclose(feats[0, :, 2], 0.0, atol=0.02)       # heading error
    np.testing.assert_allclose(feats[0, -1, 0], 0.0)
    np.testing.assert_allclose(feats[0, 0, 0], -19 * 0.15, atol=1e-6)  # distance travelled
    # the figure-eight's lanes do not describe the city: the same window is far off them there
    wrong = to_lane_frame(X, trained.preprocessor.map_name)
    assert np.abs(wrong[0, :, 1] - 0.05).max() > 0.1 or np.abs(wrong[0, :, 2]).max() > 0.3
    # the detector's transform is the city's: identical to standardizing the city features
    p = on_city.preprocessor
    expected = ((feats - np.asarray(p.mean)) / np.asarray(p.std)).astype(np.float32)
    np.testing.assert_allclose(p.transform(X), expected, rtol=1e-6)
    assert 0.0 <= float(on_city.predict_proba(X)[0]) <= 1.0


def test_run_map_is_checked_and_baselines_need_none():
    with pytest.raises((OSError, ValueError)):
        load_detector("gru", map_name="atlantis")
    assert load_detector("gru", map_name="minicity").preprocessor.map_name == "minicity"
    baseline = load_detector("speed-threshold", map_name="city")     # no map: loads unchanged
    assert baseline.name
    shipped = load_detector("gru")                                   # the shipped one: trained on the city
    assert shipped.trained_map_name == "city" and shipped.preprocessor.map_name == "city"
