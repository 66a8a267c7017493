#!/usr/bin/env bash
# Installs what the package needs, once, on Debian 12 (Debian's own ROS 1 packages) or on Ubuntu 20.04
# (ROS Noetic from packages.ros.org plus rosdep). Does nothing when everything is present.
# The stamp file holds a hash of this script's package lists: when they change, the script runs again.
set -euo pipefail
export PATH=/usr/bin:/bin:$PATH
here=$(cd "$(dirname "$0")/.." && pwd)
stamp_dir=${VSC_WS:-$here/.catkin_ws}
stamp=$stamp_dir/.deps-installed

debian_packages=(
  build-essential cmake catkin python3-catkin-pkg python3-rospkg
  ros-base-dev libroscpp-dev libnodelet-dev pluginlib-dev librosconsole-dev
  libtf2-dev libtf2-ros-dev libtf2-eigen-dev libtf2-msgs-dev librosbag-storage-dev libeigen3-dev
  libpcl-dev libpcl-conversions-dev liburdfdom-dev liburdfdom-headers-dev libassimp-dev libyaml-cpp-dev libopencv-dev libmeshoptimizer-dev
  libsensor-msgs-dev libgeometry-msgs-dev libstd-srvs-dev libdiagnostic-updater-dev libdiagnostic-msgs-dev
  python3-rostest libgtest-dev googletest ros-robot-state-publisher rviz librviz-dev
  catkin-lint xvfb x11-apps imagemagick python3-yaml python3-matplotlib
  # The command-line tools that the README uses: rosrun, roslaunch, rosparam, rosservice, rostopic,
  # nodelet, and the Python message and service packages that rosservice call / rostopic echo need.
  rosbash rospack-tools python3-roslaunch python3-rosparam python3-rosservice python3-rostopic
  libnodeletlib-tools python3-std-srvs python3-std-msgs python3-sensor-msgs python3-geometry-msgs
  python3-diagnostic-msgs python3-tf2-msgs
)
noetic_packages=(ros-noetic-ros-base python3-rosdep xvfb x11-apps imagemagick)

# The stamp records what was installed: the system and the package lists (and package.xml, which rosdep
# reads on Ubuntu). Any change makes the script check again.
. /etc/os-release
stamp_key=$( { echo "${ID}-${VERSION_ID:-}"; printf '%s\n' "${debian_packages[@]}" "${noetic_packages[@]}"
               cat "$here/package.xml"; } | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$stamp_key" ]; then exit 0; fi

sudo_cmd=""
if [ "$(id -u)" != 0 ]; then sudo_cmd="sudo"; fi

if [ "${ID}" = debian ]; then
  missing=()
  for p in "${debian_packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    echo "[deps] installing: ${missing[*]}"
    $sudo_cmd apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  fi
elif [ "${ID}" = ubuntu ] && [ "${VERSION_ID}" = "20.04" ]; then
  if [ ! -f /opt/ros/noetic/setup.bash ]; then
    echo "[deps] installing ROS Noetic"
    $sudo_cmd apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq curl gnupg lsb-release >/dev/null
    curl -sSL https://raw.githubusercontent.com/ros/rosdistro/master/ros.key | $sudo_cmd apt-key add -
    echo "deb http://packages.ros.org/ros/ubuntu focal main" | $sudo_cmd tee /etc/apt/sources.list.d/ros-latest.list >/dev/null
    $sudo_cmd apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq "${noetic_packages[@]}" >/dev/null
  fi
  # shellcheck disable=SC1091
  source /opt/ros/noetic/setup.bash
  [ -d /etc/ros/rosdep/sources.list.d ] || $sudo_cmd rosdep init
  rosdep update
  rosdep install --from-paths "$here" --ignore-src -r -y
else
  echo "[deps] unsupported system ${PRETTY_NAME}: install the dependencies of package.xml by hand" >&2
fi
mkdir -p "$stamp_dir"
echo "$stamp_key" >"$stamp"
