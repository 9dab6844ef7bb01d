"""minicity_hardware.natnet: frame-of-data parsing for NatNet 3.x/4.x, the y-up fix, the pose-age watchdog."""
import math
import struct

import pytest

from minicity_common.params import ParameterError, params_from_dict
from minicity_hardware.natnet import (NatNetError, NatNetParams, PoseWatchdog, RigidBody, encode_frame, parse_frame,
                                      to_world)

BODIES = [RigidBody(1, (1.0, 0.1, -2.0), (0.0, 0.3826834, 0.0, 0.9238795), 0.0005, True),
          RigidBody(7, (0.5, 0.2, 0.3), (0.0, 0.0, 0.0, 1.0), 0.0, False)]


@pytest.mark.parametrize("version", [(3, 0), (3, 1), (4, 0), (4, 1)])
def test_rigid_bodies_round_trip_each_version(version):
    number, bodies = parse_frame(encode_frame(42, BODIES, version), version)
    assert number == 42 and [b.id for b in bodies] == [1, 7]
    assert bodies[0].position == pytest.approx(BODIES[0].position) and bodies[0].tracked and not bodies[1].tracked


def test_marker_sets_before_the_rigid_bodies_are_skipped():
    pkt = bytearray(encode_frame(5, BODIES[:1], (3, 1)))
    marker_set = b"car1\0" + struct.pack("<i", 2) + struct.pack("<6f", *range(6))
    legacy = struct.pack("<i", 1) + struct.pack("<3f", 9, 9, 9)
    body = pkt[4:8] + struct.pack("<i", 1) + marker_set + legacy + pkt[16:]
    packet = struct.pack("<HH", 7, len(body)) + body
    assert parse_frame(bytes(packet), (3, 1))[1][0].position == pytest.approx(BODIES[0].position)


def test_truncation_is_an_error_and_other_messages_are_ignored():
    with pytest.raises(NatNetError, match="truncated|says"):
        parse_frame(encode_frame(1, BODIES, (3, 1))[:40], (3, 1))
    assert parse_frame(struct.pack("<HH", 5, 4) + bytes(4), (3, 1)) is None


def test_y_up_becomes_z_up_with_yaw_about_the_vertical():
    pos, q = to_world(BODIES[0], "y")
    assert pos == pytest.approx((1.0, 2.0, 0.1))
    qx, qy, qz, qw = q
    assert (qx, qy) == pytest.approx((0.0, 0.0)) and 2 * math.atan2(qz, qw) == pytest.approx(math.pi / 4, abs=1e-6)
    assert to_world(BODIES[0], "z") == (BODIES[0].position, BODIES[0].orientation)


def test_watchdog_flags_stale_untracked_and_unseen_bodies():
    dog = PoseWatchdog(["car1", "car2", "car3"], max_age=0.1)
    dog.seen("car1", 10.0)
    dog.seen("car2", 10.0)
    dog.seen("car2", 10.05, tracked=False)
    status = dog.status(10.08)
    assert status["car1"][0] and not status["car2"][0] and "not tracked" in status["car2"][2]
    assert status["car3"][2] == "never seen"
    assert "stale" in dog.status(10.5)["car1"][2]


def test_parameters_checked_by_name():
    p = params_from_dict(NatNetParams, {"rigid_bodies": {"3": "car7"}}, origin="/natnet_client")
    assert p.rigid_bodies == {3: "car7"}
    for bad, word in (({"up_axis": "x"}, "up_axis"), ({"version": "2.10"}, "version"),
                      ({"rigid_bodies": {"one": "car1"}}, "rigid_bodies"), ({"conection": "x"}, "unknown")):
        with pytest.raises(ParameterError, match=word):
            params_from_dict(NatNetParams, bad, origin="/natnet_client")
