"""The car profile of the setup (scripts/venv.sh, make setup-car) and the car tests' runner
(scripts/run_car_tests.sh): one place for the versions, a car venv without the offline stack, and a
runner that fails rather than skips."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hang_guard import hang_guard
from packaging.markers import default_environment
from packaging.requirements import Requirement

from minicity_experiments.ros_session import ROOT

CAR_FILES = ("requirements-car.txt", "requirements-car-test.txt")
OFFLINE = {"torch", "ncps", "rosbags", "matplotlib", "tqdm", "safetensors"}
# the car computers' Pythons: Noetic's (Ubuntu 20.04) and Debian 12's
PYTHONS = ("3.8", "3.11")
# the ROS Python, which the project venv running these tests was made from (scripts/setup.sh)
ROS_PYTHON = str(Path(sys.base_prefix) / "bin" / "python3")


def requirement_lines(name):
    lines = (line.split("#", 1)[0].strip() for line in (ROOT / name).read_text().splitlines())
    return [Requirement(line) for line in lines if line]


def pins_for(python):
    env = dict(default_environment(), python_version=python, python_full_version=python + ".0")
    pins = {}
    for req in requirement_lines("requirements.txt"):
        if req.marker is None or req.marker.evaluate(env):
            assert req.name not in pins, f"{req.name} pinned twice for Python {python}"
            assert len(req.specifier) == 1 and next(iter(req.specifier)).operator == "==", req
            pins[req.name] = next(iter(req.specifier)).version
    return pins


def test_every_car_package_has_one_pin_per_car_python_in_requirements_txt():
    names = [req for name in CAR_FILES for req in requirement_lines(name)]
    assert {req.name for req in requirement_lines("requirements-car.txt")} >= {"numpy", "scipy", "opencv-python-headless"}
    for req in names:          # names only: a version or marker here would be a second place for it
        assert not req.specifier and req.marker is None and not req.extras, f"{req}: versions go in requirements.txt"
    assert not OFFLINE & {req.name for req in names}
    # rospy's compiled imports: the ROS Python has the distribution's, the py3.8 venv pins them
    from_distribution = {"pyyaml": "yaml", "netifaces": "netifaces"}
    for python in PYTHONS:
        pins = pins_for(python)
        missing = [req.name for req in names if req.name not in pins]
        if python == "3.8":
            assert not missing, f"no pin in requirements.txt for Python {python}: {missing}"
        else:
            assert set(missing) <= set(from_distribution), f"no pin in requirements.txt for Python {python}: {missing}"
    out = subprocess.run([ROS_PYTHON, "-c", "import " + ", ".join(from_distribution.values())], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert pins_for("3.8")["numpy"].startswith("1.") and pins_for("3.11")["torch"] == "2.13.0"


def run(cmd, env=None, timeout=300):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=hang_guard(timeout), cwd=ROOT,
                          env={**os.environ, **(env or {})})


def test_the_car_venv_has_what_the_car_nodes_import_and_no_offline_stack(tmp_path):
    venv = tmp_path / "car"
    out = run(["bash", "scripts/venv.sh", ROS_PYTHON, str(venv), "car"])
    assert out.returncode == 0, out.stdout + out.stderr
    probe = ("import importlib.util as u, json, sys\n"
             "import cv2, numpy, scipy, serial, rospy, minicity_autonomy.car_step, minicity_hardware.camera\n"
             "print(json.dumps({'numpy': numpy.__version__, 'cv2': cv2.__file__, 'python': sys.version_info[:2],"
             " 'absent': [m for m in sys.argv[1:] if u.find_spec(m) is None]}))\n")
    got = run([str(venv / "bin" / "python"), "-c", probe, "torch", "matplotlib", "ncps", "rosbags", "tqdm"], env={"PYTHONPATH": ""})
    assert got.returncode == 0, got.stderr
    info = json.loads(got.stdout)
    pins = pins_for("%d.%d" % tuple(info["python"]))
    assert info["numpy"] == pins["numpy"] and info["cv2"].startswith(str(venv))
    assert info["absent"] == ["torch", "matplotlib", "ncps", "rosbags", "tqdm"]
    assert not (venv / "bin" / "minicity").exists()                 # the offline tools stay off a car
    again = run(["bash", "scripts/venv.sh", ROS_PYTHON, str(venv), "car"])
    assert again.returncode == 0 and "up to date" in again.stdout, again.stdout + again.stderr


def test_profiles_that_cannot_work_are_refused_naming_why(tmp_path):
    venv = str(tmp_path / "v")
    out = run(["bash", "scripts/venv.sh", ROS_PYTHON, venv, "full"], env={"MINICITY_SYSTEM_OPENCV": "1"})
    assert out.returncode == 1 and "MINICITY_SYSTEM_OPENCV=1 is for the car profile" in out.stderr
    out = run(["bash", "scripts/venv.sh", ROS_PYTHON, venv, "car"], env={"MINICITY_SYSTEM_OPENCV": "yes"})
    assert out.returncode == 1 and "must be 0 or 1" in out.stderr
    out = run(["bash", "scripts/setup.sh"], env={"MINICITY_PROFILE": "laptop"})
    assert out.returncode == 1 and "MINICITY_PROFILE must be full or car" in out.stderr
    assert not Path(venv).exists()


def test_the_car_tests_fail_without_python_3_8():
    out = run(["bash", "scripts/run_car_tests.sh", "--prepare"], env={"MINICITY_PY38": sys.executable})
    assert out.returncode == 1
    assert "no Python 3.8" in out.stderr and "pyenv install 3.8" in out.stderr and "MINICITY_PY38" in out.stderr


def test_a_listed_module_that_does_not_import_fails_the_car_tests(tmp_path):
    (tmp_path / "test_car_needs_a_missing_package.py").write_text("import no_such_package\n\ndef test_x():\n    pass\n")
    (tmp_path / "test_car_skips_itself.py").write_text(
        "import pytest\npytest.importorskip('no_such_package')\n\ndef test_y():\n    pass\n")
    (tmp_path / "test_car_fine.py").write_text("def test_z():\n    pass\n")
    listing = tmp_path / "car_tests.txt"
    listing.write_text("# a list with a broken module\n" + "\n".join(
        str(tmp_path / f"{name}.py") for name in ("test_car_fine", "test_car_needs_a_missing_package",
                                                  "test_car_skips_itself")) + "\n")
    out = run(["bash", "scripts/run_car_tests.sh"], env={"MINICITY_CAR_TESTS": str(listing)})
    text = out.stdout + out.stderr
    assert out.returncode != 0, text
    assert text.count("ERROR collecting test_car_needs_a_missing_package.py") == 2, text      # in both venvs
    assert text.count("a listed module skipped itself at import: test_car_skips_itself.py") == 2, text
    assert "car tests in .venv-car-py38 (Python 3.8." in text and "car tests in .venv-car-system-opencv" in text
