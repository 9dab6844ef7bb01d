"""record.launch with the real rosbag record: a clean close on Ctrl-C, and a crash's .bag.active
recovered by `minicity reindex` (real rosbag reindex), then readable by our ingestion."""
import subprocess
import time

import pytest
import rospy
from geometry_msgs.msg import PoseStamped

from minicity_learning.bagio import read_pose_streams
from minicity_common.rosutil import pose_stamped

pytestmark = pytest.mark.ros


def publish_poses(seconds, topic="/vrpn_client_node/recorded/pose"):
    pub = rospy.Publisher(topic, PoseStamped, queue_size=100)
    time.sleep(1.5)
    t0 = rospy.get_time()
    for k in range(int(seconds * 100)):
        pub.publish(pose_stamped(rospy.Time.from_sec(t0 + 0.01 * k), 0.01 * k, 0.0, 0.0))
        time.sleep(0.01)
    pub.unregister()


def test_clean_close_and_crash_recovery(ros, rospy_node, tmp_path):
    clean = ros.launch("launch/record.launch", prefix=str(tmp_path / "clean"), compression="")
    publish_poses(2.0)
    ros.stop(clean)   # SIGINT, as Ctrl-C: rosbag closes the bag
    bags = list(tmp_path.glob("clean*.bag"))
    assert len(bags) == 1 and not list(tmp_path.glob("clean*.active"))
    stream = read_pose_streams(bags[0])["/vrpn_client_node/recorded/pose"]
    assert len(stream.t) >= 150

    crash = ros.launch("launch/record.launch", prefix=str(tmp_path / "crash"), compression="", chunksize=4)
    publish_poses(2.0)
    ros.crash(crash)   # SIGKILL: the bag is left unindexed
    active = list(tmp_path.glob("crash*.bag.active"))
    assert len(active) == 1
    out = subprocess.run(["minicity", "reindex", str(tmp_path)], capture_output=True, text=True, env=ros.env)
    assert out.returncode == 0, out.stdout + out.stderr
    recovered = list(tmp_path.glob("crash*.bag"))
    assert len(recovered) == 1 and (tmp_path / (active[0].name + ".orig")).exists()
    # everything up to the last full chunk (4 KB, about 0.3 s of poses) survives the crash
    assert len(read_pose_streams(recovered[0])["/vrpn_client_node/recorded/pose"].t) >= 150
