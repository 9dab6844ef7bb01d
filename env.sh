# Source this file (bash) to use the MiniCity stack: ROS 1, our catkin packages, the project venv
# and the `minicity` command:   source env.sh
_MC_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
for _d in /opt/ros/noetic /opt/ros/one /opt/ros/*; do
  if [ -f "$_d/setup.bash" ]; then source "$_d/setup.bash"; break; fi
done
if [ ! -f "$_MC_ROOT/catkin_ws/devel/setup.bash" ]; then
  echo "env.sh: the workspace is not built yet; run 'make setup' first" >&2
else
  source "$_MC_ROOT/catkin_ws/devel/setup.bash"
fi
export PATH="$_MC_ROOT/.venv/bin:$PATH"
export VIRTUAL_ENV="$_MC_ROOT/.venv"
export MINICITY_ROOT="$_MC_ROOT"
unset _d _MC_ROOT
