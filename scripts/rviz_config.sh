#!/usr/bin/env bash
# Writes the rviz configuration of one calibration instance and starts rviz on it. The launch files use it
# as the launch-prefix of their rviz node:
#
#   rviz_config.sh --calibration /left/calibration --points /kinect2_left/sd/points --fixed-frame base_link \
#       -- rviz -d config/calibration.rviz [more rviz arguments]
#
# The config given with -d is the template: the config of an instance without namespace. In a copy of it,
# the topics of the calibration node (/calibration/virtual_cloud, /calibration/aligned_cloud) move to the
# node named by --calibration (a relative name is resolved in ROS_NAMESPACE), the camera's cloud (/kinect2/sd/points) becomes --points (a relative name is
# resolved in the namespace of the calibration node) and the Fixed Frame becomes --fixed-frame. The copy is
# written to $ROS_HOME/virtual_sensor_calibration/rviz/ (ROS_HOME defaults to ~/.ros), one file per
# calibration node, and the command runs with -d pointing at it. Without a command after --, the script
# takes the template from --template, writes the copy and prints its path.
set -eo pipefail

calibration=/calibration
points=/kinect2/sd/points
fixed_frame=base_link
template=""
usage() {
  sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//' >&2
  exit 2
}
while [ $# -gt 0 ]; do
  case "$1" in
    --calibration) calibration=$2; shift 2 ;;
    --points) points=$2; shift 2 ;;
    --fixed-frame) fixed_frame=$2; shift 2 ;;
    --template) template=$2; shift 2 ;;
    --) shift; break ;;
    *) echo "rviz_config.sh: unknown argument '$1'" >&2; usage ;;
  esac
done
command=("$@")
# The template is the value of the command's -d (or --display-config).
for ((i = 0; i < ${#command[@]}; ++i)); do
  case "${command[i]}" in -d | --display-config) template=${command[i + 1]:-} ;; esac
done
[ -n "$template" ] || { echo "rviz_config.sh: no template config (give -d FILE or --template FILE)" >&2; exit 2; }
[ -r "$template" ] || { echo "rviz_config.sh: cannot read the template config '$template'" >&2; exit 2; }

name_ok() { [[ $1 =~ ^[A-Za-z0-9_/~]+$ ]]; }
if [[ $calibration != /* ]]; then
  ns=${ROS_NAMESPACE:-/}  # roslaunch sets it to the namespace of the rviz node
  calibration=${ns%/}/$calibration
fi
calibration=${calibration%/}
name_ok "$calibration" || { echo "rviz_config.sh: bad calibration node name '$calibration'" >&2; exit 2; }
if [[ $points != /* ]]; then
  points=${calibration%/*}/$points  # relative: in the calibration node's namespace
fi
name_ok "$points" || { echo "rviz_config.sh: bad cloud topic '$points'" >&2; exit 2; }
[[ $fixed_frame =~ ^[A-Za-z0-9_/]+$ ]] || { echo "rviz_config.sh: bad fixed frame '$fixed_frame'" >&2; exit 2; }

# The template must still hold the names that are replaced; otherwise the copy would silently keep them.
for expected in "Topic: /calibration/virtual_cloud" "Topic: /kinect2/sd/points" "Fixed Frame: "; do
  grep -q "$expected" "$template" || {
    echo "rviz_config.sh: the template '$template' has no '$expected' line to replace" >&2
    exit 2
  }
done

out_dir=${ROS_HOME:-$HOME/.ros}/virtual_sensor_calibration/rviz
mkdir -p "$out_dir"
file_name=${calibration#/}
out="$out_dir/${file_name//\//_}.rviz"
tmp="$out.tmp.$$"
sed -e "s|^\( *Topic: \)/calibration/|\1$calibration/|" \
    -e "s|^\( *Name: .*\)(~\([a-z_]*\))\$|\1($calibration/\2)|" \
    -e "s|^\( *Topic: \)/kinect2/sd/points\$|\1$points|" \
    -e "s|^\( *Name: Real cloud \)(/kinect2/sd/points)\$|\1($points)|" \
    -e "s|^\( *Fixed Frame: \).*\$|\1$fixed_frame|" \
    "$template" >"$tmp"
mv "$tmp" "$out"

if [ ${#command[@]} -eq 0 ]; then
  echo "$out"
  exit 0
fi
args=()
replaced=false
for ((i = 0; i < ${#command[@]}; ++i)); do
  case "${command[i]}" in
    -d | --display-config) args+=("${command[i]}" "$out"); i=$((i + 1)); replaced=true ;;
    *) args+=("${command[i]}") ;;
  esac
done
$replaced || args+=(-d "$out")
exec "${args[@]}"
