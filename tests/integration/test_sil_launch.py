"""sil.launch with two cars: measured mocap and camera rates, and a commanded car moving as the
bicycle model says it should."""
import math
import time

import numpy as np
import pytest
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
    assert (img.width, img.height, img.encoding) == (640, 480, "bgr8")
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
    from pathlib import Path
    text = Path(echo.log_path).read_text()
    assert 'kind: "road_departure"' in text and 'vehicle_a: "car2"' in text
