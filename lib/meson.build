# libtagpose: detection, LUT, camera, PnP, fusion, pose maths, rendering. No GStreamer.
tagpose_headers = files(
  'tagpose/tagpose.h',
  'tagpose/tp-error.h',
  'tagpose/tp-pose.h',
  'tagpose/tp-camera.h',
  'tagpose/tp-detect.h',
  'tagpose/tp-lut.h',
  'tagpose/tp-pnp.h',
  'tagpose/tp-fusion.h',
  'tagpose/tp-render.h',
  'tagpose/tp-posecsv.h',
)

tagpose_source_names = [
  'tp-error.c',
  'tp-family.c',         # libapriltag's families by name (internal)
  'tp-pose.c',
  'tp-camera.c',
  'tp-camera-cv.cpp',   # cv::FileStorage bridge
  'tp-detect.c',
  'tp-refine.c',         # sub-pixel corner refinement
  'tp-lut.c',
  'tp-pnp.c',
  'tp-pnp-cv.cpp',      # OpenCV solvePnP bridge
  'tp-fusion.c',
  'tp-render.c',
  'tp-png.c',
  'tp-posecsv.c',
]
tagpose_sources = []
foreach s : tagpose_source_names
  if fs.exists(s)
    tagpose_sources += files(s)
  endif
endforeach

tagpose_inc = include_directories('.', 'tagpose')

libtagpose = shared_library('tagpose', tagpose_sources,
  include_directories : tagpose_inc,
  dependencies : [glib_dep, apriltag_dep, opencv_dep, png_dep, m_dep, threads_dep],
  version : meson.project_version(),
  install : true)

tagpose_dep = declare_dependency(link_with : libtagpose,
  include_directories : include_directories('.'),
  dependencies : [glib_dep, m_dep])

install_headers(tagpose_headers, subdir : 'tagpose')

pkg.generate(libtagpose,
  name : 'tagpose',
  description : 'High-precision AprilTag-array pose measurement',
  subdirs : [''],
  requires : ['glib-2.0'])
