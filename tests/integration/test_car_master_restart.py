"""A car's nodes after a ROS master restart (issue 14, hole 2): rospy never re-registers with a new
master, so each car node exits loudly and roslaunch's respawn brings it back registered.

Its own private master (this test restarts it; the suite's session master is not touched), the real
car.launch, the real roscore; the checks use the master's XML-RPC API and a real `rostopic echo`.
"""
import time

import pytest

from minicity_experiments.ros_session import RosSession

pytestmark = pytest.mark.ros

CAR_NODES = ("/car1/failure_manager", "/car1/lane_detector", "/car1/autonomy", "/car1/noisy_driver",
             "/car1/command_mux")


def _registered(session) -> set:
    import rosgraph
    try:
        publishers, subscribers, services = rosgraph.Master("/restart_check", master_uri=session.uri).getSystemState()
    except Exception:
        return set()
    return {node for _, nodes in publishers + subscribers + services for node in nodes}


def _wait_registered(session, nodes, timeout):
    deadline = time.time() + timeout
    while time.time() < deadline:
        missing = set(nodes) - _registered(session)
        if not missing:
            return set()
        time.sleep(0.5)
    return missing


def test_car_nodes_come_back_registered_after_a_master_restart():
    session = RosSession()
    try:
        car = session.launch("launch/car.launch", car="car1")
        missing = _wait_registered(session, CAR_NODES, 60)
        assert not missing, f"car nodes never registered: {missing}\n{session.log_tail()}"
        session.crash(session.master)              # roscore and its rosmaster, as a power loss would
        time.sleep(2.0)
        session.master = session.popen(["roscore", "-p", str(session.port)], name="roscore-restarted")
        session._wait_master()
        missing = _wait_registered(session, CAR_NODES, 60)
        assert not missing, f"after the master restart these car nodes are not registered: {missing}\n" + \
            session.log_tail()
        assert car.poll() is None, "car.launch went down instead of respawning its nodes"
        # the respawned mux serves the new master: its selection topic reaches a real rostopic echo
        out = session.rostopic_echo("/car1/mux/selected", timeout=30)
        assert "data:" in out, out
        log = session.log_tail(200000)
        assert "the ROS master restarted" in log, "the nodes did not say why they exited"
    finally:
        session.close()
