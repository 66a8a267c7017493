#!/usr/bin/env bash
# Builds and runs every gtest and rostest of the package, prints per-test results and a last line
# "N passed, N failed". Exits non-zero on any failure or build error.
set -eo pipefail
source "$(dirname "$0")/env.sh"
"$(dirname "$0")/build.sh" tests
source "$VSC_WS/devel/setup.bash"
results="$VSC_WS/build/test_results/virtual_sensor_calibration"
rm -rf "$results"
cd "$VSC_WS"
start=$(date +%s)
catkin_make run_tests_virtual_sensor_calibration -j1 >"$VSC_WS/test.log" 2>&1 || true
echo "[test] ran in $(( $(date +%s) - start )) s (log: $VSC_WS/test.log)"
python3 "$VSC_ROOT/scripts/summarize_tests.py" "$results"
