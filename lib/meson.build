# libtagpose: detection, LUT, camera, PnP, fusion, pose maths, rendering. No GStreamer.
# Every module is a header in tagpose/ and a source here (C, or a small C++ bridge to
# OpenCV or Ceres behind a C API).
tagpose_header_names = [
  'tagpose.h',
  'tp-error.h',
  'tp-pose.h',
  'tp-camera.h',
  'tp-detect.h',
  'tp-refine.h',
  'tp-lut.h',
  'tp-pnp.h',
  'tp-fusion.h',
  'tp-render.h',
  'tp-posecsv.h',
  'tp-trajectory.h',
  'tp-design.h',
  'tp-arraydoc.h',
  'tp-calib.h',
  'tp-steps.h',
  'tp-plot.h',
]
tagpose_headers = []
foreach h : tagpose_header_names
  tagpose_headers += files('tagpose' / h)
endforeach

tagpose_source_names = [
  'tp-error.c',
  'tp-family.c',         # libapriltag's families by name (internal)
  'tp-pose.c',
  'tp-camera.c',
  'tp-camera-cv.cpp',    # cv::FileStorage bridge
  'tp-detect.c',
  'tp-refine.c',         # sub-pixel corner refinement
  'tp-lut.c',
  'tp-pnp.c',
  'tp-pnp-cv.cpp',       # OpenCV solvePnP bridge
  'tp-fusion.c',
  'tp-render.c',
  'tp-png.c',
  'tp-posecsv.c',
  'tp-trajectory.c',     # staircases, sines, pose lists (render, fake camera)
  'tp-design.c',         # paper eqs. 3-10: sizing camera, lens and array
  'tp-arraydoc.c',       # printable SVG/PDF of a tag array (cairo)
  'tp-calib.c',          # camera and array calibration (driver, eq. 17)
  'tp-calib-cv.cpp',     # cv::calibrateCamera bridge
  'tp-calib-ceres.cpp',  # Ceres bundle refinement bridge
  'tp-steps.c',          # minimal incremental motion, eqs. 19-23
  'tp-plot.c',           # PNG plots (cairo)
]
tagpose_sources = files(tagpose_source_names)

tagpose_inc = include_directories('.', 'tagpose')

# Meson's CMake lookup finds Debian's static libceres.a but drops its SuiteSparse and
# CXSparse link interface (LINK_ONLY targets): name those libraries here.
ceres_link_deps = []
foreach name : ['cholmod', 'spqr', 'cxsparse']
  ceres_link_deps += cc.find_library(name, required : true)
endforeach

libtagpose = shared_library('tagpose', tagpose_sources,
  include_directories : tagpose_inc,
  dependencies : [glib_dep, apriltag_dep, opencv_dep, png_dep, cairo_dep, ceres_dep, m_dep, threads_dep] + ceres_link_deps,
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
