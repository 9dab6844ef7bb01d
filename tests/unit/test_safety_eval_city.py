"""minicity safety-eval on the city: the red-light scenario and a tiny four-car evaluation."""
import json

import numpy as np
import pytest

from intersection_manager.signal_plan import FixedTimeSignal
from minicity_common.map import load_map
from minicity_experiments import cli_safety_eval as se
from minicity_experiments.driver import AutonomyDriver
from minicity_experiments.signal_crossing import SignalCrossingScenario
from test_safety_eval import FastCarDetector      # the figure-eight test's stub (pytest puts tests/unit on sys.path)


@pytest.fixture(scope="module")
def city():
    return load_map("city")


def _drivers(city, modes):
    return [AutonomyDriver(city, m, np.random.default_rng(k)) for k, m in enumerate(modes)]


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_scenario_sends_the_failing_car_into_a_red_light_across_a_green(city, seed):
    drivers = _drivers(city, ["nominal", "speeding", "nominal", "nominal", "nominal"])
    spawns, routes, info = SignalCrossingScenario()(city, drivers, np.random.default_rng(seed))
    it = city.intersections[info["intersection"]]
    signal = FixedTimeSignal.from_map(city, it.id)
    lane_a, lane_b = info["approaches"]
    arm_a, arm_b = it.approach(lane_a).arm, it.approach(lane_b).arm
    green = info["green_start_s"]
    assert signal.approach_state(arm_a, green + 0.1).colour == "green"
    assert signal.approach_state(arm_a, green - 0.1).colour == "red"
    # B arrives while its own light is red and after A's green started
    t_b = info["target_arrival_s"][1]
    assert t_b > green and signal.approach_state(arm_b, t_b).colour == "red"
    assert abs(abs(np.remainder(it.arms[arm_a] - it.arms[arm_b] + np.pi, 2 * np.pi) - np.pi) - np.pi / 2) < 0.1
    # both cross the box on paths that cross or merge
    from scipy.spatial import cKDTree
    path_a, path_b = city.lanes[routes[0][1]].centerline, city.lanes[routes[1][1]].centerline
    assert cKDTree(path_a).count_neighbors(cKDTree(path_b), 0.3) > 0
    assert routes[0][0] == lane_a and routes[1][0] == lane_b
    # five cars, spread out, none in a box, mission cars off the two crossing approaches
    assert len(spawns) == 5 and len(info["roles"]) == 5
    xy = np.array([city.pose_at(lid, s)[:2] for lid, s in spawns])
    assert not city.in_intersection_many(xy).any()
    gaps = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))[np.triu_indices(5, 1)]
    assert gaps.min() >= 0.85
    for (lid, _), role, drv in zip(spawns, info["roles"], drivers):
        if role == "mission":
            assert lid not in (lane_a, lane_b) and drv.planner.mission is not None
        else:
            assert drv.planner.mission is None
    assert info["roles"][:2] == ["cross_traffic", "red_light_runner"]


def test_scenario_refuses_a_map_without_signals():
    figure_eight = load_map("minicity")
    with pytest.raises(ValueError, match="no signal plan"):
        SignalCrossingScenario(intersections=("I0",))(figure_eight, _drivers(figure_eight, ["nominal", "speeding"]),
                                                      np.random.default_rng(0))


def test_tiny_city_safety_eval(tmp_path):
    # a green early in the session (I3's south approach at 9 s) keeps the two sessions short
    report = se.safety_eval(1, ["speeding"], FastCarDetector(), seed=3, workers=2, map_name="city", cars=4,
                            detector_params={"L": 4}, duration_s=40.0,
                            scenario=SignalCrossingScenario(green_window_s=(5.0, 12.0)))
    assert report["map"] == "city" and report["cars"] == 4
    off, on = report["sessions"]
    assert (off["warnings"], on["warnings"]) == (False, True)
    for s in (off, on):
        assert s["scenario"]["roles"][:2] == ["cross_traffic", "red_light_runner"]
        assert len(s["scenario"]["spawns"]) == 4
        assert s["failing_entry_colour"] == "red"                # B ran its red light
        assert s["nominal_red_entries"] == []                    # no nominal car did
    # without warnings B shares the box with a nominal car (or hits one): a real threat
    assert off["threatened"] or off["collision"]
    # the stub sees the speeding car; car A is warned before B reaches the box and is never flagged
    assert on["flagged_before_box"] and on["lead_time_s"] > 0 and not on["nominal_flagged"]
    assert not on["collision"]
    c = report["per_mode"]["speeding"]["city"]
    assert c["threatened_off"] == int(off["threatened"] or off["collision"])
    assert c["failing_ran_red_off"] == 1
    table = se.markdown_table(report).strip().splitlines()
    assert table[0].startswith("Safety evaluation on map `city`") and "4 cars per session" in table[0]
    assert table[2].startswith("| mode | runs | B threatened (off) | B ran red (off) | collisions off")
    assert table[4].startswith("| speeding | 1 |") and table[5].startswith("| **all** | 1 |")
    json.dumps(report, default=float)


def test_city_arguments_are_checked():
    with pytest.raises(ValueError, match="--cars"):
        se.safety_eval(1, ["speeding"], FastCarDetector(), map_name="minicity", cars=4)
    with pytest.raises(ValueError, match="--cars"):
        se.safety_eval(1, ["speeding"], FastCarDetector(), map_name="city", cars=1)
    with pytest.raises(ValueError, match="--map"):
        se.safety_eval(1, ["speeding"], FastCarDetector(), map_name="atlantis", cars=4)
