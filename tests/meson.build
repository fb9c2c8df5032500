# SPDX-License-Identifier: LGPL-2.1-or-later
# cmocka tests. Element and pipeline tests run with the uninstalled plugin and a private
# registry, the same variables `meson devenv` sets.
test_env = environment()
test_env.set('GST_PLUGIN_PATH', meson.project_build_root() / 'plugins')
test_env.set('GST_REGISTRY', meson.project_build_root() / 'registry-test.bin')
test_env.set('GST_DEBUG_NO_COLOR', '1')
test_env.set('TAGPOSE_DATA_DIR', datadir)
test_env.set('TAGPOSE_TOOLS_DIR', meson.project_build_root() / 'tools')
test_env.set('CMOCKA_MESSAGE_OUTPUT', 'stdout')
# The uninstalled typelib and the library it names (test-gir-*, docs/PYTHON.md).
test_env.prepend('GI_TYPELIB_PATH', meson.project_build_root() / 'lib/gst')
test_env.prepend('LD_LIBRARY_PATH', meson.project_build_root() / 'lib/gst')

# name : [needs GStreamer, libraries beyond the core, suite]; a disabled feature's library (a
# disabler) skips the test. Suites (`meson test --suite NAME`): 'unit' pure library tests, fast
# (the default when an entry names none); 'element' GstHarness element tests and the metas;
# 'pipeline' whole pipelines; 'tools' tests that run the command-line tools.
unit_tests = {
  'test-pose' : [false, [], 'unit'],
  'test-maths' : [false, [tagpose_internal_test_dep], 'unit'],   # lib/internal/tp-maths.c, tp-h811.h
  'test-lut' : [false, [], 'unit'],
  'test-camera' : [false, [], 'unit'],
  'test-detect' : [false, [tagpose_sim_dep], 'unit'],
  'test-refine' : [false, [tagpose_sim_dep], 'unit'],
  'test-track' : [false, [tagpose_sim_dep], 'unit'],   # tracking from frame to frame (issue 9)
  'test-imaging' : [false, [tagpose_sim_dep], 'unit'],   # issue 8: exposure, gamma, vignetting...
  'test-profile' : [false, [tagpose_sim_dep, tagpose_internal_test_dep], 'unit'],   # lib/core/tp-profile.c
  'test-pnp' : [false, [tagpose_sim_dep, tagpose_internal_test_dep], 'unit'],   # the OpenCV bridge
  'test-fusion' : [false, [], 'unit'],
  'test-covariance' : [false, [tagpose_sim_dep], 'unit'],   # pose uncertainty (issue 11)
  'test-render' : [false, [tagpose_sim_dep], 'tools'],   # and tagpose-render
  'test-posecsv' : [false, [], 'unit'],
  'test-mechcsv' : [false, [], 'unit'],   # the mechanism's pose table (issue 12)
  'test-registration' : [false, [], 'unit'],   # registration files, poses in the base (issue 12)
  'test-register' : [false, have_calibration ? [tagpose_setup_dep] : [disabler()], 'unit'],   # the registration solver
  'test-register-mechanism' : [false, [tagpose_sim_dep], 'unit'],   # the simulated hexapod (tp-mechanism)
  'test-register-render' : [true, 'tagpose-register' in tools and 'tagpose-render' in tools and 'tagpose-compare' in tools ? [] : [disabler()], 'pipeline'],   # registration end to end
  'test-meta' : [true, [], 'element'],
  'test-element-apriltagdetect' : [true, [tagpose_sim_dep], 'element'],
  'test-element-pnp' : [true, [tagpose_sim_dep], 'element'],
  'test-element-madfuse' : [true, [], 'element'],
  'test-element-posesink' : [true, [], 'element'],
  'test-registration-sink' : [true, [], 'element'],   # posesink registration= convention= (issue 12)
  'test-element-tagoverlay' : [true, [tagpose_sim_dep], 'element'],
  'test-pipeline' : [true, [tagpose_sim_dep], 'pipeline'],
  'test-trajectory' : [false, [tagpose_sim_dep], 'unit'],
  'test-design' : [false, [tagpose_setup_dep], 'unit'],
  'test-arraydoc' : [false, have_drawings ? [tagpose_setup_dep, tagpose_sim_dep] : [disabler()], 'tools'],   # and tagpose-array
  'test-calib' : [false, have_calibration ? [tagpose_setup_dep, tagpose_sim_dep] : [disabler()], 'tools'],   # and tagpose-calibrate
  'test-steps' : [true, [tagpose_eval_dep, tagpose_sim_dep], 'pipeline'],
  'test-plot' : [false, [tagpose_eval_dep, tagpose_sim_dep], 'unit'],
  'test-compare' : [false, [tagpose_eval_dep], 'tools'],   # and tagpose-compare
  'test-fakecam' : [true, 'tagpose-fakecam' in tools ? [tagpose_sim_dep, aravis_dep] : [disabler()], 'pipeline'],   # ArvCamera of aravissrc, for its trigger
  'test-tool-design' : [false, 'tagpose-design' in tools ? [tagpose_setup_dep] : [disabler()], 'tools'],
  'test-tool-bench' : [false, 'tagpose-bench' in tools ? [] : [disabler()], 'tools'],
  'test-tool-score' : [false, 'tagpose-score' in tools ? [] : [disabler()], 'tools'],
  'test-gir-access' : [true, [], 'element'],   # the accessors the typelib is built over
  'test-gir-layout' : [true, tagpose_meta_gir.length() > 0 ? [gir_dep] : [disabler()], 'element'],
}

foreach name, spec : unit_tests
  deps = [tagpose_dep, cmocka_dep, apriltag_dep] + spec[1]
  if spec[0]
    deps += [tagpose_meta_dep, gst_check_dep, gst_base_dep, gst_video_dep]
  endif
  exe = executable(name, [name + '.c', 'tp-test-util.c'],
    include_directories : include_directories('.'),
    dependencies : deps)
  # A hang guard like TP_TEST_HANG_GUARD_S, not a speed limit.
  test(name, exe, env : test_env, timeout : 1800, suite : spec.length() > 2 ? spec[2] : 'unit')
endforeach

# The examples (docs/PYTHON.md) on frames rendered by tagpose-render, their poses against the
# render's truth (tests/test-gir-example.py): the C program, and the Python script through the
# typelib with an interpreter that has PyGObject (python3-gi belongs to Debian's
# /usr/bin/python3; a pyenv or venv python3 first in PATH has none).
if 'tagpose-render' in tools
  test('test-gir-example-c', find_program('python3'),
    args : [files('test-gir-example.py'), example_print_poses],
    env : test_env, timeout : 1800, depends : [gsttagpose, tools['tagpose-render']],
    suite : 'pipeline')
  if tagpose_meta_gir.length() > 0
    python_gi = import('python').find_installation('python3', modules : ['gi'], required : false)
    if not python_gi.found()
      python_gi = import('python').find_installation('/usr/bin/python3', modules : ['gi'],
        required : false)
    endif
    if python_gi.found()
      test('test-gir-example-python', python_gi,
        args : [files('test-gir-example.py'), python_gi.full_path(),
          files('../examples/python/print-poses.py')],
        env : test_env, timeout : 1800,
        depends : [gsttagpose, tools['tagpose-render'], tagpose_meta_gir],
        suite : 'pipeline')
    else
      message('test-gir-example-python skipped: no python3 with PyGObject (python3-gi)')
    endif
  endif
endif

# test-import (tp-import.c, tagpose-array --from): its C++ half makes, writes, draws and
# measures boards with OpenCV's own aruco module.
if 'tagpose-array' in tools and have_sim
  test('test-import', executable('test-import',
      ['test-import.c', 'test-import-cv.cpp', 'tp-test-util.c'],
      include_directories : include_directories('.'),
      dependencies : [tagpose_dep, cmocka_dep, apriltag_dep, tagpose_setup_dep, tagpose_sim_dep,
        opencv_dep]),
    env : test_env, timeout : 1800, suite : 'tools')
endif

# libtagpose-cv (C++, docs/OPENCV.md): the same corners and poses as the elements, ROIs, errors
# (test-cv.cpp, a plain C++ test); and its header compiles alone, without GLib, under
# -Wall -Wextra -pedantic -std=c++17 (-Werror: not one warning).
if have_opencv_api
  exe = executable('test-cv', 'test-cv.cpp',
    include_directories : include_directories('.'),
    dependencies : [tagpose_cv_dep, tagpose_dep, tagpose_sim_dep, tagpose_meta_dep, gst_dep,
      opencv_dep])
  test('test-cv', exe, env : test_env, timeout : 1800, suite : 'pipeline', depends : gsttagpose)
  cxx_cmd = meson.get_compiler('cpp').cmd_array()
  cxx_args = []
  foreach i : range(1, cxx_cmd.length())
    cxx_args += cxx_cmd[i]
  endforeach
  test('cv-header-pedantic', find_program(cxx_cmd[0]),
    args : cxx_args + ['-std=c++17', '-Wall', '-Wextra', '-pedantic', '-Werror', '-fsyntax-only',
      '-I' + meson.project_source_root() / 'lib/cv',
      '-I' + opencv_dep.get_variable(pkgconfig : 'includedir'),
      files('test-cv-header.cpp')],
    suite : 'unit')
endif

# The shared libraries export only their TP_API functions, and the core and the plugin load
# none of the optional libraries (tests/check-exports.py).
python3 = find_program('python3')
export_checked = [libtagpose, libtagpose_meta, gsttagpose]
foreach l : ['libtagpose_sim', 'libtagpose_setup', 'libtagpose_eval', 'libtagpose_cv']
  if is_variable(l)
    export_checked += get_variable(l)
  endif
endforeach
test('check-exports', python3,
  args : [files('check-exports.py'), meson.project_source_root()] + export_checked,
  suite : 'unit')

# valgrind's memcheck (docs/TOOLS.md, "Soak and valgrind"): the test 'valgrind-pipeline' (suite
# 'valgrind', in the default run: about 20 s) runs a short pipeline under it; the setup runs
# other tests under it: `meson test -C build --setup valgrind --suite element`. Errors and
# definite leaks fail; tests/valgrind.supp names the third-party one-time allocations. Not in
# sanitizer builds: memcheck and ASan cannot share a process.
valgrind = find_program('valgrind', required : false)
if valgrind.found() and 'tagpose-render' in tools and get_option('b_sanitize') == 'none'
  valgrind_args = ['--tool=memcheck', '--leak-check=full', '--errors-for-leak-kinds=definite',
    '--error-exitcode=1', '--num-callers=40',
    '--suppressions=' + meson.current_source_dir() / 'valgrind.supp']
  add_test_setup('valgrind', exe_wrapper : [valgrind] + valgrind_args,
    env : ['G_SLICE=always-malloc', 'G_DEBUG=gc-friendly'], timeout_multiplier : 10,
    exclude_suites : ['valgrind'])
  test('valgrind-pipeline', find_program('valgrind-pipeline.sh'),
    args : [valgrind.full_path()] + valgrind_args, env : test_env, timeout : 1800,
    depends : [gsttagpose, tools['tagpose-render']], suite : 'valgrind')
endif

# `meson install --destdir` and the installed tagpose alone (tests/test-install.sh, suite
# 'install'): files, run paths, a program against the installed .pc files, gst-inspect-1.0 and
# a pipeline with the installed tools and plugin. Not in sanitizer builds: their libraries
# need the sanitizer runtime loaded first, which gst-inspect-1.0 and gst-launch-1.0 do not.
if 'tagpose-render' in tools and 'tagpose-score' in tools and get_option('b_sanitize') == 'none'
  installed_tools = []
  foreach t, exe : tools
    installed_tools += t
  endforeach
  test('test-install', find_program('test-install.sh'),
    args : [find_program('meson').full_path(), meson.project_build_root(), get_option('prefix'),
      get_option('bindir'), get_option('libdir'), get_option('includedir'),
      get_option('datadir'), get_option('mandir'), plugins_install_dir,
      gst_dep.get_variable(pkgconfig : 'pluginsdir'), cc.cmd_array()[0],
      lowdown.found() ? 'yes' : 'no'] + installed_tools,
    timeout : 600, suite : 'install', is_parallel : false)
endif
