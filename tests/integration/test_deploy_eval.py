"""A short `minicity deploy-eval` through the real nodes (one mode, one method, a short session):
the table has the paper's structure and the scored estimates respect the ground truth."""
import json
import subprocess

import pytest

from failure_injection.modes import MODES

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.xdist_group("live_sil")]


def test_short_deploy_eval(tmp_path):
    out = subprocess.run(["minicity", "deploy-eval", "--models", "lstm", "--modes", "speeding", "--minutes", "0.75",
                          "--map", "minicity",
                          "--out", str(tmp_path), "--json", str(tmp_path / "deploy.json"),
                          "--markdown", str(tmp_path / "deploy.md"), "--plots", str(tmp_path / "plots")],
                         capture_output=True, text=True, timeout=400)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    result = json.loads((tmp_path / "deploy.json").read_text())
    (name, entry), = result["methods"].items()
    assert name == "FailureNet-LSTM" and entry["params"] == 26049
    acc = entry["accuracy"]
    assert set(acc) == {"all", "n_scored", *MODES}
    # only the modes that drove are scored; the others are n/a
    assert acc["periodic"] is None and acc["lane_shift"] is None and acc["manual"] is None
    assert acc["speeding"] is not None and acc["nominal"] is not None and acc["n_scored"] >= 20
    assert "| FailureNet-LSTM |" in (tmp_path / "deploy.md").read_text()
    assert (tmp_path / "plots" / "timeline_speeding.png").stat().st_size > 10000

    from minicity_experiments.deploy_eval import score_session
    from minicity_common.map import load_map
    bag = next(tmp_path.glob("deploy_speeding*.bag"))
    session = score_session(bag, load_map("minicity"), {"lstm": "/intersection/I0/failure_estimates"})
    assert session.modes == {"car1": "nominal", "car2": "speeding"}
    scored = [e for e in session.estimates["lstm"] if not e.excluded]
    assert {e.mode for e in scored if e.vehicle == "car2"} == {"speeding"}
    assert all(abs(e.t - round(e.t)) < 1e-3 for e in scored)          # scored at 1 Hz
    assert any(e.excluded == "near intersection" for e in session.estimates["lstm"]) or not session.passages
