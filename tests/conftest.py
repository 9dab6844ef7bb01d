"""Shared pytest fixtures: a real ROS master per test session and an in-process rospy node."""
import os
import pytest

from minicity_experiments.ros_session import ROOT, RosSession

SHARED = ROOT.parent / "shared"


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """With pytest-xdist's ``--dist loadgroup`` (``make test``) each module runs on one worker, so its
    module-scoped fixtures (a recorded session, a launched intersection computer) start once; a
    module marked ``xdist_group(...)`` joins that group instead (the live SIL sessions)."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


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
    for p in reversed(started):
        ros.stop(p)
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
