"""Two nominal cars on missions drive the city live through the real nodes for 60 s at x1, camera
and lane detection in the loop, one intersection computer (light + GRU detector) per intersection,
recorded with the real rosbag record and scored from the bag with the batch city's definitions
(:func:`minicity_experiments.city_eval.score_bag`; short version of
``minicity drive-eval --map city --cars 6 --minutes 10``, issue 15): no collision, no red-light or
yellow violation by a nominal car, no deadlock, lane keeping p99 < 5 cm, the cars moved, every
intersection's signal_state recorded at about its 2 Hz, the cars' stop reasons and mission
progress recorded.
"""
import pytest

from minicity_common.map import load_map
from minicity_experiments.city_eval import CityEvalConfig, markdown, score_bag
from minicity_experiments.ros_session import run_sil_session

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.xdist_group("live_sil")]

CARS = [("car1", "nominal"), ("car2", "nominal")]


def test_two_cars_drive_the_city_live_and_obey_the_lights(tmp_path):
    city = load_map("city")
    config = CityEvalConfig(map_name="city", cars=len(CARS), minutes=1.0, seed=0, detector="gru", live=True)
    bags = run_sil_session(CARS, 60.0, tmp_path / "city", rtf=1.0, seed=0, map_name="city", camera=True,
                           intersection={"model": "gru"})
    result = score_bag(bags, city, CARS, config)
    print(markdown(result))
    o, checks = result["overall"], result["checks"]
    assert result["stop_reasons_recorded"]
    assert o["sim_s"] > 55.0, o["sim_s"]
    assert checks["no_collision_among_nominal_cars"] and o["collisions_all"] == 0, result["collisions"]
    assert checks["no_red_light_violation"], result["red_light_violations"]
    assert checks["no_yellow_violation"], result["yellow_violations"]
    assert checks["no_deadlock"], (result["deadlocks"], result["stuck"])
    assert checks["no_road_departure"]
    assert "every_car_reached_a_destination" in checks and not result["not_scored"]   # recorded
    for name, car in result["per_car"].items():
        # drove its mission: I1 can hold a car at red for up to 75 s of its 84 s cycle, so 60 s may
        # hold a car for most of the run; a car that moved off its spawn drove more than 3 m
        assert car["distance_m"] > 3.0, (name, car)
        assert car["lateral_offset_p99_m"] < 0.05, (name, car)
        assert "driving" in car["time_share_by_stop_reason"], (name, car)   # plan/status was scored
    assert sum(sum(car["passages"].values()) for car in result["per_car"].values()) >= 2, result["per_car"]
    for iid in (iid for iid, it in city.intersections.items() if it.control == "signal"):
        assert 1.6 <= o["signal_state_rate_hz"][iid] <= 2.6, o["signal_state_rate_hz"]
