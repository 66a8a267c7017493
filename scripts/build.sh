#!/usr/bin/env bash
# Creates the workspace .catkin_ws/ with this package linked into its src/, and builds it in Release.
# Extra arguments go to catkin_make (for example a target such as `tests`).
set -eo pipefail
source "$(dirname "$0")/env.sh"
mkdir -p "$VSC_WS/src"
link="$VSC_WS/src/virtual_sensor_calibration"
[ -L "$link" ] || ln -sfn "$VSC_ROOT" "$link"
launcher=()
command -v ccache >/dev/null && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
cd "$VSC_WS"
log="$VSC_WS/build.log"
if ! catkin_make -DCMAKE_BUILD_TYPE=Release -DPYTHON_EXECUTABLE=/usr/bin/python3 -DCATKIN_ENABLE_TESTING=ON -DVSC_CORE_ONLY=OFF \
    "${launcher[@]}" -j2 "$@" >"$log" 2>&1; then
  grep -E "error|Error|warning" "$log" | head -60 >&2 || true
  tail -20 "$log" >&2
  echo "[build] FAILED (full log: $log)" >&2
  exit 1
fi
if grep -q "warning:" "$log"; then
  grep -A3 "warning:" "$log" | head -40 >&2
fi
echo "[build] ok: $VSC_WS"
