#!/usr/bin/env bash
# Idempotent setup of the MiniCity stack: ROS 1, the project venv, the catkin workspace.
# Called by `make setup` (and so by demo, test and bench). Fast when everything is in place.
# MINICITY_PROFILE (scripts/venv.sh): full (the default: everything, Python >= 3.10) or car (make
# setup-car: only what a car computer's nodes import, requirements-car.txt; Python 3.11 or Noetic's 3.8).
# MINICITY_SYSTEM_OPENCV=1 with the car profile: the system's OpenCV, built with GStreamer (a CSI camera),
# instead of the pip wheel, which has none.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMP="$ROOT/.setup-stamp"
PROFILE="${MINICITY_PROFILE:-full}"
log() { printf '[setup] %s\n' "$*"; }
case "$PROFILE" in
  full|car) ;;
  *) echo "scripts/setup.sh: MINICITY_PROFILE must be full or car, not '$PROFILE'" >&2; exit 1 ;;
esac

# --- ROS 1 ---------------------------------------------------------------------------------
ROS_SETUP=""
for d in /opt/ros/noetic /opt/ros/one /opt/ros/*; do
  if [ -f "$d/setup.bash" ]; then ROS_SETUP="$d/setup.bash"; break; fi
done
DEBIAN_ROS_PKGS=(ros-core python3-rospy python3-roslaunch python3-rostest python3-rosbag rosbash
  catkin catkin-lint ros-message-generation ros-message-runtime python3-genpy python3-genmsg
  ros-std-msgs python3-std-msgs ros-std-srvs python3-std-srvs ros-geometry-msgs python3-geometry-msgs
  ros-sensor-msgs python3-sensor-msgs ros-nav-msgs python3-nav-msgs ros-visualization-msgs
  python3-visualization-msgs ros-rosgraph-msgs python3-rosgraph-msgs python3-rostopic python3-rosnode
  python3-rosservice python3-rosmsg python3-venv g++ cmake
  python3-serial ros-diagnostic-msgs python3-diagnostic-msgs python3-diagnostic-updater)
# A car's computer also needs the camera calibration tool (system Python: Debian's cv_bridge is built for
# numpy 1.x, the venv has numpy 2) and chrony for clock sync: MINICITY_CAR_TOOLS=1 make setup-car
if [ "${MINICITY_CAR_TOOLS:-0}" = "1" ]; then
  DEBIAN_ROS_PKGS+=(ros-camera-calibration python3-camera-calibration python3-cv-bridge chrony)
fi
if [ -n "$ROS_SETUP" ]; then
  log "ROS 1 from $ROS_SETUP"
else
  missing=()
  for p in "${DEBIAN_ROS_PKGS[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    log "installing Debian ROS 1 packages: ${missing[*]}"
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
  else
    log "Debian ROS 1 packages present"
  fi
fi
ROS_PY=/usr/bin/python3

# --- Python venv from the ROS Python (--system-site-packages: rospy stays visible) ---------------
bash "$ROOT/scripts/venv.sh" "$ROS_PY" "$VENV" "$PROFILE"

# --- catkin workspace --------------------------------------------------------------------------
# Use the system's ackermann_msgs when it has one; otherwise build the standard copy we carry.
if [ -n "$ROS_SETUP" ] && ( source "$ROS_SETUP" && rospack find ackermann_msgs >/dev/null 2>&1 ); then
  touch "$ROOT/src/ackermann_msgs/CATKIN_IGNORE"
fi
src_hash=$(cd "$ROOT/src" && find . -path ./CMakeLists.txt -prune -o \( -name package.xml -o -name CMakeLists.txt \
  -o -name '*.msg' -o -name '*.srv' -o -name setup.py -o -path '*/nodes/*' \) -type f -print0 \
  | sort -z | xargs -0 sha256sum | sha256sum | cut -c1-16)
if [ "$(cat "$STAMP" 2>/dev/null)" != "$src_hash" ] || [ ! -f "$ROOT/catkin_ws/devel/setup.bash" ]; then
  log "catkin_make in catkin_ws/"
  (
    set +u
    [ -n "$ROS_SETUP" ] && source "$ROS_SETUP"
    cd "$ROOT/catkin_ws"
    # a pyenv python3 first on PATH breaks catkin; build with the venv python explicitly
    PATH="/usr/bin:$PATH" catkin_make -DPYTHON_EXECUTABLE="$VENV/bin/python" -DCATKIN_ENABLE_TESTING=OFF \
      > "$ROOT/catkin_ws/catkin_make.log" 2>&1 || { tail -40 "$ROOT/catkin_ws/catkin_make.log"; exit 1; }
  )
  echo "$src_hash" > "$STAMP"
else
  log "catkin workspace up to date"
fi
if [ "$PROFILE" = full ]; then
  log "done: source $ROOT/env.sh to use rosrun/roslaunch and minicity"
else
  log "done ($PROFILE profile): source $ROOT/env.sh to use rosrun/roslaunch"
fi
