"""Batch-city evaluation (issue 15, ``minicity drive-eval --batch``): a short city drive with cars on
missions passes the verdict's checks, the red-light check catches a car that runs a red, and bad
arguments are refused before any work."""
import subprocess
import sys

import pytest

from minicity_experiments.city_eval import CityEvalConfig, build_city, drive


def test_short_city_drive_on_missions_is_safe_and_reaches_destinations():
    config = CityEvalConfig(map_name="city", cars=4, minutes=3.0, seed=0)
    result = drive(build_city(config), config)
    o = result["overall"]
    assert result["checks"]["no_collision_among_nominal_cars"] and o["collisions_all"] == 0
    assert o["deadlocks"] == 0 and o["stuck_cars"] == 0
    assert o["red_light_violations_nominal"] == 0 and o["yellow_violations_nominal"] == 0
    assert o["road_departures_nominal"] == 0
    assert o["destinations_min_per_car"] >= 1                       # every car reached a destination
    assert all(o["passages"][r] > 0 for r in ("I1", "I2", "I3", "R1"))   # the fleet used every box and the ring
    assert o["lateral_offset_p99_m_max"] < 0.03
    assert o["sim_s"] == pytest.approx(180.0)
    # the cars did wait at red lights (the check above is not vacuous)
    assert any(c["time_share_by_stop_reason"].get("red_light", 0) > 0 for c in result["per_car"].values())


def test_a_car_running_a_red_light_is_counted_and_a_nominal_one_stops():
    from minicity_common.map import load_map

    city = load_map("city")
    north = city.intersections["I1"].approach_of_arm("north").lane_id   # red from 0 to 21 s (phase 2 of 4)
    west = city.intersections["I1"].approach_of_arm("west").lane_id     # red from 0 to 42 s
    config = CityEvalConfig(map_name="city", cars=2, minutes=0.25, seed=1, modes=("speeding", "nominal"), stuck_s=5.0)
    bc = build_city(config, city, spawns=[(north, city.lanes[north].length - 2.0),
                                          (west, city.lanes[west].length - 2.0)])
    assert bc.controllers["I1"].signal.state(0.0)[north].colour == "red"
    result = drive(bc, config)
    runs = result["red_light_violations"]
    assert [v["car"] for v in runs] == ["car1"] and runs[0]["approach"] == north and runs[0]["colour"] == "red"
    assert runs[0]["t"] < 15.0
    assert result["overall"]["red_light_violations_nominal"] == 0
    assert result["checks"]["no_red_light_violation"]               # only nominal cars count for the verdict
    assert result["per_car"]["car2"]["time_share_by_stop_reason"].get("red_light", 0) > 0.5
    # standing at the red for longer than stuck_s (5 s here) is reported, with what held the car
    assert [(s["car"], s["reason"]) for s in result["stuck"]] == [("car2", "red_light")]
    assert not result["checks"]["no_deadlock"] and result["overall"]["deadlocks"] == 0   # car1 kept moving


@pytest.mark.parametrize("argv, named", [
    (["--cars", "0"], "--cars"),
    (["--minutes", "-2"], "--minutes"),
    (["--map", "no_such_map"], "--map"),
    (["--modes", "nominal,flying"], "--modes"),
    (["--rtf", "2"], "--rtf"),
    (["--deadlock-s", "0"], "--deadlock-s"),
    (["--json", "no_such_dir/r.json"], "--json"),
])
def test_bad_arguments_are_refused_before_working(argv, named, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "minicity_experiments.cli", "drive-eval", "--batch",
                           "--map", "city", *argv], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0
    assert named in proc.stderr and "Traceback" not in proc.stderr
    assert "wall" not in proc.stderr                                 # no progress line: nothing ran
