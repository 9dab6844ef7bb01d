"""Batch SIL generation: run planning, determinism, labels in the bags, rosbag API, dataset end to end."""
import hashlib
import json

import numpy as np
import pytest

from failure_injection.modes import MODES
from minicity_experiments import generate as gen
from minicity_learning.bagio import read_bag, read_messages

SHORT = 15.0 / 60.0     # 15 s runs


def sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def params(**kw):
    return gen.GenerateParams.from_yaml(gen.DEFAULT_CONFIG, **{"run_minutes": SHORT, **kw})


def test_plan_runs_balanced_over_modes():
    specs = gen.plan_runs(1.0, MODES, n_cars=1, seed=4, run_minutes=5.0)
    assert len(specs) == 12
    assert sum(s.duration_s for s in specs) == pytest.approx(3600.0)
    counts = {m: sum(s.profiles == [m] for s in specs) for m in MODES}
    assert min(counts.values()) >= 2 and max(counts.values()) <= 3
    two = gen.plan_runs(0.5, ["nominal", "speeding"], n_cars=2, run_minutes=5.0)
    assert [s.profiles for s in two[:2]] == [["nominal", "speeding"], ["nominal", "speeding"]]
    assert sum(s.duration_s for s in two) * 2 == pytest.approx(1800.0)
    with pytest.raises(ValueError, match="unknown mode 'flying'"):
        gen.plan_runs(1.0, ["nominal", "flying"])
    with pytest.raises(ValueError, match="hours"):
        gen.plan_runs(0, MODES)


def test_params_errors(tmp_path):
    with pytest.raises(ValueError, match="control_period_s"):
        gen.GenerateParams(control_period_s=0.033)
    with pytest.raises(ValueError, match="handover"):
        gen.GenerateParams(handover="teleport")
    bad = tmp_path / "g.yaml"
    bad.write_text("run_minute: 3\n")
    with pytest.raises(ValueError, match="unknown key"):
        gen.GenerateParams.from_yaml(bad)
    with pytest.raises(ValueError, match=r"g\.yaml: unknown key.*run_minute"):
        gen.GenerateParams.from_yaml(bad)


def test_generate_yaml_documents_every_parameter_with_its_default():
    import dataclasses
    import yaml

    doc = yaml.safe_load(gen.DEFAULT_CONFIG.read_text())
    assert set(doc) == {f.name for f in dataclasses.fields(gen.GenerateParams)}
    assert gen.GenerateParams.from_yaml() == gen.GenerateParams()


def test_bad_seed_workers_and_out_are_refused_before_any_run(tmp_path, monkeypatch):
    monkeypatch.setattr(gen, "simulate_run", lambda *a: pytest.fail("simulated despite a bad argument"))
    for kwargs, message in (({"seed": -1}, "--seed"), ({"workers": 0}, "--workers"), ({"workers": -2}, "--workers")):
        with pytest.raises(ValueError, match=message):
            gen.generate(tmp_path / "out", hours=0.01, modes=["nominal"], progress=False, **kwargs)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="exists and is not a directory"):
        gen.generate(tmp_path / "file", hours=0.01, modes=["nominal"], progress=False)
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def all_modes(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen_all")
    manifest = gen.generate(out, hours=5 * 20.0 / 3600, modes=MODES, seed=11, workers=2,
                            params=params(run_minutes=20.0 / 60), progress=False, echo=lambda *a: None)
    return out, manifest


def test_each_mode_labelled_in_its_bag(all_modes):
    out, manifest = all_modes
    assert manifest["runs_ok"] == 5 and manifest["runs_failed"] == 0
    for run, mode in zip(manifest["runs"], MODES):
        bag = out / run["bag"]
        contents = read_bag(bag)
        assert set(contents.labels) == {"car1"}
        label = contents.labels["car1"]
        assert MODES[int(label.mode[0])] == mode and bool(label.unsafe[0]) == (mode != "nominal")
        msgs = read_messages(bag, "/car1/failure_status")
        assert len(msgs) == 1 and msgs[0][1].profile == mode and msgs[0][1].vehicle_id == "car1"
        drawn = dict(zip(msgs[0][1].param_names, msgs[0][1].param_values))
        assert drawn == pytest.approx(run["cars"][0]["parameters"])
        poses = contents.streams["/vrpn_client_node/car1/pose"]
        assert 0.9 * 2000 <= len(poses) <= 2000                    # 100 Hz minus dropouts
        dt = np.diff(poses.t)
        assert np.all(dt > 0) and np.median(dt) == pytest.approx(0.01, abs=1e-6)
        assert poses.t[0] == pytest.approx(gen.GenerateParams().epoch_s + 0.01, abs=1e-5)
        # header stamp = capture, bag time = delivery: mocap.yaml's 5-10 ms latency lands each frame
        # on the next 10 ms world step
        received = read_bag(bag, time_source="bag").streams["/vrpn_client_node/car1/pose"]
        assert len(received) == len(poses) and np.allclose(received.t - poses.t, 0.01, atol=1e-6)
        cmds = read_messages(bag, "/car1/ackermann_cmd")
        assert len(cmds) == 400                                       # 20 Hz
        assert max(abs(m.drive.speed) for _, m in cmds) > 0.1
    speeding = manifest["runs"][3]["cars"][0]
    nominal = manifest["runs"][0]["cars"][0]
    assert speeding["parameters"]["desired_speed"] > 0.45 > nominal["parameters"]["desired_speed"]


def test_bags_readable_by_ros_rosbag_api(all_modes):
    rosbag = pytest.importorskip("rosbag")
    out, manifest = all_modes
    bag = rosbag.Bag(str(out / manifest["runs"][2]["bag"]))
    try:
        info = bag.get_type_and_topic_info()
        assert info.topics["/vrpn_client_node/car1/pose"].msg_type == "geometry_msgs/PoseStamped"
        assert info.topics["/car1/ackermann_cmd"].msg_type == "ackermann_msgs/AckermannDriveStamped"
        status = [m for _, m, _ in bag.read_messages(topics=["/car1/failure_status"])]
        assert status[0].mode == "lane_shift" and status[0].unsafe
        n = sum(1 for _ in bag.read_messages(topics=["/vrpn_client_node/car1/pose"]))
        assert n == manifest["runs"][2]["cars"][0]["pose_messages"]
    finally:
        bag.close()


def test_manifest_records_runs(all_modes):
    out, manifest = all_modes
    on_disk = json.loads((out / gen.MANIFEST_NAME).read_text())
    assert on_disk["seed"] == 11 and on_disk["car_hours"] == pytest.approx(100 / 3600, abs=1e-4)
    for r in on_disk["runs"]:
        assert r["status"] == "ok" and r["duration_s"] == pytest.approx(20.0)
        assert r["wall_s"] > 0 and r["x_real_time"] > 0
        car = r["cars"][0]
        assert car["distance_m"] > 1.0 and {"handovers", "road_departures", "collisions"} <= set(car)


def test_deterministic_for_a_seed_whatever_the_workers(tmp_path):
    kw = dict(hours=2 * 15.0 / 3600, modes=["periodic", "manual"], params=params(), progress=False)
    a = gen.generate(tmp_path / "a", seed=5, workers=1, **kw)
    b = gen.generate(tmp_path / "b", seed=5, workers=2, **kw)
    c = gen.generate(tmp_path / "c", seed=6, workers=2, **kw)
    for ra, rb, rc in zip(a["runs"], b["runs"], c["runs"]):
        assert sha(tmp_path / "a" / ra["bag"]) == sha(tmp_path / "b" / rb["bag"])
        assert sha(tmp_path / "a" / ra["bag"]) != sha(tmp_path / "c" / rc["bag"])
        assert ra["cars"] == rb["cars"]


def test_failed_run_reported_and_skipped(tmp_path, monkeypatch):
    real = gen._simulate

    def flaky(spec, p, bag_path):
        if spec.index == 1:
            raise RuntimeError("simulated crash")
        return real(spec, p, bag_path)

    monkeypatch.setattr(gen, "_simulate", flaky)
    said = []
    m = gen.generate(tmp_path, hours=2 * 5.0 / 3600, modes=["nominal"], workers=1,
                     params=params(run_minutes=5.0 / 60), progress=False, echo=said.append)
    assert m["runs_ok"] == 1 and m["runs_failed"] == 1
    bad = m["runs"][1]
    assert bad["status"] == "failed" and "simulated crash" in bad["error"]
    assert not (tmp_path / bad["bag"]).exists() and (tmp_path / m["runs"][0]["bag"]).exists()
    assert any("FAILED" in s and "simulated crash" in s for s in said)


def test_camera_in_the_loop_run(tmp_path):
    m = gen.generate(tmp_path, hours=3.0 / 3600, modes=["lane_shift"], workers=1, camera=True,
                     params=params(run_minutes=3.0 / 60), progress=False)
    run = m["runs"][0]
    assert run["status"] == "ok" and run["camera"] and run["lane_frames"] == pytest.approx(45, abs=1)
    assert run["cars"][0]["distance_m"] > 0.3


def test_end_to_end_dataset_has_all_classes(all_modes, tmp_path):
    from minicity_learning.dataset import DatasetParams, build_dataset

    out, manifest = all_modes
    bags = sorted(str(out / r["bag"]) for r in manifest["runs"])
    ds = build_dataset(bags, tmp_path / "ds", DatasetParams(L=10, rate_hz=2.0, intersection_filter=False),
                       echo=lambda *a: None)
    total = {m: sum(ds["counts"][s][m] for s in ds["counts"]) for m in MODES}
    assert all(total[m] > 0 for m in MODES), total


# ---- issue 16: the city-traffic scenario (batch city, missions, failures that start mid-run) ----
def city_params(**kw):
    return params(**{"scenario": "city_traffic", "map_name": "city", "run_minutes": 1.5, "from_start_fraction": 0.0,
                     "recover_fraction": 1.0, "onset_s": [25.0, 30.0], "failure_duration_s": [25.0, 30.0],
                     "severity": [0.2, 0.3], **kw})


def test_city_traffic_failure_starts_and_stops_mid_run_with_its_status(tmp_path):
    kw = dict(hours=3 * 1.5 / 60, modes=["nominal", "periodic", "nominal"], n_cars=3, progress=False,
              params=city_params())
    m = gen.generate(tmp_path / "a", seed=3, workers=1, **kw)
    assert m["runs_ok"] == 1, m["runs"][0].get("traceback")
    run = m["runs"][0]
    bag = tmp_path / "a" / run["bag"]
    failing = run["cars"][1]
    assert failing["mode"] == "periodic" and failing["unsafe"]
    phases = failing["phases"]
    assert [p["profile"] for p in phases] == ["nominal", "periodic", "nominal"]
    onset, end = phases[1]["t"], phases[2]["t"]
    assert 25.0 <= onset <= 30.05 and 25.0 <= end - onset <= 30.1
    assert 0.2 <= phases[1]["severity"] <= 0.3 and failing["parameters"]["severity"] == phases[1]["severity"]
    statuses = read_messages(bag, "/car2/failure_status")
    assert [s.mode for _, s in statuses] == ["nominal", "periodic", "nominal"]
    stamps = [s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 - gen.GenerateParams().epoch_s for _, s in statuses]
    assert stamps == pytest.approx([0.0, onset, end], abs=1e-3)
    label = read_bag(bag).labels["car2"]                 # the dataset's label timeline sees the changes
    epoch = gen.GenerateParams().epoch_s
    assert [MODES[int(k)] for k in label.mode_at([epoch + onset - 1.0, epoch + onset + 1.0, epoch + end + 1.0])] == \
        ["nominal", "periodic", "nominal"]
    assert [len(c["phases"]) for c in run["cars"]] == [1, 3, 1]
    assert all(c["distance_m"] > 5.0 for c in run["cars"])          # they drove their missions
    b = gen.generate(tmp_path / "b", seed=3, workers=1, **kw)
    assert sha(bag) == sha(tmp_path / "b" / b["runs"][0]["bag"])


def test_city_traffic_settings_are_checked_by_name():
    with pytest.raises(ValueError, match="scenario"):
        params(scenario="highway")
    with pytest.raises(ValueError, match="severity"):
        params(severity=[0.5, 0.2])
    with pytest.raises(ValueError, match="onset_s"):
        params(onset_s=[10.0])
    with pytest.raises(ValueError, match="recover_fraction"):
        params(recover_fraction=2.0)
