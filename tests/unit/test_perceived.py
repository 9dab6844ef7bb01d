"""Perceived cars are placed with the pose at their stamp and seen from the current pose."""
import math

import numpy as np
import pytest

from minicity_autonomy.perceived import PerceivedCars


def test_a_stopped_car_ahead_gets_closer_while_we_drive():
    cars = PerceivedCars()
    assert cars.update(1.0, [(1.0, 0.0, 0.0)], (0.0, 0.0, 0.0))
    # 0.2 s later we are 6 cm further: the stopped car is 0.94 m ahead, not 1.0
    now = cars.in_base_link((0.06, 0.0, 0.0))
    assert now[0, 0] == pytest.approx(0.94) and now[0, 1] == pytest.approx(0.0)


def test_rotation_and_relative_yaw():
    cars = PerceivedCars()
    cars.update(0.0, [(1.0, 0.0, 0.0)], (2.0, 3.0, math.pi / 2))      # seen 1 m ahead, facing north
    assert cars._world[0, :2] == pytest.approx([2.0, 4.0])
    rel = cars.in_base_link((2.0, 3.0, 0.0))                          # we turned to face east
    assert rel[0] == pytest.approx([0.0, 1.0, math.pi / 2])


def test_bad_reports_are_dropped_and_counted():
    cars = PerceivedCars()
    assert not cars.update(1.0, [(1.0, 0.0, 0.0)], None)              # no pose at the stamp
    assert not cars.update(1.0, [(math.nan, 0.0, 0.0)], (0.0, 0.0, 0.0))
    assert cars.stamp is None and cars.dropped == 2
    assert cars.update(2.0, [], (0.0, 0.0, 0.0)) and cars.stamp == 2.0
    assert len(cars.in_base_link((0.0, 0.0, 0.0))) == 0
    assert not cars.update(1.5, [(1.0, 0.0, 0.0)], (0.0, 0.0, 0.0))   # older than the last report
    assert cars.stamp == 2.0 and cars.dropped == 3
    assert np.shape(cars.in_base_link(None)) == (0, 3)
