# Source this file to get semloc's environment in a shell:
#   source scripts/semloc_env.sh
# Debian's ROS 1 hooks, the catkin devel space with the generated messages,
# and the project's venv (first on PATH).
_semloc_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
for _f in /etc/catkin/profile.d/*.sh; do [ -r "$_f" ] && source "$_f"; done
if [ -r "$_semloc_root/.ws/devel/setup.bash" ]; then
  source "$_semloc_root/.ws/devel/setup.bash"
fi
export PATH="$_semloc_root/.venv/bin:$PATH"
export ROS_HOME="${ROS_HOME:-$_semloc_root/.ws/ros_home}"
unset _f _semloc_root
