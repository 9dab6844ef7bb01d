"""CPU of the failure_detector node watching 6 cars' mocap at 100 Hz, as before the node set its
numeric threads (``OMP_NUM_THREADS`` and ``MKL_NUM_THREADS`` empty: libgomp and MKL ignore an
empty value and pick the machine's cores, and the node keeps a value the environment has) against
the node's default (one thread, ``rosutil.single_threaded_numerics_before_import``), side by side in
one run on a real master; a do-nothing rospy subscriber of the same topics is the floor (receiving
and deserialising the poses). The inference thread's second OpenMP thread spins at the barrier
while other processes hold the cores, so the gap depends on the machine's load.

The cars circle I1 of the city map at 0.3 m/s, inside the detector's watch radius, so every pose
is validated and windowed and the deployed model (failure_detector.yaml) judges six full windows
at 2 Hz.

    python bench/bench_detector_node.py      # prints the rows as json
"""
import json
import math
import os
import sys
import threading
import time

CARS, RATE_HZ, WARMUP_S, SECONDS = 6, 100.0, 40.0, 20.0
VEHICLES = [f"car{k + 1}" for k in range(CARS)]


def _publisher():
    import rospy
    from geometry_msgs.msg import PoseStamped
    from minicity_common.rosutil import synchronous_publisher
    rospy.init_node("bench_detector_node_mocap")
    pubs = [synchronous_publisher(f"/vrpn_client_node/{v}/pose", PoseStamped) for v in VEHICLES]
    t0, n = time.monotonic(), 0
    while not rospy.is_shutdown():
        t = time.monotonic() - t0
        stamp = rospy.Time.now()
        for k, pub in enumerate(pubs):
            msg = PoseStamped()
            msg.header.frame_id, msg.header.stamp = "world", stamp
            a = 0.3 * t + k
            msg.pose.position.x, msg.pose.position.y = math.cos(a), math.sin(a)
            msg.pose.orientation.z, msg.pose.orientation.w = math.sin((a + math.pi / 2) / 2), math.cos((a + math.pi / 2) / 2)
            pub.publish(msg)
        n += 1
        time.sleep(max(0.0, t0 + n / RATE_HZ - time.monotonic()))


def _floor_subscriber():
    import rospy
    from geometry_msgs.msg import PoseStamped
    rospy.init_node("bench_detector_node_floor")
    for v in VEHICLES:
        rospy.Subscriber(f"/vrpn_client_node/{v}/pose", PoseStamped, lambda m: None, queue_size=200)
    rospy.spin()


def _cpu_percent(pid, seconds):
    def ticks():
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return int(fields[11]) + int(fields[12])
    a = ticks()
    time.sleep(seconds)
    return 100.0 * (ticks() - a) / os.sysconf("SC_CLK_TCK") / seconds


def bench():
    from minicity_experiments.ros_session import RosSession
    session = RosSession()
    detector = ["rosrun", "intersection_manager", "failure_detector", f"_vehicles:=[{','.join(VEHICLES)}]",
                "_intersection_id:=I1"]
    try:
        procs = {"publisher": session.popen([sys.executable, __file__, "--publisher"], name="mocap"),
                 "floor": session.popen([sys.executable, __file__, "--floor"], name="floor"),
                 "default": session.popen(detector + ["__name:=failure_detector", "__ns:=/intersection/I1"],
                                          name="detector_default")}
        env = dict(session.env, OMP_NUM_THREADS="", MKL_NUM_THREADS="")
        procs["before"] = session.popen(detector + ["__name:=failure_detector", "__ns:=/intersection/I2"],
                                        name="detector_before", env=env)
        time.sleep(WARMUP_S)   # torch import, model load and trace, and 10 s to fill the windows
        for name, proc in procs.items():
            if proc.poll() is not None:
                raise RuntimeError(f"{name} exited with {proc.returncode}; see {proc.log_path}")
        cpu = {}
        threads = [threading.Thread(target=lambda k=k, p=p: cpu.__setitem__(k, _cpu_percent(p.pid, SECONDS)))
                   for k, p in procs.items()]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        session.close()
    name = f"failure_detector node, {CARS} cars' mocap x {RATE_HZ:g} Hz, deployed model, city I1"
    rows = [
        {"benchmark": name, "metric": "node CPU, OpenMP/MKL threads not set (before)", "value": cpu["before"],
         "unit": "% of a core", "target": ""},
        {"benchmark": name, "metric": "node CPU, node default (one OpenMP/MKL thread)", "value": cpu["default"],
         "unit": "% of a core", "target": ""},
        {"benchmark": name, "metric": "floor: a rospy subscriber that does nothing", "value": cpu["floor"],
         "unit": "% of a core", "target": ""},
        {"benchmark": name, "metric": "before / default CPU", "value": cpu["before"] / max(cpu["default"], 1e-9),
         "unit": "x", "target": "> 1 (why the node runs torch on one thread)"},
    ]
    return rows


if __name__ == "__main__":
    if sys.argv[1:2] == ["--publisher"]:
        _publisher()
    elif sys.argv[1:2] == ["--floor"]:
        _floor_subscriber()
    else:
        print(json.dumps(bench(), indent=1))
