#!/usr/bin/env bash
# SPDX-License-Identifier: LGPL-2.1-or-later
# The paper's minimal-incremental-motion experiment (§5.3, Table 1, Fig. 18) on rendered frames:
# a 0.5 µm staircase in x and a 15 µm staircase in z, each 10 steps forward and 10 back with 20
# images per position, rendered through the paper's camera (data/h811-camera.yml) with 2 DN of
# sensor noise, measured by the pipeline (apriltagdetect ! pnp mode=joint solver=sqpnp ! madfuse
# ! posesink) and scored by tagpose-steps, which also draws Fig. 18 as PNG.
#
#   scripts/staircase.sh [--steps N] [--images M] [--pose X,Y,Z,RX,RY,RZ] [--detect PROPS]
#                        [--out DIR] [--keep-frames]
#
# --pose is the base of both staircases (mm, degrees), by default the home pose (the array
# centred and square to the camera, as in the paper). --detect adds apriltagdetect properties,
# e.g. --detect refine-corners=false for libapriltag's own corners. Both axes are rendered and
# measured side by side (one core each); the 2·(2N+1)·M frames take ~0.7 s each on one core and
# are deleted after measuring unless --keep-frames. Results go to DIR (default
# $BUILD_DIR/staircase): AXIS/poses.csv, AXIS.txt (tagpose-steps' report), AXIS.png (Fig. 18).
# Exits 0 when both staircases pass all three criteria, 1 when one fails, 2 on bad arguments.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$here/build}
steps=10
images=20
pose=
detect=
out=$build_dir/staircase
keep_frames=0

usage() { sed -n '2,18s/^# \{0,1\}//p' "${BASH_SOURCE[0]}"; }
while [ $# -gt 0 ]; do
  case $1 in
    --steps) steps=${2:?--steps needs N}; shift 2 ;;
    --images) images=${2:?--images needs M}; shift 2 ;;
    --pose) pose=${2:?--pose needs X,Y,Z,RX,RY,RZ}; shift 2 ;;
    --detect) detect=${2:?--detect needs PROPS}; shift 2 ;;
    --out) out=${2:?--out needs DIR}; shift 2 ;;
    --keep-frames) keep_frames=1; shift ;;
    -h|--help) usage; exit 0 ;;
    *) echo "staircase.sh: unknown argument '$1'" >&2; usage >&2; exit 2 ;;
  esac
done
case $steps$images in
  *[!0-9]*|'') echo "staircase.sh: --steps and --images take whole numbers" >&2; exit 2 ;;
esac

"$here/scripts/setup.sh"
run() { meson devenv -C "$build_dir" -w "$here" "$@"; }
frames=$(( (2 * steps + 1) * images ))
mkdir -p "$out"

# measure AXIS STEP_MM: renders the staircase into $out/AXIS and measures it into poses.csv.
measure() {
  local axis=$1 step_mm=$2 dir=$out/$1
  rm -rf "$dir"
  mkdir -p "$dir"
  run tagpose-render --out-dir "$dir" --lut "$here/data/h811.lut" \
    --camera "$here/data/h811-camera.yml" ${pose:+--pose "$pose"} \
    --staircase "$axis,$step_mm,$steps,$images" --noise 2 --quiet
  run gst-launch-1.0 -q \
    multifilesrc location="$dir/frame-%05d.png" index=0 stop-index=$((frames - 1)) \
      caps="image/png,framerate=10/1" \
    ! pngdec ! video/x-raw,format=GRAY8 \
    ! apriltagdetect $detect \
    ! pnp tag-lut="$here/data/h811.lut" camera="$here/data/h811-camera.yml" \
      mode=joint solver=sqpnp \
    ! madfuse \
    ! posesink location="$dir/poses.csv"
  [ "$keep_frames" -eq 1 ] || rm -f "$dir"/frame-*.png
}

echo "== rendering and measuring $frames frames per axis (2448x2048, noise 2 DN) about the" \
  "${pose:-home} pose${detect:+, apriltagdetect $detect}"
echo "   x: $steps steps of 0.5 um forward and back, z: of 15 um; $images images per position"
start=$(date +%s)
measure x 0.0005 > "$out/x.log" 2>&1 & pid_x=$!
measure z 0.015 > "$out/z.log" 2>&1 & pid_z=$!
failed=0
wait $pid_x || { echo "x staircase failed:"; cat "$out/x.log"; failed=1; }
wait $pid_z || { echo "z staircase failed:"; cat "$out/z.log"; failed=1; }
[ $failed -eq 0 ] || exit 1
echo "   done in $(( $(date +%s) - start )) s"

verdicts=0
for spec in "x 0.5um" "z 15um"; do
  set -- $spec
  echo
  echo "== tagpose-steps --axis $1 --step $2 --steps $steps --images $images --plot $out/$1.png"
  status=0
  run tagpose-steps --axis "$1" --step "$2" --steps "$steps" --images "$images" \
    --plot "$out/$1.png" "$out/$1/poses.csv" | tee "$out/$1.txt" || status=$?
  [ "$status" -le 1 ] || exit "$status"
  verdicts=$(( verdicts + status ))
done

echo
echo "== Table 1 side by side (paper: H-811.I2 hexapod, 10 steps, 100 images per position;"
echo "   rendered: $steps steps, $images images per position," \
  "${pose:-home} pose${detect:+, $detect})"
printf '%-9s ' "" && grep -m1 '^motion' "$out/x.txt"
printf '%-9s %-11s %-4s %12s %7s%% %12s %12s %12s\n' paper translation x "0.5 um" 3.67 "0.38 um" \
  "1.93 um" "1.18 um"
printf '%-9s ' rendered && grep -A1 -m1 '^motion' "$out/x.txt" | tail -1
printf '%-9s %-11s %-4s %12s %7s%% %12s %12s %12s\n' paper translation z "15 um" 11.08 "7.01 um" \
  "47.38 um" "19.06 um"
printf '%-9s ' rendered && grep -A1 -m1 '^motion' "$out/z.txt" | tail -1
echo
echo "verdicts (all three criteria): x $(grep -m1 '^verdict' "$out/x.txt" | cut -d' ' -f2)," \
  "z $(grep -m1 '^verdict' "$out/z.txt" | cut -d' ' -f2); plots: $out/x.png $out/z.png"
exit $(( verdicts > 0 ))
