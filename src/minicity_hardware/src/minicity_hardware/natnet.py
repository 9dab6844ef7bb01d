"""OptiTrack NatNet (Motive) client: the protocol's messages, a session that follows the server's NatNet
version, its sockets, the axis fix and a pose-age watchdog.

Protocol: NatNet 3.0, 3.1, 4.0 (Motive 2.x to 3.0) and 4.1 (Motive 3.1+). All little-endian; every
packet is uint16 message id, uint16 payload bytes, payload:

    NAT_CONNECT (0), NAT_REQUEST_MODELDEF (4): client -> Motive's command port (unicast, also when the
        frames come by multicast); connect carries szName[256], app version[4], NatNet version[4]
    NAT_SERVERINFO (1): szName[256], app version[4], NatNet version[4]; 3.0+: uint64 high-resolution
        clock frequency (ticks/s), uint16 data port, uint8 multicast, 4-byte multicast group
    NAT_MODELDEF (5): int32 n; per description int32 type [+ int32 bytes, 4.1+]; type 1, rigid body:
        name, int32 streaming id, int32 parent, 3 float32 offset, int32 m, m x 3 float32, m int32
        labels [+ m marker names, 4.0+]; 0 marker set, 2 skeleton, 3 force plate, 4 device, 5 camera
    NAT_FRAMEOFDATA (7), on the data port: int32 frame number; sections, each an int32 count
        [+ int32 byte size, 4.1+]: marker sets, legacy markers, rigid bodies (int32 id, 3 float32 m,
        4 float32 qx qy qz qw, float32 mean marker error m, int16 params: bit 0 tracked), skeletons,
        [assets, 4.1+], labeled markers, force plates, devices; suffix: uint32 timecode, uint32
        subframe, float64 timestamp s, uint64 camera mid-exposure, data received and transmit times
        (server clock ticks) [+ uint32 precision s, uint32 fraction, 4.1+], int16 params (bit 1:
        tracked models changed), int32 end of data.

Every other message (echo, discovery, keep-alive, unrecognized request, ...) is recognised by its id,
counted and ignored.

Version: the session asks the server (NAT_CONNECT) and reads frames with the NatNet version of its
NAT_SERVERINFO; before that no frame is read. A configured ``version`` that disagrees is refused.
Names: rigid-body names come from the server's model definitions (name -> streaming id); the
``rigid_bodies`` parameter (streaming id -> name) overrides or adds.
Time: a frame's latency is its transmit minus camera mid-exposure time over the server's clock
frequency; a pose is stamped at receipt minus that latency (the network transit, well below a
millisecond on the MiniCity's switch, is not counted).
Axes: Motive streams y-up by default; ``up_axis: y`` turns positions and orientations into the z-up
REP-103 world (x_world = x, y_world = -z, z_world = y; the body's axes are turned the same way, so a
body created in Motive facing +x has yaw 0). Set Motive's streaming "Up Axis" to Z and ``up_axis: z``
to pass poses through unchanged.
"""
from __future__ import annotations

import math
import re
import select
import socket
import struct
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field

from minicity_common.params import ParameterError, require_finite

NAT_CONNECT, NAT_SERVERINFO, NAT_REQUEST, NAT_RESPONSE = 0, 1, 2, 3
NAT_REQUEST_MODELDEF, NAT_MODELDEF, NAT_REQUEST_FRAMEOFDATA, NAT_FRAMEOFDATA = 4, 5, 6, 7
NAT_MESSAGESTRING, NAT_DISCONNECT, NAT_KEEPALIVE = 8, 9, 10
NAT_ECHOREQUEST, NAT_ECHORESPONSE, NAT_DISCOVERY = 12, 13, 14
NAT_UNRECOGNIZED_REQUEST = 100
MESSAGE_NAMES = {
    NAT_CONNECT: "NAT_CONNECT", NAT_SERVERINFO: "NAT_SERVERINFO", NAT_REQUEST: "NAT_REQUEST",
    NAT_RESPONSE: "NAT_RESPONSE", NAT_REQUEST_MODELDEF: "NAT_REQUEST_MODELDEF", NAT_MODELDEF: "NAT_MODELDEF",
    NAT_REQUEST_FRAMEOFDATA: "NAT_REQUEST_FRAMEOFDATA", NAT_FRAMEOFDATA: "NAT_FRAMEOFDATA",
    NAT_MESSAGESTRING: "NAT_MESSAGESTRING", NAT_DISCONNECT: "NAT_DISCONNECT", NAT_KEEPALIVE: "NAT_KEEPALIVE",
    NAT_ECHOREQUEST: "NAT_ECHOREQUEST", NAT_ECHORESPONSE: "NAT_ECHORESPONSE", NAT_DISCOVERY: "NAT_DISCOVERY",
    NAT_UNRECOGNIZED_REQUEST: "NAT_UNRECOGNIZED_REQUEST",
}
CLIENT_NAME = "minicity natnet_client"
WINDOW_S = 2.0      # s, frame rate, latency and receipt-stamped frames are reported over this window
RECHECK_S = 0.25    # s, earliest repeat of a request the stream made urgent (a bad frame, changed models)

_I32, _II, _U16 = struct.Struct("<i"), struct.Struct("<ii"), struct.Struct("<HH")
_RB = struct.Struct("<i3f4ffh")                 # rigid body of a frame (also skeleton bones, asset bodies)
_MARKER_BYTES = 26          # labeled / asset marker: int32 id, 3 float32, float32 size, int16, float32 residual
_SUFFIX, _PRECISION, _END = struct.Struct("<IIdQQQ"), struct.Struct("<II"), struct.Struct("<hi")
_SERVER, _SERVER_3 = struct.Struct("<256s4B4B"), struct.Struct("<QH?4s")
_ROS_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


class NatNetError(ValueError):
    """A packet that is not well formed for the NatNet version it is read with; ``reason`` is its kind."""

    def __init__(self, message: str, reason: str = "malformed"):
        super().__init__(message)
        self.reason = reason


@dataclass
class RigidBody:
    id: int
    position: tuple            # m, Motive axes
    orientation: tuple         # qx, qy, qz, qw, Motive axes
    marker_error: float = 0.0  # m, mean marker residual
    tracked: bool = True


@dataclass
class Frame:
    """The parts of a NAT_FRAMEOFDATA the client uses; times in the server's clock ticks (0 = not sent)."""
    number: int
    bodies: list
    timestamp: float = 0.0      # s, Motive's frame time
    mid_exposure: int = 0
    data_received: int = 0
    transmit: int = 0
    models_changed: bool = False

    def latency(self, clock_hz: int):
        """s from camera mid-exposure to transmission, None without timestamps or clock frequency."""
        if not (self.mid_exposure and self.transmit and clock_hz):
            return None
        return (self.transmit - self.mid_exposure) / clock_hz


@dataclass
class ServerInfo:
    """NAT_SERVERINFO; the clock and connection fields are 0/None before NatNet 3.0."""
    app_name: str
    app_version: tuple          # 4 ints
    natnet_version: tuple       # 4 ints
    clock_hz: int = 0           # ticks/s of the frames' camera and transmit times
    data_port: int = 0
    multicast: bool = None
    multicast_group: str = ""


@dataclass
class ModelDefinitions:
    rigid_bodies: dict          # Motive's rigid-body name -> streaming id
    note: str = ""              # why the list may be incomplete ("" = every description read)


@dataclass
class Pose:
    """A tracked rigid body's pose in the world frame; ``latency`` s (None: unknown, stamp on receipt)."""
    name: str
    position: tuple
    orientation: tuple
    latency: float = None
    frame_number: int = 0


def parse_version(text) -> tuple:
    try:
        parts = tuple(int(v) for v in str(text).split("."))
    except ValueError:
        raise NatNetError(f"NatNet version {text!r} is not like '3.1'") from None
    if len(parts) < 2 or parts[0] < 3:
        raise NatNetError(f"NatNet version {text!r} unsupported: this client reads NatNet 3.0 and later")
    return parts[:2]


def _is_auto(version) -> bool:
    return version is None or str(version).strip().lower() in ("auto", "")


def _v(version) -> str:
    return ".".join(str(v) for v in version)


class _Reader:
    """Bounds-checked reads from ``data[pos:end]``."""

    def __init__(self, data: bytes, pos: int, end: int):
        self.data, self.pos, self.end = data, pos, end

    def left(self) -> int:
        return self.end - self.pos

    def take(self, fmt: struct.Struct) -> tuple:
        self._need(fmt.size)
        values = fmt.unpack_from(self.data, self.pos)
        self.pos += fmt.size
        return values

    def int32(self) -> int:
        return self.take(_I32)[0]

    def skip(self, n: int) -> None:
        self._need(n)
        self.pos += n

    def string(self) -> str:
        end = self.data.find(b"\0", self.pos, self.end)
        if end < 0:
            raise NatNetError(f"unterminated string at byte {self.pos}", "truncated")
        text = self.data[self.pos:end].decode("utf-8", "replace")
        self.pos = end + 1
        return text

    def count(self, item_bytes: int, what: str, room: int = None) -> int:
        """An int32 count of items of at least ``item_bytes`` each that must fit in ``room`` (the rest)."""
        n = self.int32()
        room = self.left() if room is None else room
        if n < 0 or n * item_bytes > room:
            raise NatNetError(f"{what} count {n} cannot fit in the {room} bytes left", "count")
        return n

    def _need(self, n: int) -> None:
        if not 0 <= n <= self.end - self.pos:
            raise NatNetError(f"truncated at byte {self.pos}: {n} bytes needed, {self.end - self.pos} left",
                              "truncated")


def _message(packet: bytes, message_id: int) -> _Reader:
    """A reader over the payload of a packet of ``message_id`` whose header size matches its length."""
    if len(packet) < 4:
        raise NatNetError(f"packet of {len(packet)} bytes has no message header", "runt")
    got, size = _U16.unpack_from(packet, 0)
    if got != message_id:
        raise NatNetError(f"message id {got} is not {MESSAGE_NAMES.get(message_id, message_id)}", "message id")
    if size != len(packet) - 4:
        raise NatNetError(f"{MESSAGE_NAMES.get(message_id, message_id)} says {size} bytes, got {len(packet) - 4}",
                          "size mismatch")
    return _Reader(packet, 4, len(packet))


def message_id(packet: bytes):
    """The message id of a packet, None for one shorter than the 4-byte header."""
    return _U16.unpack_from(packet, 0)[0] if len(packet) >= 4 else None


def parse_frame(packet: bytes, version=(3, 1), quaternion_tolerance: float = 0.01):
    """The :class:`Frame` of a NAT_FRAMEOFDATA packet (None for other message ids), after its structural
    checks: header and section sizes, counts that fit, nothing after the end, unit quaternions."""
    if message_id(packet) not in (None, NAT_FRAMEOFDATA):
        return None
    version = tuple(version)[:2]
    try:
        return _read_frame(_message(packet, NAT_FRAMEOFDATA), version, quaternion_tolerance)
    except NatNetError as exc:
        raise NatNetError(f"NatNet {_v(version)} frame: {exc}", exc.reason) from None


def _read_frame(r: _Reader, version: tuple, quaternion_tolerance: float) -> Frame:
    sized = version >= (4, 1)

    def section(what, item_bytes, read_item):
        n = r.int32()
        declared = r.int32() if sized else None
        if declared is not None and not 0 <= declared <= r.left():
            raise NatNetError(f"{what} section says {declared} bytes, {r.left()} left", "section size")
        room = r.left() if declared is None else declared
        if n < 0 or n * item_bytes > room:
            raise NatNetError(f"{what} count {n} cannot fit in the {room} bytes left", "count")
        start = r.pos
        items = [read_item() for _ in range(n)]
        if declared is not None and r.pos - start != declared:
            raise NatNetError(f"{what} section says {declared} bytes, its {n} items take {r.pos - start}",
                              "section size")
        return items

    def marker_set():
        r.string()
        r.skip(12 * r.count(12, "marker set marker"))

    def body():
        rid, x, y, z, qx, qy, qz, qw, err, params = r.take(_RB)
        return RigidBody(rid, (x, y, z), (qx, qy, qz, qw), err, bool(params & 0x01))

    def skeleton():
        r.skip(4)
        r.skip(_RB.size * r.count(_RB.size, "skeleton bone"))

    def asset():
        r.skip(4)
        r.skip(_RB.size * r.count(_RB.size, "asset rigid body"))
        r.skip(_MARKER_BYTES * r.count(_MARKER_BYTES, "asset marker"))

    def channels():                                   # force plates and devices alike
        r.skip(4)
        for _ in range(r.count(4, "channel")):
            r.skip(4 * r.count(4, "channel frame"))

    (number,) = r.take(_I32)
    section("marker set", 5, marker_set)
    section("legacy marker", 12, lambda: r.skip(12))
    bodies = section("rigid body", _RB.size, body)
    section("skeleton", 8, skeleton)
    if sized:
        section("asset", 12, asset)
    section("labeled marker", _MARKER_BYTES, lambda: r.skip(_MARKER_BYTES))
    section("force plate", 8, channels)
    section("device", 8, channels)
    _timecode, _subframe, timestamp, mid, received, transmit = r.take(_SUFFIX)
    if sized:
        r.take(_PRECISION)
    params, _end_of_data = r.take(_END)
    if r.left():
        raise NatNetError(f"{r.left()} bytes after the end of data", "trailing bytes")
    for b in bodies:
        if b.tracked:
            _check_pose(b, quaternion_tolerance)
    return Frame(number, bodies, timestamp, mid, received, transmit, bool(params & 0x02))


def _check_pose(body: RigidBody, tolerance: float) -> None:
    if not all(math.isfinite(v) for v in tuple(body.position) + tuple(body.orientation)):
        raise NatNetError(f"rigid body {body.id}: non-finite pose", "non-finite")
    norm = math.sqrt(sum(q * q for q in body.orientation))
    if abs(norm - 1.0) > tolerance:
        raise NatNetError(f"rigid body {body.id}: quaternion norm {norm:.4f} is not 1 (tolerance {tolerance})",
                          "quaternion")


def parse_server_info(packet: bytes) -> ServerInfo:
    """NAT_SERVERINFO; the clock and connection fields only where the server sends them (NatNet 3.0+)."""
    r = _message(packet, NAT_SERVERINFO)
    name, *versions = r.take(_SERVER)
    info = ServerInfo(name.split(b"\0", 1)[0].decode("utf-8", "replace"), tuple(versions[:4]), tuple(versions[4:]))
    if info.natnet_version[0] >= 3 and r.left() >= _SERVER_3.size:
        info.clock_hz, info.data_port, info.multicast, group = r.take(_SERVER_3)
        info.multicast_group = socket.inet_ntoa(group)
    return info


def parse_model_definitions(packet: bytes, version) -> ModelDefinitions:
    """The rigid-body names -> streaming ids of a NAT_MODELDEF read with ``version``."""
    version = tuple(version)[:2]
    r = _message(packet, NAT_MODELDEF)
    names, note = {}, ""
    n = r.count(8 if version >= (4, 1) else 4, "model description")
    for i in range(n):
        kind = r.int32()
        if version >= (4, 1):                         # every description carries its size: skip what is not needed
            size = r.int32()
            if not 0 <= size <= r.left():
                raise NatNetError(f"model description {i + 1} says {size} bytes, {r.left()} left", "section size")
            end = r.pos + size
            if kind == 1:
                sub = _Reader(r.data, r.pos, end)
                name, rid = _rigid_body_description(sub, version)
                if sub.left():
                    raise NatNetError(f"rigid body description {name!r} says {size} bytes, read {size - sub.left()}",
                                      "section size")
                names[name] = rid
            r.pos = end
            continue
        read = _DESCRIPTIONS.get(kind)
        if read is None:
            note = f"description {i + 1} of {n} has type {kind}, unknown before NatNet 4.1; later ones not read"
            break
        result = read(r, version)
        if kind == 1:
            names[result[0]] = result[1]
    if not note and r.left():
        raise NatNetError(f"{r.left()} bytes after the last model description", "trailing bytes")
    return ModelDefinitions(names, note)


def _rigid_body_description(r: _Reader, version: tuple):
    name = r.string()
    rid, _parent = r.take(_II)
    r.skip(12)                                        # offset from the parent
    m = r.count(16, "rigid body marker")
    r.skip(16 * m)                                    # marker offsets, active labels
    if version >= (4, 0):
        for _ in range(m):
            r.string()
    return name, rid


def _names(r: _Reader, what: str) -> None:
    for _ in range(r.count(1, what)):
        r.string()


def _marker_set_description(r: _Reader, version: tuple) -> None:
    r.string()
    _names(r, "marker name")


def _skeleton_description(r: _Reader, version: tuple) -> None:
    r.string()
    r.skip(4)
    for _ in range(r.count(25, "skeleton bone")):
        _rigid_body_description(r, version)


def _force_plate_description(r: _Reader, version: tuple) -> None:
    r.skip(4)
    r.string()                                        # serial number
    r.skip(4 * (2 + 3 + 144 + 12 + 2))                # size, origin, calibration matrix, corners, types
    _names(r, "channel name")


def _device_description(r: _Reader, version: tuple) -> None:
    r.skip(4)
    r.string()
    r.string()                                        # serial number
    r.skip(8)                                         # device and channel data types
    _names(r, "channel name")


def _camera_description(r: _Reader, version: tuple) -> None:
    r.string()
    r.skip(28)                                        # position, orientation


_DESCRIPTIONS = {0: _marker_set_description, 1: _rigid_body_description, 2: _skeleton_description,
                 3: _force_plate_description, 4: _device_description, 5: _camera_description}


def _packet(message: int, payload: bytes = b"") -> bytes:
    return _U16.pack(message, len(payload)) + payload


def _cstr(text: str) -> bytes:
    return text.encode("utf-8") + b"\0"


def connect_request() -> bytes:
    """NAT_CONNECT to Motive's command port; NatNet version 0.0.0.0 asks for no particular bitstream, so
    the server streams the version it announces in its NAT_SERVERINFO reply."""
    return _packet(NAT_CONNECT, CLIENT_NAME.encode().ljust(256, b"\0") + bytes(4) + bytes(4))


def model_definitions_request() -> bytes:
    """NAT_REQUEST_MODELDEF, an empty payload."""
    return _packet(NAT_REQUEST_MODELDEF)


def encode_server_info(info: ServerInfo) -> bytes:
    """NAT_SERVERINFO as Motive sends it, for emulators."""
    payload = info.app_name.encode()[:255].ljust(256, b"\0") + bytes(info.app_version) + bytes(info.natnet_version)
    if info.natnet_version[0] >= 3:
        payload += _SERVER_3.pack(info.clock_hz, info.data_port, bool(info.multicast),
                                  socket.inet_aton(info.multicast_group or "0.0.0.0"))
    return _packet(NAT_SERVERINFO, payload)


def encode_model_definitions(rigid_bodies: dict, version) -> bytes:
    """NAT_MODELDEF of ``rigid_bodies`` (name -> streaming id, one marker each) and an "all" marker set."""
    version = tuple(version)[:2]

    def described(kind: int, body: bytes) -> bytes:
        return _I32.pack(kind) + (_I32.pack(len(body)) if version >= (4, 1) else b"") + body

    out = []
    for name, rid in rigid_bodies.items():
        body = _cstr(name) + _II.pack(rid, -1) + struct.pack("<3f", 0.0, 0.0, 0.0)
        body += _I32.pack(1) + struct.pack("<3f", 0.05, 0.0, 0.0) + _I32.pack(0)
        if version >= (4, 0):
            body += _cstr(f"{name}_1")
        out.append(described(1, body))
    markers = b"".join(_cstr(f"{name}_1") for name in rigid_bodies)
    out.append(described(0, _cstr("all") + _I32.pack(len(rigid_bodies)) + markers))
    return _packet(NAT_MODELDEF, _I32.pack(len(out)) + b"".join(out))


def encode_frame(frame_number: int, bodies, version=(3, 1), timing=(0, 0, 0), models_changed: bool = False) -> bytes:
    """A NAT_FRAMEOFDATA as Motive sends it (empty marker/skeleton/device sections), for emulators;
    ``timing``: camera mid-exposure, data received and transmit times in server clock ticks."""
    sized = tuple(version)[:2] >= (4, 1)

    def section(n, items: bytes) -> bytes:
        return _I32.pack(n) + (_I32.pack(len(items)) if sized else b"") + items

    rb = b"".join(_RB.pack(b.id, *b.position, *b.orientation, b.marker_error, 1 if b.tracked else 0) for b in bodies)
    body = _I32.pack(frame_number) + section(0, b"") + section(0, b"") + section(len(bodies), rb)
    body += section(0, b"")                             # skeletons
    if sized:
        body += section(0, b"")                         # assets
    body += section(0, b"") + section(0, b"") + section(0, b"")   # labeled markers, force plates, devices
    body += _SUFFIX.pack(0, 0, frame_number / 120.0, *timing)
    if sized:
        body += _PRECISION.pack(0, 0)
    body += _END.pack(0x02 if models_changed else 0, 0)
    return _packet(NAT_FRAMEOFDATA, body)


def to_world(body: RigidBody, up_axis: str):
    """(x, y, z), (qx, qy, qz, qw) of ``body`` in the z-up world frame."""
    (x, y, z), (qx, qy, qz, qw) = body.position, body.orientation
    if up_axis == "z":
        return (x, y, z), (qx, qy, qz, qw)
    # +90 deg about x maps Motive's y-up axes to z-up; the quaternion's vector part turns like a vector
    return (x, -z, y), (qx, -qz, qy, qw)


@dataclass
class NatNetParams:
    """Parameters of the NatNet client node (config/natnet_client.yaml)."""
    connection: str = "multicast"            # multicast | unicast
    multicast_group: str = "239.255.42.99"   # Motive's default data group
    data_port: int = 1511                    # UDP port Motive streams frames to
    command_port: int = 1510                 # Motive's command port (NAT_CONNECT, model definitions)
    server_address: str = ""                 # Motive PC; "" = ask nothing (then 'version' must be given)
    local_address: str = "0.0.0.0"           # interface to listen on / join the group on
    version: str = "auto"                    # auto (or null) = the server's; else refused when it differs
    rigid_bodies: dict = field(default_factory=dict)   # streaming id -> name, over Motive's names
    up_axis: str = "y"                       # y = Motive default (converted to z-up) | z = pass through
    frame_id: str = "world"
    topic_prefix: str = "/vrpn_client_node"  # poses on <prefix>/<name>/pose (vrpn_client_ros convention)
    max_pose_age: float = 0.1                # s, the watchdog reports a body older than this as stale
    keepalive_interval: float = 1.0          # s, NAT_CONNECT (and model definition request) repeat
    quaternion_tolerance: float = 0.01       # a frame with a tracked body's | |q| - 1 | above this is dropped
    max_latency: float = 0.5                 # s, a reported latency outside 0..this is not trusted

    def validate(self, origin: str) -> None:
        require_finite(origin, max_pose_age=self.max_pose_age, keepalive_interval=self.keepalive_interval,
                       quaternion_tolerance=self.quaternion_tolerance, max_latency=self.max_latency)
        if self.connection not in ("multicast", "unicast"):
            raise ParameterError(f"{origin}: 'connection' must be multicast or unicast, got {self.connection!r}")
        if self.up_axis not in ("y", "z"):
            raise ParameterError(f"{origin}: 'up_axis' must be y or z, got {self.up_axis!r}")
        if self.max_pose_age <= 0 or self.keepalive_interval <= 0 or self.max_latency <= 0:
            raise ParameterError(f"{origin}: 'max_pose_age', 'keepalive_interval' and 'max_latency' must be positive")
        if not 0 < self.quaternion_tolerance < 1:
            raise ParameterError(f"{origin}: 'quaternion_tolerance' must be in (0, 1), got {self.quaternion_tolerance}")
        if not _is_auto(self.version):
            try:
                parse_version(self.version)
            except NatNetError as exc:
                raise ParameterError(f"{origin}: 'version': {exc}") from None
        elif not self.server_address:
            raise ParameterError(f"{origin}: 'server_address' is empty and 'version' is auto: the client asks "
                                 "Motive (NAT_CONNECT to its command port) for the NatNet version it streams; "
                                 "set 'server_address' to the Motive PC (or 'version' to what Motive streams)")
        if not isinstance(self.rigid_bodies, dict):
            raise ParameterError(f"{origin}: 'rigid_bodies' must map streaming ids to names, got {self.rigid_bodies!r}")
        try:
            self.rigid_bodies = {int(k): str(v) for k, v in self.rigid_bodies.items()}
        except ValueError:
            raise ParameterError(f"{origin}: 'rigid_bodies' keys must be integer streaming ids, "
                                 f"got {sorted(self.rigid_bodies)}") from None
        bad = sorted(v for v in self.rigid_bodies.values() if not _ROS_NAME.match(v))
        if bad:
            raise ParameterError(f"{origin}: 'rigid_bodies' names must be ROS names (letters, digits, _), got {bad}")
        for port in (self.data_port, self.command_port):
            if not isinstance(port, int) or not 0 <= port <= 65535:
                raise ParameterError(f"{origin}: ports must be integers 0..65535, got {port!r}")


class PoseWatchdog:
    """Age of each rigid body's last tracked pose; a body that stops streaming or loses tracking goes stale."""

    def __init__(self, names, max_age: float):
        self.max_age = max_age
        self.last, self.untracked, self.count = {}, {}, {}
        self.track(names)

    def track(self, names) -> None:
        """Watch exactly ``names``, keeping what is known of those already watched."""
        names = list(names)
        for table, empty in ((self.last, None), (self.untracked, False), (self.count, 0)):
            for gone in set(table) - set(names):
                del table[gone]
            for name in names:
                table.setdefault(name, empty)

    def seen(self, name: str, now: float, tracked: bool = True) -> None:
        self.untracked[name] = not tracked
        if tracked:
            self.last[name] = now
            self.count[name] += 1

    def status(self, now: float) -> dict:
        """{name: (ok, age s or inf, message)}."""
        out = {}
        for name, t in self.last.items():
            age = math.inf if t is None else now - t
            if t is None:
                out[name] = (False, age, "never seen")
            elif self.untracked[name]:
                out[name] = (False, age, f"not tracked by Motive for {age:.2f} s")
            elif age > self.max_age:
                out[name] = (False, age, f"stale: last pose {age:.2f} s ago (> {self.max_age} s)")
            else:
                out[name] = (True, age, "tracking")
        return out


class NatNetSession:
    """One client's protocol state, without sockets: the requests due, and what each received packet means."""

    def __init__(self, p: NatNetParams):
        self.p = p
        self.configured = None if _is_auto(p.version) else parse_version(p.version)
        self.server = None                       # the last ServerInfo
        # with no server to ask, the configured version is all there is
        self.version = None if p.server_address else self.configured
        self.refusal = ""                        # why no frame is read although the server answered
        self.model_ids, self.model_note, self.model_received = {}, "", False
        self.names, self.unusable, self.unnamed = {}, [], set()
        self.watchdog = PoseWatchdog([], p.max_pose_age)
        self.messages, self.dropped = Counter(), Counter()    # per message id; per drop reason
        self.frames = self.held = self.untimed = 0
        self.untimed_reason = self.last_error = ""
        self._frames, self._latencies, self._untimed = deque(), deque(), deque()   # times (, latency) in the window
        self._last_connect = self._last_modeldef = -math.inf
        self._recheck = False
        self._want_modeldef, self._modeldef_urgent = True, True
        self._rename()

    def due(self, now: float) -> list:
        """Packets for the server's command port now: NAT_CONNECT every ``keepalive_interval`` (keep-alive
        and version check), NAT_REQUEST_MODELDEF until the model definitions arrive."""
        out = []
        if not self.p.server_address:
            return out
        if now - self._last_connect >= (RECHECK_S if self._recheck else self.p.keepalive_interval):
            out.append(connect_request())
            self._last_connect, self._recheck = now, False
        if self.version is not None and self._want_modeldef and \
                now - self._last_modeldef >= (RECHECK_S if self._modeldef_urgent else self.p.keepalive_interval):
            out.append(model_definitions_request())
            self._last_modeldef, self._modeldef_urgent = now, False
        return out

    def handle(self, packet: bytes, now: float) -> list:
        """The [Pose] of a received packet (none for other messages); raises NatNetError for a packet dropped."""
        mid = message_id(packet)
        if mid is None:
            self._dropped("runt", f"packet of {len(packet)} bytes has no message header")
        self.messages[mid] += 1
        if mid == NAT_FRAMEOFDATA:
            return self._frame(packet, now)
        try:
            if mid == NAT_SERVERINFO:
                self._server_info(parse_server_info(packet))
            elif mid == NAT_MODELDEF and self.version is not None:
                self._model_definitions(parse_model_definitions(packet, self.version))
        except NatNetError as exc:
            self._dropped(f"{MESSAGE_NAMES[mid]} {exc.reason}", f"{MESSAGE_NAMES[mid]}: {exc}")
        return []

    def _dropped(self, reason: str, message: str):
        self.dropped[reason] += 1
        self.last_error = message
        raise NatNetError(message, reason)

    def _server_info(self, info: ServerInfo) -> None:
        self.server = info
        server = info.natnet_version[:2]
        who = f"the server ({info.app_name} {_v(info.app_version)})"
        if server < (3, 0):
            self.refusal = f"{who} streams NatNet {_v(server)}; this client reads NatNet 3.0 and later"
        elif self.configured is not None and self.configured != server:
            self.refusal = (f"'version' is {_v(self.configured)} but {who} streams NatNet {_v(server)}: set "
                            f"'version' to auto (or null) to follow the server, or to {_v(server)}")
        else:
            self.refusal = ""
            if self.version != server:
                self.version = server
                self._want_modeldef = self._modeldef_urgent = True
            return
        self.version = None

    def _model_definitions(self, defs: ModelDefinitions) -> None:
        self.model_ids, self.model_note, self.model_received = defs.rigid_bodies, defs.note, True
        self._want_modeldef = False
        self._rename()

    def _rename(self) -> None:
        """Published names: Motive's, then ``rigid_bodies`` over them (by id, and for the names it uses)."""
        configured = self.p.rigid_bodies
        taken = set(configured.values())
        names, unusable = {}, []
        for name, rid in self.model_ids.items():
            if rid in configured or name in taken:
                continue
            if _ROS_NAME.match(name):
                names[rid] = name
            else:
                unusable.append(name)
        names.update(configured)
        self.names, self.unusable = names, sorted(unusable)
        self.unnamed -= set(names)
        self.watchdog.track(names.values())

    def _frame(self, packet: bytes, now: float) -> list:
        if self.version is None:
            self.held += 1
            return []
        try:
            frame = parse_frame(packet, self.version, self.p.quaternion_tolerance)
        except NatNetError as exc:
            self._recheck = True                 # a server that changed its version is asked again soon
            self._dropped(exc.reason, str(exc))
        self.frames += 1
        self._frames.append(now)
        if frame.models_changed:
            self._want_modeldef = self._modeldef_urgent = True
        latency = self._latency(frame, now)
        poses = []
        for body in frame.bodies:
            name = self.names.get(body.id)
            if name is None:
                if body.id not in self.model_ids.values():
                    self.unnamed.add(body.id)
                    self._want_modeldef = True
                continue
            self.watchdog.seen(name, now, body.tracked)
            if body.tracked:
                position, orientation = to_world(body, self.p.up_axis)
                poses.append(Pose(name, position, orientation, latency, frame.number))
        self._prune(now)
        return poses

    def _latency(self, frame: Frame, now: float):
        hz = self.server.clock_hz if self.server else 0
        latency = frame.latency(hz)
        if latency is not None and 0.0 <= latency <= self.p.max_latency:
            self._latencies.append((now, latency))
            return latency
        if latency is not None:
            self.untimed_reason = (f"reported latency {latency:.3f} s is outside 0..{self.p.max_latency} s "
                                   "('max_latency')")
        elif not (frame.mid_exposure and frame.transmit):
            self.untimed_reason = "the frames carry no camera timestamps"
        else:
            self.untimed_reason = "the server's clock frequency is unknown (no NAT_SERVERINFO with it)"
        self.untimed += 1
        self._untimed.append(now)
        return None

    def _prune(self, now: float) -> None:
        cutoff = now - WINDOW_S
        for window, first in ((self._frames, lambda e: e), (self._untimed, lambda e: e),
                              (self._latencies, lambda e: e[0])):
            while window and first(window[0]) < cutoff:
                window.popleft()

    def latency_stats(self, now: float):
        """(mean s, max s, n) of the latencies of the last ``WINDOW_S``; (None, None, 0) without any."""
        self._prune(now)
        values = [lat for _, lat in self._latencies]
        if not values:
            return None, None, 0
        return sum(values) / len(values), max(values), len(values)

    def stream_status(self, now: float):
        """(level "ok" | "warn" | "error", message, [(key, value)]) of the stream for diagnostics."""
        self._prune(now)
        rate = len(self._frames) / WINDOW_S
        mean, peak, n = self.latency_stats(now)
        server = self.server
        if not self.p.server_address:
            source = "configured ('version'), not confirmed: no 'server_address' to ask"
        elif server is None:
            source = f"unknown: no NAT_SERVERINFO from {self.p.server_address}:{self.p.command_port} yet"
        else:
            source = "the server's"
        stamps = ("capture time: receipt minus the frame's latency (camera mid-exposure to transmit)"
                  if not self._untimed else f"receipt time: {self.untimed_reason}")
        values = [
            ("server", "none" if server is None else
             f"{server.app_name} {_v(server.app_version)} at {self.p.server_address}:{self.p.command_port}"),
            ("NatNet version", f"{_v(self.version) if self.version else 'none'} ({source})"),
            ("configured version", str(self.p.version)),
            ("server clock Hz", str(server.clock_hz if server else 0)),
            ("rate Hz", f"{rate:.1f}"),
            ("frames", str(self.frames)),
            ("frames held (version unknown)", str(self.held)),
            ("frames dropped", _tally(self.dropped)),
            ("ignored messages", _tally(Counter({MESSAGE_NAMES.get(k, f"id {k}"): v for k, v in self.messages.items()
                                                 if k not in (NAT_FRAMEOFDATA, NAT_SERVERINFO, NAT_MODELDEF)}))),
            ("latency mean ms", "n/a" if mean is None else f"{1e3 * mean:.2f}"),
            ("latency max ms", "n/a" if peak is None else f"{1e3 * peak:.2f}"),
            ("latency frames", str(n)),
            ("stamps", stamps),
            ("frames stamped on receipt", str(self.untimed)),
            ("rigid bodies", ", ".join(f"{name}={rid}" for rid, name in sorted(self.names.items())) or "none"),
            ("model definitions", self.model_note or ("read" if self.model_received else "not received")),
            ("Motive names that are no ROS names", ", ".join(self.unusable) or "none"),
            ("streamed ids without a name", ", ".join(str(i) for i in sorted(self.unnamed)) or "none"),
            ("last error", self.last_error),
        ]
        if self.refusal:
            return "error", self.refusal, values
        if self.version is None:
            return "error", (f"no pose published: waiting for NAT_SERVERINFO from {self.p.server_address}:"
                             f"{self.p.command_port} ({self.held} frames held)"), values
        if not rate:
            return "error", "no frames", values
        warnings = []
        if server is None:
            warnings.append("NatNet version not confirmed by the server (no 'server_address')")
        if self._untimed:
            warnings.append(f"stamped on receipt: {self.untimed_reason}")
        mismatch = self._connection_mismatch()
        if mismatch:
            warnings.append(mismatch)
        message = f"{rate:.0f} frames/s, NatNet {_v(self.version)}"
        return ("warn" if warnings else "ok"), "; ".join([message] + warnings), values

    def _connection_mismatch(self) -> str:
        s = self.server
        if s is None or not s.data_port:
            return ""
        mine = _endpoint(self.p.connection == "multicast", self.p.multicast_group, self.p.data_port)
        theirs = _endpoint(s.multicast, s.multicast_group, s.data_port)
        return "" if mine == theirs else f"Motive says it streams {theirs}, this client listens {mine}"


def _endpoint(multicast: bool, group: str, port: int) -> str:
    return f"multicast {group}:{port}" if multicast else f"unicast port {port}"


def _tally(counts: Counter) -> str:
    return ", ".join(f"{k}: {v}" for k, v in sorted(counts.items(), key=lambda kv: str(kv[0]))) or "0"


class NatNetClient:
    """A :class:`NatNetSession` on sockets: the data port (multicast group or unicast) and Motive's command
    port. Unicast uses one socket for both, so the server's replies and frames come back to the data port."""

    def __init__(self, p: NatNetParams, clock=time.time):
        self.p, self.clock = p, clock
        self.session = NatNetSession(p)
        self.lock = threading.Lock()
        self.server = None
        if p.server_address:
            try:
                self.server = (socket.gethostbyname(p.server_address), p.command_port)
            except OSError as exc:
                raise OSError(f"'server_address' {p.server_address!r}: {exc}") from None
        self.data = self._data_socket(p)
        self.command = self.data
        if p.connection == "multicast" and self.server:
            self.command = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
            self.command.bind((p.local_address, 0))

    @staticmethod
    def _data_socket(p: NatNetParams) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        if p.connection == "multicast":
            sock.bind(("", p.data_port))
            group = struct.pack("4s4s", socket.inet_aton(p.multicast_group), socket.inet_aton(p.local_address))
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, group)
        else:
            sock.bind((p.local_address, p.data_port))
        return sock

    def step(self, timeout: float = 0.1):
        """Send the requests due, wait up to ``timeout`` s for packets: ([(receipt clock, [Pose])], [error])."""
        with self.lock:
            requests = self.session.due(time.monotonic())
        errors = []
        for packet in requests:
            try:
                self.command.sendto(packet, self.server)
            except OSError as exc:
                errors.append(OSError(f"send to {self.server[0]}:{self.server[1]}: {exc}"))
        sockets = [self.data] if self.command is self.data else [self.data, self.command]
        readable, _, _ = select.select(sockets, [], [], timeout)
        received = []
        for sock in readable:
            try:
                packet = sock.recv(65536)
            except OSError as exc:
                errors.append(OSError(f"receive: {exc}"))
                continue
            stamp, now = self.clock(), time.monotonic()
            with self.lock:
                try:
                    received.append((stamp, self.session.handle(packet, now)))
                except NatNetError as exc:
                    errors.append(exc)
        if errors:
            with self.lock:
                self.session.last_error = str(errors[-1])
        return received, errors

    def close(self) -> None:
        for sock in {self.data, self.command}:
            sock.close()
