#!/usr/bin/env bash
# SPDX-License-Identifier: LGPL-2.1-or-later
# The main job on a bundled default, no camera needed: renders frames of the paper's H-811 tag
# array (data/h811.lut) through the paper's camera (data/h811-camera.yml) at random poses, runs
# the full GStreamer pipeline on them from image files, and prints the poses and their error
# against ground truth.
#   scripts/demo.sh [FRAMES]        (default 5 frames)
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$here/build}
frames=${1:-5}

"$here/scripts/setup.sh"

out=$build_dir/demo
rm -rf "$out"
mkdir -p "$out"
run() { meson devenv -C "$build_dir" -w "$here" "$@"; }

echo "== rendering $frames frames (2448x2048, sensor noise on) into $out"
run tagpose-render --random "$frames" --seed 2022 --noise 2 --out-dir "$out"

for cfg in "joint sqpnp" "per-tag apriltag"; do
  set -- $cfg
  mode=$1 solver=$2
  csv=$out/poses-$mode-$solver.csv
  echo
  echo "== pipeline: mode=$mode solver=$solver, apriltagdetect's defaults (auto decimation, all cores)"
  run gst-launch-1.0 -q \
    multifilesrc location="$out/frame-%05d.png" index=0 stop-index=$((frames - 1)) \
      caps="image/png,framerate=10/1" \
    ! pngdec ! video/x-raw,format=GRAY8 \
    ! apriltagdetect \
    ! pnp tag-lut="$here/data/h811.lut" camera="$here/data/h811-camera.yml" mode=$mode solver=$solver \
    ! madfuse \
    ! posesink location="$csv"
  echo "-- poses (array in camera; mm, degrees): $csv"
  cut -d, -f1,3-10 "$csv" | column -t -s,
  echo "-- error against ground truth:"
  run tagpose-score "$csv" "$out/truth.csv"
done
