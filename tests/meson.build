# cmocka tests. Element and pipeline tests run with the uninstalled plugin and a private
# registry, the same variables `meson devenv` sets.
test_env = environment()
test_env.set('GST_PLUGIN_PATH', meson.project_build_root() / 'plugins')
test_env.set('GST_REGISTRY', meson.project_build_root() / 'registry-test.bin')
test_env.set('GST_DEBUG_NO_COLOR', '1')
test_env.set('TAGPOSE_DATA_DIR', datadir)
test_env.set('TAGPOSE_TOOLS_DIR', meson.project_build_root() / 'tools')
test_env.set('CMOCKA_MESSAGE_OUTPUT', 'stdout')

# name : needs GStreamer
unit_tests = {
  'test-pose' : false,
  'test-lut' : false,
  'test-camera' : false,
  'test-detect' : false,
  'test-refine' : false,
  'test-pnp' : false,
  'test-fusion' : false,
  'test-render' : false,
  'test-posecsv' : false,
  'test-meta' : true,
  'test-element-apriltagdetect' : true,
  'test-element-pnp' : true,
  'test-element-madfuse' : true,
  'test-element-posesink' : true,
  'test-pipeline' : true,
  'test-trajectory' : false,
  'test-design' : false,
  'test-arraydoc' : false,
  'test-calib' : false,
  'test-steps' : true,
  'test-plot' : false,
  'test-fakecam' : true,
}

foreach name, uses_gst : unit_tests
  deps = [tagpose_dep, cmocka_dep, apriltag_dep]
  if uses_gst
    deps += [tagpose_meta_dep, gst_check_dep, gst_base_dep, gst_video_dep]
  endif
  if name == 'test-fakecam'
    deps += [aravis_dep]   # ArvCamera of aravissrc, for its software trigger
  endif
  exe = executable(name, [name + '.c', 'tp-test-util.c'],
    include_directories : include_directories('.'),
    dependencies : deps)
  # A hang guard like TP_TEST_HANG_GUARD_S, not a speed limit.
  test(name, exe, env : test_env, timeout : 1800)
endforeach
