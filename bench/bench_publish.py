"""rospy publishing cost: queued (``queue_size=10``) against synchronous (``queue_size=None``)
publishers, side by side in one run, on a real master.

The SIL world publishes each car's mocap and ground-truth pose at 100 Hz to several subscribers
(the car, three intersection computers, the camera, rosbag). A queued rospy publisher hands every
message to one writer thread per subscriber; a synchronous one writes to the sockets in the
publishing thread. This measures the publisher process's CPU for 6 topics x 100 Hz PoseStamped to
4 subscriber processes, as the 6-car city does.

    python bench/bench_publish.py            # prints the rows as json
"""
import json
import os
import subprocess
import sys
import time

TOPICS, RATE_HZ, SUBSCRIBERS, SECONDS = 6, 100.0, 4, 12.0


def _subscriber():
    import rospy
    from geometry_msgs.msg import PoseStamped
    rospy.init_node("bench_publish_sub", anonymous=True)
    for k in range(TOPICS):
        rospy.Subscriber(f"/bench_publish/pose{k}", PoseStamped, lambda m: None, queue_size=10)
    rospy.spin()


def _publisher(queue_size):
    """CPU % of this process while publishing (printed as the last line)."""
    import rospy
    from geometry_msgs.msg import PoseStamped
    rospy.init_node("bench_publish_pub", anonymous=True)
    pubs = [rospy.Publisher(f"/bench_publish/pose{k}", PoseStamped, queue_size=queue_size) for k in range(TOPICS)]
    deadline = time.monotonic() + 20
    while min(p.get_num_connections() for p in pubs) < SUBSCRIBERS:
        if time.monotonic() > deadline:
            raise SystemExit("subscribers did not connect")
        time.sleep(0.1)
    msg, n = PoseStamped(), 0
    c0, t0 = os.times(), time.monotonic()
    while time.monotonic() - t0 < SECONDS:
        for p in pubs:
            msg.header.stamp = rospy.Time.now()
            p.publish(msg)
        n += 1
        time.sleep(max(0.0, t0 + n / RATE_HZ - time.monotonic()))
    c1 = os.times()
    print(json.dumps(100.0 * (c1.user + c1.system - c0.user - c0.system) / (time.monotonic() - t0)))


def bench():
    from minicity_experiments.ros_session import RosSession
    session = RosSession()
    try:
        subs = [session.popen([sys.executable, __file__, "--subscriber"], name=f"sub{k}") for k in range(SUBSCRIBERS)]
        cpu = {}
        for label, qs in (("queued (queue_size=10)", "10"), ("synchronous (queue_size=None)", "none")):
            out = subprocess.run([sys.executable, __file__, "--publisher", qs], env=session.env,
                                 stdout=subprocess.PIPE, text=True, check=True)
            cpu[label] = json.loads(out.stdout.strip().splitlines()[-1])
        for p in subs:
            session.stop(p)
    finally:
        session.close()
    name = f"rospy publish, {TOPICS} PoseStamped topics x {RATE_HZ:g} Hz to {SUBSCRIBERS} subscribers"
    rows = [{"benchmark": name, "metric": f"publisher CPU, {label}", "value": value, "unit": "% of a core",
             "target": ""} for label, value in cpu.items()]
    q, s = cpu.values()
    rows.append({"benchmark": name, "metric": "queued / synchronous CPU", "value": q / s, "unit": "x",
                 "target": "> 1 (why the sim publishes synchronously)"})
    return rows


if __name__ == "__main__":
    if sys.argv[1:2] == ["--subscriber"]:
        _subscriber()
    elif sys.argv[1:2] == ["--publisher"]:
        _publisher(None if sys.argv[2] == "none" else int(sys.argv[2]))
    else:
        print(json.dumps(bench(), indent=1))
