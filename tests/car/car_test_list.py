"""pytest plugin of scripts/run_car_tests.sh (``-p car_test_list``): a listed module that skips itself at
import (``pytest.importorskip``, a module-level skip) fails the run, as one that fails to import already
does, so no module of tests/car_tests.txt drops out of the car tests unseen."""
import pytest

_skipped = []


def pytest_collectreport(report):
    if report.skipped and report.nodeid.endswith(".py"):
        reason = report.longrepr[-1] if isinstance(report.longrepr, tuple) else report.longrepr
        _skipped.append(f"{report.nodeid}: {reason}")


def pytest_sessionfinish(session, exitstatus):
    if _skipped:
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        for line in _skipped:
            reporter.write_line(f"car tests: a listed module skipped itself at import: {line}", red=True)
        if session.exitstatus in (pytest.ExitCode.OK, pytest.ExitCode.NO_TESTS_COLLECTED):
            session.exitstatus = pytest.ExitCode.TESTS_FAILED
