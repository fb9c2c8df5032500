# Command-line programs over libtagpose.
# name : extra dependencies
tool_names = {
  'tagpose-render' : [],
  'tagpose-score' : [],
  'tagpose-bench' : [],
  'tagpose-fakecam' : [aravis_dep],
  'tagpose-design' : [],
  'tagpose-array' : [],
  'tagpose-calibrate' : [],
  'tagpose-steps' : [],
}
tools = {}
foreach t, extra : tool_names
  tools += { t : executable(t, [t + '.c', 'tagpose-tool.c'],
    dependencies : [tagpose_dep, gobject_dep, gst_dep, apriltag_dep] + extra,
    install : true) }
endforeach

# `meson test -C build --benchmark` prints the frame rates; it needs the uninstalled plugin.
bench_env = environment()
bench_env.set('GST_PLUGIN_PATH', meson.project_build_root() / 'plugins')
bench_env.set('GST_REGISTRY', meson.project_build_root() / 'registry-bench.bin')
bench_env.set('TAGPOSE_DATA_DIR', datadir)
benchmark('pipeline-fps', tools['tagpose-bench'], env : bench_env, timeout : 1800, verbose : true)
