"""``minicity calibrate``: drive-train values from mocap bags of a simulated car with known true values,
written into the car's calibration yaml; camera intrinsics from a camera_calibration archive."""
import io
import math
import shutil
import tarfile

import numpy as np
import pytest

from minicity_common.params import load_params_yaml
from minicity_experiments.cli import main
from minicity_hardware.cars import CARS_DIR
from minicity_hardware.vesc import VescParams
from minicity_learning.bagio import BagWriter

TOPIC = "/vrpn_client_node/car1/pose"


@pytest.fixture
def cars(tmp_path):
    shutil.copytree(CARS_DIR / "car1", tmp_path / "car1")
    return tmp_path


def record_drive(path, speed, wheel_angle, wheelbase=0.33, seconds=6.0, rate=120.0, seed=0):
    """A mocap bag of a bicycle-model car: 0.3 s standing, constant speed/angle, 0.3 s braking; 1 mm noise."""
    rng = np.random.default_rng(seed)
    x = y = yaw = 0.0
    with BagWriter(path) as w:
        for k in range(int(seconds * rate)):
            t = 10.0 + k / rate
            v = 0.0 if t < 10.3 or t > 10.0 + seconds - 0.3 else speed
            x += v * math.cos(yaw) / rate
            y += v * math.sin(yaw) / rate
            yaw += v * math.tan(wheel_angle) / wheelbase / rate
            w.write_pose(TOPIC, t, x + rng.normal(0, 0.001), y + rng.normal(0, 0.001), yaw + rng.normal(0, 0.002))


def test_steering_offset_speed_gain_and_steering_gain_recover_the_true_car(cars, tmp_path, capsys):
    p = load_params_yaml(VescParams, cars / "car1" / "vesc.yaml")
    true_offset, true_erpm_gain, true_servo_gain = 0.55, 5000.0, -1.0
    # 1. straight ahead commanded: the servo sits at the file's offset, the car drives a slight arc
    record_drive(tmp_path / "straight.bag", 0.5, (p.steering_angle_to_servo_offset - true_offset) / p.steering_angle_to_servo_gain)
    assert main(["calibrate", "steering-offset", "--car", "car1", "--bag", str(tmp_path / "straight.bag"),
                 "--cars-dir", str(cars)]) == 0
    p = load_params_yaml(VescParams, cars / "car1" / "vesc.yaml")
    assert p.steering_angle_to_servo_offset == pytest.approx(true_offset, abs=0.002)
    # 2. 0.5 m/s commanded: the ERPM sent moves the car at erpm / true gain
    record_drive(tmp_path / "speed.bag", p.speed_to_erpm_gain * 0.5 / true_erpm_gain, 0.0)
    assert main(["calibrate", "speed-gain", "--car", "car1", "--bag", str(tmp_path / "speed.bag"), "--speed", "0.5",
                 "--cars-dir", str(cars)]) == 0
    p = load_params_yaml(VescParams, cars / "car1" / "vesc.yaml")
    assert p.speed_to_erpm_gain == pytest.approx(true_erpm_gain, rel=0.01)
    # 3. 0.3 rad commanded (offset right now): the servo position drives the true gain's angle, on a circle
    servo = (1.2135 * -1) * 0.3 + p.steering_angle_to_servo_offset
    record_drive(tmp_path / "circle.bag", 0.5, (servo - true_offset) / true_servo_gain, seconds=12.0)
    assert main(["calibrate", "steering-gain", "--car", "car1", "--bag", str(tmp_path / "circle.bag"),
                 "--steering-angle", "0.3", "--cars-dir", str(cars)]) == 0
    p = load_params_yaml(VescParams, cars / "car1" / "vesc.yaml")
    assert p.steering_angle_to_servo_gain == pytest.approx(true_servo_gain, rel=0.01)
    out = capsys.readouterr().out
    assert "circle diameter" in out and "wrote" in out
    text = (cars / "car1" / "vesc.yaml").read_text()
    assert "# servo units per rad" in text and "# ERPM per m/s" in text       # comments kept


def test_bad_inputs_are_refused_before_writing(cars, tmp_path, capsys):
    before = (cars / "car1" / "vesc.yaml").read_text()
    record_drive(tmp_path / "still.bag", 0.0, 0.0)
    cases = [(["steering-offset", "--car", "car9"], "cars with one: ['car1']"),
             (["speed-gain", "--car", "car1", "--bag", str(tmp_path / "still.bag")], "needs --speed"),
             (["speed-gain", "--car", "car1", "--bag", str(tmp_path / "still.bag"), "--speed", "0.5"], "hardly moves"),
             (["steering-offset", "--car", "car1", "--bag", str(tmp_path / "still.bag"), "--topic", "/x/pose"],
              "no poses on /x/pose"),
             (["steering-offset", "--car", "car1", "--bag", str(tmp_path / "missing.bag")], "missing.bag")]
    for argv, words in cases:
        assert main(["calibrate", *argv, "--cars-dir", str(cars)]) == 2
        assert words in capsys.readouterr().err
    record_drive(tmp_path / "reversed.bag", 0.5, -0.2)
    assert main(["calibrate", "steering-gain", "--car", "car1", "--bag", str(tmp_path / "reversed.bag"),
                 "--steering-angle", "0.3", "--cars-dir", str(cars)]) == 2
    assert "servo reversed" in capsys.readouterr().err
    assert (cars / "car1" / "vesc.yaml").read_text() == before


def test_camera_intrinsics_from_the_calibrator_archive(cars, tmp_path):
    ost = (CARS_DIR / "car1" / "camera_intrinsics.yaml").read_text().replace("330.0, 0.0, 320.0", "341.5, 0.0, 318.2")
    archive = tmp_path / "calibrationdata.tar.gz"
    with tarfile.open(archive, "w:gz") as tar:
        info = tarfile.TarInfo("ost.yaml")
        info.size = len(ost.encode())
        tar.addfile(info, io.BytesIO(ost.encode()))
    assert main(["calibrate", "camera", "--car", "car1", "--calibration", str(archive), "--cars-dir", str(cars)]) == 0
    assert "341.5, 0.0, 318.2" in (cars / "car1" / "camera_intrinsics.yaml").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text("image_width: 640\n")
    assert main(["calibrate", "camera", "--car", "car1", "--calibration", str(bad), "--cars-dir", str(cars)]) == 2
