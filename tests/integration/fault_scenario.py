"""One warned crossing at the real intersection computer with a fault injected (run as a script by
test_intersection_faults.py, in a process of its own: a restarted master leaves rospy deaf).

Its own private master (RosSession), the real intersection.launch (speed-threshold detector at
0.4 m/s), and two cars emulated in this process at 50 Hz that publish their mocap poses stamped
with the clock:
* "failing" drives the west_to_south approach at 0.5 m/s straight through the box, ignoring
  everything (a failing car), and parks 3.5 m past the box;
* "nominal" approaches on the perpendicular south_to_west at 0.3 m/s with the real
  IntersectionClient (autonomy.yaml parameters) wired as nodes/autonomy wires it: the real
  reservation service and release topic, its intersection_warning, the heartbeats
  /intersection/I0/signal_state and /intersection/I0/detector_status. It moves only as the client
  allows (starting 4 m before its stop line): safety stop = stop now; permission False = stop at the stop line; None = all-way stop
  (1 s at the line); inside the box it drives on.

At FAULT_AT_S the fault is applied: SIGKILL of the failure_detector or the reservation_manager
process (roslaunch respawns it), or SIGKILL of the master (roscore and rosmaster) and a new one on the same port 2 s later.
Writes a json timeline: per 50 Hz tick t, the nominal car's front in the box, the failing car in
the box or within the threat distance, the client's intersection state, speed, distance to line.
"""
import argparse
import json
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

FAULT_AT_S = 12.0
END_S = 70.0     # a respawned detector starts (5-20 s under a loaded CI), warms up (10 s of windows) and judges
                 # the standing cars (10 s); one CI run beside a live session had it not ready by 50 s
# The scenario ends early once the nominal car has crossed (its station only grows, so it cannot be
# in the box again) and the intersection was seen back after the fault: nothing left to judge.
THREAT_M = 3.0
FRONT_M = 0.35     # rear axle to front bumper
LENGTH_M = 0.5


def restart_master(session, after_s=2.0):
    time.sleep(after_s)
    session.master = session.popen(["roscore", "-p", str(session.port)], name="roscore-restarted")
    session._wait_master()


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--fault", choices=("failure_detector", "reservation_manager", "master"), required=True)
    ap.add_argument("--detector", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)

    from minicity_experiments.ros_session import RosSession
    session = RosSession()
    os.environ.update({k: session.env[k] for k in ("ROS_MASTER_URI", "ROS_HOSTNAME", "ROS_HOME", "ROS_LOG_DIR")})
    try:
        run(session, args)
    finally:
        session.close()


def run(session, args):
    import rospy
    from diagnostic_msgs.msg import DiagnosticStatus
    from geometry_msgs.msg import PoseStamped
    from minicity_autonomy.intersection_client import IntersectionClient
    from minicity_common.map import load_map
    from minicity_common.rosutil import pose_stamped
    from minicity_experiments.batch_city import load_client_params
    from minicity_msgs.msg import IntersectionWarning, ReservationRelease, SignalState
    from minicity_msgs.srv import RequestReservation

    city = load_map("minicity")
    launch = session.launch("launch/intersection.launch", intersection_id="I0", map="minicity", checkpoint=args.detector,
                            vehicles="[nominal,failing]")
    session.wait_for_topic("/intersection/I0/detector_status", timeout=60)
    session.wait_for_topic("/intersection/I0/signal_state", timeout=60)
    rospy.init_node("fault_scenario", anonymous=True, disable_signals=True)
    client = IntersectionClient(load_client_params())
    rospy.Subscriber("/intersection/I0/signal_state", SignalState,
                     lambda m: client.on_heartbeat(rospy.get_time(), "reservations"), queue_size=1)
    rospy.Subscriber("/intersection/I0/detector_status", DiagnosticStatus, lambda m: client.on_heartbeat(
        rospy.get_time(), "detector", m.level == DiagnosticStatus.OK), queue_size=1)
    rospy.Subscriber("/nominal/intersection_warning", IntersectionWarning,
                     lambda m: client.on_warning(rospy.get_time(), m.active), queue_size=5)
    reserve = rospy.ServiceProxy("/intersection/I0/request_reservation", RequestReservation)
    release_pub = rospy.Publisher("/intersection/I0/release", ReservationRelease, queue_size=5)
    pubs = {v: rospy.Publisher(f"/vrpn_client_node/{v}/pose", PoseStamped, queue_size=50) for v in ("nominal", "failing")}
    time.sleep(2.0)

    f_lane, n_lane = city.lanes["west_to_south"], city.lanes["south_to_west"]

    def along(lane, s):
        if s <= lane.length:
            return city.pose_at(lane.id, s)
        x, y, yaw = city.pose_at(lane.id, lane.length)
        d = s - lane.length
        return x + d * math.cos(yaw), y + d * math.sin(yaw), yaw

    f_s0, f_park = f_lane.length - 8.0, f_lane.length + 2.2 + 3.5
    n_s = n_lane.length - 4.0 - FRONT_M          # rear axle station; the front is FRONT_M ahead
    dwell_until = None
    timeline, events = [], []
    t0 = rospy.get_time()
    fault_done = False
    back_after_fault = False
    period = 0.02
    k = 0
    while True:
        t = rospy.get_time()
        rel = t - t0
        if rel > END_S:
            break
        if not fault_done and rel >= FAULT_AT_S:
            fault_done = True
            events.append({"t": round(rel, 2), "fault": args.fault})
            if args.fault == "master":
                session.crash(session.master)        # roscore and its rosmaster, as a power loss would
                threading.Thread(target=restart_master, args=(session,), daemon=True).start()
            else:
                os.kill(session.node_pid(launch, args.fault), signal.SIGKILL)
        f_s = min(f_s0 + 0.5 * rel, f_park)
        fx, fy, fyaw = along(f_lane, f_s)
        front = n_s + FRONT_M
        dist = n_lane.length - front                  # front bumper before the stop line (m)
        inside = dist < 0 and dist > -(2.2 + LENGTH_M)
        plan = SimpleNamespace(distance_to_stop_line=max(dist, 0.0), intersection_id="I0" if inside else None,
                               next_turn=None if dist < 0 else "straight", lane_id=n_lane.id)
        request = client.step(t, plan, 0.3)
        if client.to_release is not None:
            release_pub.publish(ReservationRelease(vehicle_id="nominal", reservation_id=client.to_release))
            client.to_release = None
        if request is not None:
            try:
                reply = reserve(vehicle_id="nominal", entry_lane=request.entry_lane, turn=request.turn,
                                arrival_time=rospy.Time.from_sec(request.arrival_time), speed=request.speed)
                client.on_reply(request, reply.granted, reply.reservation_id, reply.valid_until.to_sec())
            except Exception:
                client.on_unavailable()
        permission = client.permission(t)
        stop = client.safety_stop(t, plan)
        state = client.intersection_state(t)
        speed = 0.3
        if stop:
            speed = 0.0
        elif not inside and dist >= 0:
            if permission is False and dist <= 0.05:
                speed = 0.0
            elif permission is None and dist <= 0.05:
                dwell_until = dwell_until or t + 1.0
                speed = 0.0 if t < dwell_until else 0.3
        n_s += speed * period
        stamp = rospy.Time.from_sec(t)
        pubs["failing"].publish(pose_stamped(stamp, fx, fy, fyaw))
        pubs["nominal"].publish(pose_stamped(stamp, *along(n_lane, n_s)))
        f_in = bool(city.in_intersection_many([[fx, fy]])[0])
        f_near = bool(city.near_intersection_many([[fx, fy]], THREAT_M)[0])
        timeline.append({"t": round(rel, 3), "nominal_in_box": bool(dist < 0 and inside), "dist": round(dist, 3),
                         "speed": speed, "failing_in_box": f_in, "failing_near": f_near, "state": state,
                         "permission": permission, "stop": bool(stop)})
        for line in client.take_log():
            events.append({"t": round(rel, 2), "log": line})
        back_after_fault = back_after_fault or (fault_done and rel > FAULT_AT_S + 2.0 and state == "ok")
        if back_after_fault and dist < -(2.2 + LENGTH_M) and rel > FAULT_AT_S + 6.0:
            events.append({"t": round(rel, 2), "end": "crossed after the intersection came back"})
            break
        k += 1
        time.sleep(max(0.0, t0 + k * period - rospy.get_time()))
    registered = None
    if args.fault == "master":
        import rosgraph
        deadline = time.time() + 30
        while time.time() < deadline:
            nodes = rosgraph.Master("/fault_check", master_uri=session.uri).getSystemState()
            publishers = {t for t, _ in nodes[0]}
            if {"/intersection/I0/signal_state", "/intersection/I0/detector_status"} <= publishers:
                registered = sorted(publishers)
                break
            time.sleep(0.5)
    rospy.signal_shutdown("scenario done")
    Path(args.out).write_text(json.dumps({"timeline": timeline, "events": events, "registered": registered,
                                          "log_tail": session.log_tail(3000)}))


if __name__ == "__main__":
    sys.exit(main())
