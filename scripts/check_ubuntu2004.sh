#!/usr/bin/env bash
# Builds the package and runs all its tests in an Ubuntu 20.04 root made with debootstrap, against that release's
# own libraries, the ones ROS Noetic builds against: PCL 1.10, Eigen 3.3.7, GCC 9.3, assimp 5.0.1, yaml-cpp 0.6.2,
# urdfdom 1.0.4, OpenCV 4.2, Boost 1.71, Python 3.8, and no nanoflann or meshoptimizer. ROS itself comes from
# Ubuntu's universe (roscpp 1.14, the same API as Noetic's 1.15). Universe has no diagnostic_updater; its headers
# (all the package uses of it) come from Debian's libdiagnostic-updater-dev, so run this on a Debian host.
#
# Needs root (debootstrap, chroot, mounts), debootstrap, rsync and about 2.5 GB in $VSC_FOCAL_ROOT.
# The first run takes about 25 minutes on 2 cores; later ones reuse the root and its ccache.
#   scripts/check_ubuntu2004.sh            # build and run every test; the last line is "N passed, N failed"
#   scripts/check_ubuntu2004.sh --build    # build only (the library, the tools and the tests)
set -euo pipefail
export PATH=/usr/bin:/bin:/usr/sbin:/sbin:$PATH
here=$(cd "$(dirname "$0")/.." && pwd)
root=${VSC_FOCAL_ROOT:-/var/tmp/vsc-focal}
mirror=${UBUNTU_MIRROR:-http://archive.ubuntu.com/ubuntu}
build_only=false
[ "${1:-}" = "--build" ] && build_only=true

[ "$(id -u)" = 0 ] || { echo "[focal] needs root (debootstrap, chroot)" >&2; exit 1; }
for tool in debootstrap rsync apt-get; do
  command -v "$tool" >/dev/null || { echo "[focal] needs $tool (Debian: apt-get install $tool)" >&2; exit 1; }
done

if [ ! -x "$root/usr/bin/apt-get" ]; then
  echo "[focal] debootstrap into $root"
  keyring=/usr/share/keyrings/ubuntu-archive-keyring.gpg
  check=(--keyring="$keyring")
  # Debian 12 has no Ubuntu keyring package: the base system is then fetched unchecked.
  [ -f "$keyring" ] || check=(--no-check-gpg)
  debootstrap "${check[@]}" --variant=minbase --components=main,universe focal "$root" "$mirror" >"$root.debootstrap.log" 2>&1 ||
    { tail -5 "$root.debootstrap.log" >&2; exit 1; }
fi

mounted=()
cleanup() { for ((i = ${#mounted[@]} - 1; i >= 0; i--)); do umount "${mounted[$i]}" 2>/dev/null || true; done; }
trap cleanup EXIT
for m in proc sys dev dev/shm; do
  if ! mountpoint -q "$root/$m"; then
    case "$m" in
      dev/shm) mount -t tmpfs tmpfs "$root/$m" ;;
      *) mount --bind "/$m" "$root/$m" ;;
    esac
    mounted+=("$root/$m")
  fi
done
cp /etc/resolv.conf "$root/etc/resolv.conf"
grep -q " $(hostname)\$" "$root/etc/hosts" 2>/dev/null || echo "127.0.0.1 localhost $(hostname)" >>"$root/etc/hosts"

packages=(
  build-essential cmake ccache rsync catkin python3-catkin-pkg python3-rospkg python3-empy python3-yaml python3-numpy
  python3-matplotlib ros-base-dev libroscpp-dev libnodelet-dev pluginlib-dev librosconsole-dev libtf2-dev
  libtf2-ros-dev libtf2-eigen-dev libtf2-msgs-dev librosbag-storage-dev libsensor-msgs-dev libgeometry-msgs-dev
  libstd-srvs-dev libdiagnostic-msgs-dev libeigen3-dev libpcl-dev libpcl-conversions-dev liburdfdom-dev
  liburdfdom-headers-dev libassimp-dev libyaml-cpp-dev libopencv-dev python3-rostest libgtest-dev googletest
  ros-robot-state-publisher rosbash rospack-tools python3-roslaunch python3-rosparam python3-rosservice
  python3-rostopic libnodeletlib-tools python3-std-srvs python3-std-msgs python3-sensor-msgs python3-geometry-msgs
  python3-diagnostic-msgs python3-tf2-msgs
)
stamp="$root/var/lib/vsc-packages"
key=$(printf '%s\n' "${packages[@]}" | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$key" ]; then
  echo "[focal] installing ${#packages[@]} packages"
  cat >"$root/etc/apt/sources.list" <<EOF
deb $mirror focal main universe
deb $mirror focal-updates main universe
deb $mirror focal-security main universe
EOF
  # The root's own Ubuntu keyring (debootstrap installs it) checks what apt fetches.
  chroot "$root" apt-get update -qq
  chroot "$root" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    "${packages[@]}" >"$root.apt.log" 2>&1 || { tail -5 "$root.apt.log" >&2; exit 1; }
  # diagnostic_updater: the headers and the CMake config from Debian's package, and an empty library in place of
  # its one (Debian's is built against a newer C library; the package uses none of its symbols).
  tmp=$(mktemp -d)
  chmod 755 "$tmp"  # apt fetches as its own user
  (cd "$tmp" && apt-get download -qq libdiagnostic-updater-dev && dpkg -x libdiagnostic-updater-dev_*.deb x)
  cp -r "$tmp/x/usr/include/diagnostic_updater" "$root/usr/include/"
  cp -r "$tmp/x/usr/lib/x86_64-linux-gnu/cmake/diagnostic_updater" "$root/usr/lib/x86_64-linux-gnu/cmake/"
  mkdir -p "$root/usr/share/diagnostic_updater"
  cp "$tmp/x/usr/share/diagnostic_updater/package.xml" "$root/usr/share/diagnostic_updater/"
  rm -rf "$tmp"
  echo 'void vsc_empty_diagnostic_updater() {}' >"$root/tmp/empty.cpp"
  chroot "$root" g++ -shared -fPIC -o /usr/lib/x86_64-linux-gnu/libdiagnostic_updater.so /tmp/empty.cpp
  echo "$key" >"$stamp"
fi

echo "[focal] $(chroot "$root" bash -c '. /etc/os-release; echo "$PRETTY_NAME"'), PCL $(chroot "$root" dpkg-query -W -f='${Version}' libpcl-dev), GCC $(chroot "$root" gcc -dumpversion)"
copy=/root/virtual_sensor_calibration
mkdir -p "$root$copy"
rsync -a --delete --exclude .catkin_ws --exclude .git "$here/" "$root$copy/"
# The package's own scripts, as on a user's machine; install_deps.sh is not run (it would add packages.ros.org).
# The workspace is the copy's own: `make check-ubuntu2004` exports VSC_WS (this root's host path), and env.sh takes it.
chroot "$root" env -u VSC_WS -u ROS_HOME CCACHE_DIR=/root/.ccache bash -c "cd $copy && scripts/build.sh tests" ||
  { echo "[focal] build FAILED (log: $root$copy/.catkin_ws/build.log)" >&2; exit 1; }
$build_only && exit 0
chroot "$root" env -u VSC_WS -u ROS_HOME CCACHE_DIR=/root/.ccache bash -c "
  source $copy/scripts/env.sh && source $copy/.catkin_ws/devel/setup.bash && cd $copy/.catkin_ws &&
  rm -rf build/test_results/virtual_sensor_calibration &&
  start=\$(date +%s) && { catkin_make run_tests_virtual_sensor_calibration -j1 >test.log 2>&1 || true; } &&
  echo \"[focal] tests ran in \$(( \$(date +%s) - start )) s (log: $root$copy/.catkin_ws/test.log)\" &&
  python3 $copy/scripts/summarize_tests.py build/test_results/virtual_sensor_calibration"
