"""sil.launch with two cars: measured mocap and camera rates, and a commanded car moving as the
bicycle model says it should; minicity_sil.launch's N cars, their modes and one intersection
computer per intersection of the map."""
import math
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import Image

from minicity_experiments.ros_session import TopicProbe
from minicity_common.rosutil import ackermann, pose_xyyaw
from minicity_sim.vehicle import VehicleParams

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def sil(ros):
    proc = ros.launch("launch/sil.launch", cars=2, mocap_rate=100, camera_rate=15)
    ros.wait_for_topic("/vrpn_client_node/car2/pose", timeout=60)
    ros.wait_for_topic("/car2/camera/image_raw", timeout=60)
    yield ros
    ros.stop(proc)


def test_rates_are_as_configured(sil, rospy_node):
    mocap = [TopicProbe(f"/vrpn_client_node/car{i}/pose", PoseStamped) for i in (1, 2)]
    images = [TopicProbe(f"/car{i}/camera/image_raw", Image, keep=3) for i in (1, 2)]
    time.sleep(1.0)
    n0 = [p.total for p in mocap + images]
    t0 = time.monotonic()
    time.sleep(5.0)
    rates = [(p.total - n) / (time.monotonic() - t0) for p, n in zip(mocap + images, n0)]
    # mocap: 100 Hz less the configured dropouts (~1 %); camera: 15 Hz
    assert all(90 <= r <= 102 for r in rates[:2]), rates
    assert all(13.5 <= r <= 15.5 for r in rates[2:]), rates
    img = images[0].msgs[-1]
    assert (img.width, img.height, img.encoding) == (320, 240, "bgr8")     # the detector's resolution
    assert mocap[0].msgs[-1].header.frame_id == "world"


def test_commanded_car_moves_as_the_model_says(sil, rospy_node):
    params = VehicleParams.from_yaml()
    steer, speed = 0.2, 0.3
    pub = rospy_node.Publisher("/car1/ackermann_cmd", type(ackermann(rospy_node.Time(0), 0, 0)), queue_size=1)
    truth = TopicProbe("/car1/ground_truth/pose", PoseStamped, keep=5000)
    try:
        t_end = time.time() + 6.0
        while time.time() < t_end:   # the mux does this on a car: a steady 50 Hz command stream
            pub.publish(ackermann(rospy_node.Time.now(), steer, speed))
            time.sleep(0.02)
        samples = np.array([pose_xyyaw(m) for m in truth.msgs])
    finally:
        pub.unregister()
        truth.close()
    steady = samples[samples[:, 0] >= samples[-1, 0] - 2.0]      # last 2 s: past delay and lags
    dt = steady[-1, 0] - steady[0, 0]
    dist = np.sum(np.hypot(np.diff(steady[:, 1]), np.diff(steady[:, 2])))
    dyaw = np.sum(np.angle(np.exp(1j * np.diff(steady[:, 3]))))
    assert dist / dt == pytest.approx(speed, rel=0.03)
    assert dyaw / dt == pytest.approx(speed * math.tan(steer) / params.wheelbase, rel=0.05)


def test_road_departure_is_reported_and_rostopic_echo_shows_it(sil, rospy_node):
    """Drive car2 in a tight circle (0.74 m radius) off its 0.72 m wide road: the real
    `rostopic echo` prints the simulator's minicity_msgs/CollisionEvent."""
    echo = sil.popen(["rostopic", "echo", "-n", "1", "/sim/collisions"], name="echo-collisions")
    time.sleep(2.0)
    pub = rospy_node.Publisher("/car2/ackermann_cmd", type(ackermann(rospy_node.Time(0), 0, 0)), queue_size=1)
    try:
        end = time.time() + 10.0
        while time.time() < end and echo.poll() is None:
            pub.publish(ackermann(rospy_node.Time.now(), 0.42, 0.5))
            time.sleep(0.02)
        echo.wait(5)
    finally:
        pub.unregister()
    text = Path(echo.log_path).read_text()
    assert 'kind: "road_departure"' in text and 'vehicle_a: "car2"' in text


ROOT = Path(__file__).resolve().parents[2]


def _sil_params(*args):
    out = subprocess.run(["roslaunch", "--dump-params", str(ROOT / "launch" / "minicity_sil.launch"), *args],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return yaml.safe_load(out.stdout)


@pytest.mark.parametrize("map_name, intersections", [("minicity", ["I0"]), ("city", ["I1", "I2", "I3"])])
def test_minicity_sil_starts_n_cars_with_their_modes_and_a_computer_per_intersection(map_name, intersections):
    params = _sil_params(f"map:={map_name}", "cars:=4", "modes:=nominal,speeding,lane_shift,nominal")
    assert params["/minicity_sim/cars"] == 4
    assert [params[f"/car{k}/camera_sim/cars"] for k in (1, 2, 3, 4)] == [["car1"], ["car2"], ["car3"], ["car4"]]
    assert "/car5/camera_sim/cars" not in params
    assert [params[f"/car{k}/failure_manager/mode"] for k in (1, 2, 3, 4)] == ["nominal", "speeding", "lane_shift", "nominal"]
    assert sorted({params[f"/car{k}/autonomy/seed"] for k in (1, 2, 3, 4)}) == [0, 1, 2, 3]
    assert "/car5/autonomy/seed" not in params
    computers = sorted({key.split("/")[2] for key in params if key.startswith("/intersection/")})
    assert computers == intersections
    for i in intersections:
        assert params[f"/intersection/{i}/failure_detector/intersection_id"] == i
        assert params[f"/intersection/{i}/reservation_manager/known_vehicles"] == ["car1", "car2", "car3", "car4"]
        assert params[f"/intersection/{i}/failure_detector/map_name"] == map_name
    # the SIL cameras and the lane detectors share one calibration
    assert {params[f"/car{k}/camera_sim/intrinsics"] for k in (1, 2, 3, 4)} == \
        {params[f"/car{k}/lane_detector/camera_intrinsics"] for k in (1, 2, 3, 4)}


def test_minicity_sil_defaults_to_two_nominal_cars_and_refuses_a_short_mode_list():
    params = _sil_params()
    assert [params[f"/car{k}/failure_manager/mode"] for k in (1, 2)] == ["nominal", "nominal"]
    assert "/car3/autonomy/seed" not in params
    out = subprocess.run(["roslaunch", "--nodes", str(ROOT / "launch" / "minicity_sil.launch"), "cars:=3",
                          "modes:=nominal,speeding"], capture_output=True, text=True)
    assert out.returncode != 0 and "modes_must_list_one_failure_mode_per_car" in out.stderr + out.stdout


def test_minicity_sil_runs_every_intersection_computer_of_the_city():
    """map:=city, 3 cars, on a master of its own: every node registers, each computer publishes its
    signal state."""
    import rosgraph
    from minicity_experiments.ros_session import RosSession
    session = RosSession()
    try:
        session.launch("launch/minicity_sil.launch", map="city", cars=3, camera="false")
        master = rosgraph.Master("/pytest", master_uri=session.uri)
        wanted = {f"/intersection/{i}/{n}" for i in ("I1", "I2", "I3") for n in ("failure_detector", "reservation_manager")}
        wanted |= {f"/car{k}/autonomy" for k in (1, 2, 3)} | {"/minicity_sim"}
        nodes, deadline = set(), time.time() + 90
        while time.time() < deadline and not wanted <= nodes:
            session.check_alive()
            time.sleep(1.0)
            nodes = {node for group in master.getSystemState() for _, members in group for node in members}
        assert wanted <= nodes, sorted(wanted - nodes)
        for i in ("I1", "I2", "I3"):
            session.wait_for_topic(f"/intersection/{i}/signal_state", timeout=30)
        time.sleep(3.0)   # every detector sees every car's poses, most of them out of its range
        assert session.callback_errors() == []
    finally:
        session.close()
