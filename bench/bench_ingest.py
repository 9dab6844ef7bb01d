"""Ingestion throughput: bagio.read_pose_streams vs ROS's own rosbag Python API, same bag, same run.

Generates a bag of mocap-like PoseStamped poses (100 Hz per car) with BagWriter, then extracts
(t, x, y, yaw) of every pose with both readers. Run: ``python bench/bench_ingest.py [n_poses]``.
"""
from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from minicity_common.geometry import yaw_from_quaternion
from minicity_learning.bagio import BagWriter, read_pose_streams

N_CARS = 4
RATE_HZ = 100.0


def make_bag(path: Path, n_poses: int) -> float:
    """Write ``n_poses`` poses over N_CARS cars; returns seconds spent writing."""
    per_car = n_poses // N_CARS
    t = 1_700_000_000.0 + np.arange(per_car) / RATE_HZ
    start = time.perf_counter()
    with BagWriter(path) as w:
        for i in range(per_car):  # interleaved in time, as a live recording is
            ti = float(t[i])
            for c in range(N_CARS):
                a = 0.01 * i + c
                w.write_pose(f"/vrpn_client_node/car{c + 1}/pose", ti, 2 * math.cos(a), 2 * math.sin(a), a)
    return time.perf_counter() - start


def read_with_bagio(path: Path) -> int:
    streams = read_pose_streams(path)
    return sum(len(s) for s in streams.values())


def read_with_rosbag(path: Path) -> int:
    import rosbag  # Debian python3-rosbag; needs geometry_msgs from python3-geometry-msgs

    out: dict = {}
    with rosbag.Bag(str(path)) as bag:
        for topic, msg, _ in bag.read_messages():
            p, q = msg.pose.position, msg.pose.orientation
            yaw = yaw_from_quaternion(q.x, q.y, q.z, q.w)
            out.setdefault(topic, []).append((msg.header.stamp.to_sec(), p.x, p.y, yaw))
    return sum(len(v) for v in out.values())


def _timed(fn, path):
    start = time.perf_counter()
    n = fn(path)
    return n, time.perf_counter() - start


def bench(n_poses: int = 200_000) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ingest.bag"
        write_s = make_bag(path, n_poses)
        n_total = (n_poses // N_CARS) * N_CARS
        rows.append({"benchmark": "ingest", "metric": "BagWriter.write_pose throughput",
                     "value": round(n_total / write_s), "unit": "poses/s", "target": ""})
        n, bagio_s = _timed(read_with_bagio, path)
        assert n == n_total, (n, n_total)
        bagio_rate = n / bagio_s
        rows.append({"benchmark": "ingest", "metric": f"read_pose_streams ({n} poses, {N_CARS} topics)",
                     "value": round(bagio_rate), "unit": "poses/s", "target": ">= 1e5"})
        try:
            n_ros, ros_s = _timed(read_with_rosbag, path)
        except ImportError as exc:
            rows.append({"benchmark": "ingest", "metric": f"rosbag Python API unavailable ({exc})",
                         "value": float("nan"), "unit": "poses/s", "target": ""})
            return rows
        assert n_ros == n_total, (n_ros, n_total)
        ros_rate = n_ros / ros_s
        rows.append({"benchmark": "ingest", "metric": "rosbag.Bag.read_messages (ROS Python API)",
                     "value": round(ros_rate), "unit": "poses/s", "target": ""})
        rows.append({"benchmark": "ingest", "metric": "speed-up read_pose_streams / rosbag API",
                     "value": round(bagio_rate / ros_rate, 2), "unit": "x", "target": ">= 1"})
    return rows


if __name__ == "__main__":
    n = int(float(sys.argv[1])) if len(sys.argv) > 1 else 200_000
    for row in bench(n):
        print(f"{row['metric']:<55} {row['value']:>12} {row['unit']:<8} {row['target']}")
