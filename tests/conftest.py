"""Shared pytest fixtures: a real ROS master per test session and an in-process rospy node."""
import os
import re
from pathlib import Path

import pytest

from minicity_experiments.ros_session import ROOT, RosSession

SHARED = ROOT.parent / "shared"


def _xdist_group_of(path: Path):
    """The ``pytest.mark.xdist_group("...")`` a test module declares in its source, or None."""
    try:
        found = re.search(r"xdist_group\(\"([^\"]+)\"\)", path.read_text())
    except OSError:
        return None
    return found.group(1) if found else None


def pytest_xdist_make_scheduler(config, log):
    """Under pytest-xdist (``make test``: ``-n 2``) a module runs whole on one worker, so its
    module-scoped fixtures (a recorded session, a launched intersection computer) start once, and
    the modules marked ``xdist_group("live_sil")`` (closed-loop sessions with cameras at x1, and the
    hardware drivers' real-time deadlines) run one after another on one worker. xdist's own ``--dist loadgroup`` cannot do this with pytest 9: it
    renames ``item._nodeid``, which pytest 9 no longer reads. The controller never collects, so the
    group is read from the module's source."""
    from xdist.scheduler import LoadScopeScheduling

    groups = {}

    class ModuleOrGroupScheduling(LoadScopeScheduling):
        def _split_scope(self, nodeid):
            module = nodeid.split("::", 1)[0]
            if module not in groups:
                groups[module] = _xdist_group_of(Path(config.rootpath) / module) or module
            return groups[module]

    return ModuleOrGroupScheduling(config, log)


@pytest.fixture(scope="session")
def ros():
    """A private ROS master on a free port (ROS_HOME and logs in a temp dir), torn down by PID."""
    session = RosSession()
    os.environ.update({k: session.env[k] for k in ("ROS_MASTER_URI", "ROS_HOSTNAME", "ROS_HOME", "ROS_LOG_DIR")})
    yield session
    session.close()


@pytest.fixture(scope="session")
def rospy_node(ros):
    """rospy initialised once in the test process against the session master."""
    import rospy
    rospy.init_node("pytest", anonymous=True, disable_signals=True)
    yield rospy
    rospy.signal_shutdown("tests done")


@pytest.fixture
def ros_procs(ros):
    """Processes started in one test (``ros_procs.launch(...)``), stopped when the test ends."""
    started = []

    class Starter:
        def launch(self, launch_file, **args):
            p = ros.launch(launch_file, **args)
            started.append(p)
            return p

        def rosrun(self, package, node, *argv):
            p = ros.rosrun(package, node, *argv)
            started.append(p)
            return p

    yield Starter()
    ros.stop(*started)
    ros.run(["rosparam", "delete", "/use_sim_time"])


@pytest.fixture(scope="session")
def shared_dir():
    if not SHARED.is_dir():
        pytest.fail(f"{SHARED} is missing: the tests read the shared third-party data beside the checkout")
    return SHARED


@pytest.fixture(scope="session")
def speed_detector(tmp_path_factory):
    """A speed-threshold baseline at 0.4 m/s as a checkpoint file: a car at 0.5 m/s is unsafe, a
    parked one is not (the intersection tests' predictable detector)."""
    from intersection_manager.baselines import ThresholdBaseline

    det = ThresholdBaseline("speed-threshold")
    det.params = {"reduce": "mean", "threshold": 0.4, "val_accuracy": 1.0}
    path = tmp_path_factory.mktemp("det") / "speed-threshold.json"
    det.save(path)
    return path
