"""RViz marker data of the intersection computer (vehicles, trails, signals)."""
import math

import numpy as np
import pytest

from minicity_common.map import load_map
from intersection_manager import markers
from intersection_manager.online import Estimate
from intersection_manager.reservations import ReservationManager


@pytest.fixture(scope="module")
def scene():
    city = load_map("minicity")
    rm = ReservationManager(city, "I0", known_vehicles=["ok"])
    rm.request("ok", "south_to_west", "straight", 10.0, 0.5, now=5.0)
    rm.flag_unsafe("bad", "north_to_east", 5.0)
    window = np.column_stack([np.linspace(0, 1.9, 20), np.full(20, 2.0), np.zeros(20)])
    estimates = [Estimate("bad", 0.93, True, 10.0, window), Estimate("ok", 0.04, False, 10.0, window + [0, 1, 0])]
    poses = {"bad": (1.95, 2.0, 0.0), "ok": (1.95, 3.0, math.pi / 2), "new": (5.0, 5.0, 0.0)}
    return estimates, poses, rm.signal_state(6.0), window


def by_key(specs):
    return {(s.ns, s.id): s for s in specs}


def test_vehicle_spheres_labels_trails(scene):
    estimates, poses, _, window = scene
    specs = by_key(markers.marker_specs(estimates, poses))
    bad, ok, new = (markers.stable_id(v) for v in ("bad", "ok", "new"))
    assert specs[("vehicles", bad)].color == markers.RED
    assert specs[("vehicles", ok)].color == markers.GREEN
    assert specs[("vehicles", new)].color == markers.GREY           # no estimate yet (warm-up)
    assert specs[("vehicles", ok)].position == (1.95, 3.0, markers.Z_M)
    assert specs[("vehicles", ok)].yaw == pytest.approx(math.pi / 2)
    assert specs[("labels", bad)].text == "bad 0.93"
    assert specs[("labels", new)].text == "new warm-up"
    trail = specs[("trails", bad)]
    assert trail.type == markers.LINE_STRIP
    np.testing.assert_allclose(np.array(trail.points)[:, :2], window[:, :2])
    assert ("trails", new) not in specs
    # hysteresis: a flagged car is drawn red even when this tick's probability is low
    specs = by_key(markers.marker_specs(estimates, poses, flagged={"ok"}))
    assert specs[("vehicles", ok)].color == markers.RED


def test_signal_cubes_on_the_stop_lines(scene):
    _, _, signals, _ = scene
    cubes = [s for s in markers.marker_specs([], {}, signals) if s.ns == "signals"]
    assert len(cubes) == 4 and all(c.type == markers.CUBE for c in cubes)
    assert {c.color for c in cubes} == {markers.AMBER}                # a flagged vehicle: warning
    west = next(c for c in cubes if c.id == markers.stable_id("south_to_west"))
    assert west.position[:2] == pytest.approx((-1.1, -0.18))
    assert west.scale[1] == pytest.approx(0.36)                       # spans the lane


def test_build_marker_array_is_a_real_message(scene):
    pytest.importorskip("visualization_msgs.msg")
    from visualization_msgs.msg import Marker, MarkerArray
    estimates, poses, signals, window = scene
    arr = markers.build_marker_array(estimates, poses, signals, frame_id="world")
    assert isinstance(arr, MarkerArray)
    assert len(arr.markers) == len(markers.marker_specs(estimates, poses, signals))
    assert all(m.header.frame_id == "world" and m.action == Marker.ADD for m in arr.markers)
    sphere = next(m for m in arr.markers if m.ns == "vehicles" and m.id == markers.stable_id("ok"))
    assert sphere.type == Marker.SPHERE
    assert (sphere.pose.orientation.z, sphere.pose.orientation.w) == pytest.approx(
        (math.sin(math.pi / 4), math.cos(math.pi / 4)))
    trail = next(m for m in arr.markers if m.ns == "trails" and m.id == markers.stable_id("bad"))
    assert trail.type == Marker.LINE_STRIP and len(trail.points) == 20
    assert trail.points[-1].x == pytest.approx(window[-1, 0])
    assert sphere.lifetime.to_sec() == pytest.approx(1.5)
    # serialises (what rospy would do on publish)
    from io import BytesIO
    buf = BytesIO()
    arr.serialize(buf)
    assert buf.tell() > 0
