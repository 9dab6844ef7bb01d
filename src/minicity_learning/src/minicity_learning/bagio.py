"""ROS 1 bag I/O without ROS: pose streams and failure labels in, generated recordings out.

Reading uses ``rosbags.rosbag1.Reader``. Standard pose types are decoded from the raw ROS 1
bytes with ``struct`` (guarded by the connection's md5sum); anything else is deserialized with a
typestore built from the bag's own connection message definitions, so a type known only to the
bag works, and a type that cannot be parsed skips that topic with a note instead of failing.

Writing (:class:`BagWriter`) registers our message types from the ``.msg`` files under
``<workspace>/src/*/msg`` so the md5sums in the connection headers are the ones genmsg computes
and real ``rosbag info`` / ``rosbag play`` accept the files.
"""
from __future__ import annotations

import logging
import math
import os
import struct
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import lz4.frame
import numpy as np
from rosbags.rosbag1 import Reader, ReaderError, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from failure_injection.modes import MODES, is_unsafe, mode_index
from minicity_common.geometry import yaw_from_quaternion

log = logging.getLogger(__name__)

MESSAGE_PACKAGES = ("minicity_msgs", "ackermann_msgs")   # our types that bags carry beyond ROS's own


def message_package_dirs() -> list:
    """The share directories of :data:`MESSAGE_PACKAGES` as ROS finds them (``rospkg``, so the
    workspace's copies or the system's), each holding ``msg/*.msg``."""
    import rospkg

    pack = rospkg.RosPack()
    dirs = []
    for name in MESSAGE_PACKAGES:
        try:
            dirs.append(Path(pack.get_path(name)))
        except rospkg.ResourceNotFound:
            raise RuntimeError(f"ROS package {name} not found on ROS_PACKAGE_PATH; source env.sh first") from None
    return dirs
FAILURE_STATUS_TYPE = "minicity_msgs/msg/FailureStatus"

# Standard ROS 1 md5sums: the struct fast path is used only when the bag's connection matches.
MD5 = {
    "geometry_msgs/msg/PoseStamped": "d3812c3cbc69362b77dc0b19b345f8f5",
    "geometry_msgs/msg/PoseWithCovarianceStamped": "953b798c0f514ff060a53a3498ce6246",
    "nav_msgs/msg/Odometry": "cd5e73d190d741a2f92e81eda573aca7",
    "geometry_msgs/msg/TransformStamped": "b5764a33bfeb3588febc2682852579b0",
    "turtlesim/msg/Pose": "863b248d5016ca62ea2e895ae5265cf9",
}
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
POSE_TYPES = tuple(MD5) + TF_TYPES

_U32 = struct.Struct("<I")
_HDR = struct.Struct("<III")  # seq, stamp.sec, stamp.nsec
_POSE7 = struct.Struct("<7d")  # position xyz + orientation xyzw
_TURTLE = struct.Struct("<3f")


class BagReadError(RuntimeError):
    """A bag that cannot be read; the message names the file and the problem."""


def normalize_topic(name: str) -> str:
    """Topic name with exactly one leading slash (``groundtruth`` and ``/groundtruth`` match)."""
    return "/" + name.strip().lstrip("/")


@dataclass
class PoseStream:
    """Planar poses of one topic: t [N] s (increasing), poses [N, 3] (x m, y m, yaw rad)."""

    topic: str
    t: np.ndarray
    poses: np.ndarray
    frame_id: str
    msgtype: str
    n_messages: int = 0
    dropped: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class LabelTimeline:
    """Piecewise-constant ground-truth failure label of one vehicle.

    Status i holds from ``t[i]`` until ``t[i+1]``; before ``t[0]`` the label is unknown (-1).
    """

    vehicle_id: str
    t: np.ndarray  # [K] s, increasing
    mode: np.ndarray  # [K] int, index into failure_injection.modes.MODES
    unsafe: np.ndarray  # [K] bool
    profile: list = field(default_factory=list)
    topic: str = ""

    def mode_at(self, times) -> np.ndarray:
        """Mode index at each time (-1 before the first status)."""
        idx = np.searchsorted(self.t, np.asarray(times, dtype=np.float64), side="right") - 1
        return np.where(idx >= 0, self.mode[np.maximum(idx, 0)], -1)

    def changes_between(self, t_start, t_end) -> np.ndarray:
        """True where a status with a different mode starts in (t_start, t_end]."""
        t_start = np.asarray(t_start, dtype=np.float64)
        t_end = np.asarray(t_end, dtype=np.float64)
        # compress to real changes so that a re-published identical status is not a change
        keep = np.ones(len(self.mode), bool)
        keep[1:] = self.mode[1:] != self.mode[:-1]
        change_t = self.t[keep][1:]
        return np.searchsorted(change_t, t_end, side="right") > np.searchsorted(change_t, t_start, side="right")


@dataclass
class BagContents:
    """Everything :func:`read_bag` extracted from one bag."""

    path: str
    streams: dict  # topic (as in the bag) -> PoseStream
    labels: dict  # vehicle_id -> LabelTimeline
    notes: list  # human-readable notes: skipped topics, empty bag, dropped messages
    topics: dict  # topic -> (msgtype, message count from the bag index)
    duration_s: float = 0.0


class PoseStreams(dict):
    """``dict[topic, PoseStream]`` with the reader's ``notes`` attached."""

    notes: list


# ---------------------------------------------------------------- raw ROS 1 decoding


def _skip_string(raw, off: int) -> int:
    return off + 4 + _U32.unpack_from(raw, off)[0]


def _read_string(raw, off: int) -> tuple[str, int]:
    n = _U32.unpack_from(raw, off)[0]
    return bytes(raw[off + 4: off + 4 + n]).decode("utf-8", "replace"), off + 4 + n


def _decode_header(raw, off: int = 0):
    _, sec, nsec = _HDR.unpack_from(raw, off)
    frame, off = _read_string(raw, off + 12)
    return sec * 1_000_000_000 + nsec, frame, off


def _decode_pose_stamped(raw):
    stamp, frame, off = _decode_header(raw)
    return stamp, frame, _POSE7.unpack_from(raw, off)


def _decode_odometry(raw):  # header, child_frame_id, PoseWithCovariance (pose first), twist
    stamp, frame, off = _decode_header(raw)
    off = _skip_string(raw, off)
    return stamp, frame, _POSE7.unpack_from(raw, off)


def _decode_transform_stamped(raw, off: int = 0):
    stamp, frame, off = _decode_header(raw, off)
    child, off = _read_string(raw, off)
    return stamp, frame, child, _POSE7.unpack_from(raw, off), off + 56


def _decode_tf_message(raw):
    (n,) = _U32.unpack_from(raw, 0)
    off, out = 4, []
    for _ in range(n):
        stamp, frame, child, pose7, off = _decode_transform_stamped(raw, off)
        out.append((stamp, frame, child, pose7))
    return out


def _transform_as_pose(raw):
    stamp, frame, _child, pose7, _ = _decode_transform_stamped(raw)
    return stamp, frame, pose7


_FAST_DECODERS = {
    "geometry_msgs/msg/PoseStamped": _decode_pose_stamped,
    "geometry_msgs/msg/PoseWithCovarianceStamped": _decode_pose_stamped,  # pose starts the same way
    "nav_msgs/msg/Odometry": _decode_odometry,
    "geometry_msgs/msg/TransformStamped": _transform_as_pose,
}


def _pose7_from_msg(msgtype: str, msg):
    """(stamp_ns, frame_id, (px,py,pz,qx,qy,qz,qw)) from a deserialized message."""
    if msgtype == "nav_msgs/msg/Odometry" or msgtype.endswith("WithCovarianceStamped"):
        pose, header = msg.pose.pose, msg.header
    elif msgtype == "geometry_msgs/msg/TransformStamped":
        tr, header = msg.transform, msg.header
        return (_stamp_ns(header), header.frame_id,
                (tr.translation.x, tr.translation.y, tr.translation.z,
                 tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w))
    else:
        pose, header = msg.pose, msg.header
    p, q = pose.position, pose.orientation
    return _stamp_ns(header), header.frame_id, (p.x, p.y, p.z, q.x, q.y, q.z, q.w)


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


class _Collector:
    """Accumulates raw samples of one output stream, then validates them vectorized."""

    def __init__(self, topic: str, msgtype: str):
        self.topic, self.msgtype = topic, msgtype
        self.stamp_ns: list = []
        self.bag_ns: list = []
        self.values: list = []  # (px, py, pz, qx, qy, qz, qw) or (x, y, theta) for 2-D types
        self.frames: Counter = Counter()
        self.planar = False

    def finish(self, time_source: str) -> PoseStream:
        n = len(self.values)
        dropped: Counter = Counter()
        if n == 0:
            return PoseStream(self.topic, np.empty(0), np.empty((0, 3)), "", self.msgtype, 0, {})
        vals = np.asarray(self.values, dtype=np.float64)
        bag_t = np.asarray(self.bag_ns, dtype=np.int64)
        if self.planar or time_source == "bag":
            t_ns = bag_t
        else:
            stamp = np.asarray(self.stamp_ns, dtype=np.int64)
            t_ns = np.where(stamp > 0, stamp, bag_t)  # unstamped messages fall back to bag time
        t = t_ns.astype(np.float64) / 1e9  # division is correctly rounded; * 1e-9 is not
        if self.planar:
            poses = vals[:, :3].copy()
            ok = np.isfinite(poses).all(axis=1)
        else:
            qx, qy, qz, qw = vals[:, 3], vals[:, 4], vals[:, 5], vals[:, 6]
            qnorm = np.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
            ok = np.isfinite(vals).all(axis=1) & (qnorm > 1e-9)
            with np.errstate(invalid="ignore"):
                poses = np.stack([vals[:, 0], vals[:, 1], yaw_from_quaternion(qx, qy, qz, qw)], axis=1)
        dropped["non_finite"] = int((~ok).sum())
        t_ns, t, poses = t_ns[ok], t[ok], poses[ok]
        # a stamp that is not after every earlier accepted stamp is dropped (greedy = running max)
        if len(t_ns):
            prev_max = np.maximum.accumulate(t_ns)
            prev_max = np.concatenate(([np.iinfo(np.int64).min], prev_max[:-1]))
            dropped["backwards"] = int((t_ns < prev_max).sum())
            dropped["duplicate"] = int((t_ns == prev_max).sum())
            keep = t_ns > prev_max
            t, poses = t[keep], poses[keep]
        frame_id = self.frames.most_common(1)[0][0] if self.frames else ""
        return PoseStream(self.topic, t, poses, frame_id, self.msgtype, n,
                          {k: v for k, v in dropped.items() if v})


# ---------------------------------------------------------------- reading


def _typestore_for(connection, notes: list, bag: str):
    """Typestore holding the connection's type, parsed from the bag's own message definition."""
    store = get_typestore(Stores.EMPTY)
    text = connection.msgdef.data
    try:
        if not text.strip():
            raise ValueError("empty message definition in the connection header")
        store.register(get_types_from_msg(text, connection.msgtype))
        store.get_msgdef(connection.msgtype)
        return store
    except Exception as exc:  # noqa: BLE001 - any parse problem skips just this topic
        noetic = get_typestore(Stores.ROS1_NOETIC)
        if connection.msgtype in noetic.fielddefs:
            return noetic
        notes.append(f"{bag}: topic {connection.topic!r} of type {connection.msgtype} skipped: "
                     f"cannot parse its message definition ({exc})")
        return None


def _open_error(path: str, exc: Exception) -> BagReadError:
    text = str(exc)
    if "not indexed" in text:
        return BagReadError(
            f"{path}: bag is not indexed (e.g. a .bag.active left by a crashed recorder); rosbags "
            f"cannot reindex - run `rosbag reindex {path}` (ROS) and read the reindexed bag")
    return BagReadError(f"{path}: cannot read bag ({type(exc).__name__}: {text or 'truncated or corrupt'})")


def _messages_by_topic(reader, connections):
    """Messages topic by topic, each topic's connections merged in bag-time order.

    rosbags merges all requested connections by time and re-decompresses a chunk whenever the
    next message lives in another one; bags recorded with per-topic chunks then decompress every
    chunk thousands of times. One topic at a time keeps it to about one pass.
    """
    by_topic: dict = {}
    for conn in connections:
        by_topic.setdefault(conn.topic, []).append(conn)
    for conns in by_topic.values():
        yield from reader.messages(connections=conns)


def read_bag(bag_path, pose_topics=None, label_topics=None, time_source: str = "header") -> BagContents:
    """Read pose streams and failure-status labels from one ROS 1 bag in a single pass.

    Args:
        bag_path: path of a ROS 1 (v2.0) bag; bz2/lz4 chunks and unsorted chunks are fine.
        pose_topics: topics to read poses from (with or without leading slash), or a predicate
            on the normalized topic name (leading slash); None = every
            topic of a supported pose type (PoseStamped, PoseWithCovarianceStamped, Odometry,
            TransformStamped, tf2_msgs/TFMessage, turtlesim/Pose).
        label_topics: topics of minicity_msgs/FailureStatus to read; None = every such topic.
        time_source: "header" (header.stamp; bag time where the stamp is zero) or "bag".

    Returns:
        :class:`BagContents`. tf topics give one stream per child frame, keyed ``"/tf:parent->child"``.

    Raises:
        BagReadError: file missing, truncated, corrupt or unindexed (message names the file).
    """
    if time_source not in ("header", "bag"):
        raise ValueError(f"time_source must be 'header' or 'bag', got {time_source!r}")
    path = str(bag_path)
    notes: list = []
    if not os.path.exists(path):
        raise BagReadError(f"{path}: no such bag file")
    pose_match = callable(pose_topics)
    want_pose = None if pose_topics is None or pose_match else {normalize_topic(t) for t in pose_topics}
    want_label = None if label_topics is None else {normalize_topic(t) for t in label_topics}
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises several types on bad files
        raise _open_error(path, exc) from exc
    try:
        topics = {name: (info.msgtype, info.msgcount) for name, info in reader.topics.items()}
        duration = reader.duration * 1e-9 if reader.chunk_infos else 0.0
        if not reader.connections or reader.message_count == 0:
            notes.append(f"{path}: bag contains no messages")
        pose_conns, label_conns, decoders = [], [], {}
        present = set()
        for conn in reader.connections:
            topic_n = normalize_topic(conn.topic)
            present.add(topic_n)
            is_label = conn.msgtype == FAILURE_STATUS_TYPE or (
                want_label is not None and topic_n in want_label)
            if is_label and (want_label is None or topic_n in want_label):
                store = _typestore_for(conn, notes, path)
                if store is not None:
                    label_conns.append(conn)
                    decoders[conn.id] = store
                continue
            if pose_match:
                if not pose_topics(topic_n):
                    continue
            elif want_pose is None and conn.msgtype not in POSE_TYPES:
                continue
            if want_pose is not None and topic_n not in want_pose:
                continue
            if conn.msgtype not in POSE_TYPES:
                notes.append(f"{path}: topic {conn.topic!r} has type {conn.msgtype}, not a pose type; skipped")
                continue
            if conn.msgtype in _FAST_DECODERS and conn.digest == MD5[conn.msgtype]:
                decoders[conn.id] = _FAST_DECODERS[conn.msgtype]
            elif conn.msgtype == "turtlesim/msg/Pose" and conn.digest == MD5[conn.msgtype]:
                decoders[conn.id] = "turtle"
            elif conn.msgtype in TF_TYPES:
                decoders[conn.id] = "tf"
            else:
                store = _typestore_for(conn, notes, path)
                if store is None:
                    continue
                decoders[conn.id] = store
            pose_conns.append(conn)
        for wanted, kind in ((want_pose, "pose"), (want_label, "label")):
            for topic in sorted((wanted or set()) - present):
                notes.append(f"{path}: {kind} topic {topic!r} not in bag")

        collectors: dict = {}
        label_rows: dict = {}
        bad_msgs: Counter = Counter()
        label_ids = {c.id for c in label_conns}
        for conn, bag_ns, raw in _messages_by_topic(reader, pose_conns + label_conns):
            dec = decoders[conn.id]
            try:
                if conn.id in label_ids:
                    msg = dec.deserialize_ros1(raw, conn.msgtype)
                    label_rows.setdefault(conn.topic, []).append((bag_ns, msg))
                    continue
                if dec == "tf":
                    for stamp, frame, child, pose7 in _decode_tf_message(raw):
                        key = f"{conn.topic}:{frame.lstrip('/')}->{child.lstrip('/')}"
                        col = collectors.get(key) or collectors.setdefault(key, _Collector(key, conn.msgtype))
                        col.stamp_ns.append(stamp)
                        col.bag_ns.append(bag_ns)
                        col.values.append(pose7)
                        col.frames[frame] += 1
                    continue
                col = collectors.get(conn.topic) or collectors.setdefault(
                    conn.topic, _Collector(conn.topic, conn.msgtype))
                if dec == "turtle":
                    col.planar = True
                    stamp, frame, vals = 0, "", _TURTLE.unpack_from(raw, 0)
                elif callable(dec):
                    stamp, frame, vals = dec(raw)
                else:
                    stamp, frame, vals = _pose7_from_msg(conn.msgtype, dec.deserialize_ros1(raw, conn.msgtype))
            except (struct.error, UnicodeDecodeError, Exception) as exc:  # noqa: BLE001
                bad_msgs[(conn.topic, type(exc).__name__)] += 1
                continue
            col.stamp_ns.append(stamp)
            col.bag_ns.append(bag_ns)
            col.values.append(vals)
            col.frames[frame] += 1
    except BagReadError:
        raise
    except Exception as exc:  # noqa: BLE001 - corrupt chunk data surfaces while iterating
        raise BagReadError(f"{path}: bag is corrupt or truncated while reading messages "
                           f"({type(exc).__name__}: {exc})") from exc
    finally:
        try:
            reader.close()
        except Exception:  # noqa: BLE001
            pass
    for (topic, err), n in bad_msgs.items():
        notes.append(f"{path}: {n} undecodable message(s) on {topic!r} ({err}) dropped")

    streams = {}
    for key, col in collectors.items():
        stream = col.finish(time_source)
        if bad := sum(n for (tp, _), n in bad_msgs.items() if tp == key):
            stream.dropped["undecodable"] = bad
        for reason, n in stream.dropped.items():
            notes.append(f"{path}: {key!r}: {n} pose(s) dropped ({reason})")
        streams[key] = stream
    labels = _label_timelines(label_rows, time_source, notes, path)
    return BagContents(path, streams, labels, notes, topics, duration)


def _label_timelines(label_rows: dict, time_source: str, notes: list, path: str) -> dict:
    per_vehicle: dict = {}
    for topic, rows in label_rows.items():
        for bag_ns, msg in rows:
            stamp = _stamp_ns(msg.header)
            t_ns = bag_ns if (time_source == "bag" or stamp <= 0) else stamp
            vid = msg.vehicle_id or topic.strip("/").split("/")[0]
            try:
                m = mode_index(msg.mode)
            except ValueError as exc:
                notes.append(f"{path}: {topic!r}: status dropped: {exc}")
                continue
            if bool(msg.unsafe) != is_unsafe(MODES[m]):
                notes.append(f"{path}: {topic!r}: status at t={t_ns * 1e-9:.3f} s has unsafe="
                             f"{bool(msg.unsafe)} but mode {msg.mode!r}; using the mode's label")
            per_vehicle.setdefault(vid, []).append((t_ns, m, msg.profile, topic))
    out = {}
    for vid, rows in per_vehicle.items():
        rows.sort(key=lambda r: r[0])
        t = np.array([r[0] for r in rows], dtype=np.float64) / 1e9
        mode = np.array([r[1] for r in rows], dtype=np.int64)
        out[vid] = LabelTimeline(vid, t, mode, np.array([is_unsafe(MODES[m]) for m in mode]),
                                 [r[2] for r in rows], rows[0][3])
    return out


def read_pose_streams(bag_path, topics=None, time_source: str = "header") -> PoseStreams:
    """``dict[topic, PoseStream]`` of one bag (see :func:`read_bag`); ``.notes`` lists what was skipped."""
    contents = read_bag(bag_path, pose_topics=topics, label_topics=[], time_source=time_source)
    out = PoseStreams(contents.streams)
    out.notes = contents.notes
    return out


def read_label_timelines(bag_path, topics=None) -> dict:
    """``dict[vehicle_id, LabelTimeline]`` from the FailureStatus topics of one bag."""
    return read_bag(bag_path, pose_topics=[], label_topics=topics).labels


# ---------------------------------------------------------------- writing


def find_msg_files(src_root=None) -> dict:
    """``{"pkg/msg/Name": path}`` for every ``<pkg>/msg/*.msg`` under ``src_root`` (a folder of
    packages), by default of the message packages ROS finds (:func:`message_package_dirs`)."""
    pkgs = message_package_dirs() if src_root is None else sorted(Path(src_root).glob("*"))
    return {f"{d.name}/msg/{p.stem}": p for d in pkgs for p in sorted(Path(d).glob("msg/*.msg"))}


def build_typestore(src_root=None):
    """ROS 1 Noetic typestore plus our message types (minicity_msgs, ackermann_msgs)."""
    store = get_typestore(Stores.ROS1_NOETIC)
    types = {}
    for name, path in find_msg_files(src_root).items():
        types.update(get_types_from_msg(path.read_text(), name))
    store.register(types)
    return store


def time_to_ns(t: float) -> int:
    """Seconds (float) -> integer nanoseconds, rounded as the header stamps are."""
    sec = int(math.floor(t))
    return sec * 1_000_000_000 + int(round((t - sec) * 1e9))


# A message-data record as rosbags' Writer.write lays it out: u32 header length, the header fields
# op=0x02, conn=<u32 id>, time=<u32 sec, u32 nsec>, then u32 data length and the data.
_RECORD_TIME_LEN = struct.Struct("<III")   # time sec, nsec, data length


def _record_prefix(conn_id: int) -> bytes:
    """A connection's message-data record up to the value of its time field."""
    op, conn, time = b"op=\x02", b"conn=" + _U32.pack(conn_id), b"time="
    header = _U32.pack(len(op)) + op + _U32.pack(len(conn)) + conn + _U32.pack(len(time) + 8) + time
    return _U32.pack(len(header) + 8) + header


def _roslz4_compatible(data: bytes) -> bytes:
    """LZ4 frame that ROS's roslz4 accepts (it insists on a content checksum; rosbags' default
    frame has none, so `rosbag play`/the rosbag Python API fail with 'malformed data')."""
    return lz4.frame.compress(data, 0, block_size=lz4.frame.BLOCKSIZE_MAX1MB, block_linked=False,
                              content_checksum=True, store_size=False)


_GENMSG_CACHE: dict = {}


def genmsg_definition(msgtype: str, src_root=None):
    """(full message definition text, md5sum) exactly as genmsg computes them, or None.

    Uses Debian's pure-Python ``genmsg`` (no ROS master) with our ``.msg`` files plus the system
    ones under /usr/share/<pkg>/msg; returns None where genmsg or a dependency is unavailable
    (the caller then uses rosbags' normalized text; the md5sum is the same).
    """
    key = (msgtype, str(src_root))
    if key in _GENMSG_CACHE:
        return _GENMSG_CACHE[key]
    result = None
    try:
        import genmsg
        import genmsg.gentools
        import genmsg.msg_loader

        search: dict = {}
        ours = [d / "msg" for d in message_package_dirs()] if src_root is None else sorted(Path(src_root).glob("*/msg"))
        for base in sorted(Path("/usr/share").glob("*/msg")) + ours:
            search.setdefault(base.parent.name, []).append(str(base))
        ctx = genmsg.MsgContext.create_default()
        spec = genmsg.msg_loader.load_msg_by_type(ctx, msgtype.replace("/msg/", "/"), search)
        genmsg.msg_loader.load_depends(ctx, spec, search)
        result = (genmsg.gentools.compute_full_text(ctx, spec), genmsg.gentools.compute_md5(ctx, spec))
    except Exception:  # noqa: BLE001 - genmsg is optional
        result = None
    _GENMSG_CACHE[key] = result
    return result


class BagWriter:
    """Writes ROS 1 bags with our message types; use as a context manager.

    Every message's bag (receive) time equals its header stamp ``t`` (s). Connections are created
    on first use of a topic. ``compression`` is None, "bz2" or "lz4".
    """

    def __init__(self, path, compression: str | None = None, src_root=None,
                 callerid: str | None = None):
        self.path = Path(path)
        self._src_root = src_root
        self.store = build_typestore(src_root)
        self._writer = Writer(self.path)
        if compression:
            try:
                fmt = Writer.CompressionFormat[compression.upper()]
            except KeyError:
                raise ValueError(f"compression must be None, 'bz2' or 'lz4', got {compression!r}") from None
            self._writer.set_compression(fmt)
            if fmt == Writer.CompressionFormat.LZ4:
                self._writer.compressor = _roslz4_compatible
        self._callerid = callerid
        self._conns: dict = {}
        self._prefix: dict = {}       # connection id -> _record_prefix
        self._stamped_records: dict = {}   # (topic, msgtype, frame_id, body) -> _stamped_record
        self._seq: Counter = Counter()
        self._open = False

    def __enter__(self):
        self.open()
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close()

    def open(self) -> None:
        self._writer.open()
        self._open = True

    def close(self) -> None:
        if self._open:
            self._writer.close()
            self._open = False

    def connection(self, topic: str, msgtype: str, latching: bool = False):
        """The connection for ``topic`` (created with genmsg-compatible msgdef and md5sum)."""
        key = (topic, msgtype)
        conn = self._conns.get(key)
        if conn is None:
            msgdef, md5sum = self.store.generate_msgdef(msgtype)
            genmsg_def = genmsg_definition(msgtype, self._src_root)
            if genmsg_def is not None:
                if genmsg_def[1] != md5sum:
                    raise RuntimeError(f"md5sum of {msgtype}: rosbags {md5sum} != genmsg {genmsg_def[1]}; "
                                       f"the .msg files of {self._src_root or MESSAGE_PACKAGES} and the typestore disagree")
                msgdef = genmsg_def[0]  # byte-identical to what a real `rosbag record` writes
            conn = self._writer.add_connection(topic, msgtype, msgdef=msgdef, md5sum=md5sum,
                                               callerid=self._callerid, latching=int(latching))
            self._conns[key] = conn
            self._prefix[conn.id] = _record_prefix(conn.id)
        return conn

    def write_raw(self, topic: str, msgtype: str, t: float, data: bytes, latching: bool = False) -> None:
        conn = self.connection(topic, msgtype, latching)
        ns = time_to_ns(t)
        self._append(conn, ns, self._prefix[conn.id] + _RECORD_TIME_LEN.pack(ns // 1_000_000_000,
                                                                             ns % 1_000_000_000, len(data)) + data)

    def _append(self, conn, ns: int, record: bytes) -> None:
        """Append a whole message-data record to the open chunk, as ``Writer.write`` does (its
        index entry, the chunk's time range, a new chunk past the threshold): one write instead of
        five, the same bytes. Relies on rosbags 0.11's WriteChunk (pinned in requirements.txt)."""
        writer = self._writer
        chunk = writer.chunks[-1]
        data = chunk.data
        chunk.connections[conn.id].append((ns, data.tell()))
        if ns < chunk.start:
            chunk.start = ns
        if ns > chunk.end:
            chunk.end = ns
        data.write(record)
        if data.tell() > writer.chunk_threshold:
            writer.write_chunk(chunk)

    def _stamped_record(self, topic: str, msgtype: str, frame_id: str, body: str):
        """(connection, record struct, prefix, data size, frame bytes) of a stamped message type."""
        key = (topic, msgtype, frame_id, body)
        entry = self._stamped_records.get(key)
        if entry is None:
            conn = self.connection(topic, msgtype)
            frame = frame_id.encode()
            size = _HDR.size + 4 + len(frame) + struct.calcsize("<" + body)
            prefix = self._prefix[conn.id]
            entry = (conn, struct.Struct(f"<{len(prefix)}sIIIIIII{len(frame)}s{body}"), prefix, size, frame)
            self._stamped_records[key] = entry
        return entry

    def _write_stamped(self, topic: str, msgtype: str, t: float, frame_id: str, body: str, values,
                       recv_t: float | None = None) -> None:
        """A message of a std_msgs/Header (seq per topic, stamp ``t``, frame_id) and a fixed-size
        body (struct format ``body``, little-endian) of ``values``, at bag time recv_t (default t)."""
        self._write_stamped_frame((topic,), msgtype, t, frame_id, body, (values,), recv_t)

    def _write_stamped_frame(self, topics, msgtype: str, t: float, frame_id: str, body: str, rows,
                             recv_t: float | None = None) -> None:
        """:meth:`_write_stamped` for each topic with its values row, all stamped ``t`` at bag time
        recv_t: the times are converted once, the records are the same bytes in the same order."""
        stamp = time_to_ns(t)
        ns = stamp if recv_t is None else time_to_ns(recv_t)
        sec, nsec = divmod(stamp, 1_000_000_000)
        rsec, rnsec = divmod(ns, 1_000_000_000)
        seqs = self._seq
        for topic, values in zip(topics, rows):
            conn, record, prefix, size, frame = self._stamped_record(topic, msgtype, frame_id, body)
            seq = seqs[topic]
            seqs[topic] = seq + 1
            self._append(conn, ns, record.pack(prefix, rsec, rnsec, size, seq & 0xFFFFFFFF, sec, nsec, len(frame),
                                               frame, *values))

    def write_message(self, topic: str, t: float, msg, msgtype: str, latching: bool = False) -> None:
        """Serialize a typestore message object and write it."""
        self.write_raw(topic, msgtype, t, bytes(self.store.serialize_ros1(msg, msgtype)), latching)

    def _next_seq(self, topic: str) -> int:
        seq = self._seq[topic]
        self._seq[topic] += 1
        return seq

    def write_pose(self, topic: str, t: float, x: float, y: float, yaw: float, frame_id: str = "world",
                   z: float = 0.0, recv_t: float | None = None) -> None:
        """geometry_msgs/PoseStamped stamped ``t`` with a planar orientation (``yaw`` about z).

        ``recv_t``: bag (receive) time if it differs from the stamp, e.g. to reproduce jitter.
        """
        half = 0.5 * yaw
        self._write_stamped(topic, "geometry_msgs/msg/PoseStamped", t, frame_id, "7d",
                            (x, y, z, 0.0, 0.0, math.sin(half), math.cos(half)), recv_t)

    def write_pose_frame(self, topics, t: float, poses, frame_id: str = "world", z: float = 0.0,
                         recv_t: float | None = None) -> None:
        """One :meth:`write_pose` per topic, in order: ``topics[k]`` gets ``poses[k]`` (x, y, yaw),
        all stamped ``t`` (a mocap frame's visible bodies), at bag time ``recv_t`` (default t)."""
        sin, cos = math.sin, math.cos
        self._write_stamped_frame(topics, "geometry_msgs/msg/PoseStamped", t, frame_id, "7d",
                                  [(x, y, z, 0.0, 0.0, sin(0.5 * yaw), cos(0.5 * yaw)) for x, y, yaw in poses],
                                  recv_t)

    def write_poses(self, topic: str, t, poses, frame_id: str = "world") -> None:
        """Many :meth:`write_pose` calls: t [N] s, poses [N, 3] (x, y, yaw)."""
        for ti, (x, y, yaw) in zip(np.asarray(t, float).tolist(), np.asarray(poses, float).tolist()):
            self.write_pose(topic, ti, x, y, yaw, frame_id)

    def write_failure_status(self, topic: str, t: float, vehicle_id: str, mode: str, unsafe: bool,
                             profile: str = "", names=(), values=(), frame_id: str = "") -> None:
        """minicity_msgs/FailureStatus (latched, as the car publishes it)."""
        st = self.store.types
        T = FAILURE_STATUS_TYPE
        ns = time_to_ns(t)
        header = st["std_msgs/msg/Header"](
            seq=self._next_seq(topic), stamp=st["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id=frame_id)
        msg = st[T](header=header, vehicle_id=vehicle_id, mode=mode, unsafe=bool(unsafe), profile=profile,
                    param_names=list(names), param_values=np.asarray(values, dtype=np.float64))
        self.write_message(topic, t, msg, T, latching=True)

    def write_ackermann(self, topic: str, t: float, steer: float, speed: float, frame_id: str = "base_link",
                        steering_angle_velocity: float = 0.0, acceleration: float = 0.0, jerk: float = 0.0) -> None:
        """ackermann_msgs/AckermannDriveStamped (steer rad, speed m/s)."""
        self._write_stamped(topic, "ackermann_msgs/msg/AckermannDriveStamped", t, frame_id, "5f",
                            (steer, steering_angle_velocity, speed, acceleration, jerk))

    def write_ackermann_frame(self, topics, t: float, commands, frame_id: str = "base_link") -> None:
        """One :meth:`write_ackermann` per topic, in order: ``topics[k]`` gets ``commands[k]``
        (steer rad, speed m/s), all at ``t`` (one control tick of a fleet)."""
        self._write_stamped_frame(topics, "ackermann_msgs/msg/AckermannDriveStamped", t, frame_id, "5f",
                                  [(steer, 0.0, speed, 0.0, 0.0) for steer, speed in commands])


def read_messages(bag_path, topic: str) -> list:
    """``[(bag_time_ns, message)]`` of one topic, decoded with the bag's own message definitions."""
    path = str(bag_path)
    want = normalize_topic(topic)
    notes: list = []
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # noqa: BLE001
        raise _open_error(path, exc) from exc
    try:
        conns = [c for c in reader.connections if normalize_topic(c.topic) == want]
        if not conns:
            raise BagReadError(f"{path}: topic {want!r} not in bag")
        stores = {c.id: _typestore_for(c, notes, path) for c in conns}
        if any(s is None for s in stores.values()):
            raise BagReadError("; ".join(notes))
        return [(t, stores[c.id].deserialize_ros1(raw, c.msgtype))
                for c, t, raw in reader.messages(connections=conns)]
    finally:
        reader.close()
