#!/usr/bin/env bash
# Creates the workspace .catkin_ws/ with this package linked into its src/, and builds it in Release.
# Extra arguments go to catkin_make (for example a target such as `tests`).
set -eo pipefail
source "$(dirname "$0")/env.sh"
mkdir -p "$VSC_WS/src"
# The workspace's copy of the package is a real directory holding one link per entry of the package root,
# all except .catkin_ws itself (and .git). A single link to the package root would make the workspace
# contain itself, and the `find -L` of rosrun would report a file system loop.
pkg="$VSC_WS/src/virtual_sensor_calibration"
[ -L "$pkg" ] && rm "$pkg"  # the layout of older workspaces
mkdir -p "$pkg"
find "$pkg" -mindepth 1 -maxdepth 1 -type l ! -exec test -e {} \; -delete  # entries removed from the package
shopt -s dotglob
for entry in "$VSC_ROOT"/*; do
  name=$(basename "$entry")
  case "$name" in .catkin_ws | .git) continue ;; esac
  [ "$VSC_ROOT/$name" -ef "$VSC_WS" ] && continue
  [ -L "$pkg/$name" ] || ln -sfn "$entry" "$pkg/$name"
done
shopt -u dotglob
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
