"""OptiTrack NatNet motion capture: the frame-of-data packet's rigid-body part, the axis fix, a pose-age watchdog.

Supported protocol: NatNet 3.0, 3.1 and 4.0 (Motive 2.x to 3.0), and 4.1+ (Motive 3.1+, where every
section count is followed by an int32 byte size) when ``version`` says so. All little-endian:

    uint16 message id (7 = NAT_FRAMEOFDATA), uint16 payload bytes,
    int32 frame number,
    int32 marker-set count [int32 size, 4.1+], per set: name (NUL-terminated), int32 n, n x 3 float32,
    int32 legacy marker count [int32 size, 4.1+], n x 3 float32,
    int32 rigid-body count [int32 size, 4.1+], per body: int32 streaming id, 3 float32 position (m),
        4 float32 orientation (qx qy qz qw), float32 mean marker error (m), int16 params (bit 0 = tracked),
    ... skeletons, labeled markers, force plates, devices, timecode and timestamps (not read here).

Names: Motive streams rigid bodies by their *streaming id*; the client maps ids to names (the car
namespaces) with its ``rigid_bodies`` parameter, so no model-definition request is needed.
Axes: Motive streams y-up by default; ``up_axis: y`` turns positions and orientations into the z-up
REP-103 world (x_world = x, y_world = -z, z_world = y; the body's axes are turned the same way, so a
body created in Motive facing +x has yaw 0). Set Motive's streaming "Up Axis" to Z and ``up_axis: z``
to pass poses through unchanged.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

from minicity_common.params import ParameterError, require_finite

NAT_CONNECT, NAT_FRAMEOFDATA, NAT_KEEPALIVE = 0, 7, 10
_I32, _U16, _RB = struct.Struct("<i"), struct.Struct("<HH"), struct.Struct("<i3f4ffh")


class NatNetError(ValueError):
    """A packet that is not a well-formed frame of data of the configured NatNet version."""


@dataclass
class RigidBody:
    id: int
    position: tuple            # m, Motive axes
    orientation: tuple         # qx, qy, qz, qw, Motive axes
    marker_error: float = 0.0  # m, mean marker residual
    tracked: bool = True


def parse_version(text) -> tuple:
    try:
        parts = tuple(int(v) for v in str(text).split("."))
    except ValueError:
        raise NatNetError(f"NatNet version {text!r} is not like '3.1'") from None
    if len(parts) < 2 or parts[0] < 3:
        raise NatNetError(f"NatNet version {text!r} unsupported: this client reads NatNet 3.0 and later")
    return parts[:2]


def _sized(version) -> bool:
    return tuple(version) >= (4, 1)


def parse_frame(packet: bytes, version=(3, 1)):
    """(frame number, [RigidBody]) of a NAT_FRAMEOFDATA packet; None for other message ids."""
    if len(packet) < 8:
        raise NatNetError(f"packet of {len(packet)} bytes is too short")
    message_id, size = _U16.unpack_from(packet, 0)
    if message_id != NAT_FRAMEOFDATA:
        return None
    if size > len(packet) - 4:
        raise NatNetError(f"frame of data says {size} bytes, got {len(packet) - 4}")
    sized = _sized(version)
    offset = 4

    def count():
        nonlocal offset
        (n,) = _I32.unpack_from(packet, offset)
        offset += 8 if sized else 4
        if not 0 <= n <= 100000:
            raise NatNetError(f"implausible count {n} at byte {offset}")
        return n

    try:
        (frame_number,) = _I32.unpack_from(packet, offset)
        offset += 4
        for _ in range(count()):                       # marker sets
            end = packet.index(b"\0", offset)
            offset = end + 1
            (n,) = _I32.unpack_from(packet, offset)
            offset += 4 + 12 * n
        legacy = count()                               # legacy unlabeled markers
        offset += 12 * legacy
        bodies = []
        for _ in range(count()):
            rid, x, y, z, qx, qy, qz, qw, err, params = _RB.unpack_from(packet, offset)
            offset += _RB.size
            bodies.append(RigidBody(rid, (x, y, z), (qx, qy, qz, qw), err, bool(params & 0x01)))
    except (struct.error, ValueError) as exc:
        raise NatNetError(f"truncated frame of data (NatNet {'.'.join(map(str, version))}): {exc}") from None
    return frame_number, bodies


def encode_frame(frame_number: int, bodies, version=(3, 1)) -> bytes:
    """A NAT_FRAMEOFDATA packet as Motive sends it (empty marker/skeleton/device sections), for emulators."""
    sized = _sized(version)

    def count(n, section: bytes) -> bytes:
        return _I32.pack(n) + (_I32.pack(len(section)) if sized else b"") + section

    rb = b"".join(_RB.pack(b.id, *b.position, *b.orientation, b.marker_error, 1 if b.tracked else 0) for b in bodies)
    body = _I32.pack(frame_number) + count(0, b"") + count(0, b"") + count(len(bodies), rb)
    body += count(0, b"")                               # skeletons
    if sized:
        body += count(0, b"")                           # assets (4.1+)
    body += count(0, b"") + count(0, b"") + count(0, b"")   # labeled markers, force plates, devices
    body += struct.pack("<IId", 0, 0, frame_number / 120.0) + struct.pack("<QQQ", 0, 0, 0)
    if version[0] >= 4:
        body += struct.pack("<II", 0, 0)
    body += struct.pack("<hi", 0, 0)                    # frame params, end of data
    return _U16.pack(NAT_FRAMEOFDATA, len(body)) + body


def connect_request() -> bytes:
    """NAT_CONNECT as a unicast client sends it to Motive's command port (repeated as a keep-alive)."""
    payload = b"Ping\0"
    return _U16.pack(NAT_CONNECT, len(payload)) + payload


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
    command_port: int = 1510                 # Motive's command port (unicast connect/keep-alive)
    server_address: str = ""                 # Motive PC; unicast: where NAT_CONNECT goes ("" = do not send)
    local_address: str = "0.0.0.0"           # interface to listen on / join the group on
    version: str = "3.1"                     # NatNet version Motive streams (Motive: Streaming > Advanced)
    rigid_bodies: dict = field(default_factory=lambda: {"1": "car1", "2": "car2"})   # streaming id -> name
    up_axis: str = "y"                       # y = Motive default (converted to z-up) | z = pass through
    frame_id: str = "world"
    topic_prefix: str = "/vrpn_client_node"  # poses on <prefix>/<name>/pose (vrpn_client_ros convention)
    max_pose_age: float = 0.1                # s, the watchdog reports a body older than this as stale
    keepalive_interval: float = 1.0          # s, unicast NAT_CONNECT repeat

    def validate(self, origin: str) -> None:
        require_finite(origin, max_pose_age=self.max_pose_age, keepalive_interval=self.keepalive_interval)
        if self.connection not in ("multicast", "unicast"):
            raise ParameterError(f"{origin}: 'connection' must be multicast or unicast, got {self.connection!r}")
        if self.up_axis not in ("y", "z"):
            raise ParameterError(f"{origin}: 'up_axis' must be y or z, got {self.up_axis!r}")
        if self.max_pose_age <= 0 or self.keepalive_interval <= 0:
            raise ParameterError(f"{origin}: 'max_pose_age' and 'keepalive_interval' must be positive")
        try:
            parse_version(self.version)
        except NatNetError as exc:
            raise ParameterError(f"{origin}: 'version': {exc}") from None
        if not isinstance(self.rigid_bodies, dict) or not self.rigid_bodies:
            raise ParameterError(f"{origin}: 'rigid_bodies' must map streaming ids to names, got {self.rigid_bodies!r}")
        try:
            self.rigid_bodies = {int(k): str(v) for k, v in self.rigid_bodies.items()}
        except ValueError:
            raise ParameterError(f"{origin}: 'rigid_bodies' keys must be integer streaming ids, "
                                 f"got {sorted(self.rigid_bodies)}") from None
        for port in (self.data_port, self.command_port):
            if not isinstance(port, int) or not 0 <= port <= 65535:
                raise ParameterError(f"{origin}: ports must be integers 0..65535, got {port!r}")


class PoseWatchdog:
    """Age of each rigid body's last tracked pose; a body that stops streaming or loses tracking goes stale."""

    def __init__(self, names, max_age: float):
        self.max_age = max_age
        self.last = {name: None for name in names}
        self.untracked = {name: False for name in names}
        self.count = {name: 0 for name in names}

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
