"""minicity_hardware.natnet: real Motive packets, frames of NatNet 3.0-4.1 and their structural checks, the
session that follows the server's version and names, latency stamps, the client against the emulator over
UDP (unicast and multicast), the y-up fix, the pose-age watchdog and the parameters."""
import dataclasses
import math
import struct
import time
from pathlib import Path

import pytest
import yaml

from minicity_common.params import ParameterError, load_params_yaml, params_from_dict
from minicity_hardware.emulators import MotiveEmulator
from minicity_hardware.natnet import (NAT_CONNECT, NAT_DISCOVERY, NAT_ECHOREQUEST, NAT_ECHORESPONSE,
                                      NAT_FRAMEOFDATA, NAT_MODELDEF, NAT_REQUEST_MODELDEF, NatNetClient,
                                      NatNetError, NatNetParams, NatNetSession, PoseWatchdog, RigidBody, ServerInfo,
                                      encode_frame, encode_model_definitions, encode_server_info,
                                      parse_frame, parse_model_definitions, parse_server_info, to_world)

ROOT = Path(__file__).resolve().parents[2]
REAL = ROOT.parent / "shared" / "external" / "natnet"     # recorded Motive 2.1 packets beside the checkout
YAML = ROOT / "src" / "minicity_hardware" / "config" / "natnet_client.yaml"
VERSIONS = [(3, 0), (3, 1), (4, 0), (4, 1)]
BODIES = [RigidBody(1, (1.0, 0.1, -2.0), (0.0, 0.3826834, 0.0, 0.9238795), 0.0005, True),
          RigidBody(7, (0.5, 0.2, 0.3), (0.0, 0.0, 0.0, 1.0), 0.0, False)]


def real(name: str) -> bytes:
    path = REAL / name
    if not path.is_file():
        pytest.fail(f"{path} is missing: the tests read the shared recorded NatNet packets beside the checkout")
    return path.read_bytes()


def server_info(version, clock_hz=10_000_000) -> bytes:
    return encode_server_info(ServerInfo("Motive", (3, 1, 0, 0), tuple(version) + (0, 0), clock_hz, 1511, True,
                                         "239.255.42.99"))


def session(**params) -> NatNetSession:
    params.setdefault("server_address", "127.0.0.1")
    return NatNetSession(params_from_dict(NatNetParams, params, origin="/natnet_client"))


# --- real packets of Motive 2.1 (NatNet 3.0), values as their upstream decoder's tests expect ---

def test_real_frame_of_data_values():
    frame = parse_frame(real("mocapframe_packet_v3.bin"), (3, 0))
    assert frame.number == 162734 and len(frame.bodies) == 1
    body = frame.bodies[0]
    assert body.id == 2 and body.tracked
    assert body.position == pytest.approx((0.1744466, 1.4471314, -0.7343040))
    assert body.orientation == pytest.approx((-0.05459423, 0.5099482, 0.04370357, -0.8573577))
    assert body.marker_error == pytest.approx(0.0005152203)
    assert frame.timestamp == pytest.approx(1356.117, abs=1e-3)
    assert (frame.mid_exposure, frame.data_received, frame.transmit) == (1416497730518, 1416497745808, 1416497748722)
    assert frame.latency(3312787) == pytest.approx((1416497748722 - 1416497730518) / 3312787)


def test_real_occluded_frame_with_marker_sets():
    frame = parse_frame(real("mocapframe_packet_occluded_v3.bin"), (3, 0))
    assert frame.number == 269007 and [b.id for b in frame.bodies] == [7]
    assert frame.bodies[0].tracked                  # occluded is one of its markers, not the body
    assert frame.latency(3312787) is not None


def test_real_server_info_versions_and_clock():
    info = parse_server_info(real("serverinfo_packet_v3.bin"))
    assert (info.app_name, info.app_version, info.natnet_version) == ("Motive", (2, 1, 0, 0), (3, 0, 0, 0))
    assert info.clock_hz == 3312787
    assert (info.data_port, info.multicast, info.multicast_group) == (1511, True, "239.255.42.99")


def test_real_model_definitions_names_to_ids():
    defs = parse_model_definitions(real("modeldef_packet_v3.bin"), (3, 0))
    assert defs.rigid_bodies == {"RaceQuad": 2} and defs.note == ""


def test_every_real_packet_is_parsed_or_recognised_by_the_session():
    s = session()
    assert real("requestmodeldef_packet_v3.bin") == struct.pack("<HH", NAT_REQUEST_MODELDEF, 0)
    # a frame comes before the server's version is known
    order = ["discovery_packet_v3.bin", "connect_packet_v3.bin", "mocapframe_packet_v3.bin",
             "serverinfo_packet_v3.bin", "requestmodeldef_packet_v3.bin", "modeldef_packet_v3.bin",
             "echorequest_packet_v3.bin", "echoresponse_packet_v3.bin", "mocapframe_packet_occluded_v3.bin",
             "mocapframe_packet_v3.bin"]
    results = [s.handle(real(name), now=10.0 + 0.01 * i) for i, name in enumerate(order)]
    assert results[2] == [] and s.held == 1                         # no version yet: held, not read
    assert s.version == (3, 0) and s.names == {2: "RaceQuad"}
    (pose,) = results[-1]
    assert pose.name == "RaceQuad" and pose.frame_number == 162734
    assert pose.latency == pytest.approx(18204 / 3312787)           # 5.5 ms, mid-exposure to transmit
    assert pose.position == pytest.approx((0.1744466, 0.7343040, 1.4471314))   # y-up -> z-up
    assert s.dropped == {} and s.frames == 2
    assert {k: s.messages[k] for k in (NAT_CONNECT, NAT_DISCOVERY, NAT_REQUEST_MODELDEF, NAT_ECHOREQUEST,
                                       NAT_ECHORESPONSE)} == {NAT_CONNECT: 1, NAT_DISCOVERY: 1, NAT_REQUEST_MODELDEF: 1,
                                                              NAT_ECHOREQUEST: 1, NAT_ECHORESPONSE: 1}
    level, _, values = s.stream_status(10.2)
    values = dict(values)
    assert level == "ok" and "NAT_ECHORESPONSE: 1" in values["ignored messages"]
    occluded = parse_frame(real("mocapframe_packet_occluded_v3.bin"), (3, 0)).latency(3312787)
    assert values["frames dropped"] == "0" and values["latency frames"] == "2"
    assert values["latency max ms"] == f"{1e3 * max(occluded, 18204 / 3312787):.2f}"
    assert s.handle(struct.pack("<HH", 99, 0), 10.3) == [] and s.messages[99] == 1     # unknown id: counted
    with pytest.raises(NatNetError, match="no message header"):
        s.handle(b"\x07\x00", 10.4)


# --- frames of each version, and the structural checks ---

@pytest.mark.parametrize("version", VERSIONS)
def test_rigid_bodies_round_trip_each_version(version):
    frame = parse_frame(encode_frame(42, BODIES, version, timing=(100, 150, 300), models_changed=True), version)
    assert frame.number == 42 and [b.id for b in frame.bodies] == [1, 7]
    assert frame.bodies[0].position == pytest.approx(BODIES[0].position) and frame.bodies[0].tracked
    assert not frame.bodies[1].tracked and frame.models_changed and (frame.mid_exposure, frame.transmit) == (100, 300)


def test_marker_sets_before_the_rigid_bodies_are_skipped():
    pkt = bytearray(encode_frame(5, BODIES[:1], (3, 1)))
    marker_set = b"car1\0" + struct.pack("<i", 2) + struct.pack("<6f", *range(6))
    legacy = struct.pack("<i", 1) + struct.pack("<3f", 9, 9, 9)
    body = pkt[4:8] + struct.pack("<i", 1) + marker_set + legacy + pkt[16:]
    packet = struct.pack("<HH", 7, len(body)) + body
    assert parse_frame(bytes(packet), (3, 1)).bodies[0].position == pytest.approx(BODIES[0].position)


def test_truncation_is_an_error_and_other_messages_are_ignored():
    with pytest.raises(NatNetError, match="truncated|says"):
        parse_frame(encode_frame(1, BODIES, (3, 1))[:40], (3, 1))
    assert parse_frame(struct.pack("<HH", 5, 4) + bytes(4), (3, 1)) is None


def resized(packet: bytes) -> bytes:
    return struct.pack("<HH", NAT_FRAMEOFDATA, len(packet) - 4) + packet[4:]


def test_frames_failing_structural_checks_are_counted_and_dropped():
    good = encode_frame(3, BODIES[:1], (4, 1))
    rb_size_at = 4 + 4 + 8 + 8 + 4                       # frame number, marker sets, legacy markers, rigid-body count
    cases = {
        "section size": good[:rb_size_at] + struct.pack("<i", 42) + good[rb_size_at + 4:],
        "count": good[:rb_size_at - 4] + struct.pack("<i", 5000) + good[rb_size_at:],
        "size mismatch": good + b"\0\0",                  # trailing bytes the header does not count
        "trailing bytes": resized(good + b"\0\0\0\0"),
        "quaternion": encode_frame(3, [RigidBody(1, (0, 0, 0), (0.0, 0.0, 0.0, 0.7))], (4, 1)),
        "non-finite": encode_frame(3, [RigidBody(1, (math.nan, 0, 0), (0.0, 0.0, 0.0, 1.0))], (4, 1)),
    }
    s = session()
    s.handle(server_info((4, 1)), 1.0)
    assert s.handle(good, 1.01) == [] and s.frames == 1    # read, but id 1 has no name yet
    for reason, packet in cases.items():
        with pytest.raises(NatNetError) as err:
            s.handle(packet, 1.02)
        assert err.value.reason == reason, (reason, str(err.value))
    assert s.dropped == {reason: 1 for reason in cases} and s.frames == 1
    # an untracked body's orientation is not judged (Motive sends what it last had)
    assert parse_frame(encode_frame(3, [RigidBody(1, (0, 0, 0), (0, 0, 0, 0), 0.0, False)], (4, 1)), (4, 1))
    assert parse_frame(encode_frame(3, [RigidBody(1, (0, 0, 0), (0, 0, 0, 0.995))], (3, 1)), (3, 1))  # within 0.01


@pytest.mark.parametrize("n_bodies", [0, 1, 2, 3])
def test_a_41_frame_is_never_read_as_31_and_published(n_bodies):
    s = session(rigid_bodies={str(i): f"car{i}" for i in range(1, 4)})
    s.handle(server_info((3, 1)), 1.0)
    bodies = [RigidBody(i, (0.1 * i, 0.0, 0.2), (0.0, 0.0, 0.0, 1.0)) for i in range(1, n_bodies + 1)]
    with pytest.raises(NatNetError):
        s.handle(encode_frame(9, bodies, (4, 1)), 1.01)
    assert s.frames == 0 and sum(s.dropped.values()) == 1
    assert [p.name for p in s.handle(encode_frame(9, bodies, (3, 1)), 1.02)] == [f"car{b.id}" for b in bodies]


# --- the session: the server's version, refusal, names, requests, latency ---

def test_no_pose_before_the_server_version_is_known():
    s = session(rigid_bodies={"1": "car1"})
    frame = encode_frame(1, BODIES[:1], (4, 1))
    assert [p[:4] for p in s.due(0.0)] == [struct.pack("<HH", NAT_CONNECT, 264)]   # only NAT_CONNECT: no version yet
    assert s.handle(frame, 0.1) == [] and s.held == 1 and s.frames == 0
    level, message, _ = s.stream_status(0.2)
    assert level == "error" and "waiting for NAT_SERVERINFO" in message
    s.handle(server_info((4, 1)), 0.3)
    assert [p.name for p in s.handle(frame, 0.4)] == ["car1"]
    assert [p[:2] for p in s.due(0.5)] == [struct.pack("<H", NAT_REQUEST_MODELDEF)]   # now the model definitions
    assert s.due(0.6) == []                                                            # nothing until the interval
    assert len(s.due(1.5)) == 2                                                        # keep-alive and a retry


@pytest.mark.parametrize("configured, server", [("3.1", (4, 1)), ("4.1", (3, 0)), ("4.0", (4, 1))])
def test_a_configured_version_that_disagrees_with_the_server_is_refused(configured, server):
    s = session(version=configured, rigid_bodies={"1": "car1"})
    s.handle(server_info(server), 1.0)
    assert s.version is None
    assert s.handle(encode_frame(1, BODIES[:1], server), 1.01) == []
    level, message, _ = s.stream_status(1.1)
    served = ".".join(map(str, server))
    assert level == "error" and "'version'" in message and configured in message
    assert f"streams NatNet {served}" in message
    agreed = session(version=".".join(map(str, server)), rigid_bodies={"1": "car1"})
    agreed.handle(server_info(server), 1.0)
    assert [p.name for p in agreed.handle(encode_frame(1, BODIES[:1], server), 1.01)] == ["car1"]


def test_without_a_server_the_configured_version_is_used_and_said_unconfirmed():
    s = session(server_address="", version="3.1", rigid_bodies={"1": "car1"})
    assert s.due(0.0) == []
    assert [p.latency for p in s.handle(encode_frame(1, BODIES[:1], (3, 1), timing=(1, 2, 3)), 0.1)] == [None]
    level, message, values = s.stream_status(0.2)
    assert level == "warn" and "not confirmed" in message and "stamped on receipt" in message


def test_names_come_from_the_model_definitions_and_the_yaml_overrides_and_adds():
    s = session(rigid_bodies={"2": "car7", "4": "car4"})
    s.handle(server_info((4, 0)), 1.0)
    s.handle(encode_model_definitions({"car1": 1, "car2": 2, "Rigid Body 3": 3}, (4, 0)), 1.01)
    assert s.names == {1: "car1", 2: "car7", 4: "car4"} and s.unusable == ["Rigid Body 3"]
    assert set(s.watchdog.last) == {"car1", "car7", "car4"}
    bodies = [RigidBody(i, (float(i), 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)) for i in (1, 2, 3, 4, 5)]
    assert [p.name for p in s.handle(encode_frame(1, bodies, (4, 0)), 1.02)] == ["car1", "car7", "car4"]
    assert s.unnamed == {5}                             # not in Motive's list: asks again
    assert any(p[:2] == struct.pack("<H", NAT_REQUEST_MODELDEF) for p in s.due(1.03))


@pytest.mark.parametrize("version", VERSIONS)
def test_model_definitions_round_trip_each_version(version):
    packet = encode_model_definitions({"car1": 1, "car2": 22}, version)
    assert parse_model_definitions(packet, version).rigid_bodies == {"car1": 1, "car2": 22}


def test_model_definitions_41_skip_unknown_descriptions_by_size_and_before_41_stop_there():
    camera = b"cam\0" + bytes(28)
    rb41 = encode_model_definitions({"car1": 1}, (4, 1))
    n = struct.unpack_from("<i", rb41, 4)[0]
    body = struct.pack("<i", n + 1) + struct.pack("<ii", 9, len(camera)) + camera + rb41[8:]
    packet = struct.pack("<HH", NAT_MODELDEF, len(body)) + body
    assert parse_model_definitions(packet, (4, 1)).rigid_bodies == {"car1": 1}
    rb31 = encode_model_definitions({"car1": 1}, (3, 1))
    body = rb31[4:] + struct.pack("<i", 9)
    body = struct.pack("<i", struct.unpack_from("<i", body)[0] + 1) + body[4:]
    defs = parse_model_definitions(struct.pack("<HH", NAT_MODELDEF, len(body)) + body, (3, 1))
    assert defs.rigid_bodies == {"car1": 1} and "type 9" in defs.note


def test_models_changed_flag_asks_for_the_model_definitions_again():
    s = session()
    s.handle(server_info((3, 1)), 1.0)
    s.due(1.0)
    s.handle(encode_model_definitions({"car1": 1}, (3, 1)), 1.01)
    assert s.due(1.1) == []
    s.handle(encode_frame(2, BODIES[:1], (3, 1), models_changed=True), 1.2)
    assert [p[:2] for p in s.due(1.3)] == [struct.pack("<H", NAT_REQUEST_MODELDEF)]


def test_latency_from_the_frame_timestamps_and_receipt_stamps_without_them():
    s = session(rigid_bodies={"1": "car1"})
    s.handle(server_info((4, 1), clock_hz=1_000_000), 1.0)
    for i, lat_us in enumerate((4000, 6000, 5000)):
        (pose,) = s.handle(encode_frame(i, BODIES[:1], (4, 1), timing=(10_000, 0, 10_000 + lat_us)), 1.0 + 0.01 * i)
        assert pose.latency == pytest.approx(lat_us * 1e-6)
    assert s.latency_stats(1.05) == pytest.approx((0.005, 0.006, 3))
    level, _, values = s.stream_status(1.05)
    assert level == "ok" and dict(values)["latency mean ms"] == "5.00" and dict(values)["latency max ms"] == "6.00"
    (pose,) = s.handle(encode_frame(9, BODIES[:1], (4, 1)), 1.1)                    # no timestamps
    assert pose.latency is None
    (pose,) = s.handle(encode_frame(9, BODIES[:1], (4, 1), timing=(10, 0, 2_000_000)), 1.11)   # 2 s: not trusted
    assert pose.latency is None and "max_latency" in s.untimed_reason
    level, message, values = s.stream_status(1.2)
    assert level == "warn" and "stamped on receipt" in message and dict(values)["frames stamped on receipt"] == "2"


# --- the client on sockets against the emulator ---

def run_client(client, until, timeout=5.0):
    poses, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        received, _ = client.step(0.02)
        poses += [p for _, ps in received for p in ps]
        if until(poses):
            return poses
    raise AssertionError(f"timed out; session: {client.session.stream_status(time.monotonic())}")


@pytest.mark.parametrize("version", VERSIONS)
def test_client_follows_the_server_version_over_unicast(version):
    emu = MotiveEmulator(version, {"car1": 1, "car2": 2}, latency=0.02, app_version=(2, 1, 0, 0))
    p = params_from_dict(NatNetParams, {"connection": "unicast", "local_address": "127.0.0.1", "data_port": 0,
                                        "server_address": "127.0.0.1", "command_port": emu.command_port,
                                        "keepalive_interval": 0.2}, origin="/natnet_client")
    client = NatNetClient(p)
    try:
        run_client(client, lambda _: client.session.names)
        emu.send([RigidBody(1, (1.5, 0.05, -0.8), (0.0, 0.0, 0.0, 1.0)),
                  RigidBody(2, (0.2, 0.05, 0.4), BODIES[0].orientation)])
        poses = run_client(client, lambda ps: len(ps) >= 2)
        assert client.session.version == version and client.session.server.app_version == (2, 1, 0, 0)
        by_name = {pose.name: pose for pose in poses}
        assert by_name["car1"].position == pytest.approx((1.5, 0.8, 0.05), abs=1e-6)
        assert by_name["car2"].orientation == pytest.approx(to_world(BODIES[0], "y")[1], abs=1e-6)
        assert by_name["car1"].latency == pytest.approx(0.02, abs=1e-6)
    finally:
        client.close()
        emu.close()


def test_client_in_multicast_asks_the_server_on_its_command_port():
    emu = MotiveEmulator((3, 1), {"car1": 1}, multicast=("239.255.42.99", 0), latency=0.01)
    p = params_from_dict(NatNetParams, {"connection": "multicast", "local_address": "127.0.0.1", "data_port": 0,
                                        "server_address": "127.0.0.1", "command_port": emu.command_port},
                         origin="/natnet_client")
    client = NatNetClient(p)
    emu.multicast = ("239.255.42.99", client.data.getsockname()[1])
    try:
        run_client(client, lambda _: client.session.names)
        emu.send([RigidBody(1, (1.0, 0.0, -2.0), (0.0, 0.0, 0.0, 1.0))])
        (pose,) = run_client(client, lambda ps: ps)
        assert pose.name == "car1" and pose.position == pytest.approx((1.0, 2.0, 0.0))
        assert client.session.version == (3, 1)
        sources = {address for _, address in emu.requests}
        assert sources == {client.command.getsockname()} and client.command is not client.data
    finally:
        client.close()
        emu.close()


# --- axes, watchdog, parameters ---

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
    dog.track(["car1", "car4"])
    assert set(dog.status(10.5)) == {"car1", "car4"} and dog.count["car1"] == 1


def test_parameters_checked_by_name():
    p = params_from_dict(NatNetParams, {"rigid_bodies": {"3": "car7"}, "server_address": "10.0.0.5"},
                         origin="/natnet_client")
    assert p.rigid_bodies == {3: "car7"} and p.version == "auto"
    assert params_from_dict(NatNetParams, {"version": None, "server_address": "m"}, origin="/n").version is None
    for bad, word in (({"up_axis": "x"}, "up_axis"), ({"version": "2.10"}, "version"),
                      ({"rigid_bodies": {"one": "car1"}}, "rigid_bodies"), ({"conection": "x"}, "unknown"),
                      ({"rigid_bodies": {"1": "car 1"}}, "rigid_bodies"), ({"quaternion_tolerance": 0.0}, "quaternion"),
                      ({"max_latency": -1.0}, "max_latency")):
        with pytest.raises(ParameterError, match=word):
            params_from_dict(NatNetParams, dict(bad, server_address="10.0.0.5"), origin="/natnet_client")
    with pytest.raises(ParameterError, match="'server_address' is empty and 'version' is auto"):
        params_from_dict(NatNetParams, {}, origin="/natnet_client")
    assert params_from_dict(NatNetParams, {"version": "4.1"}, origin="/natnet_client").server_address == ""


def test_yaml_documents_every_parameter_with_its_default():
    doc = yaml.safe_load(YAML.read_text())
    assert set(doc) == {f.name for f in dataclasses.fields(NatNetParams)}
    assert load_params_yaml(NatNetParams, YAML, overrides={"server_address": "m"}) == \
        params_from_dict(NatNetParams, {"server_address": "m"}, origin="defaults")
    for line in YAML.read_text().splitlines():
        if line and not line.startswith((" ", "#")):
            assert "(default " in line, line
