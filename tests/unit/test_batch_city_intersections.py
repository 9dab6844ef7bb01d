"""The batch city runs one intersection computer per intersection of the map, with the step
functions the nodes use (issue 15): on the city map three signal controllers whose lights reach each
car step as the node's latched signal_state does; on the figure-eight one reservation manager."""
import pytest

from intersection_manager.intersection_step import ReservationStep, SignalControllerStep
from intersection_manager.signal_plan import FixedTimeSignal
from minicity_experiments.batch_city import BatchCity


def test_city_lights_reach_the_cars_of_each_intersection():
    from minicity_common.map import load_map
    city = load_map("city")
    a1 = city.intersections["I1"].approach_of_arm("west").lane_id
    a2 = city.intersections["I2"].approach_of_arm("west").lane_id
    spawns = [(a1, city.lanes[a1].length - 2.5), (a2, city.lanes[a2].length - 2.5)]
    bc = BatchCity([("c1", "nominal"), ("c2", "nominal")], None, seed=3, scenario=spawns, city_map=city,
                   intersection_id="I1", lane_observation=False)
    assert set(bc.intersections) == {"I1", "I2", "I3"}
    assert all(isinstance(c, SignalControllerStep) for c in bc.controllers.values())
    assert bc.manager is None and bc.reservation_step is None
    bc.run(4.0, stop_when=None)
    t = bc.world.t
    for i, (iid, lane) in enumerate((("I1", a1), ("I2", a2))):
        out = bc.fleet.outputs[i].car
        assert out.intersection_id == iid
        expected = FixedTimeSignal.from_map(city, iid).state(out.light.stamp)[lane]
        assert out.light.colour == expected.colour and t - out.light.stamp <= 0.5 + 1e-6
        assert bc.clients[i].control(iid) == "signal"
    assert bc.result.requests == []                      # nobody asks a light for a reservation


def test_figure_eight_keeps_its_reservation_manager():
    bc = BatchCity([("a", "nominal"), ("b", "nominal")], None, seed=0, lane_observation=False)
    assert list(bc.controllers) == ["I0"] and isinstance(bc.controllers["I0"], ReservationStep)
    assert bc.reservation_step is bc.controllers["I0"] and bc.manager is bc.reservation_step.manager
    res = bc.run(40.0)
    assert res.requests and {r["intersection"] for r in res.requests} == {"I0"}
    assert res.releases and {r["intersection"] for r in res.releases} == {"I0"}
    assert all(r["freed"] == 1 for r in res.releases)
