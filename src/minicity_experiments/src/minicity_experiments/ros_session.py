"""Real-ROS session helper (tests, demo, evaluations): a ROS master on a free port, roslaunch/rosrun processes torn down by PID.

Every integration test uses these helpers (through the fixtures in ``tests/conftest.py``); each
test brings up real nodes with :func:`RosSession.launch` and checks what a real ``rostopic`` or a
real subscriber sees.
"""
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

def _repository_root() -> Path:
    """The checkout whose ``launch/`` the sessions start: ``$MINICITY_ROOT`` (set by env.sh), else
    the working directory."""
    root = Path(os.environ.get("MINICITY_ROOT") or Path.cwd()).resolve()
    if not (root / "launch" / "minicity_sil.launch").is_file():
        raise RuntimeError(f"{root} has no launch/minicity_sil.launch: source the checkout's env.sh "
                           "(it sets MINICITY_ROOT) or run from the repository root")
    return root


ROOT = _repository_root()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _process_tree(pid: int) -> list:
    """[(pid, start time)] of ``pid``'s descendants: roslaunch puts each node in a session of its
    own, so signalling roslaunch's process group does not reach them."""
    out, todo = [], [pid]
    while todo:
        children = subprocess.run(["pgrep", "-P", str(todo.pop())], capture_output=True, text=True).stdout.split()
        for child in map(int, children):
            out.append((child, _start_time(child)))
            todo.append(child)
    return out


def _start_time(pid: int):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _stop(procs, timeout: float = 10.0) -> None:
    """Stop processes at once: SIGINT each process group (roslaunch shuts its
    nodes down cleanly), then SIGTERM, SIGKILL whatever is left; then SIGKILL whatever they had
    started and is still running (a roslaunch killed while its nodes took long to stop leaves them
    orphaned otherwise). Together, because a rospy node takes about 0.7 s to exit on SIGINT and each
    roslaunch waits for its nodes: launches stopped in turn added up to seconds per session."""
    live = [p for p in procs if p.poll() is None]
    trees = [_process_tree(p.pid) for p in live]
    for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
        for p in live:
            try:
                os.killpg(p.pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait
        for p in live:
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        live = [p for p in live if p.poll() is None]
        if not live:
            break
    for pid, started in (entry for tree in trees for entry in tree):
        if started is not None and _start_time(pid) == started:   # the same process, not a reused pid
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


class RosSession:
    """A private ROS master plus the processes a test started on it."""

    def __init__(self):
        self.tmp = Path(tempfile.mkdtemp(prefix="minicity-ros-"))
        self.port = free_port()
        self.uri = f"http://127.0.0.1:{self.port}"
        self.env = dict(os.environ)
        self.env.update(ROS_MASTER_URI=self.uri, ROS_HOSTNAME="127.0.0.1", ROS_HOME=str(self.tmp),
                        ROS_LOG_DIR=str(self.tmp / "log"), PYTHONUNBUFFERED="1")
        self.env.pop("ROS_IP", None)
        self.procs: list[subprocess.Popen] = []
        self.master = self.popen(["roscore", "-p", str(self.port)], name="roscore")
        self._wait_master()

    def _wait_master(self, timeout: float = 20.0) -> None:
        import rosgraph
        master = rosgraph.Master("/pytest", master_uri=self.uri)
        deadline = time.time() + timeout
        while time.time() < deadline:
            try:
                master.getPid()
                return
            except Exception:
                if self.master.poll() is not None:
                    raise RuntimeError(f"roscore exited with {self.master.returncode}; see {self.tmp}")
                time.sleep(0.1)
        raise TimeoutError(f"roscore on port {self.port} did not answer within {timeout} s")

    def popen(self, cmd, name=None, env=None) -> subprocess.Popen:
        log = open(self.tmp / f"{name or Path(cmd[0]).name}-{len(self.procs)}.log", "wb")
        proc = subprocess.Popen(cmd, env=env or self.env, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True, cwd=str(ROOT))
        proc.log_path = log.name
        self.procs.append(proc)
        return proc

    def launch(self, launch_file, **args) -> subprocess.Popen:
        """roslaunch a file (path relative to the repo root, or absolute) with ``name:=value`` args."""
        path = Path(launch_file)
        path = path if path.is_absolute() else ROOT / path
        cmd = ["roslaunch", "--wait", "--screen", str(path)] + [f"{k}:={v}" for k, v in args.items()]
        return self.popen(cmd, name=f"roslaunch-{path.stem}")

    def rosrun(self, package, node, *argv) -> subprocess.Popen:
        return self.popen(["rosrun", package, node, *argv], name=f"rosrun-{node}")

    def run(self, cmd, timeout=60.0) -> subprocess.CompletedProcess:
        """Run a ROS command line tool (rostopic, rosservice, rosbag, ...) to completion."""
        return subprocess.run(cmd, env=self.env, capture_output=True, text=True, timeout=timeout, cwd=str(ROOT))

    def rostopic_echo(self, topic, timeout=30.0) -> str:
        """The first message on ``topic`` as printed by the real ``rostopic echo -n 1``."""
        out = self.run(["rostopic", "echo", "-n", "1", topic], timeout=timeout)
        if out.returncode != 0:
            raise AssertionError(f"rostopic echo {topic} failed: {out.stderr.strip()}")
        return out.stdout

    def wait_for_topic(self, topic, timeout=30.0) -> str:
        """Block until ``topic`` is advertised; returns its type."""
        import rosgraph
        master = rosgraph.Master("/pytest", master_uri=self.uri)
        deadline = time.time() + timeout
        while time.time() < deadline:
            types = dict(master.getTopicTypes())
            if topic in types:
                return types[topic]
            self.check_alive()
            time.sleep(0.2)
        raise TimeoutError(f"topic {topic} not advertised within {timeout} s; logs in {self.tmp}")

    def check_alive(self) -> None:
        for p in self.procs:
            if p.poll() is not None and p is not self.master and p.returncode not in (0,):
                tail = Path(p.log_path).read_text(errors="replace")[-3000:]
                raise RuntimeError(f"{p.args} exited with {p.returncode}:\n{tail}")

    def callback_errors(self) -> list:
        """Lines where a node's callback raised (rospy logs "bad callback" and goes on): a node that
        keeps serving is not a node without bugs."""
        found = []
        for p in self.procs:
            try:
                text = Path(p.log_path).read_text(errors="replace")
            except OSError:
                continue
            found += [f"{Path(p.log_path).name}: {line.strip()}" for line in text.splitlines() if "bad callback" in line]
        return found

    def log_tail(self, n=4000) -> str:
        parts = []
        for p in self.procs:
            parts.append(f"--- {p.args}\n" + Path(p.log_path).read_text(errors="replace")[-n:])
        return "\n".join(parts)

    def stop(self, *procs: subprocess.Popen) -> None:
        """Stop processes this session started, all at once (SIGINT first, like Ctrl-C), and forget them."""
        _stop(procs)
        for proc in procs:
            if proc in self.procs:
                self.procs.remove(proc)

    def node_pid(self, launch_proc: subprocess.Popen, node_name: str) -> int:
        """PID of the process of node ``node_name`` (its ``__name:=``) that a roslaunch started."""
        todo = [launch_proc.pid]
        while todo:
            pid = todo.pop()
            out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
            for child in map(int, out.stdout.split()):
                try:
                    cmd = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
                except OSError:
                    continue
                if f"__name:={node_name}".encode() in cmd:
                    return child
                todo.append(child)
        raise RuntimeError(f"no process of node {node_name} under {launch_proc.args}")

    def crash(self, proc: subprocess.Popen) -> None:
        """SIGKILL a process and every process it started (roslaunch puts each node in a session of
        its own, so the process group alone is not enough), as a crash or power loss would."""
        victims = [proc.pid] + [pid for pid, _ in _process_tree(proc.pid)]
        for pid in reversed(victims):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait(10)
        if proc in self.procs:
            self.procs.remove(proc)

    def close(self) -> None:
        """Stop everything this session started, the master last (a node shutting down unregisters)."""
        _stop([p for p in self.procs if p is not self.master])
        _stop([self.master])
        self.procs.clear()
        shutil.rmtree(self.tmp, ignore_errors=True)


class TopicProbe:
    """A rospy subscriber inside the test process that keeps the last messages and counts all."""

    def __init__(self, topic, msg_class, keep=1000):
        import rospy
        self.msgs, self.keep, self.total = [], keep, 0
        self.sub = rospy.Subscriber(topic, msg_class, self._cb, queue_size=1000)

    def _cb(self, msg):
        self.total += 1
        self.msgs.append(msg)
        if len(self.msgs) > self.keep:
            del self.msgs[0]

    def wait(self, n=1, timeout=30.0):
        """Block until ``n`` messages arrived in all; returns the newest."""
        deadline = time.time() + timeout
        while self.total < n and time.time() < deadline:
            time.sleep(0.02)
        if self.total < n:
            raise TimeoutError(f"{self.sub.name}: got {self.total} of {n} messages in {timeout} s")
        return self.msgs[-1]

    def rate(self, duration=3.0) -> float:
        """Messages per wall second measured over ``duration`` seconds from now."""
        n0, t0 = self.total, time.monotonic()
        time.sleep(duration)
        return (self.total - n0) / (time.monotonic() - t0)

    def close(self):
        self.sub.unregister()


def run_sil_session(cars, duration_s, bag_prefix, rtf=2.0, seed=0, map_name="city", camera=True,
                    intersection=None, extra_detectors=(), timeout_s=None, progress=None, camera_rate=15,
                    route_mode="mission", lockstep=True, callback_errors=None, sim_time=True,
                    mocap_rate=100, sim_cpu_priority=0) -> list:
    """Run a closed-loop SIL session through the real nodes and record it with rosbag.

    ``cars``: [(name, mode)], e.g. [("car1", "nominal"), ("car2", "speeding")];
    ``intersection``: None, or a dict of sil_intersections.launch args (model, checkpoint, threshold;
    vehicles defaults to the session's cars) for the intersection computers, one per intersection of the map.
    The simulator ends the session after ``duration_s`` sim seconds; returns the recorded bag paths.
    ``extra_detectors``: [(label, model)] or [(label, model, {param: value})] further failure_detector
    nodes evaluated side by side (no warnings; estimates on /intersection/<label>/failure_estimates;
    at the map's first intersection unless the dict sets other private parameters, e.g.
    ``{"watch_radius_m": 0}``: every car everywhere).
    ``progress``: optional callable(session) called about once per wall second while it runs.
    ``route_mode``: the cars' planner route mode (car.launch): mission, scripted or random.
    ``lockstep``: the simulator holds the clock while a car's lane detection or autonomy lags it
    (minicity_sim.lockstep), so a loaded computer slows the session instead of changing it; the
    sim logs the real-time factor achieved.
    ``callback_errors``: None raises after the session if a node's callback raised (the tests); a
    list collects those log lines instead (the evaluations report them beside their scores).
    ``mocap_rate``: Hz of each car's simulated mocap pose (sil.launch mocap_rate).
    ``sim_cpu_priority``: nice of the simulator's scheduling group (sil.launch sim_cpu_priority).
    ``sim_time``: True runs every node on the simulator's /clock; False on the wall clock, as the cars
    run on hardware (``rtf`` must be 1, no lockstep, no /clock: the cheapest session, and a computer
    that cannot keep up shows in the driving instead of in the session's length).
    When the session fails, the nodes' logs are kept in ``<bag dir>/ros_logs``.
    """
    if not sim_time and rtf != 1.0:
        raise ValueError(f"a session on the wall clock runs at real-time factor 1, not {rtf:g}")
    bag_prefix = Path(bag_prefix).resolve()   # roslaunch runs rosbag in ROS_HOME: never a relative path
    bag_prefix.parent.mkdir(parents=True, exist_ok=True)
    earlier = set(bag_prefix.parent.glob(bag_prefix.name + "*.bag"))   # an earlier run's in the same directory
    session = RosSession()
    try:
        # every node must start on the same clock, so the flag is set before any of them
        session.run(["rosparam", "set", "/use_sim_time", str(bool(sim_time)).lower()])
        recorder = session.launch("launch/record.launch", prefix=str(bag_prefix), split_duration="1h")
        session.wait_for_topic("/rosout", timeout=30)
        time.sleep(1.0)
        for k, (name, mode) in enumerate(cars):
            session.launch("launch/car.launch", car=name, failure=mode, seed=seed * 100 + k, map=map_name,
                           route_mode=route_mode)
        if intersection is not None:
            # one intersection computer per intersection of the map, as minicity_sil.launch starts them
            from minicity_common.map import load_map
            ids = ",".join(load_map(map_name).intersections)
            args = {"vehicles": "[" + ",".join(n for n, _ in cars) + "]", **intersection}
            session.launch("launch/sil_intersections.launch", ids=ids, map=map_name, **args)
        for label, model, *extra in extra_detectors:
            from minicity_common.map import load_map
            private = {"intersection_id": next(iter(load_map(map_name).intersections)), **(extra[0] if extra else {})}
            session.rosrun("intersection_manager", "failure_detector", f"__name:=failure_detector_{label}",
                           f"_model:={model}", f"_map_name:={map_name}", "_send_warnings:=false",
                           *(f"_{k}:={v}" for k, v in private.items()),
                           "_vehicles:=[" + ",".join(n for n, _ in cars) + "]",
                           f"_estimates_topic:=/intersection/{label}/failure_estimates")
        for name, _ in cars:
            session.wait_for_topic(f"/{name}/autonomy/cmd_raw", timeout=90)
        sil = session.launch("launch/sil.launch", cars="[" + ",".join(n for n, _ in cars) + "]",
                             map=map_name, use_sim_time=str(bool(sim_time)).lower(), real_time_factor=rtf,
                             seed=seed, duration=duration_s, camera=str(bool(camera)).lower(),
                             camera_rate=camera_rate, mocap_rate=mocap_rate, sim_cpu_priority=sim_cpu_priority,
                             lockstep=str(bool(lockstep and sim_time)).lower())
        deadline = time.monotonic() + (timeout_s or 60 + 3 * duration_s / max(rtf, 0.1))
        while sil.poll() is None:
            if time.monotonic() > deadline:
                raise TimeoutError(f"SIL session did not finish within {timeout_s} s; logs in {session.tmp}")
            if progress is not None:
                progress(session)
            time.sleep(1.0)
        if sil.returncode not in (0,):
            raise RuntimeError(f"sil.launch exited with {sil.returncode}:\n{Path(sil.log_path).read_text()[-3000:]}")
        errors = session.callback_errors()
        if errors and callback_errors is None:
            raise RuntimeError(f"{len(errors)} callbacks raised during the session, first: {errors[:3]}; "
                               f"logs in {bag_prefix.parent / 'ros_logs'}")
        if callback_errors is not None:
            callback_errors.extend(errors)
        time.sleep(1.0)
        session.stop(recorder)
        bags = sorted(set(bag_prefix.parent.glob(bag_prefix.name + "*.bag")) - earlier)
        active = sorted(bag_prefix.parent.glob(bag_prefix.name + "*.bag.active"))
        if active or not bags:
            raise RuntimeError(f"rosbag record left {active or 'no bag'}; logs in {session.tmp}")
        return bags
    except BaseException:
        shutil.copytree(session.tmp, bag_prefix.parent / "ros_logs", dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns("*.bag", "*.active"))
        raise
    finally:
        session.close()
