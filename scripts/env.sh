# Sourced by the scripts: the ROS environment and the workspace paths.
export PATH=/usr/bin:/bin:$PATH
VSC_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VSC_WS=${VSC_WS:-$VSC_ROOT/.catkin_ws}
if [ -f /opt/ros/noetic/setup.bash ]; then
  # shellcheck disable=SC1091
  source /opt/ros/noetic/setup.bash
fi
export ROS_HOME=${ROS_HOME:-$VSC_WS/ros_home}
