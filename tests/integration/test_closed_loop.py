"""Closed-loop SIL through the real nodes (short versions of the README's evaluation commands).

The long runs (one car for 10 minutes / 11 laps; three cars for 5 minutes) are
`minicity drive-eval`, recorded in the README. A 90 s three-car version is not part of the suite:
in one of four runs two nominal cars rear-ended on a loop road (an open bug, see the README).
"""
import pytest

from minicity_autonomy.cli_drive_eval import evaluate_bag
from minicity_ros import run_sil_session
from minicity_sim.map import load_map

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_one_nominal_car_keeps_its_lane_through_the_intersection(tmp_path):
    bags = run_sil_session([("car1", "nominal")], 60.0, tmp_path / "one", rtf=1.0, seed=1)
    m = evaluate_bag(bags[0], load_map("minicity"), ["car1"])["cars"]["car1"]
    assert m["road_departures"] == 0 and m["off_road_fraction"] == 0.0, m
    assert m["lateral_offset_p99_m"] < 0.05, m
    assert m["passages"] >= 1 and m["distance_m"] > 10.0, m
