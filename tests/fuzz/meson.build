# SPDX-License-Identifier: LGPL-2.1-or-later
# libFuzzer harnesses (docs/FUZZING.md), built with -Dfuzzing=enabled and clang only:
#   CC=clang-14 CXX=clang++-14 meson setup build-fuzz -Dfuzzing=enabled \
#       -Db_sanitize=address,undefined -Db_lundef=false
# The whole tree is then compiled with -fsanitize=fuzzer-no-link (top-level meson.build), so
# coverage reaches the libraries and the plugin; the harnesses link libFuzzer's main.
# scripts/fuzz.sh sets up that build and runs them: --smoke (CI: every harness for a bounded
# time on its seed corpus and its regressions) or --runs N (the long run, execs and exec/s).
#
#   fuzz-lut       tp_lut_load on the bytes (a LUT file), then save and load again
#   fuzz-camera    tp_camera_load (OpenCV FileStorage YAML/XML/JSON), the lens model, save/load
#   fuzz-posecsv   tp_pose_csv_load (posesink's table), then write the rows and read them again
#   fuzz-pnp       the pnp element (GstHarness): bytes -> detection meta with random corners
#                  (known and unknown ids, NaN/inf/huge/duplicate/collinear corners), solver and
#                  mode -> pose meta, whose valid poses must be finite rotations
#   fuzz-meta      the detection and pose metas: add, copy, region copy, rescale
#
# corpus/<harness>/       seed inputs (valid files from data/ and docs/, a few edge cases)
# regressions/<harness>/  every input that once failed a harness: the smoke run replays them
# <harness>.dict          libFuzzer dictionary (keywords of the format)
# <harness>.lsan.supp     leak suppressions of the harness's open findings (docs/FUZZING.md)
# The harnesses read the parsers' input from a memfd (/proc/self/fd/N), see tp-fuzz.h.
fuzz_args = ['-fsanitize=fuzzer']
fuzz_data_args = [
  '-DTP_FUZZ_LUT="@0@"'.format(datadir / 'h811.lut'),
  '-DTP_FUZZ_CAMERA="@0@"'.format(datadir / 'h811-camera.yml'),
  # fuzz-pnp loads this build's plugin, instrumented like the libraries.
  '-DTP_FUZZ_PLUGIN_DIR="@0@"'.format(meson.project_build_root() / 'plugins'),
]
fuzz_harnesses = {
  'fuzz-lut' : [tagpose_dep],
  'fuzz-camera' : [tagpose_dep],
  'fuzz-posecsv' : [tagpose_dep],
  'fuzz-pnp' : [tagpose_meta_dep, dependency('gstreamer-check-1.0')],
  'fuzz-meta' : [tagpose_meta_dep, gst_video_dep],
}
fuzz_targets = {}
foreach name, deps : fuzz_harnesses
  fuzz_targets += { name : executable(name, name + '.c',
    c_args : fuzz_args + fuzz_data_args,
    link_args : fuzz_args,
    dependencies : deps) }
endforeach
