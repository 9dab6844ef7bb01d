"""minicity_hardware.vesc: packet framing as the VESC firmware reads it, calibration, limits, timeout brake."""
import math
import struct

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
    out = vesc.decode_values(vesc.encode_values(values))
    for key, value in values.items():
        assert out[key] == pytest.approx(value)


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
     "outside"), ("speed_to_erpm_gain", 0.0, "non-zero"), ("portt", "/dev/x", "unknown key")])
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
