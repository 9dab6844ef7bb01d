"""Lane detector (minicity_autonomy.lane_detection) on rendered frames with ground truth and real images."""
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import yaml

from minicity_autonomy.lane_detection import (LaneDetector, lane_center_from_detection, lane_center_polyline,
                                              load_profile)
from minicity_experiments.ros_session import ROOT
from minicity_sim.camera import CameraModel, CameraRenderer

LANE_WIDTH = 0.37
REAL = ROOT.parent / "shared" / "external" / "lane_images"   # the shared data beside the checkout
needs_real_images = pytest.mark.usefixtures("shared_dir")    # a missing ../shared fails, never skips
ANNOTATIONS = Path(__file__).resolve().parents[1] / "data" / "lane_annotations.yaml"


def _straight(kind, y):
    xs = np.linspace(-3.0, 10.0, 60)
    return SimpleNamespace(kind=kind, points=np.column_stack([xs, np.full_like(xs, y)]), width_m=0.05, dashed=False)


@pytest.fixture(scope="module")
def camera():
    return CameraModel.default()


@pytest.fixture(scope="module")
def renderer(camera):
    # a straight two-lane road along world x: the car's lane between y = -W/2 (white) and +W/2 (yellow)
    marks = [_straight("white", -LANE_WIDTH / 2), _straight("yellow", LANE_WIDTH / 2),
             _straight("white", 1.5 * LANE_WIDTH)]
    return CameraRenderer(camera, marks, {"seed": 7})


@pytest.mark.parametrize("offset, yaw", [(0.0, 0.0), (0.06, 0.0), (-0.08, 0.0), (0.04, 0.12), (-0.05, -0.1)])
def test_rendered_lane_offset_and_heading(camera, renderer, offset, yaw):
    det = LaneDetector("minicity", camera)
    frame = det.detect(renderer.render(0.0, offset, yaw))
    assert {ln.role for ln in frame.lines} == {"center", "right"}
    lateral, heading, conf = lane_center_from_detection(frame, LANE_WIDTH)
    assert lateral == pytest.approx(offset, abs=0.02)
    assert heading == pytest.approx(yaw, abs=0.03)
    assert conf > 0.5
    right = frame.line("right").points_base_link
    # the right line is at world y = -W/2, i.e. base_link y = -(W/2 + offset) at x = 0 for yaw 0
    if yaw == 0.0:
        np.testing.assert_allclose(right[:, 1], -(LANE_WIDTH / 2 + offset), atol=0.02)


def test_failure_hook_shifts_outer_lines_only(camera, renderer):
    img = renderer.render(0.0, 0.0, 0.0, variation=False)
    nominal = LaneDetector("minicity", camera).detect(img)
    shifted = LaneDetector("minicity", camera, lateral_offset_m=0.1).detect(img)
    assert shifted.lateral_offset_m == 0.1 and nominal.lateral_offset_m == 0.0
    np.testing.assert_allclose(shifted.line("right").points_base_link[:, 1],
                               nominal.line("right").points_base_link[:, 1] + 0.1, atol=1e-6)
    np.testing.assert_allclose(shifted.line("center").points_base_link, nominal.line("center").points_base_link)
    # pixels re-projected: the shifted right line is left of the nominal one
    assert shifted.line("right").x1 < nominal.line("right").x1 - 5
    # a planner taking the middle of centre and right lines moves by offset / 2 (paper, lane shift)
    lat_nom = lane_center_from_detection(nominal, LANE_WIDTH)[0]
    lat_shift = lane_center_from_detection(shifted, LANE_WIDTH)[0]
    assert lat_nom - lat_shift == pytest.approx(0.05, abs=0.005)
    with pytest.raises(ValueError, match="camera model"):
        LaneDetector("minicity", None, lateral_offset_m=0.1)


def test_one_line_only_uses_half_lane_width(camera):
    renderer = CameraRenderer(camera, [_straight("white", -LANE_WIDTH / 2)], {"seed": 1})
    frame = LaneDetector("minicity", camera).detect(renderer.render(0.0, 0.03, 0.0))
    assert [ln.role for ln in frame.lines] == ["right"]
    assert 0.0 < frame.confidence <= 0.5
    lateral, _, _ = lane_center_from_detection(frame, LANE_WIDTH)
    assert lateral == pytest.approx(0.03, abs=0.02)
    centre = lane_center_polyline(frame, LANE_WIDTH, xs=[0.5, 1.0])
    np.testing.assert_allclose(centre[:, 1], -0.03, atol=0.02)


def test_no_lines_black_saturated_uniform(camera):
    det = LaneDetector("minicity", camera)
    for img, status in [(np.zeros((480, 640, 3), np.uint8), "black"),
                        (np.full((480, 640, 3), 255, np.uint8), "saturated"),
                        (np.full((480, 640, 3), 90, np.uint8), "uniform")]:
        frame = det.detect(img, want_debug=True)
        assert frame.lines == [] and frame.confidence == 0.0 and frame.status == status
        assert frame.debug_image is not None
    floor = np.random.default_rng(0).normal(90, 6, (480, 640, 3)).clip(0, 255).astype(np.uint8)
    frame = det.detect(floor)
    assert frame.lines == [] and frame.confidence == 0.0
    lateral, heading, conf = lane_center_from_detection(frame, LANE_WIDTH)
    assert np.isnan(lateral) and np.isnan(heading) and conf == 0.0


@pytest.mark.parametrize("img, match", [
    (np.zeros((480, 640), np.uint8), "HxWx3"),
    (np.zeros((480, 640, 4), np.uint8), "HxWx3"),
    (np.zeros((480, 640, 3), np.float32), "dtype"),
    (np.zeros((240, 320, 3), np.uint8), "calibration"),
    ("not an image", "numpy"),
])
def test_wrong_encoding_or_size_is_a_clear_error(camera, img, match):
    with pytest.raises(ValueError, match=match):
        LaneDetector("minicity", camera).detect(img)


def test_temporal_smoothing_and_reset(camera, renderer):
    det = LaneDetector("minicity", camera)
    a = det.detect(renderer.render(0.0, 0.0, 0.0, variation=False)).line("right").x1
    b_raw = LaneDetector("minicity", camera).detect(renderer.render(0.0, 0.02, 0.0, variation=False)).line("right").x1
    b = det.detect(renderer.render(0.0, 0.02, 0.0, variation=False)).line("right").x1
    alpha = det.profile["smoothing"]
    assert b == pytest.approx(alpha * a + (1 - alpha) * b_raw, abs=1e-6)
    det.reset()
    assert det.detect(renderer.render(0.0, 0.02, 0.0, variation=False)).line("right").x1 == pytest.approx(b_raw)
    # a lost line is not carried over: a black frame in between gives no lines
    assert det.detect(np.zeros((480, 640, 3), np.uint8)).lines == []


def test_profiles_load_and_bad_profile_is_named(tmp_path):
    for name in ("minicity", "udacity", "duckietown", "deeppicar"):
        assert load_profile(name)["name"] == name
    with pytest.raises(ValueError, match="known profiles"):
        load_profile("no_such_venue")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\ncolours: {white: {role: top, hsv_lo: [0,0,0], hsv_hi: [1,1,1]}}\n")
    with pytest.raises(ValueError, match="bad.yaml.*role"):
        load_profile(str(bad))


def test_debug_overlay_only_when_asked(camera, renderer):
    img = renderer.render(0.0, 0.0, 0.0)
    det = LaneDetector("minicity", camera)
    assert det.detect(img).debug_image is None
    overlay = det.detect(img, want_debug=True).debug_image
    assert overlay.shape == img.shape and not np.array_equal(overlay, img)


# ---------------------------------------------------------------------------------- real images
def _annotations():
    data = yaml.safe_load(ANNOTATIONS.read_text())
    return data["tol_frac"], data["images"]


@needs_real_images
@pytest.mark.parametrize("entry", _annotations()[1], ids=lambda e: Path(e["path"]).name)
def test_real_images_match_hand_annotations(entry):
    tol_frac = _annotations()[0]
    img = cv2.imread(str(REAL / entry["path"]))
    assert img is not None, entry["path"]
    frame = LaneDetector(entry["profile"]).detect(img)
    width = img.shape[1]
    checked = 0
    for role in ("left", "right", "center"):
        expected = entry.get(role)
        if expected is None:
            continue
        line = frame.line(role)
        assert line is not None, f"{entry['path']}: no {role} line"
        assert abs(line.x_at(entry["row"]) - expected) <= tol_frac * width, \
            f"{entry['path']}: {role} at row {entry['row']} is {line.x_at(entry['row']):.0f}, annotated {expected}"
        assert min(line.y1, line.y2) <= entry["row"] + 0.1 * img.shape[0]
        checked += 1
    assert checked and frame.confidence > 0.2


@needs_real_images
@pytest.mark.parametrize("profile", ["udacity", "duckietown", "deeppicar"])
def test_real_profiles_see_nothing_on_black(profile):
    frame = LaneDetector(profile).detect(np.zeros((480, 640, 3), np.uint8))
    assert frame.lines == [] and frame.confidence == 0.0


def test_lane_detector_node_yaml_documents_exactly_the_node_parameters(tmp_path):
    import dataclasses

    import yaml

    from minicity_autonomy.lane_detection import LaneDetectorNodeParams
    from minicity_autonomy.package_paths import CONFIG_DIR
    from minicity_common.params import load_params_yaml

    path = CONFIG_DIR / "lane_detector.yaml"
    documented = set(yaml.safe_load(path.read_text()))
    assert documented == {f.name for f in dataclasses.fields(LaneDetectorNodeParams)}
    assert load_params_yaml(LaneDetectorNodeParams, path) == LaneDetectorNodeParams()
    bad = tmp_path / "lane_detector.yaml"
    bad.write_text("profile: minicity\nmin_confidence: 0.3\n")
    with pytest.raises(ValueError, match=r"lane_detector\.yaml.*min_confidence"):
        load_params_yaml(LaneDetectorNodeParams, bad)


def test_the_camera_never_steers_a_car_off_its_route_on_the_roundabout():
    """City render + OpenCV detector + planner along a route round R1 (east entry, past the north
    exit, out west). The ring splits and merges at every arm, so the camera's lines there lead into
    the exits (measured up to 16 cm off the route before this rule: the live 6-car city's car6 took
    the north exit on every lap and circled the block 5 times). On the ring and its connectors the
    path is the map's; on the road before it the detection still moves it (here the lane-shift
    failure's shifted lines: s_bar = 0.1 m moves the path about s_bar / 2 to the left)."""
    from minicity_autonomy.planner import Planner, PlannerParams
    from minicity_common.map import load_map

    city = load_map("city")
    config = ROOT / "src"
    camera = CameraModel.from_yaml(config / "minicity_sim/config/camera/front_camera_320x240.yaml",
                                   config / "minicity_common/config/camera/front_camera_mount.yaml")
    render = CameraRenderer(camera, city.markings,
                            yaml.safe_load((config / "minicity_sim/config/camera/render.yaml").read_text()))
    route = ["R1_block_cw", "R1.east.entry", "R1.ring.east.north", "R1.ring.north", "R1.ring.north.west",
             "R1.west.exit", "R1_to_I3"]
    for shift in (0.0, 0.1):
        detector = LaneDetector(load_profile("minicity"), camera, lateral_offset_m=shift)
        planner = Planner(city, PlannerParams(route_mode="scripted"), route=list(route))
        on_road, on_ring, t = [], [], 0.0
        for lid, lo, hi in [("R1_block_cw", 0.6, 0.95), *((lid, 0.0, 1.0) for lid in route[1:6])]:
            lane = city.lanes[lid]
            for k in range(int(lo * (len(lane.s) - 1)), int(hi * (len(lane.s) - 1)) + 1, 3):
                (x, y), yaw = lane.centerline[k], lane.headings[k]
                t += 0.05
                out = planner.plan(t, (x, y, yaw), detector.detect(render.render(x, y, yaw)))
                (on_ring if city.lanes[out.lane_id].roundabout_id else on_road).append(out)
        assert all(not o.used_detection and o.lane_correction == 0.0 for o in on_ring), shift
        assert {o.lane_id for o in on_ring} >= {"R1.east.entry", "R1.ring.east.north", "R1.ring.north"}
        road = [o.lane_correction for o in on_road if o.lane_id == "R1_block_cw" and o.used_detection]
        assert len(road) >= 3                                       # the road before the ring: lines used
        assert np.median(road) == pytest.approx(shift / 2, abs=0.02), shift
