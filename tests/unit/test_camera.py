"""CameraModel (pinhole + ground homography) and CameraRenderer of minicity_sim.camera."""
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from minicity_sim.camera import CameraModel, CameraRenderer, DEFAULT_EXTRINSICS, DEFAULT_INTRINSICS


def _line(kind, y, x0=-2.0, x1=8.0, width=0.05, dashed=False):
    xs = np.linspace(x0, x1, 40)
    return SimpleNamespace(kind=kind, points=np.column_stack([xs, np.full_like(xs, y)]), width_m=width, dashed=dashed)


def _hand_projection(x, y, fx, fy, cx, cy, cam_x, cam_z, pitch):
    """Pinhole projection written out for a camera at (cam_x, 0, cam_z) pitched down by `pitch`."""
    dx, dz = x - cam_x, 0.0 - cam_z
    depth = dx * np.cos(pitch) - dz * np.sin(pitch)   # along the optical axis
    down = -dx * np.sin(pitch) - dz * np.cos(pitch)   # optical y (image down)
    right = -y                                        # optical x (image right)
    return cx + fx * right / depth, cy + fy * down / depth


def test_default_calibration_sees_the_lane_ahead():
    cam = CameraModel.default()
    assert (cam.width, cam.height) == (640, 480)
    near = cam.pixel_to_ground([[320, 479]])[0]
    assert 0.2 < near[0] < 0.45
    uv = cam.ground_to_pixel([[2.5, 0.0], [0.6, 0.185], [0.6, -0.185]])
    assert np.all((uv[:, 0] >= 0) & (uv[:, 0] < 640) & (uv[:, 1] >= 0) & (uv[:, 1] < 480))


def test_ground_point_projects_to_hand_computed_pixel():
    cam = CameraModel(640, 480, [[330, 0, 320], [0, 330, 240], [0, 0, 1]], mount=(0.25, 0, 0.18, 0, 0.42, 0))
    for x, y in [(1.0, 0.0), (0.8, 0.185), (2.0, -0.3)]:
        u, v = _hand_projection(x, y, 330, 330, 320, 240, 0.25, 0.18, 0.42)
        np.testing.assert_allclose(cam.ground_to_pixel([[x, y]])[0], [u, v], atol=1e-6)
    # straight ahead on the optical axis: the principal point
    d = 0.18 / np.tan(0.42)
    np.testing.assert_allclose(cam.ground_to_pixel([[0.25 + d, 0.0]])[0], [320, 240], atol=1e-6)


def test_pixel_to_ground_inverts_and_sky_is_nan():
    cam = CameraModel.default()
    xy = np.array([[0.5, 0.1], [1.5, -0.4], [3.0, 0.2]])
    np.testing.assert_allclose(cam.pixel_to_ground(cam.ground_to_pixel(xy)), xy, atol=1e-9)
    assert np.all(np.isnan(cam.pixel_to_ground([[320, 5]])))      # above the horizon
    assert cam.horizon_row() == pytest.approx(240 - 330 * np.tan(0.42), abs=1e-6)


def test_camera_info_dict_fields():
    info = CameraModel.default().camera_info_dict()
    assert info["width"] == 640 and info["height"] == 480 and len(info["K"]) == 9 and len(info["P"]) == 12
    assert info["K"][0] == 330.0 and info["distortion_model"] == "plumb_bob"


def _write(tmp_path, name, data):
    path = Path(tmp_path) / name
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("mutate, key", [
    (lambda d: d.pop("camera_matrix"), "camera_matrix"),
    (lambda d: d["camera_matrix"].update(data=[-330.0, 0, 320, 0, 330, 240, 0, 0, 1]), "focal"),
    (lambda d: d["camera_matrix"].update(data=[330.0, 0, 320, 0, 330, 240]), "camera_matrix"),
    (lambda d: d.pop("image_width"), "image_width"),
])
def test_bad_intrinsics_name_file_and_key(tmp_path, mutate, key):
    data = yaml.safe_load(Path(DEFAULT_INTRINSICS).read_text())
    mutate(data)
    path = _write(tmp_path, "bad_intrinsics.yaml", data)
    with pytest.raises(ValueError, match=key) as err:
        CameraModel.from_yaml(path, DEFAULT_EXTRINSICS)
    assert "bad_intrinsics.yaml" in str(err.value)


def test_camera_looking_above_horizon_is_rejected(tmp_path):
    mount = yaml.safe_load(Path(DEFAULT_EXTRINSICS).read_text())
    mount["pitch"] = -0.8
    path = _write(tmp_path, "up_mount.yaml", mount)
    with pytest.raises(ValueError, match="pitch.*horizon") as err:
        CameraModel.from_yaml(DEFAULT_INTRINSICS, path)
    assert "up_mount.yaml" in str(err.value)
    mount.pop("pitch")
    with pytest.raises(ValueError, match="missing key 'pitch'"):
        CameraModel.from_yaml(DEFAULT_INTRINSICS, _write(tmp_path, "m.yaml", mount))


def test_renderer_draws_marking_at_projected_pixel():
    cam = CameraModel.default()
    renderer = CameraRenderer(cam, [_line("yellow", 0.185), _line("white", -0.185)], {"floor_texture_std": 0.0})
    img = renderer.render(0.0, 0.0, 0.0, variation=False)
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    for x, y, bgr in [(1.0, 0.185, (30, 200, 235)), (1.0, -0.185, (235, 235, 235)), (1.0, 0.0, (88, 90, 92))]:
        u, v = cam.ground_to_pixel([[x, y]])[0]
        np.testing.assert_allclose(img[int(round(v)), int(round(u))], bgr, atol=12)
    # the car moved 0.1 m left in the world: the yellow line moves right in the image
    moved = renderer.render(0.0, 0.1, 0.0, variation=False)
    u, v = cam.ground_to_pixel([[1.0, 0.085]])[0]
    np.testing.assert_allclose(moved[int(round(v)), int(round(u))], (30, 200, 235), atol=12)


def test_renderer_variation_is_seeded_and_bounded():
    cam = CameraModel.default()
    marks = [_line("white", -0.185, dashed=True)]
    a = CameraRenderer(cam, marks, {"seed": 3}).render(0, 0, 0)
    b = CameraRenderer(cam, marks, {"seed": 3}).render(0, 0, 0)
    c = CameraRenderer(cam, marks, {"seed": 4}).render(0, 0, 0)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    with pytest.raises(ValueError, match="marking kind"):
        CameraRenderer(cam, [_line("blue", 0.0)])


def test_renderer_on_the_real_map():
    from minicity_common.map import load_map
    city = load_map()
    cam = CameraModel.default()
    renderer = CameraRenderer(cam, city.markings)
    lane_id = city.road_lane_ids()[0]
    x, y, yaw = city.pose_at(lane_id, 0.5)[:3]
    img = renderer.render(x, y, yaw, variation=False)
    ground = img[int(cam.horizon_row()) + 20:]
    yellowish = (ground[:, :, 2] > 180) & (ground[:, :, 0] < 100)
    whitish = ground.min(axis=2) > 180
    assert yellowish.sum() > 500 and whitish.sum() > 500


SIL_INTRINSICS = Path(__file__).resolve().parents[2] / "src" / "minicity_sim" / "config" / "camera" / "front_camera_320x240.yaml"


def test_sil_calibration_is_the_default_camera_binned_2x2():
    full, half = (yaml.safe_load(p.read_text()) for p in (Path(DEFAULT_INTRINSICS), SIL_INTRINSICS))
    assert (half["image_width"], half["image_height"]) == (full["image_width"] // 2, full["image_height"] // 2)
    for key in ("camera_matrix", "projection_matrix"):
        scale = np.ones(len(full[key]["data"]))
        scale[-1 if key == "camera_matrix" else -2] = 2.0     # K[2,2] / P[2,2] stay 1
        np.testing.assert_allclose(np.asarray(half[key]["data"]) * 2 / scale, full[key]["data"], err_msg=key)
    assert half["distortion_coefficients"] == full["distortion_coefficients"]


def test_sil_render_is_the_full_resolution_render_downscaled():
    """What the lane detector works on (it downscales to 320 px) is the same from the 320x240 SIL
    camera as from a 640x480 one: the same rays, within rounding; variation scaled to match."""
    import cv2
    from minicity_common.map import load_map
    city = load_map()
    full = CameraRenderer(CameraModel.default(), city.markings)
    half_cam = CameraModel.from_yaml(SIL_INTRINSICS, DEFAULT_EXTRINSICS)
    half = CameraRenderer(half_cam, city.markings)
    assert half.render(0, 0, 0).shape == (240, 320, 3)
    for lane_id in city.road_lane_ids()[:4]:
        x, y, yaw = city.pose_at(lane_id, 0.8)[:3]
        a = cv2.resize(full.render(x, y, yaw, variation=False), (320, 240), interpolation=cv2.INTER_AREA)
        b = half.render(x, y, yaw, variation=False)
        assert np.abs(a.astype(int) - b).mean() < 3.0            # grey levels; marking vs floor is ~140
        painted = (a.min(axis=2) > 180) | ((a[:, :, 2] > 180) & (a[:, :, 0] < 100))
        assert painted.sum() > 200
        assert (((b.min(axis=2) > 180) | ((b[:, :, 2] > 180) & (b[:, :, 0] < 100))) == painted).mean() > 0.98
    # per-pixel noise: the 320 camera's is the 640 camera's averaged over 2x2 pixels
    flat = [SimpleNamespace(kind="white", points=np.array([[50.0, 50.0], [51.0, 50.0]]), width_m=0.05, dashed=False)]
    quiet = {"gain_range": [1.0, 1.0], "offset_range": [0.0, 0.0], "blur_sigma_range": [0.0, 0.0],
             "floor_texture_std": 0.0, "noise_bank": 1}
    noise_full = cv2.resize(CameraRenderer(CameraModel.default(), flat, quiet).render(0, 0, 0), (320, 240),
                            interpolation=cv2.INTER_AREA)[200:, :, 0].std()
    noise_half = CameraRenderer(half_cam, flat, quiet).render(0, 0, 0)[200:, :, 0].std()
    assert noise_half == pytest.approx(noise_full, rel=0.25) and noise_half > 0.5
