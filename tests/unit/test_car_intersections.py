"""The car step talks to the intersection its route approaches (issue 15): on the city map the
next box on the route names the intersection, its approach lane picks the light, only a fresh
light reaches the planner, and requests go only to intersections under reservation control."""
import math

import numpy as np
import pytest

from minicity_autonomy.car_step import CarStep, load_autonomy_params
from minicity_common.map import load_map
from minicity_common.traffic_light import ApproachLight


@pytest.fixture(scope="module")
def city():
    return load_map("city")


def _drive_ticks(car, city, lane_id, before_line_m, t0, n, on_tick, reserve=None):
    x, y, yaw = city.pose_at(lane_id, city.lanes[lane_id].length - before_line_m)
    off = car.params.localization.body_offset_x
    outs = []
    for k in range(n):
        t = t0 + 0.05 * k
        car.on_pose(t, x + off * math.cos(yaw), y + off * math.sin(yaw), yaw)
        car.on_perceived(t, [])
        on_tick(t)
        outs.append(car.step(t, reserve))
    return outs


def test_the_light_of_the_approach_reaches_the_planner_only_while_fresh(city):
    car = CarStep(city, load_autonomy_params(), np.random.default_rng(0))
    approach = city.intersections["I2"].approach_of_arm("west").lane_id
    other = city.intersections["I2"].approach_of_arm("east").lane_id
    asked = []

    def beat(t):
        lights = {approach: ApproachLight("green", 5.0, t), other: ApproachLight("red", 5.0, t)}
        car.client.on_signal(t, "I2", "signal", lights)
        car.client.on_heartbeat(t, "detector", True, "I2")

    outs = _drive_ticks(car, city, approach, 1.2, 1.0, 10, beat, reserve=lambda r: asked.append(r) or None)
    assert car.next_intersection() == ("I2", approach)
    assert outs[-1].intersection_id == "I2" and outs[-1].light.colour == "green"
    assert outs[-1].light.time_to_change_s == pytest.approx(5.0)
    assert asked == [] and outs[-1].request is None                  # a light takes no reservations
    # the light dies: two seconds later the planner gets None (it holds at a signalized line)
    outs = _drive_ticks(car, city, approach, 1.2, 3.5, 5, lambda t: None)
    assert all(o.light is None for o in outs) and outs[-1].intersection_id == "I2"


def test_requests_go_to_the_intersection_under_reservation_control(city):
    car = CarStep(city, load_autonomy_params(), np.random.default_rng(1))
    approach = city.intersections["I1"].approach_of_arm("south").lane_id
    asked = []

    def beat(t):
        car.client.on_signal(t, "I1", "reservation", {})
        car.client.on_signal(t, "I2", "signal", {})

    outs = _drive_ticks(car, city, approach, 1.2, 1.0, 10, beat,
                        reserve=lambda r: asked.append(r) or (True, 4, r.arrival_time + 10.0))
    assert asked and {r.intersection_id for r in asked} == {"I1"} and asked[0].entry_lane == approach
    assert outs[-1].light is None and car.client.permission(1.45) is True
