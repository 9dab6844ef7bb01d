"""The ROS adapter shared by every node of the stack: message conversions and parameter loading.

The only module of the libraries that imports rospy; nodes use it so the libraries stay ROS-free.
"""
import math
import os
import sys
import warnings

import rospy
from ackermann_msgs.msg import AckermannDriveStamped
from geometry_msgs.msg import PoseStamped, Quaternion

from minicity_common import geometry


def yaw_from_quaternion(q) -> float:
    """Yaw (rad) of a geometry_msgs/Quaternion (rotation about z, REP-103)."""
    return float(geometry.yaw_from_quaternion(q.x, q.y, q.z, q.w))


def quaternion_from_yaw(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def pose_stamped(stamp, x, y, yaw, frame_id="world") -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    msg.pose.orientation = quaternion_from_yaw(float(yaw))
    return msg


def pose_xyyaw(msg: PoseStamped):
    """(t s, x m, y m, yaw rad) of a PoseStamped."""
    p = msg.pose.position
    return msg.header.stamp.to_sec(), p.x, p.y, yaw_from_quaternion(msg.pose.orientation)


def ackermann(stamp, steering_angle, speed, frame_id="base_link") -> AckermannDriveStamped:
    msg = AckermannDriveStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.drive.steering_angle = float(steering_angle)
    msg.drive.speed = float(speed)
    return msg


def private_params(required=()) -> dict:
    """All private (~) parameters of this node as a dict; missing required ones stop the node."""
    params = rospy.get_param("~", {})
    missing = [k for k in required if k not in params]
    if missing:
        raise rospy.ROSInitException(
            f"{rospy.get_name()}: missing parameter(s) {', '.join('~' + k for k in missing)}; "
            "load the node's yaml from its package's config/ in the launch file")
    return params


def fail_fast(exc: Exception) -> None:
    """Log a startup error (bad map, profile, calibration, ...) clearly and exit non-zero."""
    rospy.logfatal(f"{rospy.get_name()}: {exc}")
    raise SystemExit(2)


def exit_on_master_restart(private_params_dict: dict, period_s: float = 1.0, before_exit=None) -> None:
    """Exit loudly (non-zero) when the ROS master comes back as a new process: rospy never
    re-registers its topics and services with a restarted master, so the node would run deaf and
    mute. The node's private parameters are put back on the new master first, so roslaunch's
    ``respawn`` brings the node back registered and configured. A master that is merely
    unreachable (being restarted) is waited for. ``before_exit``: called first (a motor driver
    brakes there, since ``os._exit`` runs no shutdown hooks)."""
    import threading
    import time

    import rosgraph

    name = rospy.get_name()
    master = rosgraph.Master(name)
    first_pid = master.getPid()

    def watch():
        while not rospy.is_shutdown():
            time.sleep(period_s)
            try:
                pid = master.getPid()
            except Exception:     # the master is down or restarting: keep serving, look again
                continue
            if pid != first_pid:
                try:
                    rospy.set_param("~", private_params_dict)
                except Exception as exc:
                    rospy.logerr(f"{name}: could not restore my parameters on the new master: {exc}")
                rospy.logfatal(f"{name}: the ROS master restarted (pid {first_pid} -> {pid}); exiting so "
                               "respawn brings this node back registered with it")
                if before_exit is not None:
                    try:
                        before_exit()
                    except Exception as exc:   # still exit: a deaf node must not keep running
                        rospy.logerr(f"{name}: before exit: {exc}")
                os._exit(3)

    threading.Thread(target=watch, name="master-watch", daemon=True).start()


def single_threaded_numerics_before_import() -> None:
    """Make OpenMP and MKL (torch's kernels) run on one thread in every thread of this process.
    Call it before torch is imported: libgomp reads ``OMP_NUM_THREADS`` once, when it loads, and
    ``torch.set_num_threads`` (see :func:`one_numeric_thread`) binds only the calling thread, so a
    node's inference thread would otherwise run MKL's sgemm on a two-thread OpenMP team whose
    second thread spins at the barrier while the loaded machine's other processes hold the cores
    (measured side by side, bench/bench_detector_node.py: the failure_detector with 6 cars at
    100 Hz, 15.0 % of a core -> 10.5 %). A value the operator set in the environment is kept."""
    if "torch" in sys.modules:
        raise RuntimeError("single_threaded_numerics_before_import() must run before torch is imported")
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def one_numeric_thread() -> None:
    """Run OpenCV's and torch's kernels (when loaded) on the calling thread only. A node handles
    small images and batches many times a second beside a dozen other nodes on the same cores:
    thread pools there cost more CPU than they save (measured: lane detection on a 320x240 frame
    2.5 ms of CPU per frame on one thread, 3.3 ms with OpenCV's default pool)."""
    if "cv2" in sys.modules:
        sys.modules["cv2"].setNumThreads(1)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def raise_cpu_priority(nice: int):
    """Give the calling node's scheduling group the CPU priority ``nice`` (-20..19, lower first;
    0 = leave it) and log the outcome.

    For nodes that stand in for hardware (the SIL world and mocap, its cameras): on the real city
    they do not share the cars' computers, so on a saturated SIL machine they must not queue behind
    the car software they feed (measured, 6 cars: the world fell 0.1-1.5 s behind the wall clock and
    the cars planned on poses 0.3-0.7 s old). Linux with autogroup (the default) shares the CPU
    fairly between sessions and roslaunch starts each node in a session of its own, so a process's
    nice value alone would only rank it within that session: the session's autogroup is set too
    (/proc/self/autogroup). Returns None when applied, else why not (raising a priority needs root
    or CAP_SYS_NICE)."""
    if isinstance(nice, bool) or not isinstance(nice, int) or not -20 <= nice <= 19:
        raise ValueError(f"cpu priority must be an integer nice value in [-20, 19], got {nice!r}")
    if nice == 0:
        return None
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
        if os.path.exists("/proc/self/autogroup"):
            with open("/proc/self/autogroup", "w") as f:
                f.write(str(nice))
    except OSError as exc:
        why = f"could not set cpu_priority {nice} ({exc}); on a saturated machine it may fall behind the cars"
        rospy.logwarn(f"{rospy.get_name()}: {why}")
        return why
    rospy.loginfo(f"{rospy.get_name()}: cpu_priority nice {nice}")
    return None


def serialized_by(lock):
    """A decorator running the function under ``lock``. rospy runs each subscription's callbacks
    and each timer in a thread of its own; a node whose step is one object's state (not thread-safe)
    wraps every callback and its tick with the same lock."""
    def wrap(fn):
        def call(*args):
            with lock:
                return fn(*args)
        return call
    return wrap


def synchronous_publisher(topic, msg_class, **kwargs) -> rospy.Publisher:
    """A rospy publisher that writes to its subscribers' sockets in the publishing thread
    (``queue_size=None``), without rospy's warning about it. A queued publisher wakes one writer
    thread per subscriber for every message, three times the CPU at 100 Hz (bench/bench_publish.py);
    the price is that a subscriber that stops reading, socket open, blocks ``publish`` once the
    kernel's socket buffer is full. For the simulator's high-rate streams, not the car's safety path."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SyntaxWarning)
        return rospy.Publisher(topic, msg_class, queue_size=None, **kwargs)
