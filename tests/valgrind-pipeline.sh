#!/usr/bin/env bash
# SPDX-License-Identifier: LGPL-2.1-or-later
# The measuring pipeline under valgrind's memcheck, on two rendered 2448x2048 frames:
#   multifilesrc ! pngdec ! apriltagdetect ! pnp ! madfuse ! posesink
# Fails on any memcheck error (invalid reads and writes, uses of uninitialised values) and on
# any definitely lost block not suppressed by tests/valgrind.supp; also unless both frames give
# a pose row. Run by meson in the suite 'valgrind' with the test environment (uninstalled
# plugin, TAGPOSE_TOOLS_DIR, TAGPOSE_DATA_DIR):
#   valgrind-pipeline.sh VALGRIND [VALGRIND OPTIONS...]
# The frames are rendered outside valgrind, and the plugin registry is built outside it too
# (gst-plugin-scanner, not followed): what memcheck sees is the pipeline.
set -euo pipefail
export LC_ALL=C

[ $# -ge 1 ] || { echo "usage: $0 VALGRIND [OPTIONS...]" >&2; exit 2; }
valgrind=("$@")
tools=${TAGPOSE_TOOLS_DIR:?}
data=${TAGPOSE_DATA_DIR:?}
dir=$(mktemp -d "${TMPDIR:-/tmp}/tagpose-valgrind-XXXXXX")
trap 'rm -rf "$dir"' EXIT

"$tools/tagpose-render" --quiet --out-dir "$dir" --pose 0.5,-0.3,72,3,-2,10 --noise 2 \
  --sine x,0.01,2
# Registry first, outside valgrind.
gst-inspect-1.0 posesink > /dev/null

# GLib 2.74's slice allocator would hide blocks from memcheck; gc-friendly clears freed
# pointers so that what is still reachable is not reported as possibly lost.
status=0
G_SLICE=always-malloc G_DEBUG=gc-friendly "${valgrind[@]}" --log-file="$dir/memcheck.log" \
  gst-launch-1.0 -q multifilesrc location="$dir/frame-%05d.png" caps=image/png,framerate=10/1 \
    ! pngdec ! apriltagdetect quad-decimate=2 nthreads=2 \
    ! pnp tag-lut="$data/h811.lut" camera="$data/h811-camera.yml" mode=joint solver=sqpnp \
    ! madfuse ! posesink location="$dir/poses.csv" || status=$?
grep -E 'ERROR SUMMARY|definitely lost|indirectly lost|possibly lost|still reachable|suppressed:' \
  "$dir/memcheck.log" | sed 's/^==[0-9]*== *//'
if [ "$status" -ne 0 ]; then
  cat "$dir/memcheck.log"
  echo "valgrind-pipeline: exit status $status (1: memcheck errors or definite leaks, above)" >&2
  exit 1
fi
# Both frames measured: a row each, with tags used.
rows=$(awk -F, 'NR > 1 && $3 > 0' "$dir/poses.csv" | wc -l)
if [ "$rows" -ne 2 ]; then
  cat "$dir/poses.csv"
  echo "valgrind-pipeline: $rows rows with a pose, expected 2" >&2
  exit 1
fi
echo "valgrind-pipeline: memcheck clean, 2 frames measured"
