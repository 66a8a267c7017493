#!/usr/bin/env bash
# Feeds the calibration nodelet the simulated Kinect's full 512 x 424 clouds at 30 Hz in continuous mode and
# samples the nodelet manager's resident memory. Usage: scripts/soak.sh [seconds, default 600].
# The robot holds one pose and the simulated camera replays its last 4 noisy renders (a 2-core machine cannot
# render 30 noisy clouds a second next to the calibration); every cloud still goes through the whole pipeline.
# Prints one line per sample and, at the end, the peak RSS, the cloud rate and the nodelet's diagnostics.
set -eo pipefail
source "$(dirname "$0")/env.sh"
source "$VSC_WS/devel/setup.bash"
duration=${1:-600}
export ROS_MASTER_URI=${ROS_MASTER_URI:-http://localhost:11391}
log_dir=${ROS_HOME}/soak
mkdir -p "$log_dir"
roscore -p "${ROS_MASTER_URI##*:}" >"$log_dir/roscore.log" 2>&1 &
core_pid=$!
sleep 3
rosparam set /calibration/max_update_rate 30.0
roslaunch virtual_sensor_calibration demo.launch rviz:=false sensor_rate:=30 replay_frames:=4 hold_time:=3600 >"$log_dir/launch.log" 2>&1 &
launch_pid=$!
cleanup() {
  kill -INT "$launch_pid" 2>/dev/null || true
  wait "$launch_pid" 2>/dev/null || true
  kill -INT "$core_pid" 2>/dev/null || true
  wait "$core_pid" 2>/dev/null || true
}
trap cleanup EXIT
sleep 5
manager=$(pgrep -f "__name:=vsc_manager" | head -1)
peak=0
start=$(date +%s)
while [ $(( $(date +%s) - start )) -lt "$duration" ]; do
  rss=$(ps -o rss= -p "$manager" | tr -d ' ')
  [ "$rss" -gt "$peak" ] && peak=$rss
  echo "[soak] t=$(( $(date +%s) - start )) s  rss=$(( rss / 1024 )) MB"
  sleep 30
done
diag=$(timeout 10 rostopic echo -n 1 /diagnostics 2>/dev/null | grep -A1 -E "clouds received|clouds used|tracker state|tracking updates|cloud age" | grep value | tr -s ' ' || true)
hz=$(timeout 12 rostopic hz /kinect2/sd/points 2>/dev/null | grep "average rate" | tail -1 || true)
echo "[soak] peak rss $(( peak / 1024 )) MB over ${duration} s; cloud rate: ${hz}"
echo "[soak] diagnostics (tracker state, clouds received, clouds used, tracking updates, cloud age after an update last / max ms):" $diag
