# SPDX-License-Identifier: LGPL-2.1-or-later
# libtagpose-meta: the GstMeta types, for the elements and for applications.
libtagpose_meta = shared_library('tagpose-meta', files('tagpose-meta.c'),
  dependencies : [tagpose_dep, gst_dep, gst_video_dep],
  gnu_symbol_visibility : 'hidden',
  link_args : tp_link_args,
  link_depends : tp_version_script,
  version : meson.project_version(),
  install : true)

tagpose_meta_dep = declare_dependency(link_with : libtagpose_meta,
  include_directories : include_directories('.'),
  dependencies : [tagpose_dep, gst_dep, gst_video_dep])

install_headers('tagpose-meta.h', subdir : 'tagpose')

pkg.generate(libtagpose_meta,
  name : 'tagpose-meta-1.0',
  filebase : 'tagpose-meta-1.0',
  description : 'GstMeta types of the tagpose GStreamer elements',
  subdirs : ['', 'tagpose'],
  requires : ['gstreamer-1.0', 'gstreamer-video-1.0', 'tagpose'])
