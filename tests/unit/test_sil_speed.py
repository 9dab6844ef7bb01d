"""The batch-SIL speed-ups give the same numbers as the straightforward computations they replace."""
import math

import numpy as np
import pytest

from minicity_experiments.driver import AutonomyDriver
from minicity_autonomy.planner import (Planner, PolylineNormals, _median, extract_lines, map_lane_lines,
                                       polyline_curvature, polyline_curvature_slice, polyline_gradient,
                                       polyline_normals, project_on_polyline)
from minicity_common.map import _PolygonTest, load_map
from minicity_sim.mocap import Mocap, MocapParams


@pytest.fixture(scope="module")
def city():
    return load_map("minicity")


def _random_paths(n=200, seed=0):
    rng = np.random.default_rng(seed)
    for k in range(n):
        m = int(rng.integers(2, 50))
        yield np.cumsum(rng.normal(size=(m, 2)) * 0.05, axis=0) + rng.normal(size=2)


def test_polyline_gradient_is_numpy_gradient():
    for pts in _random_paths():
        assert np.array_equal(polyline_gradient(pts), np.gradient(pts, axis=0))
    # hand-checked: x = 0, 1, 4 -> one-sided 1, central (4 - 0) / 2 = 2, one-sided 3
    assert polyline_gradient(np.array([[0.0, 0.0], [1.0, 0.0], [4.0, 0.0]]))[:, 0].tolist() == [1.0, 2.0, 3.0]


def test_normals_and_curvature_match_np_gradient_reference():
    for pts in _random_paths():
        t = np.gradient(pts, axis=0)
        t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
        np.testing.assert_allclose(polyline_normals(pts), np.column_stack((-t[:, 1], t[:, 0])), rtol=0, atol=1e-15)
        if len(pts) >= 3:
            d1 = np.gradient(pts, axis=0)
            d2 = np.gradient(d1, axis=0)
            ref = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.maximum(np.linalg.norm(d1, axis=1) ** 3, 1e-12)
            np.testing.assert_allclose(polyline_curvature(pts), ref, rtol=1e-14, atol=0)
    # a circle of radius 2 sampled finely: curvature 1/2 away from the ends
    a = np.linspace(0, 1.5, 300)
    assert np.allclose(polyline_curvature(np.column_stack((2 * np.cos(a), 2 * np.sin(a))))[2:-2], 0.5, atol=1e-4)


def test_curvature_slice_equals_full_curvature_slice():
    for pts in _random_paths(60, seed=1):
        n = len(pts)
        full = polyline_curvature(pts)
        for lo in range(n):
            for hi in range(lo + 1, n + 1):
                assert np.array_equal(polyline_curvature_slice(pts, lo, hi), full[lo:hi]), (n, lo, hi)
    with pytest.raises(ValueError, match="lo < hi"):
        polyline_curvature_slice(np.zeros((5, 2)), 3, 3)


def test_window_normals_equal_normals_of_the_window():
    for pts in _random_paths(60, seed=2):
        normals = PolylineNormals(pts)
        for a in range(len(pts) - 1):
            for b in range(a + 2, len(pts) + 1):
                assert np.array_equal(normals.window(a, b), polyline_normals(pts[a:b])), (len(pts), a, b)
    with pytest.raises(ValueError, match="window"):
        PolylineNormals(np.zeros((5, 2))).window(2, 3)


def test_map_lane_lines_with_precomputed_normals_is_unchanged(city):
    lane = city.lanes[city.road_lane_ids()[0]]
    centre = lane.centerline[10:60]
    pose = (*centre[5], float(lane.headings[5]))
    plain = map_lane_lines(centre, pose, city.lane_width, 0.03)
    fast = map_lane_lines(centre, pose, city.lane_width, 0.03, normals=polyline_normals(centre))
    assert plain.keys() == fast.keys() == {"center", "right"}
    for role in plain:
        assert np.array_equal(plain[role], fast[role])


def _project_reference(points, polyline):
    """Brute force: every point against every segment."""
    out_s, out_d = [], []
    cum = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(polyline, axis=0), axis=1))))
    for p in points:
        best = None
        for i in range(len(polyline) - 1):
            a, b = polyline[i], polyline[i + 1]
            ab = b - a
            L = max(np.linalg.norm(ab), 1e-12)
            u = min(max(np.dot(p - a, ab) / L**2, 0.0), 1.0)
            dist = np.linalg.norm(p - (a + u * ab))
            if best is None or dist < best[0]:
                t = ab / L
                best = (dist, cum[i] + u * L, t[0] * (p - a)[1] - t[1] * (p - a)[0])
        out_s.append(best[1])
        out_d.append(best[2])
    return np.array(out_s), np.array(out_d)


def test_project_on_polyline_matches_brute_force():
    # hand-checked: an L-shaped path, points beside each leg
    poly = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    s, d = project_on_polyline(np.array([[0.5, 0.2], [1.3, 0.5]]), poly)
    np.testing.assert_allclose(s, [0.5, 1.5])
    np.testing.assert_allclose(d, [0.2, -0.3])
    rng = np.random.default_rng(3)
    for pts in _random_paths(80, seed=3):
        q = rng.normal(size=(int(rng.integers(1, 12)), 2)) * 0.3 + pts.mean(axis=0)
        s, d = project_on_polyline(q, pts)
        rs, rd = _project_reference(q, pts)
        np.testing.assert_allclose(s, rs, atol=1e-12)
        np.testing.assert_allclose(d, rd, atol=1e-12)


def test_median_matches_numpy():
    rng = np.random.default_rng(4)
    for n in range(1, 40):
        v = rng.normal(size=n)
        assert _median(v) == float(np.median(v))
    assert _median(np.array([3.0, 1.0, 2.0, 10.0])) == 2.5
    assert math.isnan(_median(np.array([1.0, np.nan, 2.0])))


def test_extract_lines_array_fast_path_copies():
    pts = np.array([[0.3, 0.1, 9.0], [0.6, 0.12, 9.0], [0.9, 0.15, 9.0]])
    lines = extract_lines({"center": pts, "right": pts[:1]})
    assert set(lines) == {"center"}                       # a 1-point line is dropped
    assert np.array_equal(lines["center"], pts[:, :2])
    assert np.array_equal(lines["center"], extract_lines({"center": pts.tolist()})["center"])
    lines["center"][0, 0] = -1.0
    assert pts[0, 0] == 0.3                               # the caller's array is not aliased


def _frenet_reference(lane, x, y):
    p = lane.centerline
    a, ab = p[:-1], np.diff(p, axis=0)
    seg_len2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    q = np.array([x, y], float)
    t = np.clip(np.einsum("ij,ij->i", q - a, ab) / seg_len2, 0.0, 1.0)
    i = int(np.argmin(np.sum((q - (a + t[:, None] * ab)) ** 2, axis=1)))
    seg_len = math.sqrt(seg_len2[i])
    tx, ty = ab[i] / seg_len
    rx, ry = q - a[i]
    along = rx * tx + ry * ty
    if i == 0 and along < 0:
        s = along
    elif i == len(ab) - 1 and along > seg_len:
        s = lane.s[i] + along
    else:
        s = lane.s[i] + t[i] * seg_len
    return float(s), float(tx * ry - ty * rx)


def test_frenet_with_cached_segments_matches_reference(city):
    rng = np.random.default_rng(5)
    lo, hi = city._pts.min(axis=0) - 0.5, city._pts.max(axis=0) + 0.5
    for lid in city.lane_ids:
        lane = city.lanes[lid]
        for x, y in rng.uniform(lo, hi, size=(15, 2)):
            assert city.frenet(lid, x, y) == _frenet_reference(lane, x, y)
    # on the centreline, d = 0 and s is the sample's station
    lane = city.lanes[city.lane_ids[0]]
    s, d = city.frenet(lane.id, *lane.centerline[7])
    assert abs(d) < 1e-12 and abs(s - lane.s[7]) < 1e-12


def test_box_and_zone_lookups_match_polygon_tests(city):
    rng = np.random.default_rng(6)
    centres = np.array([it.center for it in city.intersections.values()])
    pts = np.vstack([c + rng.uniform(-1.0, 1.0, size=(300, 2)) for c in centres])
    hits = 0
    for x, y in pts:
        want = next((iid for iid, it in city.intersections.items() if _PolygonTest(it.box)([[x, y]])[0]), None)
        assert city.in_intersection(x, y) == want
        zone = next(((iid, a.lane_id) for iid, it in city.intersections.items() for a in it.approaches
                     if _PolygonTest(a.entrance_zone)([[x, y]])[0]), None)
        assert city.entrance_zone_of(x, y) == zone
        hits += want is not None
    assert 0 < hits < len(pts)


def test_localize_cache_returns_the_same_and_follows_route_changes(city):
    lane_id = city.road_lane_ids()[0]
    x, y, yaw = city.pose_at(lane_id, 0.5, 0.02)
    cached = Planner(city, rng=np.random.default_rng(0))
    fresh = Planner(city, rng=np.random.default_rng(0))
    first = cached._localize(x, y, yaw)
    route = list(cached.route)
    assert cached._localize(x, y, yaw) == first and cached.route == route
    assert fresh._localize(x, y, yaw) == first
    np.testing.assert_allclose(first, (0.5, 0.02), atol=1e-9)
    cached.route = []                                     # re-localize (generate's handover does this)
    assert cached._localize(x, y, yaw) == first and cached.route[0] == route[0]
    assert cached.route != route                          # planned afresh: the next scripted turns
    x2, y2, _ = city.pose_at(lane_id, 0.8, 0.0)           # a new pose is not served from the cache
    np.testing.assert_allclose(cached._localize(x2, y2, yaw), (0.8, 0.0), atol=1e-9)


def test_simulated_detection_equals_masked_window(city):
    drv = AutonomyDriver(city, rng=np.random.default_rng(1))
    lane_id = city.road_lane_ids()[2]
    for s in (0.3, 1.0, 2.0):
        pose = city.pose_at(lane_id, s, 0.01)
        got = drv.simulated_detection(pose)
        st_now, _ = drv.planner._localize(*pose)
        pts, st, box = drv.planner._route_polyline()
        window = (st >= st_now - 0.1) & (st <= st_now + 1.5)
        want = map_lane_lines(pts[window], pose, city.lane_width, drv.lane_offset, skip_mask=box[window])
        assert got.keys() == want.keys() and got
        for role in want:
            assert np.array_equal(got[role], want[role])


def test_mocap_sample_matches_body_pose_plus_noise():
    params = MocapParams(dropout_rate_per_s=20.0, occlusion_rate_per_s=0.0, outlier_rate_per_s=0.0,
                         swap_rate_per_s=0.0)      # the noise-and-dropout model (test_mocap tests the rest)
    poses = np.array([[1.0, 2.0, 3.1], [-0.5, 0.3, -3.1], [0.0, 0.0, 0.0]])
    mocap, rng = Mocap(params, 3, np.random.default_rng(8)), np.random.default_rng(8)
    until, was_visible = np.full(3, -np.inf), np.ones(3, bool)
    dropped = 0
    for k in range(400):
        t = k * 0.01
        visible, got = mocap.sample(t, poses)
        start = (rng.random(3) < params.dropout_rate_per_s / params.rate_hz) & was_visible & (t >= until)
        if np.any(start):
            until[start] = t + rng.uniform(*params.dropout_duration_s, int(start.sum()))
        want_visible = t >= until
        was_visible = want_visible
        want = mocap.body_poses(poses) + rng.normal(size=(3, 3)) * np.array(
            [params.position_noise_std_m, params.position_noise_std_m, params.yaw_noise_std_rad])
        want[:, 2] = (want[:, 2] + np.pi) % (2 * np.pi) - np.pi
        want[~want_visible] = np.nan
        assert np.array_equal(visible, want_visible)
        assert np.array_equal(got, want, equal_nan=True)
        dropped += int(np.count_nonzero(~visible))
    assert dropped > 0
