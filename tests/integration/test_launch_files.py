"""Every system launch file parses with real roslaunch, names the nodes we expect, and the RViz
config shows the topics the nodes publish."""
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
EXPECTED = {
    "sil.launch": {"/minicity_sim", "/car1/camera_sim", "/car2/camera_sim"},   # one camera per car
    "car.launch": {"/car1/failure_manager", "/car1/lane_detector", "/car1/autonomy", "/car1/noisy_driver",
                   "/car1/command_mux"},
    # with the required intersection_id:=I1 vehicles:=[car1]
    "intersection.launch": {"/intersection/I1/failure_detector", "/intersection/I1/reservation_manager"},
    "record.launch": {"/recorder"},
    # the default map is the city: one intersection computer per intersection
    "minicity_sil.launch": {"/minicity_sim", "/car1/autonomy", "/car2/command_mux", "/intersection/I1/failure_detector",
                            "/intersection/I2/reservation_manager", "/intersection/I3/failure_detector"},
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_launch_file_parses_and_names_its_nodes(name):
    args = ["intersection_id:=I1", "vehicles:=[car1]"] if name == "intersection.launch" else []
    out = subprocess.run(["roslaunch", "--nodes", str(ROOT / "launch" / name), *args], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert EXPECTED[name] <= set(out.stdout.split())


def test_hardware_car_remaps_to_the_real_driver_topics():
    out = subprocess.run(["roslaunch", "--dump-params", str(ROOT / "launch" / "car.launch"), "sim:=false"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    params = yaml.safe_load(out.stdout)
    assert params["/car1/autonomy/synthetic_manual_driver"] is False
    assert params["/car1/autonomy/planner/perception_timeout"] == 0.5     # the planner.yaml default, kept
    out = subprocess.run(["roslaunch", "--dump-params", str(ROOT / "launch" / "car.launch"), "sim:=false",
                          "perception_timeout:=0"], capture_output=True, text=True)
    assert yaml.safe_load(out.stdout)["/car1/autonomy/planner/perception_timeout"] == 0


def test_rviz_config_shows_the_detector_markers():
    cfg = yaml.safe_load((ROOT / "launch" / "minicity.rviz").read_text())
    topics = {d.get("Marker Topic") or d.get("Topic") for d in cfg["Visualization Manager"]["Displays"]}
    assert "/intersection/I0/markers" in topics and "/car1/plan/path" in topics


def test_real_car_has_failure_injection_off_unless_allowed():
    def params(*args):
        out = subprocess.run(["roslaunch", "--dump-params", str(ROOT / "launch" / "car.launch"), *args],
                             capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
        return yaml.safe_load(out.stdout)
    nodes = ("failure_manager", "autonomy", "noisy_driver")
    for args, allowed in ((("sim:=true",), True), (("sim:=false",), False),
                          (("sim:=false", "allow_failure_injection:=true"), True)):
        p = params(*args)
        assert all(p[f"/car1/{n}/allow_failure_injection"] is allowed for n in nodes), args
