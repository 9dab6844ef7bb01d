"""Hang guards (subprocess timeouts, wall-clock bounds) of the unit tests, scaled for where they run.

`make test` runs the unit tests at idle CPU priority beside the integration tests
(scripts/run_tests.sh): while a session wants both cores they get almost none, so a command that
takes seconds may wait minutes. The script sets ``MINICITY_TEST_TIMEOUT_SCALE`` (and scales
pytest-timeout's per-test limit the same way); run on their own, the guards are as written."""
import os


def hang_guard(seconds: float) -> float:
    """``seconds`` times ``$MINICITY_TEST_TIMEOUT_SCALE`` (default 1)."""
    scale = float(os.environ.get("MINICITY_TEST_TIMEOUT_SCALE", "1"))
    if not scale >= 1.0:
        raise ValueError(f"MINICITY_TEST_TIMEOUT_SCALE must be a number >= 1, got {scale!r}")
    return seconds * scale
