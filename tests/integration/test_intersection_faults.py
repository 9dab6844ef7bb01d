"""Issue 14 hole 2, fail safe not fail open: during a warned crossing the failure_detector, the
reservation_manager and the master are killed in turn (real intersection.launch on a real
master; the two cars are emulated around the real IntersectionClient, see fault_scenario.py). No
car may enter the box while the flagged car is inside or within the threat distance; the killed
node comes back (respawn, or re-registration with a restarted master)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from minicity_experiments.ros_session import ROOT

pytestmark = [pytest.mark.ros, pytest.mark.slow]

HERE = Path(__file__).resolve().parent


@pytest.mark.parametrize("fault", ["failure_detector", "reservation_manager", "master"])
def test_no_car_enters_the_box_near_a_flagged_car_when_the_intersection_computer_fails(fault, speed_detector,
                                                                                       tmp_path):
    out = tmp_path / "timeline.json"
    run = subprocess.run([sys.executable, str(HERE / "fault_scenario.py"), "--fault", fault,
                          "--detector", str(speed_detector), "--out", str(out)],
                         capture_output=True, text=True, timeout=240, cwd=str(ROOT))
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    result = json.loads(out.read_text())
    tl, events = result["timeline"], result["events"]
    fault_t = next(e["t"] for e in events if "fault" in e)
    # the scenario is a real warned crossing: the nominal car was stopped by a warning before the fault
    assert any(r["stop"] and r["t"] < fault_t for r in tl), "the nominal car was never warned"
    violations = [r for r in tl if r["nominal_in_box"] and (r["failing_in_box"] or r["failing_near"])]
    assert not violations, (violations[:3], events)
    # ... and it was held after the fault, not released 1.5 s later
    assert all(r["speed"] == 0.0 for r in tl if fault_t < r["t"] < fault_t + 6.0), events
    logs = [e["log"] for e in events if "log" in e]
    if fault == "master":
        assert result["registered"], "the intersection nodes did not come back with the restarted master:\n" + \
            result["log_tail"]
        assert any("holding at the stop line" in line for line in logs), events
    else:
        culprit = "detector" if fault == "failure_detector" else "reservations"
        assert any(culprit in line and "holding at the stop line" in line for line in logs), events
        # respawned: the heartbeat comes back and the car's client sees the intersection again
        assert any(r["state"] == "ok" for r in tl if r["t"] > fault_t + 2.0), events
