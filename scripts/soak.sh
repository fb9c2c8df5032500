#!/usr/bin/env bash
# SPDX-License-Identifier: LGPL-2.1-or-later
# Soak test of the camera path (a benchmark, run on demand; not part of the test suite):
# tagpose-fakecam drops a share of its GVSP packets while the measuring pipeline
#   aravissrc ! apriltagdetect ! pnp ! madfuse ! posesink frame-numbers=timestamp
# runs until the camera has sent FRAMES frames, in a private network namespace holding only lo.
#
#   scripts/soak.sh [FRAMES [FPS [LOST_PACKET_RATIO]]]     (default 10000 frames, 10 fps, 0.01)
#
# SAMPLE_EVERY=N (default 250): the pipeline process's VmRSS is sampled each time the camera
# has sent N more frames, into $OUT/rss.csv (frames_sent,rows,vmrss_kb,seconds); the summary
# gives the first, last and largest sample and the least-squares slopes in kB per 1000 frames
# over the samples from frame 1000 on (after the warm-up: Aravis' 50 frame buffers fill) and
# over the second half.
#
# Every frame the camera sent is accounted for, from the camera's truth file (one line per frame
# sent), Aravis' per-frame account (ARV_DEBUG=stream-thread:3: completed, timed out, incomplete,
# missed; block id = frame + 1) and the pose file:
#   sent = rows + failed in Aravis + completed in Aravis but not delivered + never seen by Aravis
# and the script exits 1 unless it closes, every frame is in exactly one class, the failed
# frames are exactly those that lost a packet at the camera (its "Drop GVSP" lines,
# ARV_DEBUG=stream-thread:2), and posesink's own count of missing frames equals Aravis' failures
# between its first and last row. It prints Aravis' stream statistics (n_missing_packets,
# n_resend_requests, n_resent_packets, ...), packets received + dropped per frame sent and,
# last, the error of the delivered poses against the camera's ground truth (tagpose-score).
#
# OUT=DIR (default $BUILD_DIR/soak) keeps the logs; BUILD_DIR (default build/) is built first
# (scripts/setup.sh). Root runs it in a plain network namespace (unshare -n); other users in a
# user namespace (unshare -n -r), where the kernel allows that.
set -euo pipefail
export LC_ALL=C

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$here/build}
frames=${1:-10000}
fps=${2:-10}
lost=${3:-0.01}
sample_every=${SAMPLE_EVERY:-250}
out=${OUT:-$build_dir/soak}

case $frames$sample_every in *[!0-9]*) echo "soak: FRAMES and SAMPLE_EVERY are whole numbers" >&2; exit 2;; esac
[ "$frames" -ge 1 ] && [ "$sample_every" -ge 1 ] || { echo "soak: FRAMES and SAMPLE_EVERY must be >= 1" >&2; exit 2; }

if [ "${TAGPOSE_SOAK_NETNS:-}" != 1 ]; then
  "$here/scripts/setup.sh"
  ns=(unshare --net)
  [ "$(id -u)" -eq 0 ] || ns+=(--map-root-user)
  echo "== entering a private network namespace (${ns[*]}): only lo, nothing leaves the machine"
  exec env TAGPOSE_SOAK_NETNS=1 "${ns[@]}" "$0" "$@"
fi

ip link set lo up
# The uninstalled tools and plugin, in this shell: the RSS sampled is gst-launch-1.0's own.
set +u   # the dump appends to variables that may be unset
eval "$(meson devenv -C "$build_dir" --dump)"
set -u
rm -rf "$out"
mkdir -p "$out"
unset ARV_DEBUG GST_DEBUG

echo "== tagpose-fakecam: 2448x2048 Mono8 at $fps fps, lost-packet ratio $lost, 65000-byte packets;"
echo "   logs, rows and samples in $out"
# A staircase of 7 cached positions: the camera sends at the rate asked for whatever the load.
ARV_DEBUG=stream-thread:2 tagpose-fakecam --serial SOAK --pose 0.5,-0.3,72,3,-2,10 \
  --staircase y,0.01,3,2 --frame-rate "$fps" --lost-packet-ratio "$lost" \
  --truth "$out/truth.csv" > "$out/fakecam.out" 2> "$out/fakecam.log" &
camera=$!
pipeline=""
trap 'kill $camera ${pipeline:-} 2>/dev/null || true' EXIT
until grep -q ready "$out/fakecam.out" 2>/dev/null; do
  kill -0 $camera 2>/dev/null || { cat "$out/fakecam.out" "$out/fakecam.log"; exit 1; }
  sleep 0.2
done
head -1 "$out/fakecam.out"

echo "== pipeline until the camera has sent $frames frames; VmRSS every $sample_every frames"
ARV_DEBUG=stream:2,stream-thread:3 gst-launch-1.0 -e \
    aravissrc camera-name=tagpose-fakecam-SOAK packet-size=65000 \
    ! "video/x-raw,format=GRAY8,width=2448,height=2048,framerate=$fps/1" \
    ! apriltagdetect quad-decimate=2 nthreads=2 \
    ! pnp tag-lut="$here/data/h811.lut" camera="$here/data/h811-camera.yml" mode=joint solver=sqpnp \
    ! madfuse ! posesink post-messages=false frame-numbers=timestamp location="$out/poses.csv" \
  > "$out/gst.out" 2> "$out/aravis.log" &
pipeline=$!

lines() { if [ -s "$1" ]; then wc -l < "$1"; else echo 1; fi; }
echo "frames_sent,rows,vmrss_kb,seconds" > "$out/rss.csv"
start=$EPOCHREALTIME
next=$sample_every
sent=0
while kill -0 $pipeline 2>/dev/null; do
  sent=$(( $(lines "$out/truth.csv") - 1 ))
  if [ "$sent" -ge "$next" ] || [ "$sent" -ge "$frames" ]; then
    rss=$(awk '/^VmRSS:/ { print $2 }' /proc/$pipeline/status 2>/dev/null || true)
    rows=$(( $(lines "$out/poses.csv") - 1 ))
    [ -z "$rss" ] || printf '%d,%d,%d,%.1f\n' "$sent" $(( rows < 0 ? 0 : rows )) "$rss" \
      "$(echo "$EPOCHREALTIME - $start" | bc)" | tee -a "$out/rss.csv"
    next=$(( (sent / sample_every + 1) * sample_every ))
  fi
  if [ "$sent" -ge "$frames" ]; then
    kill -INT $pipeline   # gst-launch -e: EOS, posesink writes out its rows
    break
  fi
  kill -0 $camera 2>/dev/null || { echo "soak: the camera died" >&2; break; }
  sleep 0.2
done
status=0
wait $pipeline || status=$?
pipeline=""
kill $camera
wait $camera || true
trap - EXIT
cat "$out/gst.out" | grep -v '^Setting\|^Pipeline\|^Redistribute\|^New clock\|^Execution\|^Freeing\|^Got EOS\|^Waiting\|^EOS\|^Handling\|^Interrupt' || true
echo "== camera:"
grep 'frames sent' "$out/fakecam.out" || true
[ "$status" -eq 0 ] || { echo "soak: gst-launch-1.0 exited with status $status" >&2; exit 1; }

echo "== memory (VmRSS of gst-launch-1.0, kB; $out/rss.csv):"
awk -F, -v frames="$frames" '
  # Least-squares slope of VmRSS against frames sent over the samples from frame @from on.
  function slope(from,   i, m, sx, sy, sxx, sxy) {
    for (i = 1; i <= n; i++) if (f[i] >= from) { m++; sx += f[i]; sy += r[i]; sxx += f[i] * f[i]; sxy += f[i] * r[i] }
    if (m < 2 || m * sxx - sx * sx <= 0) return "-"
    return sprintf("%.2f kB per 1000 frames (%d samples)", 1000 * (m * sxy - sx * sy) / (m * sxx - sx * sx), m)
  }
  NR > 1 { n++; f[n] = $1; r[n] = $3; if (r[n] > max) { max = r[n]; at = f[n] } }
  END {
    if (n == 0) { print "no samples"; exit 1 }
    printf "first %d kB at frame %d, last %d kB at frame %d, max %d kB at frame %d\n", r[1], f[1], r[n], f[n], max, at
    printf "slope from frame 1000 on (after the warm-up): %s\n", slope(1000)
    printf "slope over the second half: %s\n", slope(frames / 2)
  }' "$out/rss.csv"

echo "== every frame accounted for:"
posesink_missing=$(sed -n 's/.*: \([0-9]*\) frames were lost upstream.*/\1/p' "$out/gst.out" | tail -1)
awk -F, -v posesink_missing="${posesink_missing:-0}" '
  # Block id = frame + 1 in both logs. Files: the truth (a line per frame sent), the pose file
  # (a row per frame delivered), the camera log (dropped packets), Aravis log (per frame).
  FILENAME == ARGV[1] { if (FNR > 1) sent++; next }
  FILENAME == ARGV[2] { if (FNR > 1) { row[$1 + 0] = 1; rows++; if (rows == 1) first = $1 + 0; last = $1 + 0 } next }
  FILENAME == ARGV[3] {
    if (match($0, /Drop GVSP [a-z]+ packet frame: ?[0-9]+/)) {
      n = split(substr($0, RSTART, RLENGTH), w, /[ :]+/); dropped++; dropped_in[w[n] - 1] = 1 }
    next
  }
  {
    if (match($0, /Completed frame [0-9]+/)) { split(substr($0, RSTART, RLENGTH), w, " "); completed[w[3] - 1] = 1 }
    else if (match($0, /(Timeout for|Incomplete) frame [0-9]+/)) { n = split(substr($0, RSTART, RLENGTH), w, " "); failed[w[n] - 1] = 1 }
    else if (match($0, /Missed [0-9]+ frame\(s\) before [0-9]+/)) {
      split(substr($0, RSTART, RLENGTH), w, " "); for (k = 1; k <= w[2]; k++) failed[w[5] - 1 - k] = 1 }
    else if (match($0, /n_[a-z_]+ *= *[0-9]+/)) { split(substr($0, RSTART, RLENGTH), w, /[ =]+/); stat[w[1]] = w[2] }
  }
  END {
    bad = 0
    for (i = 0; i < sent; i++) {
      c = (i in completed); x = (i in failed); r = (i in row); d = (i in dropped_in)
      if (r && !c) { printf "frame %d: a row but Aravis did not complete it\n", i; bad++ }
      if (c && x) { printf "frame %d: Aravis completed and failed it\n", i; bad++ }
      if (d && c) { printf "frame %d: completed although the camera dropped a packet of it\n", i; bad++ }
      if (x && !d) { printf "frame %d: failed although the camera dropped none of its packets\n", i; bad++ }
      if (r) n_rows++; else if (x) n_failed++; else if (c) n_undelivered++; else n_unseen++
      if (d) n_dropped_frames++
      if (x && i > first && i < last) failed_between++
    }
    for (i in row) if (i + 0 >= sent) { printf "frame %d: a row but the camera did not send it\n", i; bad++ }
    printf "camera sent %d frames (truth file); it dropped %d GVSP packets, in %d frames\n", sent, dropped, n_dropped_frames
    printf "rows %d (frames %d..%d); posesink counted %d frames missing between them\n", rows, first, last, posesink_missing
    printf "Aravis failed %d (timeout, incomplete or missed), completed but not delivered %d, never seen %d (in flight at the stop)\n", \
      n_failed, n_undelivered, n_unseen
    closes = (sent == n_rows + n_failed + n_undelivered + n_unseen) && n_rows == rows
    printf "sent %d = rows %d + failed %d + undelivered %d + unseen %d: %s\n", sent, n_rows, n_failed, \
      n_undelivered, n_unseen, closes ? "closes" : "DOES NOT CLOSE"
    if (failed_between != posesink_missing) {
      printf "posesink counted %d missing, Aravis failed %d between its first and last row\n", posesink_missing, failed_between; bad++ }
    printf "Aravis stream statistics (n_missing_packets counts from the first gap of each failed frame to its end):"
    split("n_completed_buffers n_failures n_timeouts n_underruns n_aborted n_missing_frames n_size_mismatch_errors n_received_packets n_missing_packets n_error_packets n_ignored_packets n_resend_requests n_resent_packets n_duplicated_packets", keys, " ")
    for (k = 1; k in keys; k++) printf "%s%s = %s", (k % 4 == 1 ? "\n  " : ", "), keys[k], (keys[k] in stat ? stat[keys[k]] : "?")
    print ""
    if ("n_received_packets" in stat && sent > 0)
      printf "packets: Aravis received %d + the camera dropped %d = %d, %.3f per frame sent\n", \
        stat["n_received_packets"], dropped, stat["n_received_packets"] + dropped, \
        (stat["n_received_packets"] + dropped) / sent
    if (bad > 0) printf "%d inconsistencies\n", bad
    exit (closes && bad == 0) ? 0 : 1
  }' "$out/truth.csv" "$out/poses.csv" "$out/fakecam.log" "$out/aravis.log" || status=1

echo "== error of the delivered poses against the camera's ground truth:"
tagpose-score --quiet "$out/poses.csv" "$out/truth.csv" | tail -7
exit $status
