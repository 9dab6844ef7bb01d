"""`minicity benchmark-eval` (issue 16): metrics by hand on synthetic runs with fake detectors,
bad arguments refused by name, and one small end-to-end run on generated city bags."""
import json
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hang_guard import hang_guard

from failure_injection.modes import MODES
from minicity_experiments.benchmark_city import closed_loop_false_flags, flag_episodes, poisson_interval
from minicity_learning.benchmark import (BenchmarkConfig, RunLabels, bootstrap_weights, column_masks,
                                         false_flag_episodes, score_method, weighted_auc)
from minicity_learning.evaluation import roc_curve

STEP = 0.5          # s between a run's windows (stride 1 at 2 Hz)


def synthetic(runs_spec, n=40, t0=100.0):
    """Arrays + RunLabels from [(profile, mode, severity, onset index or None)]: run r has n windows
    at t0 + k STEP; windows from ``onset`` on are failing (onset at that window's t_end)."""
    y, mode, run, t_end, labels = [], [], [], [], {}
    for r, (profile, m, sev, onset) in enumerate(runs_spec):
        t = t0 + STEP * np.arange(n)
        fail = np.zeros(n, bool) if onset is None else np.arange(n) >= onset
        y.append(fail.astype(np.uint8))
        mode.append(np.where(fail, MODES.index(m), 0).astype(np.uint8))
        run.append(np.full(n, r, np.int32))
        t_end.append(t)
        lab = RunLabels(r, f"car{r}", f"run{r}.bag")
        if onset is not None:
            lab.profile, lab.severity, lab.onset = profile, sev, float(t[onset])
            lab.changes = np.array([t[onset]]) if onset > 0 else np.zeros(0)
        labels[r] = lab
    return (np.concatenate(y), np.concatenate(mode), np.concatenate(run), np.concatenate(t_end)), labels


SPEC = [("nominal", "nominal", None, None), ("nominal", "nominal", None, None),
        ("periodic", "periodic", 0.65, 0), ("lane_shift", "lane_shift", 0.5, 10),
        ("speeding", "speeding", 0.65, 0), ("manual", "manual", 0.1, 20),
        ("steering_bias", "periodic", 0.3, 0)]


def cfg(**kw):
    kw.setdefault("bootstrap", 200)
    return BenchmarkConfig(train_severity=(0.3, 1.0), window_step_s=STEP, **kw)


def test_all_flag_detector():
    (y, mode, run, t), labels = synthetic(SPEC)
    flags = np.ones(len(y), bool)
    m = score_method(flags, flags.astype(float), y, mode, run, t, labels, cfg(), bootstrap_weights(len(labels), 200, 0))
    acc = m["accuracy"]
    assert acc["nominal"]["value"] == 0.0
    for k in ("periodic", "lane_shift", "speeding", "manual", "unseen", "below_train_severity"):
        assert acc[k]["value"] == 100.0, k
    assert acc["all"]["value"] == pytest.approx(round(100 * y.mean(), 2))
    # the steering_bias run is in its own column only; the manual run (s = 0.1 < 0.3) is below range
    assert acc["periodic"]["runs"] == 1 and acc["unseen"]["runs"] == 1 and acc["unseen"]["windows"] == 40
    assert acc["below_train_severity"]["windows"] == 20 and acc["below_train_severity"]["runs"] == 1
    d = m["delay"]["summary"]
    assert d["median_s"] == 0.0 and d["p90_s"] == 0.0 and d["misses"] == 0 and d["detected"] == 5
    # every nominal phase is one episode: 2 nominal runs + the nominal starts of lane_shift and manual
    ff = m["false_flags"]
    hours = ff["nominal_windows"] * STEP / 3600
    assert ff["nominal_windows"] == 40 + 40 + 10 + 20 and ff["episodes"] == 4
    assert ff["per_nominal_hour"] == pytest.approx(4 / hours, rel=1e-3)
    assert m["auc"]["value"] == 0.5                     # one score for every window: chance
    s = m["detection_vs_severity"]
    assert s["rate"] == [100.0, None, 100.0, 100.0, None] and s["windows"] == [20, 0, 30, 80, 0]


def test_never_flag_detector():
    (y, mode, run, t), labels = synthetic(SPEC)
    flags = np.zeros(len(y), bool)
    m = score_method(flags, np.zeros(len(y)), y, mode, run, t, labels, cfg(), bootstrap_weights(len(labels), 200, 0))
    assert m["accuracy"]["nominal"]["value"] == 100.0 and m["accuracy"]["nominal"]["ci95"] == [100.0, 100.0]
    assert m["accuracy"]["manual"]["value"] == 0.0
    d = m["delay"]["summary"]
    assert d["misses"] == 5 and d["miss_share"] == 1.0 and d["median_s"] is None
    assert m["false_flags"]["episodes"] == 0 and m["false_flags"]["per_nominal_hour"] == 0.0


def test_delayed_detector_gives_its_delay_and_perfect_auc():
    (y, mode, run, t), labels = synthetic(SPEC)
    onset = np.array([labels[r].onset if labels[r].onset is not None else np.inf for r in run])
    flags = t >= onset + 3.0                   # flags 3 s (6 windows) after the onset
    scores = y + 0.5 * flags                    # ranks every failing window above every nominal one
    m = score_method(flags, scores, y, mode, run, t, labels, cfg(), bootstrap_weights(len(labels), 100, 0))
    d = m["delay"]["summary"]
    assert d["median_s"] == 3.0 and d["p90_s"] == 3.0 and d["misses"] == 0
    assert all(e["floor_s"] == 0.0 and e["delay_s"] == 3.0 for e in m["delay"]["per_run"])
    assert m["accuracy"]["periodic"]["value"] == pytest.approx(100 * 34 / 40, abs=0.01)
    assert m["accuracy"]["nominal"]["value"] == 100.0 and m["false_flags"]["episodes"] == 0
    assert m["auc"]["value"] == 1.0 and m["auc"]["ci95"] == [1.0, 1.0]


def test_a_failure_that_stops_ends_the_delay_window():
    (y, mode, run, t), labels = synthetic([("periodic", "periodic", 0.5, 0)])
    labels[0].failure_end = t[10]               # failing phase: the first 10 windows only
    flags = np.arange(len(y)) >= 15             # flagged only after the phase: a miss
    m = score_method(flags, flags.astype(float), y, mode, run, t, labels, cfg(bootstrap=0))
    assert m["delay"]["summary"]["misses"] == 1 and m["accuracy"]["all"]["ci95"] is None


def test_false_flag_episodes_by_hand():
    (y, mode, run, t), labels = synthetic([("nominal", "nominal", None, None)], n=8)
    flags = np.array([0, 1, 1, 0, 1, 0, 0, 1], bool)
    assert false_flag_episodes(flags, y, run, t, labels) == {0: (3, 8)}
    order = np.r_[7, 0:7]                       # window order on disk does not matter
    assert false_flag_episodes(flags[order], y[order], run[order], t[order], labels) == {0: (3, 8)}
    labels[0].changes = np.array([t[2] + 0.1])  # a label change between windows 2 and 3 splits the phase ...
    assert false_flag_episodes(np.ones(8, bool), y, run, t, labels) == {0: (2, 8)}


def test_cis_contain_the_estimate_and_shrink_with_more_runs():
    widths = []
    for n_runs in (8, 64):
        spec = [("periodic", "periodic", 0.5, 0)] * n_runs
        (y, mode, run, t), labels = synthetic(spec, n=10)
        flags = (np.arange(len(y)) % 10) < np.where(run % 2 == 0, 2, 8)     # runs at 20 % and 80 %
        m = score_method(flags, flags.astype(float), y, mode, run, t, labels, cfg(bootstrap=500),
                         bootstrap_weights(n_runs, 500, 1))
        a = m["accuracy"]["periodic"]
        assert a["value"] == 50.0 and a["ci95"][0] < 50.0 < a["ci95"][1]
        widths.append(a["ci95"][1] - a["ci95"][0])
    assert widths[1] < 0.5 * widths[0]


def test_weighted_auc_matches_roc_curve_and_repetition():
    rng = np.random.default_rng(0)
    y = rng.integers(0, 2, 300)
    s = np.round(rng.normal(size=300) + y, 1)   # with ties
    assert weighted_auc(s, y) == pytest.approx(roc_curve(s, y)[2], abs=1e-12)
    w = rng.integers(0, 4, 300)
    assert weighted_auc(s, y, w) == pytest.approx(roc_curve(np.repeat(s, w), np.repeat(y, w))[2], abs=1e-12)
    assert weighted_auc(s, np.zeros(300)) is None


def test_bootstrap_weights_draw_every_run_count():
    w = bootstrap_weights(5, 300, 0)
    assert w.shape == (300, 5) and (w.sum(axis=1) == 5).all() and (w >= 0).all()
    assert np.array_equal(w, bootstrap_weights(5, 300, 0)) and not np.array_equal(w, bootstrap_weights(5, 300, 1))


def test_column_masks_refuse_windows_without_ground_truth():
    (y, mode, run, t), labels = synthetic(SPEC)
    del labels[3]
    with pytest.raises(ValueError, match=r"no ground truth for run\(s\) \[3\]"):
        column_masks(y, mode, run, labels, cfg())


@pytest.mark.parametrize("kw, match", [({"train_severity": (0.8, 0.3)}, "--train-severity"),
                                       ({"severity_bins": 0}, "--severity-bins"),
                                       ({"bootstrap": -1}, "--bootstrap"), ({"seed": -2}, "--seed")])
def test_config_refuses_bad_values_by_name(kw, match):
    with pytest.raises(ValueError, match=match):
        BenchmarkConfig(**kw).validate()


def test_flag_episodes_merge_intersections_per_tick():
    est = [{"t": 1.0, "vehicle": "a", "flagged": False}, {"t": 1.5, "vehicle": "a", "flagged": True},
           {"t": 1.5, "vehicle": "a", "flagged": False}, {"t": 2.0, "vehicle": "a", "flagged": True},
           {"t": 2.5, "vehicle": "a", "flagged": False}, {"t": 3.0, "vehicle": "a", "flagged": True},
           {"t": 1.0, "vehicle": "b", "flagged": True}]
    assert flag_episodes(est) == {"a": 2, "b": 1}


class AlwaysUnsafe:
    name, L, rate_hz, n_params, threshold = "always", 20, 2.0, 0, 0.5

    def predict_proba(self, X):
        return np.ones(len(X), np.float32)

    score = predict_proba


def test_closed_loop_counts_the_flags_of_an_always_unsafe_detector():
    r = closed_loop_false_flags(AlwaysUnsafe(), cars=2, minutes=1.0, seed=0)
    assert r["episodes"] >= 1 and r["per_car_hour"] == pytest.approx(r["episodes"] / (2 / 60), rel=1e-3)
    with pytest.raises(ValueError, match="--closed-loop-cars"):
        closed_loop_false_flags(AlwaysUnsafe(), cars=0)


def test_poisson_interval_is_the_exact_garwood_interval():
    assert poisson_interval(0, 1.0) == pytest.approx((0.0, 3.6889), abs=1e-4)      # the "rule of three" bound
    lo, hi = poisson_interval(10, 2.0)
    assert (lo, hi) == pytest.approx((4.7954 / 2, 18.3904 / 2), abs=1e-4)


def test_closed_loop_car_hours_are_seeded_sessions_on_workers_with_a_poisson_interval():
    pooled = closed_loop_false_flags(AlwaysUnsafe(), cars=2, minutes=0.5, seed=3, car_hours=0.04, workers=2)
    assert pooled["sessions"] == 3 and pooled["seeds"] == [3, 4, 5] and pooled["car_hours"] == pytest.approx(0.05)
    alone = [closed_loop_false_flags(AlwaysUnsafe(), cars=2, minutes=0.5, seed=s)["episodes"] for s in (3, 4, 5)]
    assert pooled["episodes_per_session"] == alone and pooled["episodes"] == sum(alone)
    lo, hi = pooled["per_car_hour_95ci"]
    assert lo <= pooled["per_car_hour"] <= hi
    with pytest.raises(ValueError, match="--closed-loop-car-hours"):
        closed_loop_false_flags(AlwaysUnsafe(), car_hours=0)


# ------------------------------------------------------------------ the command

def minicity(*argv, cwd=None, timeout=300):
    return subprocess.run(["minicity", *map(str, argv)], capture_output=True, text=True, cwd=cwd,
                          timeout=hang_guard(timeout))


ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def city_benchmark(tmp_path_factory):
    """The make target's miniature: scripts/benchmark.sh at a tiny size (three-car, one-minute runs,
    one epoch) -> bags, datasets, every network and baseline, the streaming networks with their
    calibrated alarms, the delay-against-false-alarm reports, the benchmark table."""
    d = tmp_path_factory.mktemp("bench")
    env = dict(os.environ, TRAIN_HOURS="0.2", TEST_HOURS="0.15", SELECTION_HOURS="0.15", CARS="3", RUN_MINUTES="1", EPOCHS="1",
               RESTARTS="1", BOOTSTRAP="50", CLOSED_LOOP_MINUTES="0")   # closed loop: its own test below
    out = subprocess.run([str(ROOT / "scripts" / "benchmark.sh"), "out"], capture_output=True, text=True, cwd=d,
                         env=env, timeout=hang_guard(600))
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    return d / "out"


def test_benchmark_script_end_to_end(city_benchmark):
    d = city_benchmark
    for name in ("stream_selection", "stream_test"):
        report = json.loads((d / name / "stream_eval.json").read_text())
        names = [m["name"] for m in report["methods"]]
        assert names[:3] == ["Streaming FailureNet-CfC", "Streaming FailureNet-GRU", "Streaming FailureNet-LSTM"]
        assert "FailureNet-LSTM" in names and "Residual CUSUM" in names and report["samples"] > 0
    assert json.loads((d / "stream_selection" / "stream_eval.json").read_text())["split"] == "val"
    text = (d / "benchmark.json").read_text()
    assert str(d) not in text and "/work/" not in text          # no machine paths
    r = json.loads(text)
    manifest = json.loads((d / "test" / "manifest.json").read_text())
    assert sum(manifest["counts"]["train"].values()) == sum(manifest["counts"]["val"].values()) == 0
    n_windows = sum(manifest["counts"]["test"].values())
    assert r["windows"]["all"] == n_windows and r["runs"] == 9 and r["map_name"] == "city"
    assert r["profiles"]["steering_bias"]["runs"] == 1 and r["windows"]["unseen"] > 0
    trained = json.loads((d / "trainval" / "manifest.json").read_text())
    assert sum(trained["counts"]["test"].values()) == 0 and sum(trained["counts"]["val"].values()) > 0
    assert set(r["methods"]) == {"FailureNet-LSTM", "FailureNet-GRU", "FailureNet-CfC", "MLP", "Speed + MLP",
                                 "FFT + MLP", "Speed Threshold", "FFT Threshold", "Kalman Filter"}
    for m in r["methods"].values():
        a = m["accuracy"]["all"]
        assert a["ci95"][0] <= a["value"] <= a["ci95"][1]
        assert m["delay"]["summary"]["failing_runs"] == 5 and m["false_flags"]["nominal_windows"] > 0
        floors = [e["floor_s"] for e in m["delay"]["per_run"] if e["windows"]]
        assert min(floors) >= 9.5 - 1e-6                       # no window spans the onset
        online = m["delay_online"]
        assert online["summary"]["failing_runs"] == 5
        dataset_floor = {e["run"]: e["floor_s"] for e in m["delay"]["per_run"] if e["windows"]}
        for e in online["per_run"]:       # the online windows include the dataset's: never a later floor
            if e["run"] in dataset_floor:
                assert 0.0 <= e["floor_s"] <= dataset_floor[e["run"]] + 1e-6
        assert len(m["detection_vs_severity"]["rate"]) == 5
    md = (d / "benchmark.md").read_text()
    assert "| FailureNet-GRU |" in md and "Unseen variant" in md
    assert "val split" in (d / "val_table.md").read_text()
    assert (d / "plots" / "detection_vs_severity.png").stat().st_size > 1000


@pytest.mark.parametrize("extra, match", [
    (["--bootstrap", "-1"], "--bootstrap"),
    (["--train-severity", "0.9", "0.2"], "--train-severity"),
    (["--severity-bins", "0"], "--severity-bins"),
    (["--threshold", "1.5"], "--threshold"),
    (["--json", "."], "--json"),
    (["--bags", "nowhere"], "--bags"),
    (["--data", "nowhere"], "nowhere"),
    (["--models", "no-such-model"], "no-such-model"),
    (["--compare", "no-such-report.json"], "--compare"),
])
def test_benchmark_eval_refuses_bad_arguments_before_work(city_benchmark, extra, match):
    args = {"--data": "test", "--bags": "test_bags"}
    rest = []
    i = 0
    while i < len(extra):
        if extra[i] in args:
            args[extra[i]] = extra[i + 1]
            i += 2
        else:
            rest.append(extra[i])
            i += 1
    out = minicity("benchmark-eval", *[x for kv in args.items() for x in kv], *rest, "--markdown", "bad/t.md",
                   cwd=city_benchmark)
    assert out.returncode == 1 and match in out.stderr and "benchmark-eval" in out.stderr, out.stderr
    assert "[benchmark] FailureNet" not in out.stdout and not (city_benchmark / "bad").exists()


def test_benchmark_eval_names_a_missing_bag(city_benchmark, tmp_path):
    (tmp_path / "bags").mkdir()
    out = minicity("benchmark-eval", "--data", city_benchmark / "test", "--bags", tmp_path / "bags",
                   "--models", "gru", cwd=tmp_path)
    assert out.returncode == 1 and "missing 3 bag(s)" in out.stderr and "run_0000_" in out.stderr


# ------------------------------------------------------------------ delay as the online detector sees it

class _PastX:
    """Flags a window once its newest pose is past x_flag (m): a detector with a known delay."""
    name, n_params = "past-x", 0

    def __init__(self, x_flag):
        self.x_flag = x_flag

    def predict_proba(self, X):
        return (np.asarray(X)[:, -1, 0] > self.x_flag).astype(float)

    score = predict_proba


def _stream(duration=60.0, v=0.3, gap=None):
    t = np.round(np.arange(0.0, duration, 0.01), 6)
    if gap is not None:
        t = t[(t < gap[0]) | (t >= gap[1])]
    return t, np.column_stack([v * t, np.zeros_like(t), np.zeros_like(t)])


MANIFEST = {"L": 20, "rate_hz": 2.0, "params": {"max_gap_s": 0.5, "bridge_gap_s": 1.0, "max_plausible_speed_mps": 3.0}}


def test_onset_windows_span_the_onset_and_restart_after_a_long_gap():
    from minicity_learning.benchmark import onset_windows

    t, p = _stream()
    X, e = onset_windows(t, p, 30.0, np.inf, MANIFEST)
    assert e[0] == 30.0 and len(e) == 60 and np.all(np.diff(e) == 0.5)     # 30.0 .. 59.5 s
    assert X[0, 0, 0] == pytest.approx(0.3 * 20.5)                          # its oldest pose is before the onset
    t, p = _stream(gap=(40.0, 42.0))                                        # longer than bridge_gap_s
    _, e = onset_windows(t, p, 30.0, 50.0, MANIFEST)
    assert e.max() < 40.0 or e[e > 40.0].min() == pytest.approx(42.0 + 9.5)


def test_onset_delays_count_from_the_onset_on_the_raw_stream():
    from minicity_learning.benchmark import onset_delays, onset_windows

    t, p = _stream()
    labels = {}
    for r, onset in enumerate((20.0, 30.0)):
        lab = RunLabels(r, f"car{r}", "run.bag", profile="periodic", onset=onset)
        lab.onset_X, lab.onset_t_end = onset_windows(t, p, onset, np.inf, MANIFEST)
        labels[r] = lab
    labels[2] = RunLabels(2, "car2", "run.bag")                               # nominal: no onset
    d = onset_delays(_PastX(0.3 * 33.0), labels, 0.5)                         # flags from t = 33 s on
    per = {e["run"]: e for e in d["per_run"]}
    assert set(per) == {0, 1} and per[1]["floor_s"] == 0.0
    assert per[0]["delay_s"] == pytest.approx(13.5) and per[1]["delay_s"] == pytest.approx(3.5)
    assert d["summary"]["median_s"] == pytest.approx(8.5) and d["summary"]["misses"] == 0
    never = onset_delays(_PastX(1e9), labels, 0.5)["summary"]
    assert never["misses"] == 2 and never["median_s"] is None


def test_compare_reports_tells_inside_outside_and_overlap():
    from minicity_learning.benchmark import COLUMNS, compare_reports, comparison_text

    def method(acc_all, ci_all, ff=(5.0, [2.0, 9.0])):
        acc = {c: {"value": 90.0, "ci95": [85.0, 95.0]} for c in COLUMNS}
        acc["all"] = {"value": acc_all, "ci95": ci_all}
        acc["unseen"] = {"value": None, "ci95": None}           # a column with no windows
        return {"accuracy": acc, "auc": {"value": 0.95, "ci95": [0.9, 0.99]},
                "false_flags": {"per_nominal_hour": ff[0], "ci95": ff[1]}}

    reference = {"methods": {"GRU": method(96.0, [94.0, 98.0]), "MLP": method(96.0, [94.0, 98.0])}}
    fresh = {"methods": {"GRU": method(93.0, [91.0, 95.0]),          # outside, intervals overlap
                         "MLP": method(97.0, [96.0, 98.0], ff=(20.0, [15.0, 25.0])),   # flags: no overlap
                         "LSTM": method(96.0, [94.0, 98.0])}}          # not in the reference
    c = compare_reports(fresh, reference)
    per_method = len(COLUMNS) - 1 + 2                                   # columns with values, AUC, flags
    assert c["figures"] == 2 * per_method and c["overall"] == 2 and c["overall_inside"] == 1
    out = {(r["method"], r["figure"]): r for r in c["outside"]}
    assert set(out) == {("GRU", "accuracy.all"), ("MLP", "false_flags_per_nominal_hour")}
    assert out["GRU", "accuracy.all"]["overlap"] and not out["MLP", "false_flags_per_nominal_hour"]["overlap"]
    assert c["inside"] == c["figures"] - 2 and c["overlap"] == c["figures"] - 1
    assert any("LSTM" in s for s in c["skipped"]) and any("unseen" in s for s in c["skipped"])
    text = comparison_text(c, "results/benchmark/benchmark.json")
    assert text[0].startswith(f"against results/benchmark/benchmark.json: {c['inside']} of {c['figures']}")
    assert sum("outside:" in t for t in text) == 2 and any("(no overlap)" in t for t in text)
