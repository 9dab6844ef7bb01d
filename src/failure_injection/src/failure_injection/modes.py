"""The failure modes of the FailureNet paper: the one place their names and labels live."""

MODES = ("nominal", "periodic", "lane_shift", "speeding", "manual")
FAILURE_MODES = MODES[1:]


def mode_index(mode: str) -> int:
    """Index of ``mode`` in :data:`MODES`; ValueError naming the mode otherwise."""
    try:
        return MODES.index(mode)
    except ValueError:
        raise ValueError(f"unknown failure mode {mode!r}; expected one of {', '.join(MODES)}") from None


def is_unsafe(mode: str) -> bool:
    """Binary FailureNet label z: every mode but nominal is a failure."""
    return mode_index(mode) != 0
