"""Fail-safe stop latencies through ROS on loopback (issue 14 hole 2): a real master, the SIL
(sil.launch, one car, no camera), the real car stack (car.launch) and the intersection computer
(intersection.launch).

* autonomy killed: SIGKILL of /car1/autonomy while the car cruises; latency = the first
  ``/car1/ackermann_cmd`` with speed 0 after the kill (the mux's watchdog on the stale autonomy
  input). car.launch respawns the node; the next repetition waits until the car cruises again.
* intersection heartbeat lost: SIGKILL of /intersection/I0/failure_detector (roslaunch respawns it); latency = the
  car's autonomy node logging that it holds at the stop line (its intersection client's decision:
  heartbeat_timeout after the last beat it heard). Repeated after the detector is back and ready.
"""
import os
import signal
import time

import numpy as np

REPS = int(os.environ.get("BENCH_FAIL_SAFE_REPS", 3))


def _alive_other(session, launch_proc, old_pid) -> bool:
    """True once a process of the autonomy node other than ``old_pid`` runs under ``launch_proc``."""
    try:
        return session.node_pid(launch_proc, "autonomy") != old_pid
    except RuntimeError:
        return False


def bench():
    from minicity_experiments.ros_session import RosSession

    session = RosSession()
    try:
        os.environ.update({k: session.env[k] for k in ("ROS_MASTER_URI", "ROS_HOSTNAME", "ROS_HOME", "ROS_LOG_DIR")})
        import rospy
        from ackermann_msgs.msg import AckermannDriveStamped
        from rosgraph_msgs.msg import Log

        car = session.launch("launch/car.launch", car="car1", failure="nominal", seed=0, map="minicity")
        intersection = session.launch("launch/intersection.launch", intersection_id="I0", map="minicity", vehicles="[car1]")
        session.wait_for_topic("/car1/autonomy/cmd_raw", timeout=90)
        session.launch("launch/sil.launch", cars="[car1]", camera="false", seed=0, map="minicity")
        session.wait_for_topic("/intersection/I0/detector_status", timeout=90)
        rospy.init_node("bench_fail_safe", anonymous=True, disable_signals=True)
        cmds, logs = [], []
        rospy.Subscriber("/car1/ackermann_cmd", AckermannDriveStamped,
                         lambda m: cmds.append((time.monotonic(), m.drive.speed)), queue_size=100)
        rospy.Subscriber("/rosout", Log, lambda m: logs.append((time.monotonic(), m.name, m.msg)), queue_size=100)

        def wait_for(cond, timeout, what):
            deadline = time.monotonic() + timeout
            while not cond():
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{what} within {timeout} s; logs in {session.tmp}\n{session.log_tail(2000)}")
                time.sleep(0.02)

        wait_for(lambda: len(cmds) > 10 and cmds[-1][1] > 0.15, 90, "the car does not cruise")
        time.sleep(2.0)
        heartbeat = []
        for _ in range(REPS):
            pid = session.node_pid(intersection, "failure_detector")
            n_logs = len(logs)
            t_kill = time.monotonic()
            os.kill(pid, signal.SIGKILL)
            wait_for(lambda: any(n == "/car1/autonomy" and "holding at the stop line" in msg
                                 for _, n, msg in logs[n_logs:]), 10, "no hold after the heartbeat loss")
            heartbeat.append(next(t for t, n, msg in logs[n_logs:] if n == "/car1/autonomy"
                                  and "holding at the stop line" in msg) - t_kill)
            # the detector must be back and ready (its windows refilled) before the next loss
            wait_for(lambda: any(n == "/car1/autonomy" and "back" in msg for _, n, msg in logs[n_logs:]), 60,
                     "the respawned detector was never heard again")
            time.sleep(1.0)

        autonomy_kill = []
        for _ in range(REPS):
            wait_for(lambda: len(cmds) > 10 and cmds[-1][1] > 0.15, 60, "the car does not cruise")
            pid = session.node_pid(car, "autonomy")      # car.launch respawns it after each kill
            n_cmds = len(cmds)
            t_kill = time.monotonic()
            os.kill(pid, signal.SIGKILL)
            wait_for(lambda: any(s == 0.0 for _, s in cmds[n_cmds:]), 5, "no zero command after the kill")
            autonomy_kill.append(next(t for t, s in cmds[n_cmds:] if s == 0.0) - t_kill)
            wait_for(lambda: _alive_other(session, car, pid), 30, "car.launch did not respawn the autonomy node")
        rospy.signal_shutdown("bench done")
    finally:
        session.close()
    a, h = np.array(autonomy_kill), np.array(heartbeat)
    return [
        {"benchmark": "fail safe (ROS loopback)", "metric": f"stop after autonomy killed, max of {len(a)}",
         "value": float(a.max()), "unit": "s", "target": "<= 0.25"},
        {"benchmark": "fail safe (ROS loopback)", "metric": f"hold after detector heartbeat lost, max of {len(h)}",
         "value": float(h.max()), "unit": "s", "target": "<= 2.0 (timeout 1.5 + one 2 Hz beat)"},
    ]


if __name__ == "__main__":
    for row in bench():
        print(row)
