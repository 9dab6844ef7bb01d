"""The SIL clock waits for the cars' stamped outputs (lockstep), never for a dead node."""
import struct

import pytest

from minicity_common.params import ParameterError
from minicity_sim.lockstep import Lockstep, LockstepParams, header_stamp


def test_header_stamp_is_read_from_the_serialized_message():
    from io import BytesIO
    import rospy
    from minicity_msgs.msg import LaneLines
    msg = LaneLines()
    msg.header.stamp = rospy.Time(12, 345000000)
    buff = BytesIO()
    msg.serialize(buff)
    assert header_stamp(buff.getvalue()) == pytest.approx(12.345)
    assert header_stamp(b"\x00" * 5) != header_stamp(b"\x00" * 5)     # too short: NaN


def test_the_clock_waits_for_a_lagging_car_and_not_for_a_dead_one():
    lock = Lockstep(LockstepParams(enabled=True, max_lag_s=0.2, max_wait_s=1.0))
    assert lock.may_advance(5.0, wall=0.0)                      # nothing heard yet: free run
    lock.heard("car1", "lane_lines", 4.95)
    lock.heard("car2", "lane_lines", 4.70)
    assert lock.behind(5.0) == [("car2", "lane_lines")]
    assert not lock.may_advance(5.0, wall=10.0)
    assert not lock.may_advance(5.0, wall=10.5)
    lock.heard("car2", "lane_lines", 4.90)                      # caught up
    assert lock.may_advance(5.0, wall=10.6) and lock.held_wall_s == pytest.approx(0.6)
    # car2's detector dies: after max_wait_s the clock goes on, and no longer waits for it
    lock.heard("car1", "lane_lines", 5.45)
    assert not lock.may_advance(5.5, wall=20.0)
    assert lock.may_advance(5.5, wall=21.0) and lock.stalled == [("car2", "lane_lines")]
    lock.heard("car1", "lane_lines", 9.95)
    assert lock.may_advance(10.0, wall=22.0)
    lock.heard("car2", "lane_lines", 9.0)                       # back: waited for again
    assert not lock.may_advance(10.0, wall=23.0)
    lock.heard("car2", "lane_lines", 8.0)                       # an older stamp does not count
    assert lock.behind(10.0) == [("car2", "lane_lines")]


def test_lockstep_off_never_holds_and_bad_parameters_are_refused():
    lock = Lockstep(LockstepParams(enabled=False))
    lock.heard("car1", "lane_lines", 0.0)
    assert lock.may_advance(100.0, wall=0.0)
    with pytest.raises(ParameterError, match="max_lag_s"):
        LockstepParams(max_lag_s=0.0).validate("sim/lockstep")
    with pytest.raises(ParameterError, match="relative topic names"):
        LockstepParams(topics=["/car1/lane_lines"]).validate("sim/lockstep")
