#!/usr/bin/env bash
# Regenerates the test fixtures in test/data with the package's own simulator (`make fixtures`).
# Every frame is a simulated Kinect V2 (512 x 424, noise on, clutter on the table), binary_compressed PCD.
set -eo pipefail
source "$(dirname "$0")/env.sh"
source "$VSC_WS/devel/setup.bash"
out="$VSC_ROOT/test/data"
urdf="$VSC_ROOT/urdf/sia5.urdf"
mkdir -p "$out"
sim() { "$VSC_WS/devel/lib/virtual_sensor_calibration/simulate" --urdf "$urdf" --out-dir "$out" --compressed "$@"; }

# One camera 1.7 m in front of the robot, slightly to its left and above, three robot poses.
# multi_0 alone is the single-frame case; multi_0..2 together the multi-frame set.
sim --name multi --look-at "1.55 0.65 0.95  0.15 0.0 0.35" --seed 11 \
    --joints "0.3 0.4 0.2 0.6 0.3 -0.5 0.2" \
    --joints "-0.9 -0.3 0.8 1.1 -0.6 0.9 -0.4" \
    --joints "1.2 0.6 -1.0 0.2 1.0 -1.1 0.8"
# The camera looking away from the robot, at the wall and the floor: no robot in the cloud.
sim --name norobot --look-at "0.8 0.5 0.9  0.8 2.5 0.2" --seed 31 --joints "0.3 0.4 0.2 0.6 0.3 -0.5 0.2"
du -sh "$out"
