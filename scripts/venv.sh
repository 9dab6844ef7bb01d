#!/usr/bin/env bash
# Make or update one of the project's venvs; fast when its hash stamp says it is up to date.
#
#   scripts/venv.sh PYTHON VENV PROFILE [--ros-path DIR[:DIR...]]
#
# PROFILE (versions: requirements.txt, the one place they are pinned; the other files name packages):
#   full      every line of requirements.txt for this Python and the project (editable, with the
#             `minicity` command); Python >= 3.10
#   car       what a car computer's nodes import (requirements-car.txt); Python >= 3.8
#   car-test  the car profile and the test tools (requirements-car-test.txt): the car tests' venvs
# The car profiles put the packages' sources on the venv's path with a .pth file instead of an editable
# install: the pip (20) and setuptools (44) of a venv on Ubuntu 20.04 cannot install a pyproject-only
# project in editable mode, and a car needs no offline tools.
#
# The venv sees PYTHON's system site, where the ROS Python has rospy. --ros-path is for a Python that is
# not the ROS Python (pyenv's 3.8 in the car tests): no system site, and the ROS Python's pure-Python
# packages (the directories of rospy, rospkg, ...) appended to the venv's path, after its own packages.
#
# MINICITY_SYSTEM_OPENCV=1 (car profiles): the system's OpenCV instead of the pip wheel, which has no
# GStreamer (CSI cameras: nvarguscamerasrc, libcamerasrc) and would shadow the system's cv2. JetPack
# ships its OpenCV; elsewhere python3-opencv is installed with apt-get when the Python has no cv2, and
# gstreamer1.0-plugins-base (videoconvert, appsink) when missing. A compiled cv2 imports only beside a
# numpy of the ABI it was built for: numpy 1.24 runs one built for an older 1.x (the pins for 3.8 beside
# JetPack's), numpy 2 none built for 1.x (the pins for 3.11 beside Debian 12's cv2 4.6: "_ARRAY_API not
# found"). When the system's cv2 does not import beside the pinned numpy, the venv takes the
# distribution's numpy and scipy as well (the scipy wheel needs its own numpy).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
log() { printf '[venv] %s\n' "$*"; }
die() { printf 'scripts/venv.sh: %s\n' "$*" >&2; exit 1; }

[ $# -ge 3 ] || die "usage: scripts/venv.sh PYTHON VENV full|car|car-test [--ros-path DIR[:DIR...]]"
PY="$1" VENV="$2" PROFILE="$3"
shift 3
ROS_PATH=""
if [ $# -gt 0 ]; then
  [ "$1" = "--ros-path" ] && [ $# -eq 2 ] || die "unknown arguments: $*"
  ROS_PATH="$2"
fi
SYSTEM_OPENCV="${MINICITY_SYSTEM_OPENCV:-0}"
PIP=(-m pip install -q --disable-pip-version-check)

case "$PROFILE" in
  full) REQS=() ;;
  car) REQS=("$ROOT/requirements-car.txt") ;;
  car-test) REQS=("$ROOT/requirements-car.txt" "$ROOT/requirements-car-test.txt") ;;
  *) die "unknown profile '$PROFILE' (full, car or car-test)" ;;
esac
if [ ! -x "$PY" ]; then
  found="$(command -v "$PY" 2>/dev/null)" || die "no Python '$PY'"
  PY="$found"
fi
PY_VERSION="$("$PY" -c 'import sys; print("%d.%d.%d" % sys.version_info[:3])')" || die "$PY does not run"
if [ "$PROFILE" = full ] && ! "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 10))'; then
  die "the full profile needs Python >= 3.10 (torch $(grep -m1 '^torch==' "$ROOT/requirements.txt" | cut -d= -f3)), $PY is $PY_VERSION; a car computer on Noetic's Python 3.8 installs the car profile: make setup-car"
fi
"$PY" -c 'import sys; sys.exit(sys.version_info < (3, 8))' || die "$PY is $PY_VERSION; the car profile needs Python >= 3.8"
if [ "$SYSTEM_OPENCV" = 1 ]; then
  [ "$PROFILE" != full ] || die "MINICITY_SYSTEM_OPENCV=1 is for the car profile (make setup-car): the full profile's wheels (torch, matplotlib) need requirements.txt's numpy"
  [ -z "$ROS_PATH" ] || die "MINICITY_SYSTEM_OPENCV=1 needs the distribution's Python (its OpenCV is built for it), not $PY with --ros-path"
elif [ "$SYSTEM_OPENCV" != 0 ]; then
  die "MINICITY_SYSTEM_OPENCV must be 0 or 1, not '$SYSTEM_OPENCV'"
fi

# What the venv is made of: another Python, profile or source of OpenCV makes a new venv (a car venv
# keeps no torch from a full one); changed requirement files update it in place.
config="profile=$PROFILE system_opencv=$SYSTEM_OPENCV ros_path=$ROS_PATH python=$(readlink -f "$PY") $PY_VERSION"
req_hash=$( (echo "$config"; cat "$ROOT/requirements.txt" "$ROOT/requirements-car.txt" "$ROOT/requirements-car-test.txt" \
  "$ROOT/pyproject.toml" "${BASH_SOURCE[0]}") | sha256sum | cut -c1-16)
ros_pth=zz-ros-python.pth
if [ "$PROFILE" = full ] && [ ! -f "$VENV/.profile" ] && [ -f "$VENV/.req-hash" ]; then
  echo "$config" > "$VENV/.profile"       # a hash stamp without a profile record: the ROS Python's full venv
fi
if [ -x "$VENV/bin/python" ] && [ "$(cat "$VENV/.profile" 2>/dev/null)" = "$config" ] \
    && "$VENV/bin/python" -c "import rospy" 2>/dev/null; then
  if [ "$(cat "$VENV/.req-hash" 2>/dev/null)" = "$req_hash" ]; then
    log "$VENV ($PROFILE, Python $PY_VERSION) up to date"
    exit 0
  fi
else
  log "creating $VENV from $PY (Python $PY_VERSION, profile $PROFILE)"
  rm -rf "$VENV"
  if [ -n "$ROS_PATH" ]; then "$PY" -m venv "$VENV"; else "$PY" -m venv --system-site-packages "$VENV"; fi
  echo "$config" > "$VENV/.profile"
fi
SITE="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
# pip would take the ROS Python's packages for installed ones (its netifaces is built for another Python)
rm -f "$SITE/$ros_pth"

apt_install() {
  command -v apt-get >/dev/null || die "MINICITY_SYSTEM_OPENCV=1: $PY lacks $* and there is no apt-get to install them"
  log "installing the distribution's $*"
  local sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "$@" >/dev/null
}
if [ "$SYSTEM_OPENCV" = 1 ]; then
  missing=()
  "$PY" -c "import cv2" 2>/dev/null || missing+=(python3-opencv)
  if command -v dpkg-query >/dev/null && ! dpkg-query -W -f='${Status}' gstreamer1.0-plugins-base 2>/dev/null \
      | grep -q "install ok installed"; then
    missing+=(gstreamer1.0-plugins-base)
  fi
  [ ${#missing[@]} -eq 0 ] || apt_install "${missing[@]}"
fi

log "installing the $PROFILE profile's packages into $VENV"
if [ "$PROFILE" = full ]; then
  "$VENV/bin/python" "${PIP[@]}" -r "$ROOT/requirements.txt"
  "$VENV/bin/python" "${PIP[@]}" --no-deps --no-build-isolation -e "$ROOT"
else
  names="$(mktemp)"
  trap 'rm -f "$names"' EXIT
  if [ "$SYSTEM_OPENCV" = 1 ]; then
    grep -h -v -E '^opencv-python-headless([[:space:]#]|$)' "${REQS[@]}" > "$names" || true
  else
    cat "${REQS[@]}" > "$names"
  fi
  if grep -q -E '^[A-Za-z]' "$names"; then
    "$VENV/bin/python" "${PIP[@]}" -r "$names" -c "$ROOT/requirements.txt"
  fi
  ls -d "$ROOT"/src/*/src > "$SITE/minicity-src.pth"
fi
if [ -n "$ROS_PATH" ]; then
  tr ':' '\n' <<< "$ROS_PATH" > "$SITE/$ros_pth"
fi
"$VENV/bin/python" -c "import rospy" 2>/dev/null || die "$VENV cannot import rospy (ROS Python: $PY${ROS_PATH:+, --ros-path $ROS_PATH})"
if [ "$SYSTEM_OPENCV" = 1 ]; then
  if ! "$VENV/bin/python" -c "import cv2" 2>/dev/null; then
    log "the system's cv2 does not import beside numpy $("$VENV/bin/python" -c 'import numpy; print(numpy.__version__)' 2>/dev/null || echo '?'): the distribution's numpy and scipy instead"
    missing=()
    "$PY" -c "import numpy" 2>/dev/null || missing+=(python3-numpy)
    "$PY" -c "import scipy" 2>/dev/null || missing+=(python3-scipy)
    [ ${#missing[@]} -eq 0 ] || apt_install "${missing[@]}"
    "$VENV/bin/python" -m pip uninstall -q -y numpy scipy
  fi
  "$VENV/bin/python" - "$VENV" <<'EOF' || die "MINICITY_SYSTEM_OPENCV=1: the venv cannot use the system's OpenCV"
import os, re, sys
import cv2, numpy, scipy
if os.path.realpath(cv2.__file__).startswith(os.path.realpath(sys.argv[1]) + os.sep):
    sys.exit(f"cv2 is installed in the venv ({cv2.__file__}), not the system's")
found = re.search(r"^\s*GStreamer:\s*(\S+)", cv2.getBuildInformation(), re.M)
gst = found.group(1) if found else "NO"
print(f"[venv] the system's OpenCV {cv2.__version__} (GStreamer: {gst}) with numpy {numpy.__version__} ({numpy.__file__}), "
      f"scipy {scipy.__version__}")
if gst != "YES":
    print(f"[venv] warning: {cv2.__file__} has no GStreamer: the camera driver cannot open GStreamer pipelines",
          file=sys.stderr)
EOF
fi
echo "$req_hash" > "$VENV/.req-hash"
