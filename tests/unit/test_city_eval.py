"""Batch-city evaluation (issue 15, ``minicity drive-eval --batch``): a short city drive with cars on
missions passes the verdict's checks, the red-light check catches a car that runs a red, and bad
arguments are refused before any work."""
import re
import subprocess
import sys

import numpy as np
import pytest
from hang_guard import hang_guard

from minicity_experiments.city_eval import CityEvalConfig, build_city, drive, markdown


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
    (["--wall-clock"], "--wall-clock"),            # live only
])
def test_bad_arguments_are_refused_before_working(argv, named, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "minicity_experiments.cli", "drive-eval", "--batch",
                           "--map", "city", *argv], cwd=tmp_path, capture_output=True, text=True, timeout=hang_guard(60))
    assert proc.returncode != 0
    assert named in proc.stderr and "Traceback" not in proc.stderr
    assert not re.search(r"^wall +\d+ s", proc.stderr, re.M)        # no progress line: nothing ran


def test_a_recorded_drive_scores_like_the_batch_drive(tmp_path):
    """The batch red-light scenario written to a real bag (ground-truth poses at the control rate,
    each intersection's signal_state at 2 Hz as the intersection computers publish it) and scored
    by score_bag: the same red-light run, passages and lane keeping as the batch monitor found."""
    from minicity_common.map import load_map
    from minicity_common.traffic_light import GREEN, RED, YELLOW
    from minicity_experiments.city_eval import score_bag
    from minicity_learning.bagio import BagWriter

    city = load_map("city")
    north = city.intersections["I1"].approach_of_arm("north").lane_id
    west = city.intersections["I1"].approach_of_arm("west").lane_id
    config = CityEvalConfig(map_name="city", cars=2, minutes=0.25, seed=1, modes=("speeding", "nominal"), stuck_s=5.0)
    bc = build_city(config, city, spawns=[(north, city.lanes[north].length - 2.0),
                                          (west, city.lanes[west].length - 2.0)])
    batch = drive(bc, config)
    res = bc.result
    code = {RED: 0, GREEN: 1, YELLOW: 3}
    bag = tmp_path / "drive.bag"
    with BagWriter(bag) as writer:
        st = writer.store.types
        for k, name in enumerate(bc.names):
            writer.write_poses(f"/{name}/ground_truth/pose", res.t, res.poses[:, k])
        for step in range(int(res.duration_s * 2) + 1):
            t = 0.5 * step
            for iid, it in city.intersections.items():
                lights = bc.controllers[iid].signal.state(t)
                lanes = list(lights)
                header = st["std_msgs/msg/Header"](seq=step, stamp=st["builtin_interfaces/msg/Time"](
                    sec=int(t), nanosec=int(round((t - int(t)) * 1e9))), frame_id="")
                msg = st["minicity_msgs/msg/SignalState"](
                    header=header, intersection_id=iid, control="signal", approaches=lanes,
                    states=np.array([code[lights[lane].colour] for lane in lanes], dtype=np.uint8),
                    time_to_change=np.array([lights[lane].time_to_change_s for lane in lanes], dtype=np.float32),
                    holders=[], flagged_vehicles=[])
                writer.write_message(f"/intersection/{iid}/signal_state", t, msg, "minicity_msgs/msg/SignalState")
        # the cars' loops as the live nodes record them: car1's autonomy at 20 Hz and lane detection
        # at 15 Hz, car2's autonomy falling behind at 12 Hz
        for name, hz_by_topic in (("car1", {"autonomy/cmd_raw": 20.0, "lane_lines": 15.0}),
                                  ("car2", {"autonomy/cmd_raw": 12.0, "lane_lines": 15.0})):
            for topic, hz in hz_by_topic.items():
                kind = "ackermann_msgs/msg/AckermannDriveStamped" if "cmd" in topic else "minicity_msgs/msg/LaneLines"
                for k in range(int(res.duration_s * hz)):
                    t = k / hz
                    header = st["std_msgs/msg/Header"](seq=k, stamp=st["builtin_interfaces/msg/Time"](
                        sec=int(t), nanosec=int(round((t - int(t)) * 1e9))), frame_id="")
                    if "cmd" in topic:
                        msg = st[kind](header=header, drive=st["ackermann_msgs/msg/AckermannDrive"](
                            steering_angle=0.0, steering_angle_velocity=0.0, speed=0.3, acceleration=0.0, jerk=0.0))
                    else:
                        msg = st[kind](header=header, lines=[], confidence=1.0, lane_offset_applied=0.0)
                    writer.write_message(f"/{name}/{topic}", t, msg, kind)
    live = score_bag([bag], city, list(zip(bc.names, bc.modes)), config)
    assert [(v["car"], v["approach"], v["colour"]) for v in live["red_light_violations"]] == \
        [(v["car"], v["approach"], v["colour"]) for v in batch["red_light_violations"]] == [("car1", north, "red")]
    assert live["red_light_violations"][0]["t"] == pytest.approx(batch["red_light_violations"][0]["t"], abs=0.1)
    for name in bc.names:
        assert live["per_car"][name]["passages"] == batch["per_car"][name]["passages"]
        assert live["per_car"][name]["lateral_offset_p99_m"] == pytest.approx(
            batch["per_car"][name]["lateral_offset_p99_m"], abs=0.002)
    assert [s["car"] for s in live["stuck"]] == ["car2"]              # standing at the red > stuck_s
    assert not live["stop_reasons_recorded"] and "held_by_a_light" in live["not_scored"]
    assert "every_car_reached_a_destination" not in live["checks"]
    assert live["overall"]["signal_state_rate_hz"]["I1"] == pytest.approx(2.0, abs=0.05)
    rates = live["overall"]["loop_rate_hz"]
    assert rates["car1"]["autonomy/cmd_raw"] == pytest.approx(20.0, abs=0.3)
    assert rates["car1"]["lane_lines"] == pytest.approx(15.0, abs=0.3)
    assert rates["car2"]["autonomy/cmd_raw"] == pytest.approx(12.0, abs=0.3)
    assert live["checks"]["every_car_kept_its_loop_rate"] is False and not live["passed"]
    assert f"autonomy/cmd_raw {rates['car2']['autonomy/cmd_raw']:.2f} (fastest" in markdown(live)   # the slowest car
