#!/usr/bin/env bash
# Installs what the package needs, once, on Debian 12 (Debian's own ROS 1 packages) or on Ubuntu 20.04
# (ROS Noetic from packages.ros.org plus rosdep). Does nothing when everything is present.
set -euo pipefail
export PATH=/usr/bin:/bin:$PATH
here=$(cd "$(dirname "$0")/.." && pwd)
stamp_dir=${VSC_WS:-$here/.catkin_ws}
stamp=$stamp_dir/.deps-installed
[ -f "$stamp" ] && exit 0

sudo_cmd=""
if [ "$(id -u)" != 0 ]; then sudo_cmd="sudo"; fi
. /etc/os-release

debian_packages=(
  build-essential cmake catkin python3-catkin-pkg python3-rospkg
  ros-base-dev libroscpp-dev libnodelet-dev pluginlib-dev librosconsole-dev
  libtf2-dev libtf2-ros-dev libtf2-eigen-dev libeigen3-dev
  libpcl-dev libpcl-conversions-dev liburdfdom-dev liburdfdom-headers-dev libassimp-dev libyaml-cpp-dev libopencv-dev libnanoflann-dev
  libsensor-msgs-dev libgeometry-msgs-dev libstd-srvs-dev libdiagnostic-updater-dev libdiagnostic-msgs-dev
  python3-rostest libgtest-dev googletest ros-robot-state-publisher rviz librviz-dev
  catkin-lint xvfb x11-apps imagemagick python3-yaml python3-matplotlib
)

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
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq ros-noetic-ros-base python3-rosdep \
      xvfb x11-apps imagemagick >/dev/null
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
touch "$stamp"
