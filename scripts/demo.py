"""`make demo`: the MiniCity FailureNet stack end to end in SIL.

A nominal car1 and a failing car2 drive the SIL city (default: the city map, three signalized
intersections and a roundabout) on seeded missions through the real nodes (camera, lane detection,
planner, controller, noisy driver, mux); one intersection computer per intersection runs the
shipped FailureNet on their mocap poses, runs its light (or reservations) and warns cars
approaching it.
A live status shows who is flagged and which warnings went out (one line rewritten in place on a
terminal, a line every 10 s in a log); at the end a short report (per car: flag episodes, warnings
its flag caused, the failing car's delay from onset to flag; accuracy at 1 Hz outside the
intersection, collisions) and plots are written to a folder whose path is printed.
"""
import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

from minicity_experiments.ros_session import run_sil_session


class LiveStatus:
    """Subscribes (in this process) to the session's estimates, warnings and clock."""

    def __init__(self, intersections):
        self.started = False
        self.intersections = list(intersections)
        self.last_line = -math.inf

    def __call__(self, session):
        if not self.started:
            os.environ["ROS_MASTER_URI"] = session.uri
            os.environ["ROS_HOME"] = str(session.tmp)
            import rospy
            from minicity_msgs.msg import FailureEstimate, IntersectionWarning
            from rosgraph_msgs.msg import Clock
            rospy.init_node("demo_status", anonymous=True, disable_signals=True)
            self.rospy, self.t, self.p, self.warnings = rospy, 0.0, {}, 0
            rospy.Subscriber("/clock", Clock, lambda m: setattr(self, "t", m.clock.to_sec()), queue_size=1)
            for iid in self.intersections:   # a car near two boxes: the latest estimate shows
                rospy.Subscriber(f"/intersection/{iid}/failure_estimates", FailureEstimate,
                                 lambda m: self.p.__setitem__(m.vehicle_id, (m.probability, m.unsafe)), queue_size=20)
            for car in ("car1", "car2"):
                rospy.Subscriber(f"/{car}/intersection_warning", IntersectionWarning, self._on_warning, queue_size=5)
            self.started = True
        cars = "  ".join(f"{v}: P={p:.2f}{' FLAGGED' if u else ''}" for v, (p, u) in sorted(self.p.items()))
        line = f"[demo] t={self.t:5.1f} s  {cars or 'warming up'}  warnings sent: {self.warnings}"
        if sys.stdout.isatty():          # one line rewritten in place; a log gets a line every 10 s
            sys.stdout.write(f"\r{line}    ")
        elif time.monotonic() - self.last_line >= 10.0:
            sys.stdout.write(line + "\n")
            self.last_line = time.monotonic()
        sys.stdout.flush()

    def _on_warning(self, msg):
        self.warnings += int(msg.active)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--failure", default=os.environ.get("DEMO_FAILURE", "periodic"), help="car2's failure mode")
    parser.add_argument("--seconds", type=float, default=float(os.environ.get("DEMO_SECONDS", 120)))
    parser.add_argument("--model", default=os.environ.get("DEMO_MODEL"),
                        help="detector (default: the deployed one, failure_detector.yaml's model)")
    parser.add_argument("--map", default=os.environ.get("DEMO_MAP", "city"), help="map name or yaml path (figure-eight: minicity)")
    parser.add_argument("--seed", type=int, default=int(os.environ.get("DEMO_SEED", 0)),
                        help="seed of the session (missions, mocap noise, the failure's draw)")
    parser.add_argument("--out", default=os.environ.get("DEMO_OUT"))
    args = parser.parse_args()
    from intersection_manager.checkpoint import load_detector
    from intersection_manager.intersection_step import load_detector_params
    from minicity_experiments.deploy_eval import deployment_accuracy, flag_report, plot_timeline, score_session
    from minicity_common.map import load_map
    from minicity_sim.plotting import plot_map
    from minicity_learning.bagio import read_bag

    args.model = args.model or load_detector_params().model
    try:
        detector = load_detector(args.model)
        city = load_map(args.map)
    except (OSError, ValueError) as exc:
        print(f"[demo] {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or tempfile.mkdtemp(prefix="minicity-demo-"))
    out.mkdir(parents=True, exist_ok=True)
    print(f"[demo] SIL MiniCity ({city.name}): car1 nominal, car2 {args.failure}; {len(city.intersections)} "
          f"intersection computer(s) running {detector.name}; "
          f"{args.seconds:g} s of driving")
    t0 = time.time()
    bags = run_sil_session([("car1", "nominal"), ("car2", args.failure)], args.seconds, out / "demo", rtf=1.0,
                           seed=args.seed, map_name=args.map, intersection={"model": args.model, "vehicles": "[car1,car2]"},
                           progress=LiveStatus(city.intersections))
    print()
    topics = [f"/intersection/{iid}/failure_estimates" for iid in city.intersections]
    session = score_session(bags[0], city, {"main": topics})
    flags = flag_report(bags[0], topics)
    acc = deployment_accuracy([session], "main")
    warned = sorted({w[1] for w in session.warnings if w[2]})
    timeline = plot_timeline(session, "main", out / "timeline.png", f"{detector.name}: car1 nominal, car2 {args.failure}")
    truth = read_bag(bags[0], pose_topics=["/car1/ground_truth/pose", "/car2/ground_truth/pose"]).streams
    trajectories = {f"{t.split('/')[1]} ({session.modes.get(t.split('/')[1], '?')})": [s.poses[:, :2]]
                    for t, s in truth.items()}
    plot_map(city, trajectories, out / "trajectories.png", title="demo trajectories")
    fmt = lambda v: "n/a" if v is None else f"{v:.0f}%"
    print("[demo] report")
    for car, f in flags.items():
        if f["mode"] == "nominal":
            verdict = "OK, never flagged" if f["flag_episodes"] == 0 else "FALSELY FLAGGED"
            print(f"  {car} (nominal): {f['flag_episodes']} flag episode(s), {f['warnings_caused']} warning(s) "
                  f"caused{' to ' + ', '.join(f['warned']) if f['warned'] else ''} ({f['estimates']} estimates): {verdict}")
        else:
            delay = "never flagged after its onset" if f["delay_s"] is None else \
                (f"flagged {f['delay_s']:.1f} s after its onset at t={f['onset_t']:.1f} s "
                 f"({f['delay_watched_s']:.1f} s after an intersection computer first saw it then)")
            print(f"  {car} ({f['mode']}): {delay}; {f['flag_episodes']} flag episode(s), {f['warnings_caused']} "
                  f"warning(s) caused{' to ' + ', '.join(f['warned']) if f['warned'] else ''} ({f['estimates']} estimates)")
    print(f"  detector accuracy at 1 Hz outside the intersection: all {fmt(acc['all'])}, "
          f"car2 ({args.failure}) {fmt(acc[args.failure])}, car1 (nominal) {fmt(acc['nominal'])} "
          f"({acc['n_scored']} estimates scored; a streaming detector's decision is its flag, not P >= 0.5)")
    print(f"  warnings: {sum(1 for w in session.warnings if w[2])} active messages, received by {warned or 'nobody'}")
    print(f"  intersection passages: " + ", ".join(f"{v} {len(p)}" for v, p in sorted(session.passages.items())))
    print(f"  car-car collisions: {len(session.collisions)}")
    print(f"  bag: {bags[0]}")
    print(f"[demo] plots and report in {out} ({timeline.name}, trajectories.png); {time.time() - t0:.0f} s")
    (out / "report.txt").write_text(f"flags {flags}\naccuracy {acc}\nwarnings to {warned}\n"
                                    f"collisions {session.collisions}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
