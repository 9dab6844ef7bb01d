"""The SIL nodes' parameters (sim, camera_sim, renderer) load with minicity_common.params: every
field is documented in the node's yaml, the yaml holds nothing the node does not read, unknown keys
are refused naming the namespace or file and the key."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hang_guard import hang_guard
import yaml

from minicity_common.params import ParameterError, load_params_yaml, params_from_dict
from minicity_sim.camera import DEFAULT_RENDER, CameraModel, CameraRenderer, RenderParams, load_render_params
from minicity_sim.mocap import MocapParams
from minicity_sim.node_params import CameraSimParams, SimNodeParams, car_names
from minicity_sim.vehicle import VehicleParams

CONFIG = Path(__file__).resolve().parents[2] / "src" / "minicity_sim" / "config"
NESTED = {"vehicle": "vehicle.yaml", "mocap": "mocap.yaml", "render": "camera/render.yaml"}
REQUIRED = {"intrinsics", "extrinsics"}   # set by the launch file (documented as comments)


def field_names(cls):
    return {f.name for f in dataclasses.fields(cls)}


@pytest.mark.parametrize("cls, yaml_name", [
    (SimNodeParams, "sim.yaml"), (CameraSimParams, "camera_sim.yaml"), (VehicleParams, "vehicle.yaml"),
    (MocapParams, "mocap.yaml"), (RenderParams, "camera/render.yaml")])
def test_every_field_is_in_the_yaml_and_every_yaml_key_is_a_field(cls, yaml_name):
    text = (CONFIG / yaml_name).read_text()
    documented = set(yaml.safe_load(text)) | {k for k in REQUIRED if f"# {k}:" in text}
    nested = {n for n in field_names(cls) if n in NESTED}
    assert documented == field_names(cls) - nested
    lines = text.splitlines()
    for key, value in yaml.safe_load(text).items():
        if isinstance(value, dict):
            continue
        i = next(i for i, line in enumerate(lines) if line.startswith(f"{key}:"))
        block = [lines[i]]
        for ln in lines[i + 1:]:
            if not (ln.startswith(" ") and ln.lstrip().startswith("#")):
                break
            block.append(ln)
        assert "default" in " ".join(block), f"{yaml_name}: no documented default for {key!r}"


def test_the_yaml_defaults_are_the_dataclass_defaults():
    sim = load_params_yaml(SimNodeParams, CONFIG / "sim.yaml")
    assert dataclasses.replace(sim, perception=SimNodeParams().perception) == SimNodeParams()
    assert load_render_params() == dataclasses.asdict(RenderParams())
    assert load_params_yaml(VehicleParams, CONFIG / "vehicle.yaml") == VehicleParams()
    assert load_params_yaml(MocapParams, CONFIG / "mocap.yaml") == MocapParams()


def launch_like(**changes):
    """The private parameters sil.launch gives nodes/sim (sim.yaml + vehicle.yaml + mocap.yaml)."""
    values = yaml.safe_load((CONFIG / "sim.yaml").read_text())
    values["vehicle"] = yaml.safe_load((CONFIG / "vehicle.yaml").read_text())
    values["mocap"] = yaml.safe_load((CONFIG / "mocap.yaml").read_text())
    values.update(changes)
    return values


def test_sim_node_params_from_a_rosparam_dict():
    p = params_from_dict(SimNodeParams, launch_like(cars=["alpha", "beta"], seed=3, duration=60),
                         "/minicity_sim")
    assert p.names == ["alpha", "beta"] and p.seed == 3 and p.duration == 60.0
    assert isinstance(p.vehicle, VehicleParams) and isinstance(p.mocap, MocapParams)
    assert params_from_dict(SimNodeParams, launch_like(cars=3), "/minicity_sim").names == ["car1", "car2", "car3"]


@pytest.mark.parametrize("change, message", [
    ({"perception": {"range": 3.0}}, r"/minicity_sim/perception: unknown key.*'range'"),
    ({"vehicle": {"wheel_base": 0.3}}, r"/minicity_sim/vehicle: unknown key.*'wheel_base'"),
    ({"mocap": {"rate_hz": -1.0}}, r"/minicity_sim/mocap: rate_hz must be >= 0"),
    ({"real_time": 2.0}, r"/minicity_sim: unknown key.*'real_time'"),
    ({"cars": 0}, r"/minicity_sim: 'cars' must be a count >= 1"),
    ({"cars": ["car1", "car1"]}, r"'cars' lists a name twice"),
    ({"seed": -1}, r"'seed' must be an integer >= 0"),
    ({"dt": 0.0}, r"need dt > 0"),
    ({"spawn": [["lane"]]}, r"'spawn' must be a list of \[lane_id, s\]"),
    ({"clock_rate": 30.0}, r"'clock_rate' must divide the step rate 1/dt = 100 Hz"),
    ({"clock_rate": 200.0}, r"'clock_rate' must divide"),
    ({"clock_rate": 0.0}, r"'clock_rate' must divide"),
    ({"cpu_priority": -21}, r"/minicity_sim: 'cpu_priority' must be an integer nice value in \[-20, 19\]"),
    ({"cpu_priority": 2.5}, r"'cpu_priority' must be an integer"),
])
def test_bad_sim_node_params_are_named(change, message):
    with pytest.raises(ValueError, match=message):
        params_from_dict(SimNodeParams, launch_like(**change), "/minicity_sim")


def test_clock_rate_sets_the_steps_between_clock_messages():
    assert params_from_dict(SimNodeParams, launch_like(), "/minicity_sim").clock_every == 1
    assert params_from_dict(SimNodeParams, launch_like(clock_rate=25.0), "/minicity_sim").clock_every == 4


def test_camera_sim_params_and_renderer_params():
    values = {**yaml.safe_load((CONFIG / "camera_sim.yaml").read_text()), "intrinsics": "a.yaml",
              "extrinsics": "b.yaml", "render": yaml.safe_load(DEFAULT_RENDER.read_text())}
    p = params_from_dict(CameraSimParams, values, "/camera_sim")
    assert p.names == ["car1", "car2"] and p.rate == 15.0 and p.render == RenderParams()
    with pytest.raises(ParameterError, match="/camera_sim: missing required parameter 'intrinsics'"):
        params_from_dict(CameraSimParams, {"extrinsics": "b.yaml"}, "/camera_sim")
    with pytest.raises(ParameterError, match=r"/camera_sim/render: unknown key.*'noise_sdt'"):
        params_from_dict(CameraSimParams, {**values, "render": {"noise_sdt": 1.0}}, "/camera_sim")


def test_render_yaml_unknown_key_names_the_file(tmp_path):
    bad = tmp_path / "render.yaml"
    bad.write_text(DEFAULT_RENDER.read_text() + "blur_sigma: 2.0\n")
    with pytest.raises(ParameterError, match=r"render\.yaml: unknown key.*'blur_sigma'"):
        load_render_params(bad)
    with pytest.raises(ParameterError, match=r"CameraRenderer: unknown key.*'gain'"):
        CameraRenderer(CameraModel.default(), [], {"gain": 1.0})


def test_renderer_output_is_unchanged_by_the_loader():
    """The same frames from the yaml's parameters as from the dataclass defaults (the loader only
    checks, it changes no value)."""
    cam = CameraModel.default()
    marking = type("M", (), {"kind": "white", "points": np.array([[0.2, -0.2], [3.0, -0.2]]),
                             "width_m": 0.05, "dashed": False})()
    a = CameraRenderer(cam, [marking], load_render_params()).render(0.0, 0.0, 0.0)
    b = CameraRenderer(cam, [marking]).render(0.0, 0.0, 0.0)
    assert np.array_equal(a, b) and a.std() > 0


def test_car_names():
    assert car_names(2, "x") == ["car1", "car2"] and car_names(["a"], "x") == ["a"]
    with pytest.raises(ParameterError, match="x: 'cars'"):
        car_names(True, "x")


def test_raise_cpu_priority_sets_the_session_autogroup_and_the_process():
    """The SIL world and cameras outrank the car nodes on a saturated machine: with autogroup each
    roslaunch session is scheduled as one, so the session's group is raised, not only the process."""
    import os
    import subprocess
    import sys
    code = ("import os; from minicity_common.rosutil import raise_cpu_priority; r = raise_cpu_priority(-5); "
            "print(repr(r)); print(os.getpriority(os.PRIO_PROCESS, 0)); "
            "print(open('/proc/self/autogroup').read().strip() if os.path.exists('/proc/self/autogroup') else 'none')")
    out = subprocess.run(["setsid", sys.executable, "-c", code], capture_output=True, text=True, timeout=hang_guard(60))
    assert out.returncode == 0, out.stderr
    why, nice, autogroup = out.stdout.strip().splitlines()[-3:]
    if os.geteuid() == 0:
        assert why == "None" and nice == "-5"
        assert autogroup == "none" or autogroup.endswith("nice -5")
    else:
        assert "could not set cpu_priority -5" in why
    with open("/proc/self/autogroup") if os.path.exists("/proc/self/autogroup") else open(os.devnull) as f:
        assert "nice -5" not in f.read()           # the test's own session is untouched
    from minicity_common.rosutil import raise_cpu_priority
    with pytest.raises(ValueError, match=r"\[-20, 19\]"):
        raise_cpu_priority(30)
