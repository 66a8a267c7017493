#!/usr/bin/env bash
# Renders an rviz screenshot of the running demo (launch/demo.launch rviz:=true) under Xvfb into
# docs/images/overlay.png: the robot model, TF, the real (simulated) cloud in grey and the virtual
# cloud in magenta, once the calibration has converged (the robot holds its first pose meanwhile).
set -eo pipefail
source "$(dirname "$0")/env.sh"
source "$VSC_WS/devel/setup.bash"
out="$VSC_ROOT/docs/images/overlay.png"
mkdir -p "$(dirname "$out")" "$ROS_HOME/screenshot"
display=${SCREENSHOT_DISPLAY:-:97}
Xvfb "$display" -screen 0 1280x800x24 -nolisten tcp >"$ROS_HOME/screenshot/xvfb.log" 2>&1 &
xvfb_pid=$!
launch_pid=""
cleanup() {
  [ -n "$launch_pid" ] && kill -INT "$launch_pid" 2>/dev/null && wait "$launch_pid" 2>/dev/null || true
  kill "$xvfb_pid" 2>/dev/null || true
}
trap cleanup EXIT
sleep 2
export DISPLAY="$display" LIBGL_ALWAYS_SOFTWARE=1
roslaunch virtual_sensor_calibration demo.launch rviz:=true hold_time:=60 >"$ROS_HOME/screenshot/launch.log" 2>&1 &
launch_pid=$!
rosrun virtual_sensor_calibration demo_monitor _timeout:="${DEMO_TIMEOUT:-120}"
sleep "${SCREENSHOT_SETTLE:-8}"  # let rviz draw a few frames of the converged overlay
xwd -root -silent -display "$display" | convert xwd:- "$out"
echo "[screenshot] wrote $out"
