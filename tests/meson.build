# cmocka tests. Element and pipeline tests run with the uninstalled plugin and a private
# registry, the same variables `meson devenv` sets.
test_env = environment()
test_env.set('GST_PLUGIN_PATH', meson.project_build_root() / 'plugins')
test_env.set('GST_REGISTRY', meson.project_build_root() / 'registry-test.bin')
test_env.set('GST_DEBUG_NO_COLOR', '1')
test_env.set('TAGPOSE_DATA_DIR', datadir)
test_env.set('TAGPOSE_TOOLS_DIR', meson.project_build_root() / 'tools')
test_env.set('CMOCKA_MESSAGE_OUTPUT', 'stdout')

# name : [needs GStreamer, libraries beyond the core]; a disabled feature's library (a
# disabler) skips the test.
unit_tests = {
  'test-pose' : [false, []],
  'test-lut' : [false, []],
  'test-camera' : [false, []],
  'test-detect' : [false, [tagpose_sim_dep]],
  'test-refine' : [false, [tagpose_sim_dep]],
  'test-pnp' : [false, [tagpose_sim_dep, tagpose_internal_test_dep]],   # the OpenCV bridge
  'test-fusion' : [false, []],
  'test-render' : [false, [tagpose_sim_dep]],
  'test-posecsv' : [false, []],
  'test-meta' : [true, []],
  'test-element-apriltagdetect' : [true, [tagpose_sim_dep]],
  'test-element-pnp' : [true, [tagpose_sim_dep]],
  'test-element-madfuse' : [true, []],
  'test-element-posesink' : [true, []],
  'test-pipeline' : [true, [tagpose_sim_dep]],
  'test-trajectory' : [false, [tagpose_sim_dep]],
  'test-design' : [false, [tagpose_setup_dep]],
  'test-arraydoc' : [false, have_drawings ? [tagpose_setup_dep, tagpose_sim_dep] : [disabler()]],
  'test-calib' : [false, have_calibration ? [tagpose_setup_dep, tagpose_sim_dep] : [disabler()]],
  'test-steps' : [true, [tagpose_eval_dep, tagpose_sim_dep]],
  'test-plot' : [false, [tagpose_eval_dep, tagpose_sim_dep]],
  'test-fakecam' : [true, 'tagpose-fakecam' in tools ? [tagpose_sim_dep, aravis_dep] : [disabler()]],   # ArvCamera of aravissrc, for its trigger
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
  test(name, exe, env : test_env, timeout : 1800)
endforeach
