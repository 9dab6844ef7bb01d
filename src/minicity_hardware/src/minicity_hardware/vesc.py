"""VESC motor controller of a MiniCity car: the serial protocol, the per-car calibration, the safe driver.

Protocol (VESC firmware ``comm`` packets over UART/USB, the subset a car needs): a short frame is
``0x02 len payload crc_hi crc_lo 0x03`` (``0x03 len_hi len_lo ...`` when the payload exceeds 255 bytes),
the CRC is CRC-16/XMODEM (poly 0x1021, init 0) of the payload, numbers are big-endian. The payload's
first byte is the command id of the firmware's ``COMM_PACKET_ID``:

- ``COMM_SET_RPM`` (8): int32 ERPM
- ``COMM_SET_CURRENT_BRAKE`` (7): int32 brake current in mA
- ``COMM_SET_SERVO_POS`` (12): int16 servo position x 1000 (0..1)
- ``COMM_GET_VALUES`` (4): no argument; the reply carries the telemetry decoded by :func:`decode_values`

Car model (the F1TENTH/MIT RACECAR convention): ``erpm = speed_to_erpm_gain * speed + speed_to_erpm_offset``
(m/s), ``servo = steering_angle_to_servo_gain * steering_angle + steering_angle_to_servo_offset`` (rad),
both clamped to the car's limits. The driver sends the brake and the centred servo (the offset) when no
command arrived for ``command_timeout`` seconds, when the serial link was just re-opened, and on shutdown.
"""
from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass

from minicity_common.params import ParameterError, require_finite

COMM_GET_VALUES, COMM_SET_CURRENT_BRAKE, COMM_SET_RPM, COMM_SET_SERVO_POS = 4, 7, 8, 12
START_SHORT, START_LONG, STOP = 0x02, 0x03, 0x03
_MAX_PAYLOAD = 512


def crc16_xmodem(data: bytes) -> int:
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def frame(payload: bytes) -> bytes:
    """One packet around ``payload`` as the VESC expects it on the wire."""
    n = len(payload)
    if not 0 < n <= 0xFFFF:
        raise ValueError(f"VESC payload of {n} bytes")
    head = bytes([START_SHORT, n]) if n <= 255 else bytes([START_LONG]) + struct.pack(">H", n)
    return head + payload + struct.pack(">H", crc16_xmodem(payload)) + bytes([STOP])


class FrameParser:
    """Payloads out of a byte stream; garbage and bad-CRC frames are skipped and counted."""

    def __init__(self):
        self._buf = bytearray()
        self.bad_frames = 0

    def feed(self, data: bytes) -> list:
        self._buf += data
        out = []
        while self._buf:
            start = self._buf[0]
            if start not in (START_SHORT, START_LONG):
                del self._buf[0]
                continue
            head = 2 if start == START_SHORT else 3
            if len(self._buf) < head:
                break
            n = self._buf[1] if start == START_SHORT else struct.unpack_from(">H", self._buf, 1)[0]
            if n == 0 or n > _MAX_PAYLOAD:
                self.bad_frames += 1
                del self._buf[0]
                continue
            total = head + n + 3
            if len(self._buf) < total:
                break
            payload = bytes(self._buf[head:head + n])
            crc = struct.unpack_from(">H", self._buf, head + n)[0]
            if self._buf[total - 1] != STOP or crc != crc16_xmodem(payload):
                self.bad_frames += 1
                del self._buf[0]
                continue
            out.append(payload)
            del self._buf[:total]
        return out


def set_rpm(erpm: float) -> bytes:
    return struct.pack(">Bi", COMM_SET_RPM, int(round(erpm)))


def set_current_brake(amps: float) -> bytes:
    return struct.pack(">Bi", COMM_SET_CURRENT_BRAKE, int(round(amps * 1000.0)))


def set_servo_pos(position: float) -> bytes:
    return struct.pack(">Bh", COMM_SET_SERVO_POS, int(round(position * 1000.0)))


def get_values() -> bytes:
    return bytes([COMM_GET_VALUES])


def decode_command(payload: bytes):
    """(command id, value in SI/servo units) of a command packet: ERPM, brake A, servo position, None."""
    cmd = payload[0]
    if cmd == COMM_SET_RPM and len(payload) == 5:
        return cmd, float(struct.unpack_from(">i", payload, 1)[0])
    if cmd == COMM_SET_CURRENT_BRAKE and len(payload) == 5:
        return cmd, struct.unpack_from(">i", payload, 1)[0] / 1000.0
    if cmd == COMM_SET_SERVO_POS and len(payload) == 3:
        return cmd, struct.unpack_from(">h", payload, 1)[0] / 1000.0
    if cmd == COMM_GET_VALUES and len(payload) == 1:
        return cmd, None
    raise ValueError(f"not a VESC command packet this driver sends: id {cmd}, {len(payload)} bytes")


# COMM_GET_VALUES reply (firmware 3.x-6.x share this prefix): (name, struct code, scale)
_VALUES = (("temperature_pcb", "h", 10.0), ("temperature_motor", "h", 10.0), ("current_motor", "i", 100.0),
           ("current_input", "i", 100.0), ("current_d", "i", 100.0), ("current_q", "i", 100.0),
           ("duty_cycle", "h", 1000.0), ("speed", "i", 1.0), ("voltage_input", "h", 10.0),
           ("charge_drawn", "i", 10000.0), ("charge_regen", "i", 10000.0), ("energy_drawn", "i", 10000.0),
           ("energy_regen", "i", 10000.0), ("displacement", "i", 1.0), ("distance_traveled", "i", 1.0),
           ("fault_code", "B", 1.0))
_VALUES_STRUCT = struct.Struct(">" + "".join(code for _, code, _ in _VALUES))


def decode_values(payload: bytes) -> dict:
    """Telemetry of a COMM_GET_VALUES reply: {field: value} in V, A, deg C, ERPM, Ah, Wh, steps."""
    if not payload or payload[0] != COMM_GET_VALUES or len(payload) < 1 + _VALUES_STRUCT.size:
        raise ValueError(f"not a COMM_GET_VALUES reply ({len(payload)} bytes)")
    raw = _VALUES_STRUCT.unpack_from(payload, 1)
    return {name: (int(v) if code in "B" or name in ("displacement", "distance_traveled") else v / scale)
            for (name, code, scale), v in zip(_VALUES, raw)}


def encode_values(values: dict) -> bytes:
    """The COMM_GET_VALUES reply a VESC would send (for emulators); missing fields are 0."""
    raw = [int(round(values.get(name, 0) * scale)) for name, _, scale in _VALUES]
    return bytes([COMM_GET_VALUES]) + _VALUES_STRUCT.pack(*raw)


# ====================================================================== calibration and limits
@dataclass
class VescParams:
    """Parameters of the VESC driver (config/vesc_driver.yaml, then the car's config/cars/<car>/vesc.yaml)."""
    port: str = "/dev/vesc"                     # serial device (udev symlink, see README)
    baud: int = 115200                          # bit/s (USB VESCs ignore it)
    speed_to_erpm_gain: float = 4614.0          # ERPM per m/s
    speed_to_erpm_offset: float = 0.0           # ERPM at 0 m/s
    steering_angle_to_servo_gain: float = -1.2135   # servo units per rad (negative: servo reversed)
    steering_angle_to_servo_offset: float = 0.5304  # servo position for straight ahead
    servo_min: float = 0.15                     # servo units, hard end stop
    servo_max: float = 0.85                     # servo units, hard end stop
    erpm_min: float = -10000.0                  # ERPM, reverse limit
    erpm_max: float = 10000.0                   # ERPM, forward limit
    brake_current: float = 20.0                 # A, brake current on stop/timeout/shutdown
    command_timeout: float = 0.2                # s, no command for this long -> brake, servo centred
    rate: float = 50.0                          # Hz, command send and telemetry poll rate
    reconnect_interval: float = 0.5             # s, between re-open attempts after a serial error
    wheelbase: float = 0.33                     # m, for odometry yaw rate
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    car: str = ""                               # car name the calibration belongs to (documentation, diagnostics)
    command_source: str = ""                    # caller id whose commands are obeyed (the car's mux); "" = any

    def validate(self, origin: str) -> None:
        require_finite(origin, **{k: getattr(self, k) for k in (
            "speed_to_erpm_gain", "speed_to_erpm_offset", "steering_angle_to_servo_gain",
            "steering_angle_to_servo_offset", "servo_min", "servo_max", "erpm_min", "erpm_max", "brake_current",
            "command_timeout", "rate", "reconnect_interval", "wheelbase")})
        if self.speed_to_erpm_gain == 0 or self.steering_angle_to_servo_gain == 0:
            raise ParameterError(f"{origin}: 'speed_to_erpm_gain' and 'steering_angle_to_servo_gain' must be non-zero")
        if not 0.0 <= self.servo_min < self.servo_max <= 1.0:
            raise ParameterError(f"{origin}: need 0 <= servo_min < servo_max <= 1, got {self.servo_min}, {self.servo_max}")
        if not self.servo_min <= self.steering_angle_to_servo_offset <= self.servo_max:
            raise ParameterError(f"{origin}: 'steering_angle_to_servo_offset' {self.steering_angle_to_servo_offset} "
                                 f"(straight ahead) is outside servo_min..servo_max")
        if not self.erpm_min <= 0.0 <= self.erpm_max:
            raise ParameterError(f"{origin}: need erpm_min <= 0 <= erpm_max, got {self.erpm_min}, {self.erpm_max}")
        if not 0.0 < self.command_timeout <= 0.25:
            raise ParameterError(f"{origin}: 'command_timeout' must be in (0, 0.25] s, got {self.command_timeout}")
        if self.rate < 2.0 / self.command_timeout or self.brake_current <= 0 or self.wheelbase <= 0:
            raise ParameterError(f"{origin}: need rate >= 2/command_timeout ({2.0 / self.command_timeout:.0f} Hz), "
                                 "brake_current > 0 and wheelbase > 0")
        if self.reconnect_interval <= 0 or int(self.baud) <= 0:
            raise ParameterError(f"{origin}: 'reconnect_interval' and 'baud' must be positive")


class AckermannToVesc:
    """Speed/steering <-> ERPM/servo of one calibrated car, clamped to its limits."""

    def __init__(self, params: VescParams):
        self.p = params

    def erpm(self, speed: float) -> float:
        p = self.p
        if not math.isfinite(speed):
            return 0.0
        return min(p.erpm_max, max(p.erpm_min, p.speed_to_erpm_gain * speed + p.speed_to_erpm_offset))

    def servo(self, steering_angle: float) -> float:
        p = self.p
        if not math.isfinite(steering_angle):
            return self.servo_centre
        return min(p.servo_max, max(p.servo_min, p.steering_angle_to_servo_gain * steering_angle
                                    + p.steering_angle_to_servo_offset))

    @property
    def servo_centre(self) -> float:
        return self.p.steering_angle_to_servo_offset

    def speed(self, erpm: float) -> float:
        return (erpm - self.p.speed_to_erpm_offset) / self.p.speed_to_erpm_gain

    def steering_angle(self, servo: float) -> float:
        return (servo - self.p.steering_angle_to_servo_offset) / self.p.steering_angle_to_servo_gain


class WheelOdometry:
    """Planar pose integrated from the VESC's ERPM and the commanded servo (kinematic bicycle)."""

    def __init__(self, wheelbase: float):
        self.wheelbase = wheelbase
        self.x = self.y = self.yaw = 0.0
        self.speed = self.yaw_rate = 0.0
        self._t = None

    def update(self, t: float, speed: float, steering_angle: float) -> None:
        self.speed = speed
        self.yaw_rate = speed * math.tan(steering_angle) / self.wheelbase
        if self._t is not None:
            dt = max(0.0, min(0.5, t - self._t))    # a long gap (reconnect) is not integrated blindly
            self.x += speed * math.cos(self.yaw) * dt
            self.y += speed * math.sin(self.yaw) * dt
            self.yaw = math.atan2(math.sin(self.yaw + self.yaw_rate * dt), math.cos(self.yaw + self.yaw_rate * dt))
        self._t = t


class VescDriver:
    """What to send to the VESC each period, from the latest command and its age (no I/O here)."""

    def __init__(self, params: VescParams):
        self.p = params
        self.model = AckermannToVesc(params)
        self.odometry = WheelOdometry(params.wheelbase)
        self._command = None          # (receive time s, erpm, servo)
        self.servo_sent = self.model.servo_centre
        self.braking = True

    def on_command(self, now: float, speed: float, steering_angle: float) -> None:
        if not (math.isfinite(speed) and math.isfinite(steering_angle)):
            raise ValueError(f"non-finite command speed={speed}, steering_angle={steering_angle}")
        self._command = (now, self.model.erpm(speed), self.model.servo(steering_angle))

    def stop(self) -> None:
        """Forget the command: the next packets brake with the servo centred (serial reconnect, shutdown)."""
        self._command = None

    def packets(self, now: float) -> list:
        """The payloads of this period: the command (or brake + centred servo), then a telemetry request."""
        cmd = self._command
        if cmd is None or now - cmd[0] > self.p.command_timeout:
            self._command, self.braking = None, True
            self.servo_sent = self.model.servo_centre
            return [set_current_brake(self.p.brake_current), set_servo_pos(self.servo_sent), get_values()]
        _, erpm, servo = cmd
        self.braking, self.servo_sent = False, servo
        return [set_rpm(erpm), set_servo_pos(servo), get_values()]

    def stop_packets(self) -> list:
        self.stop()
        self.braking, self.servo_sent = True, self.model.servo_centre
        return [set_current_brake(self.p.brake_current), set_servo_pos(self.servo_sent)]

    def on_values(self, now: float, values: dict) -> None:
        self.odometry.update(now, self.model.speed(values["speed"]), self.model.steering_angle(self.servo_sent))


class SerialLink:
    """A serial port that survives unplugging: every error closes it, ``ensure_open`` retries at an interval."""

    def __init__(self, port: str, baud: int, reconnect_interval: float, opener=None):
        self.port, self.baud, self.reconnect_interval = port, int(baud), reconnect_interval
        self._opener = opener
        self._serial = None
        self._next_try = 0.0
        self.last_error = ""
        self.reconnects = 0
        self.opened_once = False

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    def ensure_open(self, now: float | None = None) -> bool:
        """True when open; tries to (re)open at most every ``reconnect_interval`` s. Returns True on a fresh open too."""
        if self._serial is not None:
            return True
        now = time.monotonic() if now is None else now
        if now < self._next_try:
            return False
        self._next_try = now + self.reconnect_interval
        try:
            if self._opener is None:
                import serial
                self._serial = serial.Serial(self.port, self.baud, timeout=0, write_timeout=0.05)
            else:
                self._serial = self._opener(self.port, self.baud)
        except (OSError, ValueError) as exc:   # serial.SerialException is an OSError
            self.last_error = f"cannot open {self.port}: {exc}"
            return False
        self.reconnects += int(self.opened_once)
        self.opened_once = True
        return True

    def write(self, data: bytes) -> bool:
        if self._serial is None:
            return False
        try:
            self._serial.write(data)
            return True
        except (OSError, ValueError) as exc:
            self._fail(f"write to {self.port} failed: {exc}")
            return False

    def read(self) -> bytes:
        if self._serial is None:
            return b""
        try:
            waiting = self._serial.in_waiting
            return self._serial.read(waiting) if waiting else b""
        except (OSError, ValueError) as exc:
            self._fail(f"read from {self.port} failed: {exc}")
            return b""

    def _fail(self, message: str) -> None:
        self.last_error = message
        self.close()

    def close(self) -> None:
        if self._serial is not None:
            try:
                self._serial.close()
            except (OSError, ValueError):
                pass
        self._serial = None
