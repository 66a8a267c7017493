#!/usr/bin/env bash
# Writes frames of robots and a renderer this package did not make (scripts/independent_frames.py), after
# installing pybullet (and for some robots example-robot-data) into a virtual environment of its own
# (.catkin_ws/independent_venv, once; from PyPI).
#   scripts/independent_frames.sh --robot panda --camera realsense_640 --frames 20 --out /tmp/frames/panda
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
venv=${VSC_INDEPENDENT_VENV:-$here/.catkin_ws/independent_venv}
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c 'import pybullet, numpy' 2>/dev/null; then
  [ -x /usr/bin/python3 ] || { echo "independent_frames: /usr/bin/python3 is needed" >&2; exit 1; }
  /usr/bin/python3 -m venv "$venv" 2>/dev/null || {
    apt-get install -y python3-venv >/dev/null && /usr/bin/python3 -m venv "$venv"; }
  "$venv/bin/pip" install -q "numpy>=2" "pybullet==3.2.7"
fi
# The UR5, UR10, xArm7 and Jaco 2 come from example-robot-data (PyPI, 131 MB; data only, no Python module).
case " $* " in
  *" --robot ur"* | *" --robot xarm7"* | *" --robot jaco2"* | *" --robot=ur"* | *" --robot=xarm7"* | *" --robot=jaco2"*)
    if ! compgen -G "$venv/lib/python3*/site-packages/cmeel.prefix/share/example-robot-data/robots" >/dev/null; then
      "$venv/bin/pip" install -q --no-deps "example-robot-data==6.0.0"
    fi ;;
esac
exec "$venv/bin/python" "$here/scripts/independent_frames.py" "$@"
