#!/usr/bin/env bash
# SPDX-License-Identifier: LGPL-2.1-or-later
# Sets up (scripts/setup.sh) and runs the whole test suite.
#   scripts/test.sh              the suite in build/
#   scripts/test.sh --sanitize   the suite under AddressSanitizer + UBSan in build-asan/
# Without test names it then runs the fuzz smoke run (scripts/fuzz.sh --smoke, build-fuzz/, about
# 3 min; TAGPOSE_FUZZ_SMOKE=0 skips it).
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
setup_args=()
if [ "${1:-}" = "--sanitize" ]; then
  export BUILD_DIR=${BUILD_DIR:-$here/build-asan}
  setup_args=(-Db_sanitize=address,undefined -Db_lundef=false)
  export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:fast_unwind_on_malloc=0}
  export GST_REGISTRY_FORK=no   # plugins load in-process, where the sanitizers see them
  export G_SLICE=always-malloc  # GLib's slices would hide leaked GObjects from LeakSanitizer
  export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$here/tests/lsan.supp:print_suppressions=0}
  export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
  shift
fi
build_dir=${BUILD_DIR:-$here/build}

"$here/scripts/setup.sh" "${setup_args[@]}"
meson test -C "$build_dir" --print-errorlogs --num-processes 2 "$@"
if [ $# -eq 0 ] && [ "${TAGPOSE_FUZZ_SMOKE:-1}" != 0 ]; then
  # Its own build (clang) and sanitizer options: none of the suite's settings carry over.
  env -u BUILD_DIR -u ASAN_OPTIONS -u LSAN_OPTIONS -u UBSAN_OPTIONS "$here/scripts/fuzz.sh" --smoke
fi
