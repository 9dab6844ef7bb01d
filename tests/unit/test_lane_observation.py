"""Lane-observation model: perturbation geometry, applied statistics, frame holding, the measured config."""
import math

import numpy as np
import pytest

from minicity_experiments.lane_observation import (DEFAULT_CONFIG, LaneObservationModel, LaneObservationParams,
                                                   line_error, measure, perturb_line)


def straight(y0, xs=np.linspace(0.2, 1.2, 11)):
    return np.column_stack([xs, np.full_like(xs, y0)])


def test_perturb_line_offset_and_heading_hand_checked():
    line = straight(0.18)
    out = perturb_line(line, 0.01, 0.0, 0.6)
    np.testing.assert_allclose(out[:, 1], 0.19)
    np.testing.assert_allclose(out[:, 0], line[:, 0])
    turned = perturb_line(line, 0.0, math.radians(10), 0.6)
    # lateral error grows with tan(10 deg) per metre ahead of the 0.6 m reference, x unchanged
    k = np.argmin(np.abs(line[:, 0] - 1.2))
    assert turned[k, 1] == pytest.approx(0.18 + 0.6 * math.tan(math.radians(10)))
    assert turned[0, 1] == pytest.approx(0.18 - 0.4 * math.tan(math.radians(10)))
    np.testing.assert_allclose(turned[:, 0], line[:, 0])
    e = line_error(turned, line, 0.6)
    assert e[0] == pytest.approx(0.0, abs=2e-3) and e[1] == pytest.approx(math.radians(10), abs=2e-3)


def test_line_error_needs_overlap():
    assert line_error(straight(0.0, np.linspace(2.0, 3.0, 5)), straight(0.0), 0.6) is None
    assert line_error(straight(0.03), straight(0.0), 0.6) == pytest.approx((0.03, 0.0), abs=1e-12)


def test_applied_statistics_match_configuration():
    p = LaneObservationParams(center_offset_bias_m=0.004, center_offset_std_m=0.02, center_heading_std_rad=0.03,
                              right_offset_std_m=0.01, right_heading_bias_rad=-0.01, right_heading_std_rad=0.02,
                              center_drop_rate=0.1, right_drop_rate=0.3, offset_role_correlation=0.5,
                              frame_correlation=0.8)
    model = LaneObservationModel(p, 1, np.random.default_rng(3))
    truth = {"center": straight(0.18), "right": straight(-0.18)}
    n = 20000
    err = np.full((n, 2, 2), np.nan)
    for k in range(n):
        obs = model.observe(truth)
        for j, role in enumerate(("center", "right")):
            if role in obs:
                err[k, j] = line_error(obs[role], truth[role], p.ref_distance_m)
    c_off, r_off = err[:, 0, 0], err[:, 1, 0]
    assert np.mean(np.isnan(c_off)) == pytest.approx(0.1, abs=0.01)
    assert np.mean(np.isnan(r_off)) == pytest.approx(0.3, abs=0.015)
    assert np.nanmean(c_off) == pytest.approx(0.004, abs=0.0015)
    assert np.nanstd(c_off) == pytest.approx(0.02, rel=0.08)
    assert np.nanstd(r_off) == pytest.approx(0.01, rel=0.08)
    assert np.nanstd(err[:, 0, 1]) == pytest.approx(0.03, rel=0.08)
    assert np.nanmean(err[:, 1, 1]) == pytest.approx(-0.01, abs=0.002)
    both = ~np.isnan(c_off) & ~np.isnan(r_off)
    assert np.corrcoef(c_off[both], r_off[both])[0, 1] == pytest.approx(0.5, abs=0.05)
    lag = ~np.isnan(c_off[1:]) & ~np.isnan(c_off[:-1])
    assert np.corrcoef(c_off[1:][lag], c_off[:-1][lag])[0, 1] == pytest.approx(0.8, abs=0.04)
    # headings of the two roles are uncorrelated when configured so
    assert abs(np.corrcoef(err[both, 0, 1], err[both, 1, 1])[0, 1]) < 0.05


def test_zero_error_model_returns_map_lines_and_holds_between_frames():
    class Driver:
        calls = 0

        def simulated_detection(self, pose):
            Driver.calls += 1
            return {"center": straight(0.18 + pose[1]), "right": straight(-0.18 + pose[1])}

    class Fleet:
        drivers = [Driver()]

    class World:
        t = 0.0
        state = np.zeros((1, 5))

    model = LaneObservationModel(LaneObservationParams(camera_rate_hz=10.0), 1, np.random.default_rng(0)).bind(Fleet())
    w = World()
    first = model(w, 0)
    np.testing.assert_allclose(first["center"], straight(0.18), atol=1e-12)
    w.t, w.state[0, 1] = 0.05, 0.5            # within the 0.1 s frame period: the held frame
    assert model(w, 0) is first and Driver.calls == 1
    w.t = 0.1
    np.testing.assert_allclose(model(w, 0)["right"], straight(0.32), atol=1e-12)
    assert Driver.calls == 2


def test_params_validation_and_config(tmp_path):
    with pytest.raises(ValueError, match="center_drop_rate"):
        LaneObservationParams(center_drop_rate=1.5)
    bad = tmp_path / "bad.yaml"
    bad.write_text("center_offset_std: 0.1\n")
    with pytest.raises(ValueError, match="unknown key"):
        LaneObservationParams.from_yaml(bad)
    p = LaneObservationParams.from_yaml(DEFAULT_CONFIG)        # the measured file
    assert 0 < p.center_offset_std_m < 0.05 and 0 < p.right_offset_std_m < 0.05
    assert 0 < p.frame_correlation < 1 and p.camera_rate_hz == 15.0
    assert "--measure" in DEFAULT_CONFIG.read_text()


def test_measure_on_a_few_rendered_frames():
    result = measure(n_sequences=3, frames_per_sequence=6, seed=1, echo=None)
    p = LaneObservationParams(**result["params"])
    assert result["measured"]["frames"] > 0
    assert p.center_offset_std_m < 0.05
    assert 0.0 <= result["measured"]["frames_no_line_rate"] <= 1.0
