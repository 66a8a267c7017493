#!/usr/bin/env bash
# Runs the simulated cell headless (launch/demo.launch) and follows the calibration with demo_monitor,
# which prints the error against the ground truth in mm and deg. Exits with demo_monitor's status:
# 0 once the estimate is within 5 mm and 0.3 deg, non-zero (with the reason) after the time limit.
# Environment: VSC_WS (workspace), DEMO_TIMEOUT (s, default 120), ROS_MASTER_URI (a master is
# started by roslaunch when none runs there).
set -eo pipefail
source "$(dirname "$0")/env.sh"
source "$VSC_WS/devel/setup.bash"
timeout_s=${DEMO_TIMEOUT:-120}
log_dir=${ROS_HOME}/demo
mkdir -p "$log_dir"
roslaunch virtual_sensor_calibration demo.launch rviz:=false "$@" >"$log_dir/launch.log" 2>&1 &
launch_pid=$!
cleanup() {
  kill -INT "$launch_pid" 2>/dev/null || true
  wait "$launch_pid" 2>/dev/null || true
}
trap cleanup EXIT
echo "[demo] simulated cell started (log: $log_dir/launch.log); waiting for the calibration to converge"
status=0
"$VSC_WS/devel/lib/virtual_sensor_calibration/demo_monitor" _timeout:="$timeout_s" || status=$?
if [ "$status" -ne 0 ]; then
  echo "[demo] FAILED; the last lines of the launch log:" >&2
  tail -25 "$log_dir/launch.log" >&2
fi
exit "$status"
