#!/usr/bin/env bash
# The car tests (tests/car_tests.txt) on the two kinds of car computer the stack supports, each a venv of
# the car profile made by scripts/venv.sh and kept up to date by its hash stamp:
#   .venv-car-py38           Python 3.8, Noetic's (Ubuntu 20.04), with requirements.txt's pins for 3.8
#                            (numpy 1.24, OpenCV 4.10) and the ROS Python's rospy & co. on its path
#   .venv-car-system-opencv  the ROS Python with the distribution's numpy, scipy and OpenCV
#                            (MINICITY_SYSTEM_OPENCV=1, how a car with a CSI camera installs): the
#                            GStreamer tests must run there (MINICITY_EXPECT_GSTREAMER=1)
# Python 3.8: $MINICITY_PY38, else the newest 3.8 of pyenv (`pyenv root`, else ~/.pyenv), else python3.8
# on PATH. Without one the car tests fail: they stand for the car computers on Noetic.
#
# Usage, with env.sh sourced (the workspace's messages, the ROS tools):
#   scripts/run_car_tests.sh --prepare       make or update the venvs only (make test does this first)
#   scripts/run_car_tests.sh [pytest args]   the tests in both venvs; MINICITY_CAR_TESTS=FILE: another list
set -uo pipefail
cd "$(dirname "$0")/.."
ROOT="$PWD"
ROS_PY=/usr/bin/python3
PY38_VENV="$ROOT/.venv-car-py38"
SYSTEM_VENV="$ROOT/.venv-car-system-opencv"
LIST="${MINICITY_CAR_TESTS:-tests/car_tests.txt}"
say() { printf 'scripts/run_car_tests.sh: %s\n' "$*" >&2; }

is_py38() { [ -n "$1" ] && "$1" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 8))' 2>/dev/null; }

find_py38() {
  local candidates=() root
  if [ -n "${MINICITY_PY38:-}" ]; then
    candidates=("$MINICITY_PY38")
  else
    root="$(pyenv root 2>/dev/null || echo "$HOME/.pyenv")"
    mapfile -t candidates < <(ls -d "$root"/versions/3.8*/bin/python 2>/dev/null | sort -V -r)
    candidates+=("$(command -v python3.8 || true)")
  fi
  for py in "${candidates[@]}"; do
    if is_py38 "$py"; then echo "$py"; return 0; fi
  done
  say "no Python 3.8 (${MINICITY_PY38:+MINICITY_PY38=$MINICITY_PY38, }pyenv's versions/3.8*, python3.8 on PATH):" \
      "the car tests run under the Python of ROS Noetic's car computers; install one (pyenv install 3.8)" \
      "or set MINICITY_PY38 to its python"
  return 1
}

prepare() {
  local py38 ros_path
  if [ -z "${MINICITY_ROOT:-}" ]; then
    say "source env.sh first (make test and make test-car do): the tests need the workspace's messages"
    return 1
  fi
  py38="$(find_py38)" || return 1
  # the ROS Python's own packages (rospy, roslaunch, rospkg, ...) for the Python that is not it; the
  # workspace's messages come from env.sh's PYTHONPATH at run time
  ros_path="$(env -u PYTHONPATH "$ROS_PY" -c 'import importlib, os
dirs = [os.path.dirname(os.path.dirname(importlib.import_module(m).__file__))
        for m in ("rospy", "roslaunch", "rosgraph", "genpy", "rospkg", "catkin_pkg", "std_msgs", "diagnostic_updater")]
print(":".join(dict.fromkeys(dirs)))')" || { say "$ROS_PY cannot import rospy: run make setup"; return 1; }
  bash scripts/venv.sh "$py38" "$PY38_VENV" car-test --ros-path "$ros_path" || return 1
  MINICITY_SYSTEM_OPENCV=1 bash scripts/venv.sh "$ROS_PY" "$SYSTEM_VENV" car-test || return 1
}

if [ "${1:-}" = --prepare ]; then
  prepare
  exit
fi
prepare || exit 1
mapfile -t modules < <(sed -e 's/#.*//' -e 's/[[:space:]]*$//' "$LIST" | grep -v '^$')
if [ ${#modules[@]} -eq 0 ]; then
  say "$LIST lists no test module"
  exit 1
fi
rc=0
for venv in "$PY38_VENV" "$SYSTEM_VENV"; do
  expect_gstreamer=0
  [ "$venv" = "$SYSTEM_VENV" ] && expect_gstreamer=1
  echo "car tests in $(basename "$venv") ($("$venv/bin/python" -c 'import sys, cv2, numpy
print("Python %d.%d.%d" % sys.version_info[:3], "numpy " + numpy.__version__, "OpenCV " + cv2.__version__, sep=", ")')):"
  PYTHONPATH="$ROOT/tests/car${PYTHONPATH:+:$PYTHONPATH}" MINICITY_EXPECT_GSTREAMER=$expect_gstreamer \
    "$venv/bin/python" -m pytest -q -p no:cacheprovider -p car_test_list "${modules[@]}" "$@"
  venv_rc=$?
  [ "$rc" -ne 0 ] || rc=$venv_rc
done
exit "$rc"
