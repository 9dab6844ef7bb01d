import numpy as np
import pytest

from intersection_manager.lane_frame import LaneFrame, ProjectionMemo
from intersection_manager.preprocessing import Preprocessor, to_lane_frame
from minicity_common.map import load_map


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


def _poses(rng, n):
    city = load_map("minicity")
    lane = city.lanes[sorted(city.lanes)[0]]
    k = rng.integers(0, len(lane.centerline), n)
    xy = np.asarray(lane.centerline)[k] + rng.normal(0, 0.03, (n, 2))
    return np.column_stack([xy, np.asarray(lane.headings)[k] + rng.normal(0, 0.1, n)])


def test_memoized_projection_equals_direct_and_reuses_poses():
    frame = LaneFrame(load_map("minicity"))
    poses = _poses(np.random.default_rng(1), 500)
    direct = frame._project(poses[:, :2], poses[:, 2])
    d, err = frame.project(poses[:, :2], poses[:, 2])
    assert frame.memo.misses == 500 and frame.memo.hits == 0
    # the same poses again, shuffled and mixed with new ones: old ones are hits, values identical
    more = _poses(np.random.default_rng(2), 100)
    mixed = np.concatenate([poses[::-1], more])
    d2, err2 = frame.project(mixed[:, :2], mixed[:, 2])
    assert frame.memo.hits == 500 and frame.memo.misses == 600
    np.testing.assert_array_equal(d2[:500], d[::-1])
    np.testing.assert_array_equal(err2[:500], err[::-1])
    np.testing.assert_array_equal(np.column_stack([d, err]), np.column_stack(direct))
    d_more, err_more = frame._project(more[:, :2], more[:, 2])
    np.testing.assert_array_equal(d2[500:], d_more)


def test_memo_is_exact_under_hash_collisions_and_bounded():
    calls = []

    def fn(p):
        calls.append(len(p))
        return p[:, :2].sum(axis=1, keepdims=True)

    memo = ProjectionMemo(fn, 1, capacity=64)
    memo._hash = lambda poses: np.zeros(len(poses), np.uint64)     # every pose collides
    poses = np.random.default_rng(0).normal(size=(10, 3))
    np.testing.assert_array_equal(memo(poses)[:, 0], poses[:, :2].sum(axis=1))
    np.testing.assert_array_equal(memo(poses[::-1])[:, 0], poses[::-1, :2].sum(axis=1))
    bounded = ProjectionMemo(fn, 1, capacity=64)
    for k in range(10):
        chunk = np.random.default_rng(k + 10).normal(size=(50, 3))
        np.testing.assert_array_equal(bounded(chunk)[:, 0], chunk[:, :2].sum(axis=1))
        assert len(bounded._keys) <= 64
