"""Live SIL control-loop timing with N cars at x1 (wall time): `minicity_sil.launch cars:=N` with the
camera and OpenCV lane detection in the loop and the intersection computer(s), measured from the
messages' stamps by a subscriber in this process, and CPU per node from /proc.

Per car: the autonomy node's tick period (stamps of ``autonomy/cmd_raw``), the age on receipt of the
simulator's pose (``ground_truth/pose``, stamped with the sim time it was computed for), of the lane
detection (``lane_lines``, stamped with the pose the image was rendered from), of the autonomy
command (``autonomy/cmd_raw``) and of the mux command the simulator applies (``ackermann_cmd``); a
subscriber here sees the same ages as the node it stands beside (same host, same transport; on sim
time, use_sim_time=true, ages are on the /clock, so quantized to its period). Topic
rates, lane keeping (|lateral offset| outside the box, ground truth) and the load average are
reported with each measurement (other jobs on the machine change the figures).

    python bench/bench_sil_loop.py --cars 3 6 --seconds 60            # the figures of the README
    python bench/bench_sil_loop.py --cars 6 --variant camera_rate=15 --variant camera_rate=10
"""
import argparse
import json
import os
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

SECONDS = float(os.environ.get("BENCH_SIL_LOOP_SECONDS", 45))
WARMUP_S = 15.0
TICKS_PER_S = os.sysconf("SC_CLK_TCK")


def _descendants(pid):
    todo, out = [pid], []
    while todo:
        p = todo.pop()
        children = subprocess.run(["pgrep", "-P", str(p)], capture_output=True, text=True).stdout.split()
        for c in map(int, children):
            out.append(c)
            todo.append(c)
    return out


def _node_cpu_seconds(pids):
    """{node name: user+system CPU s} of the processes among ``pids`` that are ROS nodes."""
    out = {}
    for pid in pids:
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            continue
        name = next((a[len(b"__name:="):].decode() for a in cmd if a.startswith(b"__name:=")), None)
        try:   # roslaunch gives a node its namespace in the environment
            env = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
        except OSError:
            env = []
        ns = next((e[len(b"ROS_NAMESPACE="):].decode() for e in env if e.startswith(b"ROS_NAMESPACE=")), None)
        if name is None:
            name = "roslaunch" if any(b"roslaunch" in a for a in cmd[:2]) else None
        if name is None:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        cpu = (int(fields[11]) + int(fields[12])) / TICKS_PER_S
        key = f"{ns.rstrip('/')}/{name}" if ns and ns != "/" else f"/{name}"
        out[key] = out.get(key, 0.0) + cpu
    return out


def _pct(values, q):
    return float(np.percentile(values, q)) if len(values) else float("nan")


def _camera_of_commit(commit, cars, map_name, camera_rate, intrinsics, session):
    """Start the camera_sim node (and its renderer) of a git commit instead of sil.launch's, with the
    same parameters: the "before" of a before/after comparison in one run."""
    from minicity_experiments.ros_session import ROOT
    tmp = session.tmp / f"camera_{commit}"
    tmp.mkdir()
    show = lambda path: subprocess.run(["git", "show", f"{commit}:{path}"], cwd=ROOT, check=True,   # noqa: E731
                                       capture_output=True, text=True).stdout
    (tmp / "camera_of_commit.py").write_text(show("src/minicity_sim/src/minicity_sim/camera.py"))
    (tmp / "node_params_of_commit.py").write_text(show("src/minicity_sim/src/minicity_sim/node_params.py").replace(
        "from minicity_sim.camera import", "from camera_of_commit import"))
    node = show("src/minicity_sim/nodes/camera_sim").replace("from minicity_sim.camera import", "from camera_of_commit import")
    node = node.replace("from minicity_sim.node_params import", "from node_params_of_commit import")
    (tmp / "camera_sim").write_text(node)
    for path, ns in (("camera_sim.yaml", "/camera_sim"), ("camera/render.yaml", "/camera_sim/render")):
        (tmp / Path(path).name).write_text(show(f"src/minicity_sim/config/{path}"))
        session.run(["rosparam", "load", str(tmp / Path(path).name), ns])
    camera_config = ROOT / "src" / "minicity_common" / "config" / "camera"
    for key, value in (("cars", cars), ("map", map_name), ("rate", float(camera_rate)),
                       ("intrinsics", intrinsics),
                       ("extrinsics", str(camera_config / "front_camera_mount.yaml"))):
        session.run(["rosparam", "set", f"/camera_sim/{key}", str(value)])
    env = dict(session.env, PYTHONPATH=f"{tmp}:{session.env.get('PYTHONPATH', '')}")
    return session.popen([sys.executable, str(tmp / "camera_sim"), "__name:=camera_sim"], name="camera_of_commit", env=env)


def measure(cars, seconds=SECONDS, map_name="minicity", launch_args=None, warmup_s=WARMUP_S, camera_commit=None):
    """One session: returns a dict of per-car timing, rates, lane keeping, CPU per node, load.
    ``camera_commit``: run the camera node of this git commit instead (see :func:`_camera_of_commit`)."""
    from minicity_experiments.ros_session import ROOT, RosSession
    from minicity_common.map import load_map
    from minicity_sim.trajectory_metrics import lateral_offsets

    session = RosSession()
    try:
        os.environ.update({k: session.env[k] for k in ("ROS_MASTER_URI", "ROS_HOSTNAME", "ROS_HOME", "ROS_LOG_DIR")})
        args = dict(launch_args or {})
        if camera_commit:     # that commit's camera at the calibration it was given then (640x480 before 320x240)
            args["camera"] = "false"
            args.setdefault("camera_intrinsics", str(ROOT / "src" / "minicity_common" / "config" / "camera" / "front_camera.yaml"))
        launch = session.launch("launch/minicity_sil.launch", cars=cars, map=map_name, **args)
        extra = [_camera_of_commit(camera_commit, cars, map_name, args.get("camera_rate", 15), args["camera_intrinsics"], session)
                 ] if camera_commit else []
        names = [f"car{k + 1}" for k in range(cars)]
        for name in names:
            session.wait_for_topic(f"/{name}/lane_lines", timeout=120)
            session.wait_for_topic(f"/{name}/autonomy/cmd_raw", timeout=120)
        import rospy
        from ackermann_msgs.msg import AckermannDriveStamped
        from geometry_msgs.msg import PoseStamped
        from minicity_msgs.msg import LaneLines
        from minicity_common.rosutil import pose_xyyaw
        if not rospy.core.is_initialized():
            rospy.init_node("bench_sil_loop", anonymous=True, disable_signals=True)
        recording = [False]
        stamps = defaultdict(list)     # (car, topic) -> [(receipt wall s, stamp s)]
        poses = defaultdict(list)

        def probe(car, topic, keep_pose=False):
            def cb(msg):
                if not recording[0]:
                    return
                now = rospy.get_time()     # the session's clock: wall time, or /clock on sim time
                stamps[(car, topic)].append((now, msg.header.stamp.to_sec()))
                if keep_pose:
                    poses[car].append(pose_xyyaw(msg)[1:])
            return cb

        subs = []
        for name in names:
            subs += [rospy.Subscriber(f"/{name}/autonomy/cmd_raw", AckermannDriveStamped, probe(name, "cmd_raw"), queue_size=50),
                     rospy.Subscriber(f"/{name}/ackermann_cmd", AckermannDriveStamped, probe(name, "ackermann_cmd"), queue_size=50),
                     rospy.Subscriber(f"/{name}/lane_lines", LaneLines, probe(name, "lane_lines"), queue_size=50),
                     rospy.Subscriber(f"/{name}/ground_truth/pose", PoseStamped, probe(name, "pose", True), queue_size=200)]
        time.sleep(warmup_s)
        pids = _descendants(launch.pid) + [p.pid for p in extra]
        load0 = os.getloadavg()
        cpu0, wall0 = _node_cpu_seconds(pids), time.monotonic()
        recording[0] = True
        time.sleep(seconds)
        recording[0] = False
        cpu1, wall = _node_cpu_seconds(pids), time.monotonic() - wall0
        load1 = os.getloadavg()
        for s in subs:
            s.unregister()
        session.check_alive()
    finally:
        session.close()
    city = load_map(map_name)
    per_car = {}
    for name in names:
        row = {}
        for topic in ("cmd_raw", "ackermann_cmd", "lane_lines", "pose"):
            a = np.array(stamps[(name, topic)]).reshape(-1, 2)
            row[f"{topic}_rate_hz"] = len(a) / seconds
            age = (a[:, 0] - a[:, 1]) * 1e3
            row[f"{topic}_age_p50_ms"], row[f"{topic}_age_p99_ms"] = _pct(age, 50), _pct(age, 99)
            if topic == "cmd_raw":
                period = np.diff(a[:, 1]) * 1e3
                row["tick_period_p50_ms"], row["tick_period_p99_ms"] = _pct(period, 50), _pct(period, 99)
                row["tick_period_max_ms"] = float(period.max()) if len(period) else float("nan")
        d = lateral_offsets(city, np.array(poses[name]).reshape(-1, 3)) * 100
        row["lateral_p50_cm"], row["lateral_p99_cm"] = _pct(d, 50), _pct(d, 99)
        per_car[name] = row
    cpu = {k: 100.0 * (cpu1[k] - cpu0.get(k, 0.0)) / wall for k in cpu1}
    return {"cars": cars, "map": map_name, "seconds": seconds, "launch_args": launch_args or {}, "camera_commit": camera_commit,
            "load_before": load0, "load_after": load1, "per_car": per_car,
            "cpu_percent": dict(sorted(cpu.items(), key=lambda kv: -kv[1])),
            "cpu_total_percent": float(sum(cpu.values()))}


def summary(result):
    """Worst car's figures (max over cars) and the rates' minimum: one line per session."""
    cars = result["per_car"].values()
    worst = lambda k: max(c[k] for c in cars)      # noqa: E731
    low = lambda k: min(c[k] for c in cars)        # noqa: E731
    return {"tick_period_p99_ms": worst("tick_period_p99_ms"), "tick_period_max_ms": worst("tick_period_max_ms"),
            "pose_age_p99_ms": worst("pose_age_p99_ms"), "lane_lines_age_p99_ms": worst("lane_lines_age_p99_ms"),
            "cmd_raw_age_p99_ms": worst("cmd_raw_age_p99_ms"), "ackermann_cmd_age_p99_ms": worst("ackermann_cmd_age_p99_ms"),
            "min_rates_hz": {t: low(f"{t}_rate_hz") for t in ("cmd_raw", "ackermann_cmd", "lane_lines", "pose")},
            "lateral_p99_cm": worst("lateral_p99_cm"), "cpu_total_percent": result["cpu_total_percent"],
            "load": [round(x, 2) for x in result["load_before"]]}


def _per_node_kind(cpu, cars):
    """CPU % per node kind (per-car nodes averaged over the cars)."""
    kinds = defaultdict(float)
    for key, value in cpu.items():
        parts = key.strip("/").split("/")
        if parts[0].startswith("car") and len(parts) > 1:
            kinds[f"{parts[-1]} (per car)"] += value / cars
        else:
            kinds[key] += value
    return dict(sorted(kinds.items(), key=lambda kv: -kv[1]))


def measure_in_subprocess(cars, seconds=SECONDS, map_name="minicity", launch_args=None, camera_commit=None):
    """:func:`measure` in a process of its own (rospy initialises once per process and master)."""
    cmd = [sys.executable, __file__, "--one", json.dumps({"cars": cars, "seconds": seconds, "map_name": map_name,
                                                          "launch_args": launch_args or {},
                                                          "camera_commit": camera_commit})]
    out = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def keeps_real_time(s, camera_rate=15.0) -> bool:
    """Every car's loop keeps its rate at x1: autonomy 20 Hz, lane lines >= 0.9 of the camera's,
    the world's ground truth >= 0.95 of its rate (the rates, not the ages: this process's own
    subscriber falls behind first, and its backlog shows in the ages it measures)."""
    from minicity_common.params import load_params_yaml
    from minicity_sim.node_params import SimNodeParams
    sim_yaml = Path(__file__).resolve().parents[1] / "src" / "minicity_sim" / "config" / "sim.yaml"
    truth_rate = load_params_yaml(SimNodeParams, sim_yaml, "sim").ground_truth_rate
    rates = s["min_rates_hz"]
    return (rates["cmd_raw"] >= 19.0 and rates["lane_lines"] >= 0.9 * camera_rate
            and rates["pose"] >= 0.95 * truth_rate)


# the live evaluation's configuration (README "Live SIL city"): the cameras at 10 Hz
REDUCED = {"camera_rate": "10", "sim_cpu_priority": "-10"}


def _rows(name, r, s):
    rows = [
        {"benchmark": name, "metric": "autonomy tick period p99 (worst car)", "value": s["tick_period_p99_ms"], "unit": "ms", "target": "< 75 (20 Hz)"},
        {"benchmark": name, "metric": "autonomy/cmd_raw rate (slowest car)", "value": s["min_rates_hz"]["cmd_raw"], "unit": "Hz", "target": ">= 19"},
        {"benchmark": name, "metric": "lane_lines age p99 (worst car)", "value": s["lane_lines_age_p99_ms"], "unit": "ms", "target": ""},
        {"benchmark": name, "metric": "ground-truth pose age p99 at this probe (worst car)", "value": s["pose_age_p99_ms"], "unit": "ms", "target": ""},
        {"benchmark": name, "metric": "mux command age p99 at the sim (worst car)", "value": s["ackermann_cmd_age_p99_ms"], "unit": "ms", "target": ""},
        {"benchmark": name, "metric": "lane_lines rate (slowest car)", "value": s["min_rates_hz"]["lane_lines"], "unit": "Hz", "target": ">= 0.9 x camera rate"},
        {"benchmark": name, "metric": "lateral offset p99 (worst car)", "value": s["lateral_p99_cm"], "unit": "cm", "target": "<= 1.8"},
        {"benchmark": name, "metric": "CPU, all nodes", "value": s["cpu_total_percent"], "unit": "% of a core", "target": "< 200"},
        {"benchmark": name, "metric": "load average (1 min) at the start", "value": s["load"][0], "unit": "", "target": ""},
    ]
    cars = r["cars"]
    return rows + [{"benchmark": name, "metric": f"CPU {kind}", "value": value, "unit": "% of a core", "target": ""}
                   for kind, value in _per_node_kind(r["cpu_percent"], cars).items() if value >= 0.5]


def bench():
    rows = []
    for label, args, counts in (("", {"sim_cpu_priority": "-10"}, (2, 3, 4, 6)),
                                (", camera 10 Hz", REDUCED, (4, 6, 8))):
        kept, ok = 0, True
        camera_rate = float(args.get("camera_rate", 15.0))
        for cars in counts:
            r = measure_in_subprocess(cars, map_name="city", launch_args=args)
            s = summary(r)
            ok = ok and keeps_real_time(s, camera_rate)      # this many and every smaller fleet measured
            if ok:
                kept = cars
            rows += _rows(f"live SIL city x1, {cars} cars (camera + lane detection, 3 intersection computers{label})", r, s)
        rows.append({"benchmark": f"live SIL city x1{label}", "metric": "largest number of cars measured that keeps real time",
                     "value": kept, "unit": "cars", "target": ">= 6 (issue 15)"})
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cars", type=int, nargs="+", default=[3, 6])
    parser.add_argument("--seconds", type=float, default=SECONDS)
    parser.add_argument("--map", default="minicity")
    parser.add_argument("--variant", action="append", default=[],
                        help="minicity_sil.launch args of one variant, e.g. camera_rate=10,seed=1 (repeat to compare "
                             "side by side; each car count runs every variant in turn)")
    parser.add_argument("--camera-commit", help="also run each variant with the camera node of this git commit "
                                                    "(before/after side by side)")
    parser.add_argument("--json", help="also write the full results here")
    parser.add_argument("--one", help=argparse.SUPPRESS)    # internal: one measurement, printed as json
    args = parser.parse_args(argv)
    if args.one:
        result = measure(**json.loads(args.one))
        sys.stdout.flush()
        print(json.dumps(result))
        return
    variants = [dict(kv.split("=", 1) for kv in v.split(",") if kv) for v in args.variant] or [{}]
    results = []
    runs = [(cars, variant, commit) for cars in args.cars for variant in variants
            for commit in ([args.camera_commit] if args.camera_commit else []) + [None]]
    for cars, variant, commit in runs:
        r = measure_in_subprocess(cars, args.seconds, args.map, variant, commit)
        results.append(r)
        print(json.dumps({"cars": cars, "variant": variant, "camera": commit or "working tree", **summary(r)}), flush=True)
        print("  cpu % per node kind:", json.dumps({k: round(v, 1) for k, v in _per_node_kind(r["cpu_percent"], cars).items()}),
              flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
