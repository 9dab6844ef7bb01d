#!/usr/bin/env bash
# make test: the car tests (scripts/run_car_tests.sh: the car computers' Pythons, Python 3.8 as on Noetic
# and the ROS Python with the system's OpenCV), then the integration tests (real ROS masters, sessions
# at x1), both in the foreground and, beside them, the unit tests (no ROS) at idle CPU priority; then the
# unit tests' output; fails if any of the three failed.
#
# Why beside: the integration phase is wall-bound (its sessions run at x1 on fixed lengths) and
# leaves about a third of this 2-core machine idle; the unit phase is CPU-bound. At idle priority
# the unit tests only take CPU time no session wants. (They still cost something: on this VM a busy
# vCPU slows the other by up to about a quarter, see README.) With autogroup scheduling (Linux's default on a
# desktop and here) a nice value ranks a process only within its session, so the unit tests get a
# session of their own whose autogroup is set to nice 19, and the idle scheduling policy on top.
#
# The car tests go first, not beside the integration tests: their car.launch on emulated hardware is a
# live session of its own, and at normal priority they would take CPU from the sessions at x1.
#
# Usage: scripts/run_tests.sh [pytest args for every phase, e.g. -n 2 -k name]
# MINICITY_TESTS_IN_SERIES=1: unit tests first, then the car tests, then the integration tests (for a
# machine where the idle priority cannot be set, or to time the phases apart).
set -uo pipefail
cd "$(dirname "$0")/.."

pytest_cmd=(python -m pytest -q -p no:cacheprovider "$@")

# The car tests' venvs before any phase starts: the unit phase runs this script's own test, which then
# finds them up to date instead of making them beside this run.
car_rc=0
bash scripts/run_car_tests.sh --prepare || car_rc=$?
car_tests() {
    echo "car tests:"
    if [ "$car_rc" -eq 0 ]; then bash scripts/run_car_tests.sh "$@"; else return "$car_rc"; fi
}

if [ -e /proc/self/autogroup ] && ! [ -w /proc/self/autogroup ]; then
    echo "scripts/run_tests.sh: /proc/self/autogroup is not writable, so the unit tests cannot be put below" \
         "the ROS nodes' sessions; running the phases in series" >&2
    MINICITY_TESTS_IN_SERIES=1
fi
if [ "${MINICITY_TESTS_IN_SERIES:-0}" = 1 ]; then
    "${pytest_cmd[@]}" tests/unit && car_tests "$@" && "${pytest_cmd[@]}" tests/integration
    exit
fi

# At idle priority a test can wait minutes for CPU while a session wants both cores: its hang
# guards (pytest-timeout's 300 s per test, subprocess timeouts: tests/unit/hang_guard.py) are scaled.
timeout_scale=5
unit_log="$(mktemp -t minicity-unit-tests.XXXXXX.log)"
idle=()
if command -v chrt >/dev/null; then idle=(chrt --idle 0); fi
# setsid: a session (and so an autogroup) of its own; not a process group leader here, so setsid
# execs in place and $! is the unit tests' session leader.
setsid bash -c 'if [ -e /proc/self/autogroup ]; then echo 19 > /proc/self/autogroup || exit 97; fi; exec "$@"' \
    unit-tests env MINICITY_UNIT_TESTS_AT_IDLE=1 MINICITY_TEST_TIMEOUT_SCALE="$timeout_scale" \
    "${idle[@]}" nice -n 19 "${pytest_cmd[@]}" --timeout="$((300 * timeout_scale))" tests/unit \
    >"$unit_log" 2>&1 &
unit_pid=$!
trap 'kill -TERM -- "-$unit_pid" 2>/dev/null' EXIT
echo "unit tests: running beside the integration tests at idle CPU priority (log: $unit_log)"

car_tests "$@"
car_rc=$?

echo "integration tests:"
"${pytest_cmd[@]}" tests/integration
integration_rc=$?

if kill -0 "$unit_pid" 2>/dev/null; then echo "integration tests done; waiting for the unit tests"; fi
wait "$unit_pid"
unit_rc=$?
trap - EXIT
echo "unit tests:"
cat "$unit_log"
rm -f "$unit_log"
if [ "$integration_rc" -ne 0 ] || [ "$unit_rc" -ne 0 ] || [ "$car_rc" -ne 0 ]; then
    echo "make test: FAILED (unit tests exit $unit_rc, integration tests exit $integration_rc, car tests exit $car_rc)" >&2
    exit 1
fi
