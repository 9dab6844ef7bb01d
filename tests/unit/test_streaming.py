"""Streaming FailureNet: the CUSUM alarm and its calibration, the per-vehicle state (bridge, reset,
forget), online scores equal to offline ones, checkpoints, tracks in the dataset, training."""
import glob
import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from intersection_manager.checkpoint import CheckpointError, load_detector, save_stream_checkpoint
from intersection_manager.intersection_step import DetectorStep, MocapPose, load_detector_params
from intersection_manager.streaming import (FEATURE_NAMES, CusumRule, StepFeatures, StreamingDetector,
                                            alarm_onsets, build_stream_model)
from intersection_manager.windows import resample
from minicity_common.map import load_map
from minicity_learning.dataset_format import load_tracks, track_segments
from minicity_learning.stream_training import calibrate_alarm, chunks, load_stream_config, train_stream_model
from minicity_learning.tracks import TrackRows, alarm_figures, alarms, score_rows, track_rows

RATE = 2.0


def synthetic_rows(logits_per_segment, modes_per_segment, t0=0.0):
    """TrackRows of given per-row modes (one run per segment); returns (rows, logits)."""
    t, mode, run, bounds, n = [], [], [], [], 0
    for i, m in enumerate(modes_per_segment):
        k = len(m)
        t.append(t0 + np.arange(k) / RATE)
        mode.append(np.asarray(m))
        run.append(np.full(k, i))
        bounds.append((n, n + k))
        n += k
    rows = TrackRows(np.zeros((n, len(FEATURE_NAMES))), np.concatenate(t), np.concatenate(mode),
                     np.concatenate(run), bounds, RATE)
    return rows, np.concatenate(logits_per_segment)


# ----------------------------------------------------------------------------- the alarm


def test_cusum_step_and_path_agree_and_hysteresis():
    rule = CusumRule(drift=1.0, threshold=3.0, cap=2.0)
    z = [0.0, 2.0, 3.0, 3.0, 5.0, 10.0, -2.0, -2.0, -2.0, 0.0, 0.0]
    s, a, steps = 0.0, False, []
    for v in z:
        s, a = rule.step(s, a, v)
        steps.append((s, a))
    S, A = rule.path(z)
    assert [round(x, 9) for x in S] == [round(x, 9) for x, _ in steps]
    assert list(A) == [y for _, y in steps]
    # 0, 1, 3 (raised), 5, 6 (capped at 6), 6, 3, 0 (cleared at 0)
    assert list(S[:8]) == [0.0, 1.0, 3.0, 5.0, 6.0, 6.0, 3.0, 0.0]
    assert list(A[:8]) == [False, False, True, True, True, True, True, False]
    assert list(alarm_onsets(A)) == [2]
    with pytest.raises(ValueError, match="threshold"):
        CusumRule(0.0, 0.0)
    with pytest.raises(ValueError, match="drift"):
        CusumRule(math.nan, 1.0)


def test_calibration_gives_the_target_false_alarm_rate_on_independent_streams():
    """Nominal logits i.i.d. N(-1, 1): the threshold calibrated on 20 nominal hours for 1 alarm per
    hour gives about 1 per hour on 200 other hours (and many more at a lower threshold)."""
    rng = np.random.default_rng(0)
    per_seg = int(600 * RATE)                          # 10-minute segments

    def nominal(hours):
        n = int(hours * 6)
        return synthetic_rows([rng.normal(-1.0, 1.0, per_seg) for _ in range(n)], [np.zeros(per_seg, int)] * n)

    cal_rows, cal_logits = nominal(20)
    failing = np.concatenate([np.zeros(100, int), np.ones(per_seg - 100, int)])
    f_rows, f_logits = synthetic_rows([np.concatenate([rng.normal(-1, 1, 100), rng.normal(1.5, 1, per_seg - 100)])],
                                      [failing], t0=1e5)
    rows = TrackRows(np.vstack([cal_rows.raw, f_rows.raw]), np.concatenate([cal_rows.t, f_rows.t]),
                     np.concatenate([cal_rows.mode, f_rows.mode]), np.concatenate([cal_rows.run, f_rows.run + 10 ** 6]),
                     cal_rows.bounds + [(a + len(cal_rows.t), b + len(cal_rows.t)) for a, b in f_rows.bounds], RATE)
    cal = calibrate_alarm(np.concatenate([cal_logits, f_logits]), rows, 1.0, [0.0, 0.5, 1.0])
    rule = cal["rule"]
    assert cal["nominal_hours"] == pytest.approx(20.0 + 100 / RATE / 3600, rel=1e-6)
    test_rows, test_logits = nominal(200)
    fig = alarm_figures(alarms(rule, test_logits, test_rows), test_rows)
    assert 0.4 <= fig["false_alarms_per_hour"] <= 1.8, (rule, fig["false_alarms_per_hour"])
    lower = CusumRule(rule.drift, rule.threshold / 2, rule.cap)
    assert alarm_figures(alarms(lower, test_logits, test_rows), test_rows)["false_alarms_per_hour"] > 2.0


def test_alarm_figures_delay_missed_and_false_alarms():
    modes = [np.array([0] * 10 + [3] * 10), np.array([0] * 20), np.array([0] * 5 + [1] * 15)]
    alarmed = np.zeros(60, bool)
    alarmed[14:20] = True             # run 0: onset at row 10 (t 5 s), alarm at row 14: 2 s
    alarmed[25:27] = True             # run 1: one false alarm
    rows, _ = synthetic_rows([np.zeros(20)] * 3, modes)
    fig = alarm_figures(alarmed, rows)
    assert fig["false_alarms"] == 1 and fig["detected"] == 1 and fig["missed"] == 1
    assert fig["delays_s"] == [2.0]
    assert fig["median_delay_s"] == math.inf          # one of two failing runs never flagged
    assert fig["nominal_hours"] == pytest.approx(35 / RATE / 3600)


def test_chunks_cover_every_row_once():
    rng = np.random.default_rng(1)
    bounds = [(0, 7), (7, 250), (250, 251), (251, 500)]
    for r in (None, rng):
        got = chunks(bounds, 60, r)
        assert all(b - a <= 60 for a, b in got)
        covered = np.zeros(500, int)
        for a, b in got:
            covered[a:b] += 1
        assert (covered == 1).all()


# ----------------------------------------------------------------------------- data, model, checkpoint


@pytest.fixture(scope="module")
def city_dataset(tmp_path_factory):
    """City traffic (2-minute runs, 4 cars, onsets 20-60 s): bags -> a dataset with tracks."""
    from minicity_experiments.generate import GenerateParams, generate
    from minicity_learning.dataset import DatasetParams, build_dataset, load_intersection_filter

    root = tmp_path_factory.mktemp("stream")
    p = GenerateParams.from_yaml(run_minutes=2.0, scenario="city_traffic", map_name="city", severity=(0.5, 1.0),
                                 onset_s=(20.0, 60.0))
    generate(root / "bags", hours=16 * 2 / 60, modes=["nominal", "nominal", "speeding", "lane_shift"], n_cars=4,
             seed=3, workers=2, params=p, progress=False, echo=lambda *a: None)
    dp = DatasetParams(map_name="city", split_fractions={"train": 0.5, "val": 0.25, "test": 0.25})
    build_dataset(sorted(glob.glob(str(root / "bags" / "*.bag"))), root / "ds", dp,
                  load_intersection_filter("city", 0.3), force=True, echo=lambda *a: None)
    return root


def test_dataset_tracks_are_the_resampled_streams(city_dataset):
    from minicity_learning.bagio import read_pose_streams

    tracks = {s: load_tracks(city_dataset / "ds", s) for s in ("train", "val", "test")}
    assert sum(len(t["t"]) for t in tracks.values()) > 16 * 120 * RATE * 0.8
    # every segment is on the 2 Hz grid, in time order, and labelled from the first status on
    for t in tracks.values():
        for a, b in track_segments(t):
            assert np.allclose(np.diff(t["t"][a:b]), 1 / RATE)
            assert len(set(t["run"][a:b])) == 1
        assert (t["mode"] >= 0).mean() > 0.95
    assert any((t["mode"] > 0).any() and (t["mode"] == 0).any() for t in tracks.values())
    # a segment equals resample() of its bag's stream
    bag = sorted(glob.glob(str(city_dataset / "bags" / "*.bag")))[0]
    stream = read_pose_streams(bag)["/vrpn_client_node/car1/pose"]
    t2, p2 = resample(stream.t, stream.poses, RATE, 0.5, 1.0, 3.0)[0]
    found = [(s, a) for s, t in tracks.items() for a, b in track_segments(t)
             if b - a == len(t2) and abs(t["t"][a] - t2[0]) < 1e-9 and np.allclose(t["poses"][a:b], p2, atol=1e-5)]
    assert found, "the first segment of car1 is not in the tracks"


def random_detector(map_name="city", seed=0, kind="stream-gru"):
    torch.manual_seed(seed)
    model = build_stream_model(kind, **({"hidden_size": 16} if kind in ("stream-gru", "stream-lstm") else {}))
    feats = StepFeatures(map_name, RATE, [0.3, 0.0, 0.0, 0.0, 0.3], [0.2, 0.5, 0.05, 0.2, 0.45])
    return StreamingDetector(model, feats, CusumRule(0.0, 2.0), kind)


def online_step(det, cars, city, **over):
    p = replace(load_detector_params(), intersection_id=None, watch_radius_m=0.0, max_age_s=1e9,
                future_tolerance_s=1e9, **over)
    return DetectorStep.from_params(det, p, cars, city)


def feed(step, poses):
    """Feed (t, car, x, y, yaw) in order, ticking on new samples; (car, grid index) -> logit."""
    out = {}
    for t, car, x, y, th in poses:
        if step.add_pose(MocapPose.from_yaw(car, t, x, y, th), now=t).new_sample:
            for e in step.tick(t).estimates:
                out[(e.vehicle_id, round(e.window_end_t * RATE))] = step.online._streams[e.vehicle_id].logit
    return out


@pytest.mark.parametrize("kind", ["stream-gru", "stream-lstm", "stream-cfc", "residual-cusum"])
def test_online_scores_equal_offline_scores_of_a_recorded_bag(city_dataset, kind):
    from minicity_learning.bagio import read_pose_streams

    det = random_detector(kind=kind)
    city = load_map("city")
    bag = sorted(glob.glob(str(city_dataset / "bags" / "*.bag")))[1]
    streams = read_pose_streams(bag)
    cars = ["car1", "car2", "car3"]
    offline = {}
    for car in cars:
        s = streams[f"/vrpn_client_node/{car}/pose"]
        for t2, p2 in resample(s.t, s.poses, RATE, 0.5, 1.0, 3.0):
            if len(t2) > 1:
                z, _ = det.model(torch.from_numpy(det.features.standardize(det.features.track(p2)))[None])
                offline.update({(car, round(tk * RATE)): float(v) for tk, v in zip(t2[1:], z[0].detach().numpy())})
    poses = sorted((t, car, *pose) for car in cars
                   for t, pose in zip(streams[f"/vrpn_client_node/{car}/pose"].t, streams[f"/vrpn_client_node/{car}/pose"].poses))
    online = feed(online_step(det, cars, city, handover_max_age_s=0.0), poses)   # offline: each segment from zero
    assert len(online) > 0.95 * len(offline)
    assert set(online) <= set(offline)
    err = max(abs(online[k] - offline[k]) for k in online)
    assert err < 1e-4, err
    assert np.ptp(list(offline.values())) > 0.01        # not a constant: the comparison means something


def straight(car, t0, t1, y=0.0, hz=100.0, x0=0.0, speed=0.3):
    t = np.arange(t0, t1, 1 / hz)
    return [(float(ti), car, x0 + speed * (ti - t0), y, 0.0) for ti in t]


def test_state_bridges_short_dropouts_resets_after_long_ones_and_is_forgotten():
    det = random_detector()
    city = load_map("city")
    step = online_step(det, ["car1"], city, forget_s=5.0, stale_s=1.0, handover_max_age_s=0.0)
    feed(step, straight("car1", 100.0, 110.0))
    st = step.online._streams["car1"]
    n_before = st.steps
    assert n_before >= 19
    # a 0.8 s dropout (<= bridge_gap_s 1.0) is bridged: the state goes on
    feed(step, straight("car1", 110.8, 112.0, x0=0.3 * 10.8))
    assert step.online._streams["car1"].steps > n_before + 2
    st = step.online._streams["car1"]
    st.s, st.alarmed = 5.0, True                      # an alarm raised before the gap
    # a 3 s gap resets the recurrent state to zero but keeps the evidence
    feed(step, straight("car1", 115.0, 115.6, x0=4.5))
    st = step.online._streams["car1"]
    assert st.steps <= 2
    assert st.alarmed or st.s > 0
    # the reset state is the zero state: one more sample scores as from scratch
    fresh = online_step(det, ["car1"], city, handover_max_age_s=0.0)
    got = feed(fresh, straight("car1", 115.0, 115.6, x0=4.5))
    assert got and all(abs(v - st.logit) < 1e-5 for k, v in got.items() if k[1] == round(st.track.buffer.last_sample_time * RATE))
    # silent beyond forget_s: forgotten, state and alarm with it
    step.tick(115.6 + 6.0)
    assert "car1" not in step.online._streams and "car1" not in step.online.flagged


def test_flags_follow_the_alarm_and_warn_cross_traffic():
    det = random_detector()
    det.alarm = CusumRule(drift=-100.0, threshold=1.0)        # every sample raises the alarm
    city = load_map("city")
    step = online_step(det, ["car1"], city)
    step.online.alarm = det.alarm
    feed(step, straight("car1", 100.0, 103.0))
    assert "car1" in step.online.flagged and "car1" in step.online.judged
    det2 = random_detector()
    det2.alarm = CusumRule(drift=100.0, threshold=1.0)        # never
    step2 = online_step(det2, ["car1"], city)
    feed(step2, straight("car1", 100.0, 103.0))
    assert step2.online.flagged == {} and "car1" in step2.online.judged


def test_stream_checkpoint_round_trip_and_refusals(tmp_path):
    det = random_detector(kind="stream-lstm")
    path = save_stream_checkpoint(tmp_path / "m.safetensors", det.model, "stream-lstm", {"hidden_size": 16},
                                  det.features, det.alarm, "abc")
    back = load_detector(path, map_name="minicity")
    assert isinstance(back, StreamingDetector) and back.alarm == det.alarm
    assert back.features.map_name == "minicity" and back.kind == "stream-lstm"
    x = torch.randn(2, 5, len(FEATURE_NAMES))
    assert torch.allclose(back.model(x)[0], det.model(x)[0])
    bad = build_stream_model("stream-lstm", hidden_size=16)
    with torch.no_grad():
        next(bad.parameters()).fill_(math.nan)
    p2 = save_stream_checkpoint(tmp_path / "nan.safetensors", bad, "stream-lstm", {"hidden_size": 16},
                                det.features, det.alarm, "abc")
    with pytest.raises(CheckpointError, match="non-finite"):
        load_detector(p2)
    with pytest.raises(CheckpointError, match="2.0 Hz, caller uses 10.0 Hz"):
        load_detector(path, expected_rate_hz=10.0)


def test_training_on_tracks_calibrates_and_ships_an_alarm(city_dataset, tmp_path):
    params = load_stream_config(epochs=2, progress=False, hidden_size=16)
    path = train_stream_model("stream-gru", city_dataset / "ds", tmp_path, params, echo=lambda *a: None)
    det = load_detector(path)
    assert isinstance(det, StreamingDetector)
    assert det.features.fitted and det.meta["training"]["calibration"]["tried"]
    cal = det.meta["training"]["calibration"]
    assert det.alarm.threshold > 0 and det.alarm.drift in params.drifts
    val = det.meta["training"]["val"]
    # the calibrated alarm keeps the val split's nominal alarms within the target
    assert val["false_alarms"] <= params.target_false_alarms_per_hour * cal["nominal_hours"]
    rows = track_rows(load_tracks(city_dataset / "ds", "val"), det.features)
    assert len(score_rows(det.model, det.features, rows)) == len(rows.t)


def test_miniature_benchmark_trains_calibrates_and_scores_streaming_against_windowed(city_dataset, tmp_path, capsys):
    """The benchmark's streaming steps on a miniature: `minicity train --model stream-gru` with
    the alarm calibrated on another data set's val split, then `minicity stream-eval` beside a
    windowed network; the report's operating point is the alarm's figures recomputed here."""
    import json

    from minicity_experiments.cli import main

    ds = city_dataset / "ds"
    assert main(["train", "--model", "stream-gru", "--data", str(ds), "--calibration-data", str(ds),
                 "--out", str(tmp_path / "m"), "--epochs", "2", "--no-progress"]) == 0
    model = tmp_path / "m" / "stream-gru.safetensors"
    assert main(["train", "--model", "lstm", "--data", str(ds), "--calibration-data", str(ds),
                 "--out", str(tmp_path / "m")]) == 2         # the option belongs to stream-* models
    assert main(["stream-eval", "--data", str(ds), "--models", str(model), "lstm", "--bootstrap", "20",
                 "--closed-loop-car-hours", "0.02", "--closed-loop-cars", "2", "--closed-loop-minutes", "0.5",
                 "--out", str(tmp_path / "eval")]) == 0
    report = json.loads((tmp_path / "eval" / "stream_eval.json").read_text())
    assert [m["name"] for m in report["methods"]] == ["Streaming FailureNet-GRU", "FailureNet-LSTM"]
    loop = report["methods"][0]["closed_loop"]      # the streaming model only, in the batch city
    assert loop["car_hours"] >= 0.02 and loop["sessions"] == 2 and loop["estimates"] > 0
    assert "closed_loop" not in report["methods"][1]
    assert "Closed loop" in (tmp_path / "eval" / "stream_eval.md").read_text()
    assert (tmp_path / "eval" / "stream_eval_delay_vs_false_alarms.png").stat().st_size > 10_000
    det = load_detector(model)
    from minicity_common.map import load_map
    from minicity_learning.tracks import watched_tracks

    rows = track_rows(watched_tracks(load_tracks(ds, "test"), load_map("city"), report["watch_radius_m"]), det.features)
    fig = alarm_figures(alarms(det.alarm, score_rows(det.model, det.features, rows), rows), rows)
    op = report["methods"][0]["operating_point"]
    assert op["false_alarms"] == fig["false_alarms"] and op["detected"] == fig["detected"]
    assert report["watch_radius_m"] == load_detector_params().watch_radius_m
    for bad in (["--fa-per-hour", "0"], ["--watch-radius", "-1"], ["--bootstrap", "-1"],
                ["--closed-loop-car-hours", "-1"]):
        assert main(["stream-eval", "--data", str(ds), "--models", str(model), *bad]) == 2
    assert "--" in capsys.readouterr().err


def test_entries_flagged_ahead_counts_failing_entries_with_a_lead():
    from minicity_learning.tracks import entries_flagged_ahead

    rows, _ = synthetic_rows([np.zeros(10), np.zeros(10)], [np.array([1] * 10), np.array([1] * 10)])
    rows.in_box = np.zeros(20, bool)
    rows.in_box[[6, 7, 8, 11, 12, 13]] = True  # run 0 enters at row 6; run 1 at row 11 (its second row)
    alarmed = np.zeros(20, bool)
    alarmed[4:] = True                           # run 0 flagged from 1 s before its entry
    fig = entries_flagged_ahead(alarmed, rows, lead_s=1.0)
    assert (fig["entries"], fig["flagged_ahead"]) == (2, 1)       # run 1 was seen 0.5 s before its entry
    assert entries_flagged_ahead(alarmed, rows, lead_s=1.0, runs={1})["flagged_ahead"] == 0
    alarmed[4] = False
    assert entries_flagged_ahead(alarmed, rows, lead_s=1.0)["flagged_ahead"] == 0


def test_hand_over_continues_a_cars_state_at_the_next_computer_and_refuses_bad_states():
    """A car watched by computer A, then (after 5 s unseen) by B: B starts from A's published state
    (recurrent state, evidence, alarm) and its first score is the model continued from it; without
    hand-over B starts from zero; a state of another model, of the wrong size or with NaN is refused."""

    det = random_detector()
    det.alarm = CusumRule(drift=0.0, threshold=50.0)
    city = load_map("city")
    a = online_step(det, ["car1"], city, handover_max_age_s=30.0)
    a.online.alarm = det.alarm
    feed(a, straight("car1", 100.0, 106.0))
    st = a.online._streams["car1"]
    st.s, st.alarmed = 60.0, True                               # A has flagged the car
    states = a.online.handover_states()
    assert [h.vehicle_id for h in states] == ["car1"] and states[0].alarmed and states[0].s == 60.0
    h = states[0]
    assert h.stamp == a.online.buffer("car1").last_sample_time and h.model == det.identity
    later = straight("car1", 111.0, 112.1, x0=3.3)
    for max_age in (30.0, 0.0):
        b = online_step(det, ["car1"], city, handover_max_age_s=max_age)
        b.online.alarm = det.alarm
        b.online.intersection_id = "I2"
        assert b.online.receive_handover(h)
        feed(b, later[:51])                                      # two 2 Hz samples: one scored row
        st = b.online._streams["car1"]
        assert st.steps == 1
        assert ("car1" in b.online.flagged) is bool(max_age), max_age
        assert b.online.handovers["adopted"] == (1 if max_age else 0)
        samples = b.online.buffer("car1").recent(2)
        start = torch.tensor([h.state], dtype=torch.float32) if max_age else det.zero_state(1)
        z, _ = det.step(samples[:1], samples[1:], start)
        assert abs(float(z[0]) - st.logit) < 1e-5                # B continued A's state (or started at zero)
    for bad in (replace(h, model="stream-gru:other"), replace(h, state=h.state[:-1]),
                replace(h, state=(math.nan,) + h.state[1:]), replace(h, s=-1.0)):
        assert not b.online.receive_handover(bad)
    assert b.online.handovers["refused"] == 4


def test_residual_cusum_baseline_fits_nominal_statistics_and_flags_a_weaving_car(city_dataset, tmp_path):
    """The classical baseline: no learnt weights; its residuals are standardized on nominal driving
    (mean 0, std 1 there), and a car weaving at 0.5 Hz (yaw-rate energy) or 10 cm off the lane
    scores far above nominal."""
    params = load_stream_config(progress=False)
    path = train_stream_model("residual-cusum", city_dataset / "ds", tmp_path, params, echo=lambda *a: None)
    det = load_detector(path)
    assert isinstance(det, StreamingDetector) and det.n_params == 0 and det.kind == "residual-cusum"
    from minicity_learning.stream_training import deployed_watch_radius, load_watched_rows

    rows = load_watched_rows(city_dataset / "ds", "train", det.features, deployed_watch_radius(None))
    nominal = rows.mode == 0
    z = score_rows(det.model, det.features, rows)
    m = det.model
    r = torch.cat([m.residuals(torch.from_numpy(det.features.standardize(rows.raw[a:b]))[None])[0][0]
                   for a, b in rows.bounds]).numpy()
    rz = (r - m.residual_mean.numpy()) / m.residual_std.numpy()
    lat, speed, yaw = rz[nominal].T
    assert abs(lat.mean()) < 1e-3 and abs(yaw.mean()) < 1e-3 and abs(lat.std() - 1) < 1e-2 and abs(yaw.std() - 1) < 1e-2
    assert (r[nominal, 1] == 0).all()                         # nominal cars never exceed the limit here
    assert float(m.speed_limit) == 0.5                       # the city's lanes
    t = np.arange(40) / RATE
    weave = np.column_stack([0.3 * np.ones(40), 0.6 * np.sin(2 * np.pi * 0.5 * t), 0.1 * np.ones(40),
                             np.zeros(40), np.zeros(40)])
    zw, _ = m(torch.from_numpy(det.features.standardize(weave))[None])
    assert float(zw[0, 5:].min()) > np.percentile(z[nominal], 99)


def test_handed_over_tracks_chain_a_runs_stretches_and_carry_the_state(city_dataset):
    """Offline hand-over: a run's watched stretches form one chain while the gaps between them are
    at most max_age_s; scoring a chain equals running the model over its stretches one after the
    other from one state; with max_age 0 every stretch starts from zero."""
    from minicity_learning.tracks import handed_over_tracks

    det = random_detector()
    city = load_map("city")
    tracks = load_tracks(city_dataset / "ds", "train")
    chained = handed_over_tracks(tracks, city, 5.0, 30.0)
    rows = track_rows(chained, det.features)
    assert rows.chains is not None and len(set(rows.chains)) < len(rows.chains)     # some stretches continue
    z = score_rows(det.model, det.features, rows)
    groups = {}
    for i, c in enumerate(rows.chains):
        groups.setdefault(c, []).append(i)
    seg = next(g for g in groups.values() if len(g) >= 2)
    x = det.features.standardize(rows.raw)
    state, want = None, []
    for i in seg:
        a, b = rows.bounds[i]
        logits, state = det.model(torch.from_numpy(x[a:b])[None], state)
        want.append(logits[0].detach().numpy())
    got = np.concatenate([z[rows.bounds[i][0]:rows.bounds[i][1]] for i in seg])
    assert np.allclose(got, np.concatenate(want), atol=1e-5)
    alone = track_rows(handed_over_tracks(tracks, city, 5.0, 0.0), det.features)
    assert len(set(alone.chains)) == len(alone.chains)                               # nothing continues
    first = alone.bounds[0]
    z0 = score_rows(det.model, det.features, alone)
    zz, _ = det.model(torch.from_numpy(det.features.standardize(alone.raw[first[0]:first[1]]))[None])
    assert np.allclose(z0[first[0]:first[1]], zz[0].detach().numpy(), atol=1e-5)
