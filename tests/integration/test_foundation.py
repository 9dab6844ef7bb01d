"""The workspace is built and usable: messages, the ROS master harness, the CLI front door."""
import subprocess

import pytest

# md5sums of the upstream ackermann_msgs definitions (what RACECAR/F1TENTH drivers expect)
UPSTREAM_MD5 = {
    "ackermann_msgs/AckermannDrive": "3512e91b48d69674a0e86fadf1ea8231",
    "ackermann_msgs/AckermannDriveStamped": "1fd5d7f58889cefd44d29f6653240d0c",
}


@pytest.mark.parametrize("msg_type", sorted(UPSTREAM_MD5))
def test_ackermann_md5_matches_upstream(msg_type):
    out = subprocess.run(["rosmsg", "md5", msg_type], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == UPSTREAM_MD5[msg_type]


def test_master_and_real_rostopic_roundtrip(ros):
    pub = ros.popen(["rostopic", "pub", "-r", "5", "/foundation/estimate", "minicity_msgs/FailureEstimate",
                     "{vehicle_id: car7, probability: 0.25, unsafe: false, model: test}"], name="rostopic-pub")
    try:
        text = ros.rostopic_echo("/foundation/estimate", timeout=30)
    finally:
        ros.stop(pub)
    assert "vehicle_id: \"car7\"" in text and "probability: 0.25" in text


def test_minicity_cli_lists_subcommands():
    out = subprocess.run(["minicity", "--help"], capture_output=True, text=True, check=True)
    for name in ("generate", "dataset", "train", "evaluate", "detect-lanes"):
        assert name in out.stdout
