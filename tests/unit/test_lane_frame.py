import numpy as np
import pytest

from intersection_manager.lane_frame import LaneFrame
from intersection_manager.preprocessing import Preprocessor, to_lane_frame
from minicity_sim.map import load_map


@pytest.fixture(scope="module")
def city():
    return load_map("minicity")


def test_lateral_offset_and_heading_error_against_the_map(city):
    frame = LaneFrame(city)
    lane = city.lanes[city.intersections["I0"].approaches[0].lane_id]
    pts = [city.pose_at(lane.id, s, d) for s, d in ((0.5, 0.0), (1.0, 0.06), (1.5, -0.04))]
    xy = np.array([p[:2] for p in pts])
    yaw = np.array([p[2] for p in pts]) + np.array([0.0, 0.1, -0.05])
    d, err = frame.project(xy, yaw)
    np.testing.assert_allclose(d, [0.0, 0.06, -0.04], atol=2e-3)
    np.testing.assert_allclose(err, [0.0, 0.1, -0.05], atol=0.02)


def test_opposite_direction_lane_is_not_chosen(city):
    """At the opposite lane's centre: d ~ +lane width driving our way, d ~ 0 driving the other way."""
    frame = LaneFrame(city)
    lane = city.lanes[city.intersections["I0"].approaches[0].lane_id]
    x, y, h = city.pose_at(lane.id, 1.0, city.lane_width)   # the centre of the opposite lane
    d_same, _ = frame.project([[x, y]], [h])
    d_opposite, err = frame.project([[x, y]], [h + np.pi])
    assert abs(d_same[0] - city.lane_width) < 0.01
    assert abs(d_opposite[0]) < 0.01 and abs(err[0]) < 0.05


def test_lane_features_are_invariant_to_yaw_wrapping(city):
    lane = city.lanes[city.intersections["I0"].approaches[0].lane_id]
    win = np.array([city.pose_at(lane.id, 0.1 + 0.15 * k, 0.02) for k in range(20)])
    wrapped = win.copy()
    wrapped[:, 2] = np.where(wrapped[:, 2] > 0, wrapped[:, 2] - 2 * np.pi, wrapped[:, 2] + 2 * np.pi)
    np.testing.assert_allclose(to_lane_frame(win[None], "minicity"), to_lane_frame(wrapped[None], "minicity"),
                               atol=1e-9)
    travelled = to_lane_frame(win[None], "minicity")[0, :, 0]
    chords = np.hypot(*np.diff(win[:, :2], axis=0).T)
    assert travelled[-1] == 0.0 and travelled[0] == pytest.approx(-chords.sum(), rel=1e-9)


def test_preprocessor_round_trip_keeps_the_map(city):
    lane = city.lanes[city.intersections["I0"].approaches[0].lane_id]
    X = np.array([[city.pose_at(lane.id, 0.1 + 0.15 * k + j, 0.0) for k in range(20)] for j in range(5)])
    pre = Preprocessor("sequence", 20, 2.0, "lane", "minicity").fit(X)
    again = Preprocessor.from_dict(pre.to_dict())
    assert again.map_name == "minicity" and again.anchor == "lane"
    np.testing.assert_array_equal(pre.transform(X), again.transform(X))
