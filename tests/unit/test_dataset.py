"""minicity dataset on synthetic bags written with BagWriter (hand-checked window counts)."""
import json
import math

import numpy as np
import pytest

from failure_injection.modes import MODES, mode_index
from minicity_learning.bagio import BagWriter
from minicity_learning.dataset import DatasetParams, build_dataset, load_intersection_filter, split_runs, Run
from minicity_learning.dataset_format import SPLITS, load_dataset_arrays
from intersection_manager.windows import PoseWindowBuffer

POSE = "/vrpn_client_node/{car}/pose"
LABEL = "/{car}/failure_status"


def write_bag(path, cars, duration=30.0, t0=100.0, hz=100.0, speed=0.5, statuses=None, label=True,
              tweak=None):
    """Cars drive along +x at ``speed`` from x=0; statuses: {car: [(t, mode)]} (default one per car)."""
    with BagWriter(path) as w:
        for ci, (car, mode) in enumerate(cars.items()):
            if label:
                for t, m in (statuses or {}).get(car, [(t0, mode)]):
                    w.write_failure_status(LABEL.format(car=car), t, car, m, m != "nominal", "test.yaml")
            t = t0 + np.arange(int(round(duration * hz))) / hz
            x = speed * (t - t0)
            y = np.full_like(t, float(ci))
            recv = t
            if tweak is not None:
                t, x, y, recv = tweak(t, x, y)
            for ti, xi, yi, ri in zip(t, x, y, recv):
                w.write_pose(POSE.format(car=car), ti, xi, yi, 0.0, recv_t=ri)
    return path


def params(**kw):
    base = dict(intersection_filter=False, L=20, rate_hz=2.0, stride=1, max_gap_s=0.5)
    base.update(kw)
    return DatasetParams(**base)


def all_windows(out):
    arrays = list(load_dataset_arrays(out).values())
    return {k: np.concatenate([a[k] for a in arrays]) for k in arrays[0]}


def test_window_count_values_and_format(tmp_path):
    bag = write_bag(tmp_path / "a.bag", {"car1": "speeding"})
    out = tmp_path / "ds"
    m = build_dataset([bag], out, params(), echo=lambda s: None)
    # 30 s at 100 Hz from t=100: 2 Hz grid 100.0 .. 129.5 = 60 samples -> 60 - 20 + 1 windows
    assert sum(sum(c.values()) for c in m["counts"].values()) == 41
    w = all_windows(out)
    assert w["X"].dtype == np.float32 and w["X"].shape == (41, 20, 3)
    assert w["y"].dtype == np.uint8 and w["mode"].dtype == np.uint8
    assert w["run"].dtype == np.int32 and w["t_end"].dtype == np.float64
    assert set(w["mode"].tolist()) == {mode_index("speeding")} and set(w["y"].tolist()) == {1}
    order = np.argsort(w["t_end"])
    X, t_end = w["X"][order], w["t_end"][order]
    np.testing.assert_allclose(t_end, 109.5 + 0.5 * np.arange(41))
    np.testing.assert_allclose(X[0, :, 0], 0.25 * np.arange(20), atol=1e-6)  # x = 0.5 m/s * t
    np.testing.assert_allclose(X[:, -1, 0], 0.5 * (t_end - 100), atol=1e-5)
    np.testing.assert_allclose(X[..., 1], 0.0)
    manifest = json.loads((out / "manifest.json").read_text())
    for key in ("version", "L", "rate_hz", "modes", "sha256", "inputs", "params", "counts", "runs",
                "skipped", "dropped"):
        assert key in manifest
    assert manifest["version"] == 1 and manifest["L"] == 20 and manifest["rate_hz"] == 2.0
    assert manifest["modes"] == list(MODES)
    assert manifest["inputs"][0]["path"] == str(bag) and len(manifest["inputs"][0]["sha256"]) == 64
    summary = json.loads((out / "summary.json").read_text())
    assert {"ingest", "windows", "split", "write"} <= set(summary)
    assert (out / "summary.md").read_text().startswith("# Dataset summary")


def test_windows_spanning_a_label_change_are_dropped(tmp_path):
    bag = write_bag(tmp_path / "a.bag", {"car1": "nominal"},
                    statuses={"car1": [(100.0, "nominal"), (115.0, "periodic")]})
    m = build_dataset([bag], tmp_path / "ds", params(), echo=lambda s: None)
    # window i spans t in [100 + 0.5 i, 109.5 + 0.5 i]; the change at 115 s is inside for i = 11..29
    assert m["dropped"]["windows_label_change"] == 19
    w = all_windows(tmp_path / "ds")
    nominal = w["mode"] == 0
    assert nominal.sum() == 11 and (w["mode"] == mode_index("periodic")).sum() == 11
    assert w["t_end"][nominal].max() < 115.0 and w["t_end"][~nominal].min() - 9.5 >= 115.0
    np.testing.assert_array_equal(w["y"], (~nominal).astype(np.uint8))


def test_windows_near_intersection_are_removed(tmp_path):
    bag = write_bag(tmp_path / "a.bag", {"car1": "nominal"})
    box = lambda xy: (xy[:, 0] >= 5.0) & (xy[:, 0] <= 6.0)  # stub intersection zone, x in [5, 6] m
    m = build_dataset([bag], tmp_path / "ds", params(intersection_filter=True), near_intersection=box,
                      echo=lambda s: None)
    # samples are x = 0.25 k: k = 20..24 lie in the box; window i (samples i..i+19) touches it for i=1..24
    assert m["dropped"]["windows_near_intersection"] == 24
    w = all_windows(tmp_path / "ds")
    assert len(w["y"]) == 41 - 24
    assert not box(w["X"].reshape(-1, 3)[:, :2].astype(float)).any()


def test_real_map_filter_flags_an_intersection():
    try:
        near = load_intersection_filter("minicity", 0.3)
        from minicity_common.map import load_map
        city = load_map("minicity")
    except Exception as exc:  # the map library is another helper's; skip if it is not loadable
        pytest.skip(f"minicity map not loadable: {exc}")
    far = np.array([[1e3, 1e3]])
    assert not near(far).any()
    lo_hi = [(lo, hi) for _, _, lo, hi in getattr(city, "_boxes", [])]
    if lo_hi:
        lo, hi = lo_hi[0]
        assert near(np.array([(np.asarray(lo) + np.asarray(hi)) / 2])).all()


def _multi_run_bags(tmp_path, n_bags=4):
    bags = []
    for b in range(n_bags):
        cars = {f"car{c}": MODES[(b + c) % len(MODES)] for c in range(1, 4)}
        bags.append(write_bag(tmp_path / f"run{b}.bag", cars, duration=15.0, t0=100.0 + 50 * b))
    return bags


def test_split_is_by_run_deterministic_and_stratified(tmp_path):
    bags = _multi_run_bags(tmp_path)
    m1 = build_dataset(bags, tmp_path / "d1", params(seed=3), echo=lambda s: None)
    m2 = build_dataset(bags[::-1], tmp_path / "d2", params(seed=3), echo=lambda s: None)
    assert m1["sha256"] == m2["sha256"]  # independent of argument order
    runs = {s: {(r["file"].split("/")[-1], r["vehicle"]) for r in m1["runs"][s]} for s in SPLITS}
    assert sum(len(v) for v in runs.values()) == 12
    for a in SPLITS:
        for b in SPLITS:
            if a != b:
                assert not runs[a] & runs[b]
    ids = {s: set(a["run"].tolist()) for s, a in load_dataset_arrays(tmp_path / "d1").items()}
    assert not (ids["train"] & ids["val"]) and not (ids["train"] & ids["test"]) and not (ids["val"] & ids["test"])
    assert ids["train"] | ids["val"] | ids["test"] == set(range(12))
    # 12 runs over 5 modes: strata of sizes 3,3,2,2,2 -> every mode is in train and in test
    for mode in MODES:
        assert m1["counts"]["train"][mode] > 0 and m1["counts"]["test"][mode] > 0


def test_split_runs_never_splits_a_run_and_depends_on_seed():
    runs = [Run(f"f{i}", f"{i:064d}", "car1", np.zeros((5, 20, 3), np.float32),
                np.full(5, i % 2, np.uint8), np.zeros(5), 0.1, id=i) for i in range(20)]
    fr = {"train": 0.8, "val": 0.1, "test": 0.1}
    a = split_runs(runs, fr, seed=0)
    ids = [r.id for s in SPLITS for r in a[s]]
    assert sorted(ids) == list(range(20))
    assert {s: len(a[s]) for s in SPLITS} == {"train": 16, "val": 2, "test": 2}  # 2 strata of 10
    for s in ("val", "test"):  # stratified: one run of each mode
        assert sorted(r.id % 2 for r in a[s]) == [0, 1]
    b = split_runs(runs, fr, seed=0)
    assert [[r.id for r in b[s]] for s in SPLITS] == [[r.id for r in a[s]] for s in SPLITS]
    c = split_runs(runs, fr, seed=1)
    assert [[r.id for r in c[s]] for s in SPLITS] != [[r.id for r in a[s]] for s in SPLITS]


def test_split_runs_with_a_whole_split_puts_every_run_there():
    """A test-only data set (the benchmark's, generated with another seed): every run is test."""
    runs = [Run(f"f{i}", f"{i:064d}", "car1", np.zeros((5, 20, 3), np.float32),
                np.full(5, i % 5, np.uint8), np.zeros(5), 0.1, id=i) for i in range(12)]
    out = split_runs(runs, {"train": 0.0, "val": 0.0, "test": 1.0}, seed=0)
    assert sorted(r.id for r in out["test"]) == list(range(12)) and out["train"] == out["val"] == []


def test_cache_reused_until_params_or_inputs_change(tmp_path):
    bag = write_bag(tmp_path / "a.bag", {"car1": "manual"})
    out = tmp_path / "ds"
    m1 = build_dataset([bag], out, params(), echo=lambda s: None)
    lines = []
    m2 = build_dataset([bag], out, params(), echo=lines.append)
    assert m2 == m1 and any("cache: status=reused" in s for s in lines)
    lines.clear()
    m3 = build_dataset([bag], out, params(stride=2), echo=lines.append)
    assert not any("cache: status=reused" in s for s in lines)
    assert sum(sum(c.values()) for c in m3["counts"].values()) == 21  # ceil(41 / 2)
    (out / "train.npz").write_bytes(b"garbage")  # a damaged cache is rebuilt, not trusted
    lines.clear()
    build_dataset([bag], out, params(stride=2), echo=lines.append)
    assert not any("cache: status=reused" in s for s in lines)


def test_bad_inputs_are_reported_and_the_rest_processed(tmp_path):
    good = write_bag(tmp_path / "good.bag", {"car1": "nominal"})
    unlabelled = write_bag(tmp_path / "nolabel.bag", {"car2": "nominal"}, label=False)
    data = good.read_bytes()
    truncated = tmp_path / "truncated.bag"
    truncated.write_bytes(data[: len(data) // 3])
    nopose = tmp_path / "nopose.bag"
    with BagWriter(nopose) as w:
        w.write_ackermann("/car1/cmd", 1.0, 0.0, 1.0)

    def dirty(t, x, y):  # NaNs, a backwards stamp and a 12 s dropout (longer than a 10 s window)
        x = x.copy()
        x[100:103] = np.nan
        t = t.copy()
        t[1500:] += 12.0
        recv = t.copy()  # receive times stay monotonic, the header stamp of message 200 jumps back
        t[200] = t[150]
        return t, x, y, recv

    messy = write_bag(tmp_path / "messy.bag", {"car3": "lane_shift"}, tweak=dirty)
    missing = tmp_path / "missing.bag"
    lines = []
    m = build_dataset([good, unlabelled, truncated, nopose, messy, missing], tmp_path / "ds", params(),
                      echo=lines.append)
    reasons = {(s["file"].split("/")[-1], s.get("vehicle")): s["reason"] for s in m["skipped"]}
    assert "truncated.bag" in reasons[("truncated.bag", None)]
    assert "no label topic /car2/failure_status" in reasons[("nolabel.bag", "car2")]
    assert "no pose topic" in reasons[("nopose.bag", None)]
    assert ("missing.bag", None) in reasons
    assert m["dropped"]["poses_non_finite"] == 3
    assert m["dropped"]["poses_backwards"] == 1
    assert m["dropped"]["dropouts"] == 1
    assert any("truncated.bag" in s for s in lines)
    # good: 41 windows; messy: samples 100.0..114.5 (30) and 127.0..141.5 (30) -> 11 + 11 windows
    counts = {mode: sum(m["counts"][s][mode] for s in SPLITS) for mode in MODES}
    assert counts["nominal"] == 41 and counts["lane_shift"] == 22
    w = all_windows(tmp_path / "ds")
    assert np.isfinite(w["X"]).all()
    assert (np.diff(w["X"][..., 0], axis=1) < 0.3).all()  # no window interpolates across the dropout
    summary = json.loads((tmp_path / "ds/summary.json").read_text())
    assert summary["ingest"]["dropped"]["poses_non_finite"] == 3


def test_online_buffer_reproduces_dataset_windows(tmp_path):
    bag = write_bag(tmp_path / "a.bag", {"car1": "nominal"}, duration=12.0)
    build_dataset([bag], tmp_path / "ds", params(), echo=lambda s: None)
    w = all_windows(tmp_path / "ds")
    buf = PoseWindowBuffer(L=20, rate_hz=2.0, max_gap_s=0.5)
    online = {}
    t = 100.0 + np.arange(1200) / 100.0
    for ti in t:
        n = buf.n_samples
        buf.push(ti, 0.5 * (ti - 100.0), 0.0, 0.0)
        if buf.n_samples != n and buf.ready:
            online[round(buf.last_sample_time, 6)] = buf.window()
    assert len(online) == len(w["t_end"]) == 5
    for X, te in zip(w["X"], w["t_end"]):
        np.testing.assert_allclose(X, online[round(te, 6)], atol=1e-5)


def test_cli_dataset(tmp_path):
    import minicity_experiments.cli as minicity_cli

    bag = write_bag(tmp_path / "a.bag", {"car1": "nominal"}, duration=12.0)
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("L: 10\nrate_hz: 2.0\nintersection_filter: false\n")
    rc = minicity_cli.main(["dataset", str(bag), "--out", str(tmp_path / "ds"), "--config", str(cfg)])
    assert rc == 0
    manifest = json.loads((tmp_path / "ds/manifest.json").read_text())
    assert manifest["L"] == 10 and sum(manifest["counts"]["train"].values()) == 24 - 10 + 1
    bad = tmp_path / "bad.yaml"
    bad.write_text("L: 10\nwindow: 3\n")
    assert minicity_cli.main(["dataset", str(bag), "--out", str(tmp_path / "x"), "--config", str(bad)]) == 2


def test_params_validation():
    with pytest.raises(ValueError, match="pose_topic"):
        DatasetParams(pose_topic="/mocap/pose").validate()
    with pytest.raises(ValueError, match="split_fractions"):
        DatasetParams(split_fractions={"train": 0.9, "val": 0.2, "test": 0.0}).validate()
    with pytest.raises(ValueError, match="near_intersection"):
        build_dataset(["x.bag"], "/tmp/unused", DatasetParams(intersection_filter=True))


def test_dataset_config_loads_with_the_common_loader(tmp_path):
    from minicity_common.params import ParameterError
    from minicity_learning.dataset import DEFAULT_CONFIG

    assert DatasetParams.from_yaml() == DatasetParams()   # the yaml documents the defaults
    assert DatasetParams.from_yaml(DEFAULT_CONFIG, L=10, seed=None).L == 10
    bad = tmp_path / "dataset.yaml"
    bad.write_text(DEFAULT_CONFIG.read_text() + "strid: 2\n")
    with pytest.raises(ParameterError, match=r"dataset\.yaml: unknown key.*strid"):
        DatasetParams.from_yaml(bad)
    bad.write_text(DEFAULT_CONFIG.read_text().replace("stride: 1", "stride: 0"))
    with pytest.raises(ValueError, match=r"dataset\.yaml: stride=0"):
        DatasetParams.from_yaml(bad)


def test_dataset_bridges_and_gates_as_the_online_buffer(tmp_path):
    def gappy(t, x, y):   # a 0.8 s and a 2 s gap, two single-frame outliers and a 3-frame swap
        x = x.copy()
        x[np.searchsorted(t, 103.0)] += 0.7
        x[np.searchsorted(t, 114.0)] -= 0.5
        k = np.searchsorted(t, 118.0)
        x[k:k + 3] += 0.4
        keep = ~(((t > 107.0) & (t < 107.8)) | ((t > 111.0) & (t < 113.0)))
        return t[keep], x[keep], y[keep], t[keep]

    bag = write_bag(tmp_path / "a.bag", {"car1": "nominal"}, duration=24.0, tweak=gappy)
    m = build_dataset([bag], tmp_path / "ds", params(L=4), echo=lambda s: None)
    assert m["dropped"]["poses_implausible_jump"] == 5
    assert m["dropped"]["dropouts"] == 2 and m["dropped"]["dropouts_bridged"] == 1
    w = all_windows(tmp_path / "ds")
    t_raw, x_raw, _, _ = gappy(100.0 + np.arange(2400) / 100.0, 0.5 * np.arange(2400) / 100.0, np.zeros(2400))
    buf = PoseWindowBuffer(L=4, rate_hz=2.0, max_gap_s=0.5, bridge_gap_s=1.0, max_plausible_speed_mps=3.0)
    online = {}
    for ti, xi in zip(t_raw, x_raw):
        n = buf.n_samples
        buf.push(ti, xi, 0.0, 0.0)
        if buf.n_samples != n and buf.ready:
            online[round(buf.last_sample_time, 6)] = buf.window()
    assert sorted(online) == sorted(np.round(w["t_end"], 6).tolist())
    for X, te in zip(w["X"], w["t_end"]):
        np.testing.assert_allclose(X, online[round(te, 6)], atol=1e-5)
    # windows across the 0.8 s gap exist (bridged), none across the 2 s gap (split), no outlier in any
    assert ((w["t_end"] > 107.8) & (w["t_end"] - 1.5 < 107.0)).any()
    assert not ((w["t_end"] > 113.0) & (w["t_end"] - 1.5 < 111.0)).any()
    np.testing.assert_allclose(np.diff(w["X"][..., 0], axis=1), 0.25, atol=1e-5)
    assert buf.dropped["implausible_jump"] == 5 and (buf.bridged, buf.gaps) == (1, 1)


def test_gap_and_gate_parameters_are_validated(tmp_path):
    from minicity_learning.dataset import DEFAULT_CONFIG

    for text, key in (("bridge_gap_s: 0.2", "bridge_gap_s"), ("bridge_gap_s: .inf", "bridge_gap_s"),
                      ("max_plausible_speed_mps: 0", "max_plausible_speed_mps"),
                      ("max_plausible_speed_mps: -3", "max_plausible_speed_mps")):
        bad = tmp_path / "dataset.yaml"
        bad.write_text(text + "\n")
        with pytest.raises(ValueError, match=rf"dataset\.yaml: {key}="):
            DatasetParams.from_yaml(bad)
    assert DatasetParams.from_yaml(DEFAULT_CONFIG, max_plausible_speed_mps=float("inf")).max_plausible_speed_mps == math.inf
