"""minicity_hardware.vesc: packet framing as the VESC firmware reads it, the firmware version handshake and the
COMM_GET_VALUES layouts of each firmware (checked on real telemetry of the F1/10 VESC recording), calibration,
limits, the control modes, timeout brake."""
import math
import struct

import numpy as np
import pytest

from minicity_common.params import ParameterError, load_params_yaml, params_from_dict
from minicity_hardware import vesc
from minicity_hardware.vesc import AckermannToVesc, FrameParser, VescDriver, VescParams

from minicity_hardware.cars import CONFIG_DIR as CONFIG


def test_crc_and_frame_layout_match_the_firmware():
    assert vesc.crc16_xmodem(b"123456789") == 0x31C3          # CRC-16/XMODEM check value
    pkt = vesc.frame(vesc.set_rpm(4614))
    assert pkt[0] == 0x02 and pkt[1] == 5 and pkt[-1] == 0x03
    assert pkt[2] == vesc.COMM_SET_RPM == 8 and struct.unpack(">i", pkt[3:7])[0] == 4614
    assert struct.unpack(">H", pkt[7:9])[0] == vesc.crc16_xmodem(pkt[2:7])
    assert vesc.set_servo_pos(0.5304) == bytes([12]) + struct.pack(">h", 530)
    assert vesc.set_current_brake(20.0) == bytes([7]) + struct.pack(">i", 20000)
    long = vesc.frame(bytes(300))
    assert long[0] == 0x03 and struct.unpack(">H", long[1:3])[0] == 300


def test_parser_skips_garbage_and_bad_crc_and_keeps_partial_frames():
    good = vesc.frame(vesc.set_servo_pos(0.25))
    bad = bytearray(vesc.frame(vesc.set_rpm(7)))
    bad[4] ^= 0xFF
    parser = FrameParser()
    assert parser.feed(b"\x55\x00" + bytes(bad) + good[:4]) == []
    assert parser.feed(good[4:]) == [vesc.set_servo_pos(0.25)]
    assert parser.bad_frames >= 1
    assert vesc.decode_command(vesc.set_servo_pos(0.25)) == (12, 0.25)


def test_values_round_trip():
    values = {"speed": -3210.0, "voltage_input": 12.3, "temperature_pcb": 31.5, "current_motor": 1.25,
              "displacement": 1234, "fault_code": 2}
    for layout in vesc.LAYOUTS:
        out = vesc.decode_values(vesc.encode_values(values, layout), layout)
        for key, value in values.items():
            assert out[key] == pytest.approx(value), (layout.name, key)


def test_calibration_maps_and_clamps():
    p = load_params_yaml(VescParams, f"{CONFIG}/cars/car1/vesc.yaml")
    m = AckermannToVesc(p)
    assert m.erpm(1.0) == pytest.approx(p.speed_to_erpm_gain)
    assert m.servo(0.2) == pytest.approx(p.steering_angle_to_servo_gain * 0.2 + p.steering_angle_to_servo_offset)
    assert m.erpm(50.0) == p.erpm_max and m.erpm(-50.0) == p.erpm_min
    assert m.servo(1.5) in (p.servo_min, p.servo_max) and m.servo(-1.5) in (p.servo_min, p.servo_max)
    assert m.erpm(math.nan) == 0.0 and m.servo(math.inf) == m.servo_centre
    assert m.speed(m.erpm(0.7)) == pytest.approx(0.7) and m.steering_angle(m.servo(0.1)) == pytest.approx(0.1)


def test_timeout_brakes_with_centred_servo():
    p = VescParams()
    d = VescDriver(p)
    assert vesc.decode_command(d.packets(0.0)[0]) == (7, p.brake_current)      # no command yet: brake
    d.on_payload(0.0, vesc.encode_fw_version(6, 2, "60"))                        # telemetry polled from now on
    d.on_command(1.0, 1.0, 0.3)
    cmds = [vesc.decode_command(x) for x in d.packets(1.0 + p.command_timeout - 0.01)]
    assert cmds[0] == (8, round(p.speed_to_erpm_gain)) and cmds[2] == (4, None)
    cmds = [vesc.decode_command(x) for x in d.packets(1.0 + p.command_timeout + 0.01)]
    assert cmds[0] == (7, p.brake_current)
    assert cmds[1][1] == pytest.approx(round(p.steering_angle_to_servo_offset, 3))
    with pytest.raises(ValueError, match="non-finite"):
        d.on_command(2.0, math.nan, 0.0)


@pytest.mark.parametrize("key, value, words", [
    ("command_timeout", 0.5, "(0, 0.25]"), ("servo_max", 1.5, "servo_max"), ("steering_angle_to_servo_offset", 0.05,
     "outside"), ("speed_to_erpm_gain", 0.0, "non-zero"), ("portt", "/dev/x", "unknown key"),
    ("control_mode", "torque", "speed, duty, current"), ("max_duty", 0.99, "max_duty <= 0.95"),
    ("max_current", 0.0, "max_current > 0"), ("speed_to_current_gain", -5.0, "sign of 'speed_to_erpm_gain'"),
    ("firmware_timeout", 0.0, "firmware_timeout")])
def test_bad_parameters_are_named(key, value, words):
    with pytest.raises(ParameterError) as err:
        params_from_dict(VescParams, {key: value}, origin="/car1/vesc_driver")
    assert words in str(err.value) and "/car1/vesc_driver" in str(err.value)


def test_wheel_odometry_drives_a_circle():
    d = VescDriver(VescParams(wheelbase=0.33))
    d.on_command(0.0, 1.0, 0.2)
    d.packets(0.0)
    for k in range(101):
        d.on_values(k * 0.02, {"speed": d.model.erpm(1.0)})
    radius = 0.33 / math.tan(d.model.steering_angle(d.servo_sent))
    assert d.odometry.yaw == pytest.approx(2.0 / radius, rel=1e-3)
    assert d.odometry.speed == pytest.approx(1.0, rel=1e-3)


# ---------------------------------------------------------------- firmware version and telemetry layouts
KNOWN = {"speed": -3000.0, "current_motor": 3.5, "current_input": -1.25, "voltage_input": 12.3, "duty_cycle": -0.065,
         "temperature_pcb": 31.5, "charge_drawn": 0.0009, "charge_regen": 0.0001, "energy_drawn": 0.0112,
         "energy_regen": 0.0014, "displacement": -1951, "distance_traveled": 44155, "fault_code": 0}
# what each layout carries beyond KNOWN (temperature_pcb: the PCB sensor before 3.33, temp_fet after)
EXTRA = {
    "pre-3.33": {"temperature_mos": (30.1, 30.2, 30.3, 30.4, 30.5, 30.6)},
    "3.33-4.x": {"temperature_motor": 28.5, "current_d": -0.25, "current_q": 3.25},
    "5.x": {"temperature_motor": 28.5, "current_d": -0.25, "current_q": 3.25, "pid_position": 123.456789,
            "controller_id": 7, "temperature_mos": (31.0, 31.5, 32.0), "voltage_d": -0.125, "voltage_q": 1.5},
}
EXTRA["6.x"] = dict(EXTRA["5.x"], pid_position=-17.5, status=2)


def fw_reply(major, minor):
    return vesc.encode_fw_version(major, minor, "60", bytes(range(12)))


def test_firmware_version_replies_of_old_and_new_firmware():
    new = vesc.decode_fw_version(fw_reply(6, 2) + bytes([0, 1, 2, 0, 0]) + b"VESC\0")   # 6.x sends more after
    assert (new.major, new.minor, new.hardware, new.uuid) == (6, 2, "60", bytes(range(12)).hex())
    assert str(new) == "6.02" and new.version == (6, 2)
    old = vesc.decode_fw_version(bytes([vesc.COMM_FW_VERSION, 2, 18]))                 # 2.x: major, minor only
    assert (str(old), old.hardware, old.uuid) == ("2.18", "", "")
    assert vesc.decode_command(vesc.get_fw_version()) == (vesc.COMM_FW_VERSION, None)
    for bad in (b"", bytes([vesc.COMM_FW_VERSION, 3]), bytes([vesc.COMM_GET_VALUES, 3, 40])):
        with pytest.raises(ValueError, match="COMM_FW_VERSION"):
            vesc.decode_fw_version(bad)


@pytest.mark.parametrize("version, name", [
    ((2, 18), "pre-3.33"), ((3, 32), "pre-3.33"), ((3, 33), "3.33-4.x"), ((3, 40), "3.33-4.x"), ((4, 1), "3.33-4.x"),
    ((5, 0), "5.x"), ((5, 3), "5.x"), ((6, 0), "6.x"), ((6, 5), "6.x"), ((1, 9), None), ((7, 0), None)])
def test_each_firmware_version_gets_its_layout(version, name):
    layout = vesc.layout_for(version)
    assert (layout.name if layout else None) == name
    assert vesc.layout_for(vesc.FirmwareVersion(*version)) is layout


def test_layout_lengths_are_the_firmwares_byte_counts():
    # bytes after the id: 6 + 1 temperatures, 2 currents, duty, ERPM, voltage, 4 counters, 2 tachometers, fault
    assert {l.name: l.sizes()[0] - 1 for l in vesc.LAYOUTS} == {"pre-3.33": 55, "3.33-4.x": 53, "5.x": 72, "6.x": 73}
    assert vesc.layout_for((3, 40)).sizes() == [54, 58, 59, 65, 69, 73]   # + pid_pos, id, 3 MOSFETs, vd, vq
    assert vesc.KNOWN_FIRMWARE == "2.00-3.32, 3.33-4.x, 5.x, 6.x"


@pytest.mark.parametrize("version", [(2, 18), (3, 33), (5, 0), (6, 2)])
def test_telemetry_of_each_layout_decodes_to_known_values(version):
    layout = vesc.layout_for(version)
    values = dict(KNOWN, **EXTRA[layout.name])
    out = vesc.decode_values(vesc.encode_values(values, layout, appended=0), layout)   # the first build's reply
    assert set(out) == set(values)                   # what the layout carries, nothing it does not
    for key, value in values.items():
        assert out[key] == pytest.approx(value, abs=1e-9), key
    assert isinstance(out["displacement"], int) and out["speed"] == -3000.0 and out["current_motor"] == 3.5


def test_pre_3_33_telemetry_is_refused_by_newer_layouts_not_misread():
    old = vesc.layout_for((2, 18))
    payload = vesc.encode_values(dict(KNOWN, **EXTRA["pre-3.33"]), old)
    assert vesc.decode_values(payload, old)["voltage_input"] == pytest.approx(12.3)
    for version in ((3, 40), (5, 2), (6, 2)):
        with pytest.raises(ValueError, match="fits no"):
            vesc.decode_values(payload, vesc.layout_for(version))
    # read by the 3.33+ offsets (one fixed reading, its minimum length met) the voltage is the low half of
    # the ERPM: -3000 ERPM became -300 V
    v3 = vesc.layout_for((3, 33)).fields
    at = 1 + struct.calcsize(">" + "".join(code for name, code, _ in v3[:[f[0] for f in v3].index("voltage_input")]))
    assert len(payload) >= vesc.layout_for((3, 33)).sizes()[0]
    assert struct.unpack_from(">h", payload, at)[0] / 10.0 == -300.0
    # a driver whose VESC says 6.02 drops the 2.x reply (counted) instead of publishing it
    d = VescDriver(VescParams())
    d.on_payload(0.0, fw_reply(6, 2))
    with pytest.raises(ValueError):
        d.on_payload(0.1, payload)
    assert d.bad_telemetry == 1 and d.values is None and "fits no 6.x" in d.last_bad_telemetry
    d.on_open(1.0)                                   # another VESC on the port: 2.18
    d.on_payload(1.0, bytes([vesc.COMM_FW_VERSION, 2, 18]))
    assert d.on_payload(1.1, payload)["temperature_mos"] == EXTRA["pre-3.33"]["temperature_mos"]


def test_appended_fields_of_later_builds_decode_and_odd_lengths_are_refused():
    v3 = vesc.layout_for((3, 40))
    values = dict(KNOWN, **EXTRA["5.x"])
    assert "pid_position" not in vesc.decode_values(vesc.encode_values(values, v3, appended=0), v3)
    out = vesc.decode_values(vesc.encode_values(values, v3, appended=2), v3)       # + pid_pos, controller id
    assert out["controller_id"] == 7 and "temperature_mos" not in out
    with pytest.raises(ValueError, match="54 or 58"):
        vesc.decode_values(vesc.encode_values(values, v3, appended=2)[:-3], v3)
    v5 = vesc.layout_for((5, 2))
    assert "status" not in vesc.decode_values(vesc.encode_values(values, v5, appended=0), v5)
    assert vesc.decode_values(vesc.encode_values(dict(values, status=1), v5), v5)["status"] == 1
    v6 = vesc.layout_for((6, 5))
    assert vesc.decode_values(vesc.encode_values(values, v6) + bytes(6), v6)["voltage_q"] == 1.5  # newer fields
    with pytest.raises(ValueError, match="fits no 6.x"):
        vesc.decode_values(vesc.encode_values(values, v6)[:-1], v6)


@pytest.mark.parametrize("key, value", [("voltage_input", 3000.0), ("voltage_input", -5.0), ("duty_cycle", 1.5)])
def test_implausible_telemetry_is_refused(key, value):
    layout = vesc.layout_for((6, 2))
    with pytest.raises(ValueError, match=f"implausible {key}"):
        vesc.decode_values(vesc.encode_values(dict(KNOWN, **{key: value}), layout), layout)


def recorded_states(shared_dir):
    """(time s, vesc_msgs/VescState) of the F1/10 recording (its /sensors/core at 50 Hz)."""
    # the bag reader is an offline tool: the car computers' test venvs (tests/car_tests.txt) lack it
    AnyReader = pytest.importorskip("rosbags.highlevel", reason="rosbags (offline bag reader) not installed").AnyReader
    bag = shared_dir / "external" / "bags" / "ros1_bag_f110_vesc" / "motor_servo_bag_2018-06-20-13-40-13.bag"
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/sensors/core"]
        return [(t * 1e-9, reader.deserialize(raw, c.msgtype).state) for c, t, raw in reader.messages(conns)]


def test_recorded_f110_telemetry_is_plausible_and_round_trips_through_every_layout(shared_dir):
    states = recorded_states(shared_dir)
    t = np.array([s[0] for s in states])
    rate = (len(t) - 1) / (t[-1] - t[0])
    assert len(states) == 2244 and 49.0 < rate < 51.0          # the rate the driver polls at (rate: 50)
    assert VescParams().rate == pytest.approx(rate, abs=1.0)
    volts = np.array([s.voltage_input for _, s in states])
    erpm = np.array([s.speed for _, s in states])
    duty = np.array([s.duty_cycle for _, s in states])
    assert 11.0 < volts.min() and volts.max() < 12.6                     # a 3S LiPo under load
    assert erpm.min() < -3000 and erpm.max() > 9000 and abs(duty).max() < 0.3
    moving = abs(duty) > 0.05
    per_duty = np.median(erpm[moving] / duty[moving])
    print(f"recorded ERPM per unit duty: {per_duty:.0f} at {np.median(volts):.1f} V")
    assert VescParams().erpm_per_duty == pytest.approx(per_duty, rel=0.05)
    # the recording's driver read the pre-3.33 layout; it published the Ah/Wh counters raw (x 1e4)
    names = ("voltage_input", "temperature_pcb", "current_motor", "current_input", "speed", "duty_cycle")
    counters = ("charge_drawn", "charge_regen", "energy_drawn", "energy_regen")
    for _, s in states[::25]:
        values = {k: getattr(s, k) for k in names}
        values.update({k: getattr(s, k) / 1e4 for k in counters})
        values.update(displacement=int(s.displacement), distance_traveled=int(s.distance_traveled),
                      fault_code=s.fault_code, temperature_mos=(s.temperature_pcb,) * 6, temperature_motor=25.0)
        for layout in vesc.LAYOUTS:
            out = vesc.decode_values(vesc.encode_values(values, layout), layout)
            for key in names + counters + ("displacement", "distance_traveled", "fault_code"):
                assert out[key] == pytest.approx(values[key], abs=1e-6), (layout.name, key)


# ---------------------------------------------------------------- the driver: handshake, unknown firmware
def kinds(packets):
    return [vesc.decode_command(x)[0] for x in packets]


def test_driver_asks_the_firmware_at_start_and_on_every_reconnect():
    d = VescDriver(VescParams())
    d.on_open(0.0)
    assert kinds(d.packets(0.0)) == [7, 12, vesc.COMM_FW_VERSION]
    assert kinds(d.packets(0.02)) == [7, 12, vesc.COMM_FW_VERSION]            # until it answers
    d.on_payload(0.03, fw_reply(5, 2))
    assert str(d.firmware) == "5.02" and d.layout.name == "5.x"
    assert kinds(d.packets(0.04)) == [7, 12, vesc.COMM_GET_VALUES]
    values = d.on_payload(0.05, vesc.encode_values(dict(KNOWN, **EXTRA["5.x"]), d.layout))
    assert values["voltage_input"] == pytest.approx(12.3) and d.odometry.speed == pytest.approx(-3000.0 / 4614.0)
    assert d.problem(0.06) is None
    d.on_open(1.0)                                                             # reconnect: ask again
    assert d.firmware is None and d.values is None
    assert kinds(d.packets(1.0)) == [7, 12, vesc.COMM_FW_VERSION]


@pytest.mark.parametrize("reply", [fw_reply(7, 1), None])
def test_unknown_or_silent_firmware_gives_no_telemetry_and_keeps_commanding_safely(reply):
    p = VescParams()
    d = VescDriver(p)
    d.on_open(0.0)
    if reply is not None:
        d.on_payload(0.01, reply)
    assert d.problem(0.5)[0] == ("ERROR" if reply else "WARN")
    level, message = d.problem(p.firmware_timeout + 0.1)
    assert level == "ERROR" and "no telemetry, no odometry" in message
    assert ("firmware 7.01 (60)" in message and vesc.KNOWN_FIRMWARE in message) if reply else \
        "no COMM_FW_VERSION reply within 1 s" in message
    d.on_command(2.0, 1.0, 0.0)
    cmds = kinds(d.packets(2.0))
    assert cmds[:2] == [vesc.COMM_SET_RPM, 12] and vesc.COMM_GET_VALUES not in cmds   # drives, polls nothing
    telemetry = vesc.encode_values(dict(KNOWN, **EXTRA["6.x"]), vesc.LAYOUTS[-1]) + bytes(4)
    assert d.on_payload(2.01, telemetry) is None and d.values is None
    assert d.odometry.speed == 0.0 and d.odometry.x == 0.0
    assert kinds(d.packets(2.0 + p.command_timeout + 0.01))[0] == vesc.COMM_SET_CURRENT_BRAKE   # timeout brake
    report = dict(d.report())
    assert report["firmware"] == ("7.01" if reply else "unknown") and report["layout"] == "none"


# ---------------------------------------------------------------- control modes
def telemetry(d, now, erpm):
    d.on_payload(now, vesc.encode_values(dict(KNOWN, speed=erpm), d.layout))


def mode_driver(mode, **overrides):
    """A driver with car1's calibration in ``mode``, its VESC on firmware 6.02."""
    p = load_params_yaml(VescParams, CONFIG / "cars" / "car1" / "vesc.yaml", overrides=dict(control_mode=mode, **overrides))
    d = VescDriver(p)
    d.on_open(0.0)
    d.on_payload(0.0, fw_reply(6, 2))
    return p, d


def test_duty_mode_clamps_brakes_and_times_out():
    p, d = mode_driver("duty")
    d.on_command(1.0, 1.0, 0.1)
    assert vesc.decode_command(d.packets(1.0)[0]) == (vesc.COMM_SET_DUTY, round(p.speed_to_erpm_gain / p.erpm_per_duty, 5))
    d.on_command(1.1, 9.0, 0.0)
    assert vesc.decode_command(d.packets(1.1)[0]) == (vesc.COMM_SET_DUTY, p.max_duty)
    d.on_command(1.2, -9.0, 0.0)
    assert vesc.decode_command(d.packets(1.2)[0]) == (vesc.COMM_SET_DUTY, -p.max_duty)
    d.on_command(1.3, 0.0, 0.0)                                    # zero: brake, as the speed mode holds 0 ERPM
    assert vesc.decode_command(d.packets(1.3)[0]) == (vesc.COMM_SET_CURRENT_BRAKE, p.brake_current) and d.braking
    d.on_command(1.4, 1.0, 0.3)
    telemetry(d, 1.4, p.erpm_max + 500)                            # beyond erpm_max: zero current, not more duty
    assert vesc.decode_command(d.packets(1.41)[0]) == (vesc.COMM_SET_CURRENT, 0.0) and "coast" in d.output
    cmds = [vesc.decode_command(x) for x in d.packets(1.4 + p.command_timeout + 0.01)]
    assert cmds[0] == (vesc.COMM_SET_CURRENT_BRAKE, p.brake_current)
    assert cmds[1][1] == pytest.approx(round(p.steering_angle_to_servo_offset, 3))
    assert vesc.decode_command(vesc.set_duty(-0.12345)) == (vesc.COMM_SET_DUTY, -0.12345)


def test_current_mode_clamps_needs_telemetry_and_stops_beyond_the_erpm_limits():
    p, d = mode_driver("current")
    d.on_command(1.0, 1.0, 0.0)
    assert kinds(d.packets(1.0))[0] == vesc.COMM_SET_CURRENT_BRAKE      # no telemetry yet: nothing bounds it
    telemetry(d, 1.0, 2000.0)
    assert vesc.decode_command(d.packets(1.01)[0]) == (vesc.COMM_SET_CURRENT, p.speed_to_current_gain * 1.0)
    d.on_command(1.02, 9.0, 0.0)
    telemetry(d, 1.02, 2000.0)
    assert vesc.decode_command(d.packets(1.03)[0]) == (vesc.COMM_SET_CURRENT, p.max_current)
    d.on_command(1.04, -9.0, 0.0)
    telemetry(d, 1.04, p.erpm_min - 1.0)                          # reversing beyond erpm_min: zero current
    assert vesc.decode_command(d.packets(1.05)[0]) == (vesc.COMM_SET_CURRENT, 0.0)
    telemetry(d, 1.06, -2000.0)
    assert vesc.decode_command(d.packets(1.07)[0]) == (vesc.COMM_SET_CURRENT, -p.max_current)
    assert kinds(d.packets(1.06 + p.command_timeout + 0.01))[0] == vesc.COMM_SET_CURRENT_BRAKE
    # a car that must not reverse (erpm_min 0) gets no negative current: the command is zero, it brakes
    p, d = mode_driver("current", erpm_min=0.0)
    telemetry(d, 1.0, 0.0)
    d.on_command(1.0, -1.0, 0.0)
    assert kinds(d.packets(1.0))[0] == vesc.COMM_SET_CURRENT_BRAKE
    assert vesc.decode_command(vesc.set_current(-3.5)) == (vesc.COMM_SET_CURRENT, -3.5)


def test_diagnostic_report_names_firmware_layout_voltage_temperatures_and_fault():
    d = VescDriver(VescParams())
    d.on_open(0.0)
    d.on_payload(0.0, fw_reply(6, 2))
    d.on_payload(0.1, vesc.encode_values(dict(KNOWN, **dict(EXTRA["6.x"], temperature_motor=45.0)), d.layout))
    report = dict(d.report())
    assert (report["firmware"], report["hardware"], report["layout"], report["control mode"]) == (
        "6.02", "60", "6.x", "speed")
    assert (report["voltage"], report["temperature pcb/fet"], report["temperature motor"]) == (
        "12.3 V", "31.5 C", "45.0 C")
    assert report["temperature mos"] == "31.0 31.5 32.0" and report["fault"] == "0 NONE"
    d.on_payload(0.2, vesc.encode_values(dict(KNOWN, fault_code=6), d.layout))
    assert d.problem(0.2) == ("ERROR", "VESC fault 6 OVER_TEMP_MOTOR")


def test_state_message_fields_mark_what_the_layout_lacks():
    layout = vesc.layout_for((2, 18))
    values = vesc.decode_values(vesc.encode_values(dict(KNOWN, **EXTRA["pre-3.33"]), layout), layout)
    fields = vesc.state_fields(values, vesc.FirmwareVersion(2, 18))
    assert fields["firmware"] == "2.18" and fields["speed"] == -3000.0 and len(fields["temperature_mos"]) == 6
    assert math.isnan(fields["temperature_motor"]) and math.isnan(fields["current_d"])
    assert fields["controller_id"] == -1 and fields["status"] == -1
    assert set(fields) == set(vesc.STATE_FLOATS + vesc.STATE_INTS + ("temperature_mos", "firmware"))
