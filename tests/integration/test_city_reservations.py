"""Three nominal cars cross the intelligent intersection with reservations through the real nodes
(short version of `minicity drive-eval --cars 3 --minutes 5 --intersection gru`, issues 4 and 8):
no collision, no road departure, no deadlock (every car keeps driving, the cars cross on grants and
release them). At x1 on sim time: three cars' camera rendering and lane detection plus the
intersection computer take about one of this machine's two cores.
"""
import pytest

from minicity_learning.bagio import read_messages
from minicity_experiments.cli_drive_eval import evaluate_bag, read_bag_topics
from minicity_experiments.ros_session import run_sil_session
from minicity_common.map import load_map

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.xdist_group("live_sil")]

CARS = [("car1", "nominal"), ("car2", "nominal"), ("car3", "nominal")]


def test_three_nominal_cars_cross_with_reservations(tmp_path):
    bags = run_sil_session(CARS, 75.0, tmp_path / "city", rtf=1.0, seed=4, map_name="minicity",
                           route_mode="scripted",
                           intersection={"model": "gru", "vehicles": "[car1,car2,car3]"})
    result = evaluate_bag(bags[0], load_map("minicity"), [n for n, _ in CARS])
    assert result["collisions"] == [], result["collisions"]
    for name, m in result["cars"].items():
        assert m["road_departures"] == 0 and m["off_road_fraction"] == 0.0, (name, m)
        assert m["distance_m"] > 8.0, (name, m)          # nobody stuck at a stop line
        assert m["lateral_offset_p99_m"] < 0.05, (name, m)
    topics = read_bag_topics(bags[0])
    assert "/intersection/I0/release" in topics and "/intersection/I0/signal_state" in topics
    released = {msg.vehicle_id for _, msg in read_messages(bags[0], "/intersection/I0/release")}
    assert len(released) >= 2, released                 # crossings happened on (released) grants
    assert sum(m["passages"] for m in result["cars"].values()) >= 3
