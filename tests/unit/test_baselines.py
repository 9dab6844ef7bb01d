"""Threshold baselines: grid search, scores on hand-made windows, json round trip."""
import json
import math

import numpy as np
import pytest

from intersection_manager.baselines import (ThresholdBaseline, fft_power_scores, grid_search_threshold,
                                            kalman_residuals, speed_scores)


def straight(v, L=20, rate_hz=2.0, heading=0.4, wobble=0.0, wobble_period_steps=4):
    """A straight drive at speed v (m/s); ``wobble`` adds a yaw/lateral oscillation of that amplitude."""
    t = np.arange(L) / rate_hz
    s = v * t
    lateral = wobble * np.sin(2 * math.pi * np.arange(L) / wobble_period_steps)
    c, si = math.cos(heading), math.sin(heading)
    x, y = s * c - lateral * si, s * si + lateral * c
    theta = heading + wobble * np.cos(2 * math.pi * np.arange(L) / wobble_period_steps)
    return np.stack([x, y, theta], axis=1)


def test_grid_search_finds_the_separating_threshold():
    threshold, acc = grid_search_threshold([1, 2, 3, 10, 11, 12], [0, 0, 0, 1, 1, 1])
    assert threshold == 6.5 and acc == 1.0


def test_grid_search_best_imperfect_cut():
    # scores 1..6 with labels 0 0 1 0 1 1: cut at 2.5 -> 5/6 correct (one safe window at 4 wrong),
    # cut at 4.5 -> 5/6 too (the unsafe 3 wrong); ties go to the lowest threshold
    threshold, acc = grid_search_threshold([1, 2, 3, 4, 5, 6], [0, 0, 1, 0, 1, 1])
    assert threshold == 2.5 and acc == pytest.approx(5 / 6)


def test_grid_search_all_one_class_and_bad_input():
    threshold, acc = grid_search_threshold([0.3, 0.5], [0, 0])
    assert acc == 1.0 and threshold > 0.5  # everything predicted safe
    threshold, acc = grid_search_threshold([0.3, 0.5], [1, 1])
    assert acc == 1.0 and threshold < 0.3
    with pytest.raises(ValueError, match="equally many"):
        grid_search_threshold([1, 2], [1])


def test_speed_scores_by_hand():
    X = np.stack([straight(0.3), straight(0.5)])
    np.testing.assert_allclose(speed_scores(X, 2.0, "mean"), [0.3, 0.5], rtol=1e-9)
    np.testing.assert_allclose(speed_scores(X, 2.0, "max"), [0.3, 0.5], rtol=1e-9)


def test_speed_baseline_fits_between_nominal_and_speeding():
    X = np.stack([straight(v) for v in (0.28, 0.3, 0.32, 0.48, 0.5, 0.52)])
    y = np.array([0, 0, 0, 1, 1, 1])
    b = ThresholdBaseline("speed-threshold")
    params = b.fit(X, y)
    assert params["threshold"] == pytest.approx(0.40, abs=1e-6)  # midway between 0.32 and 0.48
    assert params["val_accuracy"] == 1.0
    np.testing.assert_array_equal(b.predict(np.stack([straight(0.35), straight(0.45)])), [0, 1])


def test_fft_power_zero_for_a_constant_yaw_and_large_for_a_wobble():
    calm, wobbly = straight(0.3), straight(0.3, wobble=0.2)
    p = fft_power_scores(np.stack([calm, wobbly]), "max")
    assert p[0] == pytest.approx(0.0, abs=1e-18)
    # cos with period 4 steps in 20 samples is rfft mode 5 with |X_5| = 20/2 * 0.2 = 2 -> power 4
    assert p[1] == pytest.approx(4.0, rel=1e-9)


def test_fft_ignores_yaw_wrapping():
    w = straight(0.3, heading=math.pi - 0.01, wobble=0.05)
    wrapped = w.copy()
    wrapped[:, 2] = (wrapped[:, 2] + math.pi) % (2 * math.pi) - math.pi
    assert np.abs(np.diff(wrapped[:, 2])).max() > 6
    np.testing.assert_allclose(fft_power_scores(wrapped[None], "max"), fft_power_scores(w[None], "max"), rtol=1e-9)


def test_kalman_residual_zero_on_constant_velocity_and_positive_on_a_wobble():
    r = kalman_residuals(np.stack([straight(0.3), straight(0.3, wobble=0.1)]), 2.0,
                         q_xy=0.01, q_theta=0.1, r_xy=0.01, r_theta=0.01)
    assert r.shape == (2, 18)
    np.testing.assert_allclose(r[0], 0.0, atol=1e-12)  # the constant-velocity model is exact
    assert r[1].mean() > 0.01


def test_kalman_baseline_separates_wobbly_windows_and_round_trips_json(tmp_path):
    X = np.stack([straight(0.3, heading=h) for h in (0.0, 1.0, 2.0)]
                 + [straight(0.3, heading=h, wobble=0.15) for h in (0.0, 1.0, 2.0)])
    y = np.array([0, 0, 0, 1, 1, 1])
    b = ThresholdBaseline("kalman")
    assert b.fit(X, y)["val_accuracy"] == 1.0
    path = b.save(tmp_path / "kalman.json")
    again = ThresholdBaseline.load(path)
    assert again.params == b.params and again.options == b.options
    np.testing.assert_array_equal(again.predict(X), y)
    np.testing.assert_array_equal(again.predict_proba(X), y.astype(np.float32))


def test_bad_baseline_files_are_refused(tmp_path):
    with pytest.raises(RuntimeError, match="no fitted threshold"):
        ThresholdBaseline("fft-threshold").predict(np.zeros((1, 20, 3)))
    bad = tmp_path / "b.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="corrupt"):
        ThresholdBaseline.load(bad)
    doc = ThresholdBaseline("kalman", params={"reduce": "max", "threshold": 0.2}).to_dict()
    doc["version"] = 99
    bad.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="version 99"):
        ThresholdBaseline.load(bad)
    with pytest.raises(ValueError, match="unknown baseline"):
        ThresholdBaseline("psychic")
