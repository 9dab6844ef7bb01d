"""minicity safety-eval: statistics against hand-checked values and a tiny end-to-end evaluation."""
import argparse
import json

import numpy as np
import pytest

from minicity_experiments import cli_safety_eval as se
from minicity_experiments.batch_city import CrossingScenario


def test_wilson_interval_reference_values():
    # reference values of the Wilson score interval at z = 1.96
    assert se.wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert se.wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert se.wilson_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    assert se.wilson_interval(0, 0) == (0.0, 1.0)


def test_reduction_and_bootstrap():
    off = [1] * 10 + [0] * 10
    on = [1] + [0] * 19
    assert se.reduction(off, on) == pytest.approx(0.9)
    assert se.reduction([0, 0], [1, 0]) is None
    lo, hi = se.bootstrap_reduction_ci(off, on, seed=0)
    assert lo < 0.9 < hi <= 1.0
    assert se.bootstrap_reduction_ci(off, on, seed=0) == (lo, hi)      # seeded
    assert se.bootstrap_reduction_ci([0, 0], [0, 0]) is None


class FastCarDetector:
    """Picklable stub: flags a window whose mean speed is above 0.4 m/s (the speeding car)."""

    L, rate_hz, name = 4, 2.0, "fast-car-stub"

    def predict_proba(self, X):
        X = np.asarray(X)
        v = np.hypot(*np.diff(X[:, :, :2], axis=1).transpose(2, 0, 1)).mean(axis=1) * self.rate_hz
        return (v > 0.4).astype(float)


def test_tiny_safety_eval_table_structure(tmp_path):
    report = se.safety_eval(2, ["speeding"], FastCarDetector(), seed=1, workers=1, duration_s=30.0,
                            detector_params={"L": 4},
                            scenario=CrossingScenario(time_to_box_s=(8.0, 9.0), offset_range_s=(0.0, 1.0)))
    assert [s["warnings"] for s in report["sessions"]] == [False, True, False, True]
    assert [s["run"] for s in report["sessions"]] == [0, 0, 1, 1]
    m = report["per_mode"]["speeding"]
    assert m["runs"] == 2 and report["all"]["runs"] == 2
    for side in ("off", "on"):
        k = m[side]["collisions"]
        assert k == sum(s["collision"] for s in report["sessions"] if s["warnings"] == (side == "on"))
        assert m[side]["collision_ci"] == list(se.wilson_interval(k, 2))
    on = [s for s in report["sessions"] if s["warnings"]]
    assert all(s["flagged_before_box"] for s in on)          # the stub sees the speeding car
    assert all(s["first_warning_t"] is not None and s["lead_time_s"] > 0 for s in on)
    assert not any(s["nominal_flagged"] for s in on)
    assert m["lead_time_s"]["n_warned"] == 2
    table = se.markdown_table(report)
    lines = table.strip().splitlines()
    assert lines[2].startswith("| mode | runs | collisions off | collisions on")
    assert lines[4].startswith("| speeding | 2 |") and lines[5].startswith("| **all** | 2 |")
    json.dumps(report, default=float)                         # serialisable for --json


def test_cli_rejects_unknown_mode(capsys):
    parser = argparse.ArgumentParser()
    se.add_arguments(parser)
    args = parser.parse_args(["--runs", "1", "--modes", "flying", "--detector", "nope", "--no-progress"])
    assert se.run(args) == 2
    assert "flying" in capsys.readouterr().err
