"""VESC motor controller of a MiniCity car: the serial protocol, the firmware's telemetry layouts, the per-car
calibration, the safe driver.

Protocol (VESC firmware ``comm`` packets over UART/USB, the subset a car needs): a short frame is
``0x02 len payload crc_hi crc_lo 0x03`` (``0x03 len_hi len_lo ...`` when the payload exceeds 255 bytes),
the CRC is CRC-16/XMODEM (poly 0x1021, init 0) of the payload, numbers are big-endian. The payload's
first byte is the command id of the firmware's ``COMM_PACKET_ID`` (the same ids in every firmware):

- ``COMM_FW_VERSION`` (0): no argument; the reply carries major, minor, the hardware name (NUL-terminated),
  the 12-byte STM32 UUID and more (firmware 2.x stops after minor), decoded by :func:`decode_fw_version`
- ``COMM_GET_VALUES`` (4): no argument; the reply carries the telemetry in the layout of the firmware
  version (:data:`LAYOUTS`), decoded by :func:`decode_values`
- ``COMM_SET_DUTY`` (5): int32 duty cycle x 100000
- ``COMM_SET_CURRENT`` (6): int32 motor current in mA
- ``COMM_SET_CURRENT_BRAKE`` (7): int32 brake current in mA
- ``COMM_SET_RPM`` (8): int32 ERPM
- ``COMM_SET_SERVO_POS`` (12): int16 servo position x 1000 (0..1)

Telemetry layouts of the COMM_GET_VALUES reply, by firmware version (the firmware appends fields, it never
reorders them; bytes after the id byte):

- ``pre-3.33`` (2.0-3.32, 55 bytes): six MOSFET temperatures, the PCB temperature, motor and input current,
  duty, ERPM, input voltage, Ah drawn/regenerated, Wh drawn/regenerated, tachometer, absolute tachometer,
  fault code
- ``3.33-4.x`` (53 bytes): the filtered MOSFET temperature, the motor temperature, motor and input current,
  d/q currents, then as before from duty to the fault code; later 3.x builds append the PID position, the
  controller id, three MOSFET temperatures, d/q voltages (read when present)
- ``5.x`` (72 bytes): all of these; later 5.x builds append a status byte (read when present)
- ``6.x`` (73 bytes): all of these and the status byte (bit 0: the firmware's command timeout fired, bit 1:
  kill switch); fields newer builds append are ignored

The driver asks the version on every (re)open of the port and decodes by that version's layout. A firmware
no layout covers, or no version reply within ``firmware_timeout``, is an error in the diagnostics and gives
no telemetry and no odometry; the commands go on as before (command timeout, brake), their ids being the
same in every firmware. A reply whose length fits no boundary of its layout, or whose voltage or duty is
physically impossible, is refused (:func:`decode_values` raises), never read shifted.

Car model (the F1TENTH/MIT RACECAR convention): ``erpm = speed_to_erpm_gain * speed + speed_to_erpm_offset``
(m/s), ``servo = steering_angle_to_servo_gain * steering_angle + steering_angle_to_servo_offset`` (rad),
both clamped to the car's limits. ``control_mode`` picks what the speed command becomes:

- ``speed``: COMM_SET_RPM of that ERPM (the VESC's speed loop)
- ``duty``: COMM_SET_DUTY of ``erpm / erpm_per_duty`` (open loop), clamped to +-``max_duty``
- ``current``: COMM_SET_CURRENT of ``speed_to_current_gain * speed`` (torque), clamped to +-``max_current``

In the duty and current modes a zero command brakes with ``brake_current`` (the speed mode holds zero ERPM),
the direction erpm_min/erpm_max forbid is clamped to zero, and while the telemetry ERPM is beyond
erpm_min..erpm_max the driver sends zero current instead of pushing further; the current mode, which
nothing else bounds, brakes while there is no telemetry newer than ``command_timeout``. In every mode the
driver sends the brake and the centred servo (the offset) when no command arrived for ``command_timeout``
seconds, when the serial link was just re-opened, and on shutdown.
"""
from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass

from minicity_common.params import ParameterError, require_finite

(COMM_FW_VERSION, COMM_GET_VALUES, COMM_SET_DUTY, COMM_SET_CURRENT, COMM_SET_CURRENT_BRAKE, COMM_SET_RPM,
 COMM_SET_SERVO_POS) = 0, 4, 5, 6, 7, 8, 12
START_SHORT, START_LONG, STOP = 0x02, 0x03, 0x03
CONTROL_MODES = ("speed", "duty", "current")
_MAX_PAYLOAD = 512
MAX_FIRMWARE_DUTY = 0.95        # the firmware's default l_max_duty: beyond it the VESC ignores the command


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

    def reset(self) -> None:
        """Forget a partial frame (the port was re-opened: its rest will never come)."""
        self._buf.clear()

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


def _int32_command(cmd: int, value: float) -> bytes:
    return struct.pack(">Bi", cmd, int(round(value)))


def set_rpm(erpm: float) -> bytes:
    return _int32_command(COMM_SET_RPM, erpm)


def set_duty(duty: float) -> bytes:
    return _int32_command(COMM_SET_DUTY, duty * 100000.0)


def set_current(amps: float) -> bytes:
    return _int32_command(COMM_SET_CURRENT, amps * 1000.0)


def set_current_brake(amps: float) -> bytes:
    return _int32_command(COMM_SET_CURRENT_BRAKE, amps * 1000.0)


def set_servo_pos(position: float) -> bytes:
    return struct.pack(">Bh", COMM_SET_SERVO_POS, int(round(position * 1000.0)))


def get_values() -> bytes:
    return bytes([COMM_GET_VALUES])


def get_fw_version() -> bytes:
    return bytes([COMM_FW_VERSION])


# command id -> divisor from the int32 on the wire to the SI value (ERPM, duty, A)
_INT32_COMMANDS = {COMM_SET_RPM: 1.0, COMM_SET_DUTY: 100000.0, COMM_SET_CURRENT: 1000.0,
                   COMM_SET_CURRENT_BRAKE: 1000.0}


def decode_command(payload: bytes):
    """(command id, value) of a command packet: ERPM, duty, A, brake A, servo position; None for requests."""
    cmd = payload[0]
    if cmd in _INT32_COMMANDS and len(payload) == 5:
        return cmd, struct.unpack_from(">i", payload, 1)[0] / _INT32_COMMANDS[cmd]
    if cmd == COMM_SET_SERVO_POS and len(payload) == 3:
        return cmd, struct.unpack_from(">h", payload, 1)[0] / 1000.0
    if cmd in (COMM_GET_VALUES, COMM_FW_VERSION) and len(payload) == 1:
        return cmd, None
    raise ValueError(f"not a VESC command packet this driver sends: id {cmd}, {len(payload)} bytes")


# ====================================================================== firmware version
@dataclass(frozen=True)
class FirmwareVersion:
    """What a COMM_FW_VERSION reply says: version, hardware name, UUID (hex; both empty on firmware 2.x)."""
    major: int
    minor: int
    hardware: str = ""
    uuid: str = ""

    @property
    def version(self) -> tuple:
        return (self.major, self.minor)

    def __str__(self) -> str:
        return f"{self.major}.{self.minor:02d}"      # as VESC Tool writes it: 3.40, 5.02, 6.02


def decode_fw_version(payload: bytes) -> FirmwareVersion:
    if len(payload) < 3 or payload[0] != COMM_FW_VERSION:
        raise ValueError(f"not a COMM_FW_VERSION reply ({len(payload)} bytes)")
    rest = payload[3:]
    end = rest.find(b"\0")
    name = rest[:end] if end >= 0 else b""
    uuid = rest[end + 1:end + 13] if end >= 0 else b""
    return FirmwareVersion(payload[1], payload[2], name.decode("ascii", errors="replace"),
                           uuid.hex() if len(uuid) == 12 else "")


def encode_fw_version(major: int, minor: int, hardware: str | None = "", uuid: bytes = bytes(12)) -> bytes:
    """The COMM_FW_VERSION reply a VESC would send (for emulators); ``hardware=None``: a 2.x reply."""
    head = bytes([COMM_FW_VERSION, major, minor])
    if hardware is None:
        return head
    return head + hardware.encode("ascii") + b"\0" + bytes(uuid[:12]).ljust(12, b"\0") + b"\0"


# ====================================================================== telemetry layouts
# (name, struct code, divisor from the wire to V, A, deg C, ERPM, Ah, Wh, deg; None: an integer as sent)
def _temps(n: int) -> tuple:
    return tuple((f"temperature_mos{i}", "h", 10.0) for i in range(1, n + 1))


_CURRENTS = (("current_motor", "i", 100.0), ("current_input", "i", 100.0))
_FROM_DUTY = (("duty_cycle", "h", 1000.0), ("speed", "i", 1.0), ("voltage_input", "h", 10.0),
              ("charge_drawn", "i", 10000.0), ("charge_regen", "i", 10000.0), ("energy_drawn", "i", 10000.0),
              ("energy_regen", "i", 10000.0), ("displacement", "i", None), ("distance_traveled", "i", None),
              ("fault_code", "B", None))
# temperature_pcb is the power stage's temperature: the PCB sensor before 3.33, the filtered MOSFET
# temperature (temp_fet) from 3.33 on, where vesc_msgs/VescState and the ROS VESC drivers put both
_V3_33 = ((("temperature_pcb", "h", 10.0), ("temperature_motor", "h", 10.0)) + _CURRENTS
          + (("current_d", "i", 100.0), ("current_q", "i", 100.0)) + _FROM_DUTY)
_APPENDED_AFTER_3_33 = ((("pid_position", "i", 1e6),), (("controller_id", "B", None),), _temps(3),
                        (("voltage_d", "i", 1000.0),), (("voltage_q", "i", 1000.0),))
_STATUS = (("status", "B", None),)


@dataclass(frozen=True)
class ValuesLayout:
    """The COMM_GET_VALUES reply of the firmware versions ``first``..``last`` ((major, minor), inclusive)."""
    name: str
    first: tuple
    last: tuple
    fields: tuple               # every reply carries these
    appended: tuple = ()        # groups of fields later builds append, in order (decoded when present)
    open_ended: bool = False    # newer builds may append more: bytes after the known fields are ignored

    def covers(self, version: tuple) -> bool:
        return tuple(self.first) <= tuple(version) <= tuple(self.last)

    def sizes(self) -> list:
        """The reply lengths (with the id byte) this layout accepts, shortest first."""
        n = [1 + _size(self.fields)]
        for group in self.appended:
            n.append(n[-1] + _size(group))
        return n

    @property
    def all_fields(self) -> tuple:
        return self.fields + tuple(f for group in self.appended for f in group)

    def versions(self) -> str:
        """The firmware versions it covers as text: 2.00-3.32, 3.33-4.x, 5.x."""
        if self.first[0] == self.last[0] and self.first[1] == 0 and self.last[1] == 255:
            return f"{self.first[0]}.x"
        last = f"{self.last[0]}.x" if self.last[1] == 255 else "%d.%02d" % tuple(self.last)
        return "%d.%02d-%s" % (self.first[0], self.first[1], last)


def _size(fields) -> int:
    return struct.calcsize(">" + "".join(code for _, code, _ in fields))


LAYOUTS = (
    ValuesLayout("pre-3.33", (2, 0), (3, 32), _temps(6) + (("temperature_pcb", "h", 10.0),) + _CURRENTS + _FROM_DUTY),
    ValuesLayout("3.33-4.x", (3, 33), (4, 255), _V3_33, _APPENDED_AFTER_3_33),
    ValuesLayout("5.x", (5, 0), (5, 255), _V3_33 + sum(_APPENDED_AFTER_3_33, ()), (_STATUS,)),
    ValuesLayout("6.x", (6, 0), (6, 255), _V3_33 + sum(_APPENDED_AFTER_3_33, ()) + _STATUS, open_ended=True),
)
KNOWN_FIRMWARE = ", ".join(layout.versions() for layout in LAYOUTS)


def layout_for(firmware) -> ValuesLayout | None:
    """The telemetry layout of a firmware (FirmwareVersion or (major, minor)); None when no layout covers it."""
    version = firmware.version if isinstance(firmware, FirmwareVersion) else tuple(firmware)
    for layout in LAYOUTS:
        if layout.covers(version):
            return layout
    return None


# Outside these the reply was not made by the layout it is read with (a VESC runs at 8-100 V; duty is a
# fraction): such a reply is refused rather than published.
_PLAUSIBLE = {"voltage_input": (0.0, 150.0), "duty_cycle": (-1.0, 1.0)}


def decode_values(payload: bytes, layout: ValuesLayout) -> dict:
    """Telemetry of a COMM_GET_VALUES reply read by ``layout``: {field: value} in V, A, deg C, ERPM, Ah, Wh,
    steps, deg; ``temperature_mos`` is the tuple of the MOSFET temperatures the layout carries. Only the
    fields the reply carries are returned. Raises ValueError for a reply the layout cannot have made."""
    if not payload or payload[0] != COMM_GET_VALUES:
        raise ValueError(f"not a COMM_GET_VALUES reply ({len(payload)} bytes)")
    fields, n = layout.fields, 1 + _size(layout.fields)
    for group in layout.appended:
        if len(payload) < n + _size(group):
            break
        fields, n = fields + group, n + _size(group)
    if len(payload) != n and not (layout.open_ended and len(payload) > n):
        raise ValueError(f"a COMM_GET_VALUES reply of {len(payload)} bytes fits no {layout.name} layout "
                         f"(expected {' or '.join(map(str, layout.sizes()))}{' or more' if layout.open_ended else ''})")
    raw = struct.unpack_from(">" + "".join(code for _, code, _ in fields), payload, 1)
    values, mos = {}, []
    for (name, _, scale), v in zip(fields, raw):
        value = int(v) if scale is None else v / scale
        if name.startswith("temperature_mos"):
            mos.append(value)
        else:
            values[name] = value
    if mos:
        values["temperature_mos"] = tuple(mos)
    for name, (lo, hi) in _PLAUSIBLE.items():
        if not lo <= values[name] <= hi:
            raise ValueError(f"implausible {name} {values[name]:g} in a {layout.name} COMM_GET_VALUES reply "
                             f"(outside {lo:g}..{hi:g})")
    return values


def encode_values(values: dict, layout: ValuesLayout, appended: int | None = None) -> bytes:
    """The COMM_GET_VALUES reply a VESC of ``layout`` would send (for emulators and tests), with the first
    ``appended`` appended groups (default all); missing fields are 0."""
    groups = layout.appended if appended is None else layout.appended[:appended]
    fields = layout.fields + tuple(f for group in groups for f in group)
    mos = list(values.get("temperature_mos", ()))
    raw = []
    for name, _, scale in fields:
        if name.startswith("temperature_mos"):
            k = int(name[len("temperature_mos"):]) - 1
            value = mos[k] if k < len(mos) else 0.0
        else:
            value = values.get(name, 0)
        raw.append(int(round(value * (1.0 if scale is None else scale))))
    return bytes([COMM_GET_VALUES]) + struct.pack(">" + "".join(code for _, code, _ in fields), *raw)


# mc_fault_code of the firmware (datatypes.h; the first seven are the same in every version)
FAULT_NAMES = ("NONE", "OVER_VOLTAGE", "UNDER_VOLTAGE", "DRV", "ABS_OVER_CURRENT", "OVER_TEMP_FET",
               "OVER_TEMP_MOTOR", "GATE_DRIVER_OVER_VOLTAGE", "GATE_DRIVER_UNDER_VOLTAGE", "MCU_UNDER_VOLTAGE",
               "BOOTING_FROM_WATCHDOG_RESET")


def fault_name(code: int) -> str:
    return f"{code} {FAULT_NAMES[code]}" if 0 <= code < len(FAULT_NAMES) else f"{code} (fault code)"


# minicity_hardware/VescStateStamped: a field the firmware's layout does not carry is NaN (floats) or -1 (ints)
STATE_FLOATS = ("voltage_input", "temperature_pcb", "temperature_motor", "current_motor", "current_input", "speed",
                "duty_cycle", "charge_drawn", "charge_regen", "energy_drawn", "energy_regen", "current_d",
                "current_q", "pid_position", "voltage_d", "voltage_q")
STATE_INTS = ("displacement", "distance_traveled", "fault_code", "controller_id", "status")


def state_fields(values: dict, firmware=None) -> dict:
    """The fields of a VescStateStamped (without header) from decoded telemetry."""
    out = {k: float(values.get(k, math.nan)) for k in STATE_FLOATS}
    out.update({k: int(values.get(k, -1)) for k in STATE_INTS})
    out["temperature_mos"] = [float(t) for t in values.get("temperature_mos", ())]
    out["firmware"] = "" if firmware is None else str(firmware)
    return out


# ====================================================================== calibration and limits
@dataclass
class VescParams:
    """Parameters of the VESC driver (config/vesc_driver.yaml, then the car's config/cars/<car>/vesc.yaml)."""
    port: str = "/dev/vesc"                     # serial device (udev symlink, see README)
    baud: int = 115200                          # bit/s (USB VESCs ignore it)
    control_mode: str = "speed"                 # speed (COMM_SET_RPM) | duty (COMM_SET_DUTY) | current (SET_CURRENT)
    speed_to_erpm_gain: float = 4614.0          # ERPM per m/s
    speed_to_erpm_offset: float = 0.0           # ERPM at 0 m/s
    steering_angle_to_servo_gain: float = -1.2135   # servo units per rad (negative: servo reversed)
    steering_angle_to_servo_offset: float = 0.5304  # servo position for straight ahead
    servo_min: float = 0.15                     # servo units, hard end stop
    servo_max: float = 0.85                     # servo units, hard end stop
    erpm_min: float = -10000.0                  # ERPM, reverse limit
    erpm_max: float = 10000.0                   # ERPM, forward limit
    erpm_per_duty: float = 38000.0              # ERPM per unit duty cycle (duty mode: duty = erpm / erpm_per_duty)
    max_duty: float = 0.3                       # duty mode: |duty| <= max_duty (<= 0.95)
    speed_to_current_gain: float = 5.0          # A per m/s (current mode: current = gain * speed)
    max_current: float = 10.0                   # A, current mode: |current| <= max_current
    brake_current: float = 20.0                 # A, brake current on stop/timeout/shutdown
    command_timeout: float = 0.2                # s, no command for this long -> brake, servo centred
    rate: float = 50.0                          # Hz, command send and telemetry poll rate
    firmware_timeout: float = 1.0               # s, no COMM_FW_VERSION reply for this long after opening -> error
    reconnect_interval: float = 0.5             # s, between re-open attempts after a serial error
    wheelbase: float = 0.33                     # m, for odometry yaw rate
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    car: str = ""                               # car name the calibration belongs to (documentation, diagnostics)
    command_source: str = ""                    # caller id whose commands are obeyed (the car's mux); "" = any

    def validate(self, origin: str) -> None:
        require_finite(origin, **{k: getattr(self, k) for k in (
            "speed_to_erpm_gain", "speed_to_erpm_offset", "steering_angle_to_servo_gain",
            "steering_angle_to_servo_offset", "servo_min", "servo_max", "erpm_min", "erpm_max", "erpm_per_duty",
            "max_duty", "speed_to_current_gain", "max_current", "brake_current", "command_timeout", "rate",
            "firmware_timeout", "reconnect_interval", "wheelbase")})
        if self.control_mode not in CONTROL_MODES:
            raise ParameterError(f"{origin}: 'control_mode' must be one of {', '.join(CONTROL_MODES)}, "
                                 f"got {self.control_mode!r}")
        if self.speed_to_erpm_gain == 0 or self.steering_angle_to_servo_gain == 0:
            raise ParameterError(f"{origin}: 'speed_to_erpm_gain' and 'steering_angle_to_servo_gain' must be non-zero")
        if self.speed_to_current_gain * self.speed_to_erpm_gain <= 0:
            raise ParameterError(f"{origin}: 'speed_to_current_gain' {self.speed_to_current_gain} must be non-zero "
                                 f"with the sign of 'speed_to_erpm_gain' {self.speed_to_erpm_gain} (the same "
                                 f"direction forward)")
        if self.erpm_per_duty <= 0 or not 0.0 < self.max_duty <= MAX_FIRMWARE_DUTY or self.max_current <= 0:
            raise ParameterError(f"{origin}: need erpm_per_duty > 0, 0 < max_duty <= {MAX_FIRMWARE_DUTY} and "
                                 f"max_current > 0, got {self.erpm_per_duty}, {self.max_duty}, {self.max_current}")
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
        if self.reconnect_interval <= 0 or self.firmware_timeout <= 0 or int(self.baud) <= 0:
            raise ParameterError(f"{origin}: 'reconnect_interval', 'firmware_timeout' and 'baud' must be positive")


class AckermannToVesc:
    """Speed/steering <-> ERPM, duty, current and servo of one calibrated car, clamped to its limits."""

    def __init__(self, params: VescParams):
        self.p = params

    def erpm(self, speed: float) -> float:
        p = self.p
        if not math.isfinite(speed):
            return 0.0
        return min(p.erpm_max, max(p.erpm_min, p.speed_to_erpm_gain * speed + p.speed_to_erpm_offset))

    def duty(self, speed: float) -> float:
        """Open-loop duty cycle of the ERPM the speed mode would ask, within +-max_duty."""
        return self._within(self.erpm(speed) / self.p.erpm_per_duty, self.p.max_duty)

    def current(self, speed: float) -> float:
        if not math.isfinite(speed):
            return 0.0
        return self._within(self.p.speed_to_current_gain * speed, self.p.max_current)

    def _within(self, value: float, limit: float) -> float:
        """``value`` clamped to +-limit and to the directions erpm_min/erpm_max allow (sign = ERPM sign)."""
        lo = -limit if self.p.erpm_min < 0 else 0.0
        hi = limit if self.p.erpm_max > 0 else 0.0
        return min(hi, max(lo, value))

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
    """What to send to the VESC each period and what its replies mean, from the latest command, its age and the
    firmware's answers (no I/O here)."""

    def __init__(self, params: VescParams):
        self.p = params
        self.model = AckermannToVesc(params)
        self.odometry = WheelOdometry(params.wheelbase)
        self._command = None          # (receive time s, ERPM | duty | A of the control mode, servo)
        self.servo_sent = self.model.servo_centre
        self.braking = True
        self.output = "brake"         # what the newest packets do to the motor (diagnostics)
        self.firmware = None          # FirmwareVersion of the newest COMM_FW_VERSION reply on this link
        self.layout = None            # its telemetry layout (None: unknown firmware)
        self.values = None            # newest decoded telemetry on this link, and its receive time
        self._values_t = None
        self._opened_t = None
        self.bad_telemetry = 0
        self.last_bad_telemetry = ""

    def on_open(self, now: float) -> None:
        """A freshly opened port: brake until the next command and ask the firmware again (it may be another
        VESC, or a re-flashed one)."""
        self.stop()
        self.firmware = self.layout = self.values = self._values_t = None
        self._opened_t = now

    def on_command(self, now: float, speed: float, steering_angle: float) -> None:
        if not (math.isfinite(speed) and math.isfinite(steering_angle)):
            raise ValueError(f"non-finite command speed={speed}, steering_angle={steering_angle}")
        mode = self.p.control_mode
        drive = (self.model.erpm(speed) if mode == "speed" else self.model.duty(speed) if mode == "duty"
                 else self.model.current(speed))
        self._command = (now, drive, self.model.servo(steering_angle))

    def stop(self) -> None:
        """Forget the command: the next packets brake with the servo centred (serial reconnect, shutdown)."""
        self._command = None

    def packets(self, now: float) -> list:
        """The payloads of this period: the command (or brake + centred servo), then the firmware version
        request until it is answered, then the telemetry request (when the firmware's layout is known)."""
        cmd = self._command
        if cmd is None or now - cmd[0] > self.p.command_timeout:
            self._command = None
            motor = self._brake("brake")
            self.servo_sent = self.model.servo_centre
        else:
            motor = self._drive(now, cmd[1])
            self.servo_sent = cmd[2]
        return [motor, set_servo_pos(self.servo_sent)] + self._requests()

    def stop_packets(self) -> list:
        self.stop()
        self.servo_sent = self.model.servo_centre
        return [self._brake("brake"), set_servo_pos(self.servo_sent)]

    def _brake(self, why: str) -> bytes:
        self.braking, self.output = True, why
        return set_current_brake(self.p.brake_current)

    def _drive(self, now: float, value: float) -> bytes:
        mode = self.p.control_mode
        self.braking, self.output = False, "drive"
        if mode == "speed":
            return set_rpm(value)
        if value == 0.0:
            return self._brake("brake (zero command)")
        fresh = self.values is not None and now - self._values_t <= self.p.command_timeout
        if mode == "current" and not fresh:
            return self._brake("brake (current mode without telemetry)")
        if fresh:
            erpm = self.values["speed"]
            if (value > 0 and erpm > self.p.erpm_max) or (value < 0 and erpm < self.p.erpm_min):
                self.output = f"coast (ERPM {erpm:.0f} beyond erpm_min..erpm_max)"
                return set_current(0.0)
        return set_duty(value) if mode == "duty" else set_current(value)

    def _requests(self) -> list:
        if self.firmware is None:
            return [get_fw_version()]
        return [get_values()] if self.layout is not None else []

    def on_payload(self, now: float, payload: bytes):
        """A reply from the VESC: the firmware version (chooses the layout), or telemetry (decoded values,
        odometry updated, returned). Returns None for everything else; raises ValueError for a bad reply."""
        if not payload:
            return None
        if payload[0] == COMM_FW_VERSION:
            self.firmware = decode_fw_version(payload)
            self.layout = layout_for(self.firmware)
            return None
        if payload[0] != COMM_GET_VALUES or self.layout is None:
            return None                 # replies to other commands; telemetry of an unknown layout
        try:
            values = decode_values(payload, self.layout)
        except ValueError as exc:
            self.bad_telemetry += 1
            self.last_bad_telemetry = str(exc)
            raise
        self.values, self._values_t = values, now
        self.on_values(now, values)
        return values

    def on_values(self, now: float, values: dict) -> None:
        self.odometry.update(now, self.model.speed(values["speed"]), self.model.steering_angle(self.servo_sent))

    def problem(self, now: float):
        """(level 'WARN' | 'ERROR', message) of what keeps the telemetry from being trusted, or None."""
        if self.firmware is None:
            if self._opened_t is None or now - self._opened_t <= self.p.firmware_timeout:
                return "WARN", "asking the firmware version (COMM_FW_VERSION)"
            return "ERROR", (f"firmware unknown: no COMM_FW_VERSION reply within {self.p.firmware_timeout:g} s; "
                             "no telemetry, no odometry")
        if self.layout is None:
            hw = f" ({self.firmware.hardware})" if self.firmware.hardware else ""
            return "ERROR", (f"firmware {self.firmware}{hw} has no known COMM_GET_VALUES layout (known: "
                             f"{KNOWN_FIRMWARE}); no telemetry, no odometry")
        if self.values is not None and self.values["fault_code"] != 0:
            return "ERROR", f"VESC fault {fault_name(self.values['fault_code'])}"
        return None

    def report(self) -> list:
        """(key, value) pairs of the firmware and the newest telemetry, for the diagnostics."""
        fw, v = self.firmware, self.values or {}

        def number(key, unit):
            return f"{v[key]:.1f} {unit}" if key in v else "n/a"
        return [("firmware", str(fw) if fw else "unknown"), ("hardware", fw.hardware if fw else ""),
                ("layout", self.layout.name if self.layout else "none"), ("control mode", self.p.control_mode),
                ("output", self.output), ("voltage", number("voltage_input", "V")),
                ("temperature pcb/fet", number("temperature_pcb", "C")),
                ("temperature motor", number("temperature_motor", "C")),
                ("temperature mos", " ".join(f"{t:.1f}" for t in v.get("temperature_mos", ())) or "n/a"),
                ("fault", fault_name(v["fault_code"]) if "fault_code" in v else "n/a"),
                ("bad telemetry", self.bad_telemetry), ("last bad telemetry", self.last_bad_telemetry)]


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
