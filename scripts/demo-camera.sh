#!/usr/bin/env bash
# SPDX-License-Identifier: LGPL-2.1-or-later
# The camera path without a camera: tagpose-fakecam (a simulated 2448x2048 Mono8 GigE Vision
# camera filming the paper's H-811 tag array on a staircase of 0.5 um steps in x) and the
# measuring pipeline
#   aravissrc ! apriltagdetect ! pnp ! madfuse ! posesink (to stdout)
# run together in a private network namespace that holds only lo, so nothing leaves this
# machine. Prints the poses live, then the frame rates and the error against the camera's
# ground truth. As a user would try it before plugging in a real camera (docs/CAMERA.md).
#
#   scripts/demo-camera.sh [FRAMES [FPS [LOST_PACKET_RATIO]]]   (default 40 frames at 5 fps, 0)
#
# NOISE=DN adds sensor noise; the camera then renders every frame anew (about 0.5 s each per
# thread) instead of sending cached frames, which limits its frame rate.
#
# Root runs it in a plain network namespace (unshare -n); other users in a user namespace
# (unshare -n -r), where the kernel allows that.
set -euo pipefail
export LC_ALL=C

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$here/build}
frames=${1:-40}
fps=${2:-5}
lost=${3:-0}
noise=${NOISE:-0}

if [ "${TAGPOSE_DEMO_NETNS:-}" != 1 ]; then
  "$here/scripts/setup.sh"
  ns=(unshare --net)
  [ "$(id -u)" -eq 0 ] || ns+=(--map-root-user)
  echo "== entering a private network namespace (${ns[*]}): only lo, nothing leaves the machine"
  exec env TAGPOSE_DEMO_NETNS=1 "${ns[@]}" "$0" "$@"
fi

ip link set lo up
out=$build_dir/demo-camera
rm -rf "$out"
mkdir -p "$out"
run() { meson devenv -C "$build_dir" -w "$here" "$@"; }

echo "== tagpose-fakecam: staircase of 0.5 um steps in x, 3 forward and back, 5 frames each;"
echo "   $fps fps, lost-packet ratio $lost, noise $noise DN; ground truth in $out/truth.csv"
run tagpose-fakecam --pose 0.5,-0.3,72,3,-2,10 --staircase x,0.0005,3,5 --noise "$noise" \
  --frame-rate "$fps" --lost-packet-ratio "$lost" --truth "$out/truth.csv" \
  > "$out/fakecam.log" 2>&1 &
camera=$!
trap 'kill $camera 2>/dev/null || true' EXIT
until grep -q ready "$out/fakecam.log"; do
  kill -0 $camera 2>/dev/null || { cat "$out/fakecam.log"; exit 1; }
  sleep 0.2
done
head -1 "$out/fakecam.log"

echo "== pipeline, $frames frames: frame numbers from the camera clock (posesink frame-numbers=timestamp)"
printf '%6s %4s %12s %12s %12s %10s %10s %10s\n' frame tags x/mm y/mm z/mm rx/deg ry/deg rz/deg
start=""
rows=0
run gst-launch-1.0 -q \
    aravissrc camera-name=tagpose-fakecam-TP01 num-buffers="$frames" packet-size=65000 \
    ! "video/x-raw,format=GRAY8,width=2448,height=2048,framerate=$fps/1" \
    ! apriltagdetect quad-decimate=2 nthreads=2 \
    ! pnp tag-lut="$here/data/h811.lut" camera="$here/data/h811-camera.yml" mode=joint solver=sqpnp \
    ! madfuse \
    ! posesink frame-numbers=timestamp \
  | tee "$out/poses.csv" \
  | while IFS=, read -r frame pts used rejected x y z rx ry rz rest; do
      [ "$frame" = frame ] && continue
      printf '%6s %4s %12.6f %12.6f %12.6f %10.5f %10.5f %10.5f\n' \
        "$frame" "$used" "${x:-nan}" "${y:-nan}" "${z:-nan}" "${rx:-nan}" "${ry:-nan}" "${rz:-nan}"
      rows=$((rows + 1))
      [ -n "$start" ] || start=$EPOCHREALTIME
      echo "$rows $start $EPOCHREALTIME" > "$out/rate"
    done
kill $camera
wait $camera || true
trap - EXIT
tail -n +2 "$out/fakecam.log"

read -r rows first last < "$out/rate"
last_frame=$(tail -1 "$out/poses.csv" | cut -d, -f1)
awk -F, -v last="$last_frame" 'NR == 1 || $1 <= last' "$out/truth.csv" > "$out/truth-run.csv"
awk -v n="$rows" -v t0="$first" -v t1="$last" -v fps="$fps" -v lost=$((last_frame + 1 - rows)) \
    -v last="$last_frame" 'BEGIN {
  printf "== end to end: %d frames of 2448x2048 in %.2f s: %.2f fps (camera asked for %s fps); " \
    "%d frames lost upstream up to frame %d\n", n, t1 - t0, (n - 1) / (t1 - t0), fps, lost, last }'
echo "== error against the camera's ground truth (frames lost upstream show as 'no pose'):"
run tagpose-score --quiet "$out/poses.csv" "$out/truth-run.csv"
