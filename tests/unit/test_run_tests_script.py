"""scripts/run_tests.sh (make test): the unit tests run beside the integration tests at idle CPU
priority in a session of their own, and a failure of either phase fails the script."""
import os
import subprocess
from pathlib import Path

import pytest
from hang_guard import hang_guard

from minicity_experiments.ros_session import ROOT


@pytest.mark.skipif(os.environ.get("MINICITY_UNIT_TESTS_AT_IDLE") != "1",
                    reason="only under scripts/run_tests.sh (make test), which sets MINICITY_UNIT_TESTS_AT_IDLE")
def test_the_unit_phase_runs_below_every_other_session(pytestconfig):
    assert os.sched_getscheduler(0) == os.SCHED_IDLE
    assert os.getpriority(os.PRIO_PROCESS, 0) == 19
    autogroup = Path("/proc/self/autogroup")
    if autogroup.exists():
        assert autogroup.read_text().split()[-1] == "19", autogroup.read_text()
    # its own session (so its autogroup is not the integration tests'): the session leader is
    # run_tests.sh's setsid, not the shell that started make
    leader_cmdline = Path(f"/proc/{os.getsid(0)}/cmdline").read_bytes().split(b"\0")
    assert any(b"pytest" in part for part in leader_cmdline), leader_cmdline
    # ... and with its hang guards scaled for that (pyproject's per-test timeout is 300 s)
    assert hang_guard(60) > 60 and pytestconfig.getoption("timeout") == hang_guard(300)


def test_a_failing_phase_fails_the_script(tmp_path):
    # selecting no test: pytest exits 5 in both phases, and the script must not report success
    env = {k: v for k, v in os.environ.items() if k != "MINICITY_TESTS_IN_SERIES"}
    out = subprocess.run(["bash", str(ROOT / "scripts" / "run_tests.sh"), "-k", "no_test_has_this_name"],
                         capture_output=True, text=True, timeout=hang_guard(300), env=env, cwd=tmp_path)
    assert out.returncode == 1, out.stdout[-2000:] + out.stderr[-2000:]
    assert "FAILED (unit tests exit 5, integration tests exit 5, car tests exit 5)" in out.stderr, out.stderr[-2000:]
    assert "unit tests:" in out.stdout and "integration tests:" in out.stdout and "car tests:" in out.stdout
