# SPDX-License-Identifier: LGPL-2.1-or-later
# The libraries, one folder each, public headers in its tagpose/ (installed as <tagpose/...>):
#   internal/  kernels shared by the libraries (family table, tp-maths), linked in as hidden
#              symbols; never installed
#   core/      libtagpose          the measuring core: what the plugin and applications link
#   sim/       libtagpose-sim      renderer, trajectories, image files      (-Dsimulation)
#   setup/     libtagpose-setup    design; drawings (-Ddrawings), calibration (-Dcalibration)
#   eval/      libtagpose-eval     ISO 230 steps, plots                     (-Devaluation)
#   gst/       libtagpose-meta     the GstMeta types (lib/gst/meson.build)
# Each library exports only what its headers mark TP_API (-fvisibility=hidden); C++ stays
# behind the *-cv.cpp / *-ceres.cpp bridges with internal C headers.

internal_inc = include_directories('internal')
tp_version_script = meson.current_source_dir() / 'tagpose.map'
tp_link_args = ['-Wl,--version-script=' + tp_version_script]
core_inc = include_directories('core')
tp_internal = static_library('tagpose-internal',
  files('internal/tp-family.c',    # libapriltag's families by name
    'internal/tp-maths.c',         # eigen, Horn, quad homography, median, ... (one of each)
    'internal/tp-text.c'),         # checks on text files the loaders share (NUL bytes)
  include_directories : [internal_inc, core_inc],   # tp-maths.h uses TpPose (a type only)
  dependencies : [glib_dep, apriltag_dep, m_dep],
  pic : true,
  gnu_symbol_visibility : 'hidden')
tp_internal_dep = declare_dependency(link_with : tp_internal,
  include_directories : internal_inc)

# ---- core ----
core_headers = files(
  'core/tagpose/tagpose.h', 'core/tagpose/tp-export.h', 'core/tagpose/tp-error.h',
  'core/tagpose/tp-pose.h', 'core/tagpose/tp-camera.h', 'core/tagpose/tp-detect.h',
  'core/tagpose/tp-refine.h', 'core/tagpose/tp-lut.h', 'core/tagpose/tp-pnp.h',
  'core/tagpose/tp-fusion.h', 'core/tagpose/tp-covariance.h', 'core/tagpose/tp-posecsv.h', 'core/tagpose/tp-h811.h',
  'core/tagpose/tp-mechcsv.h', 'core/tagpose/tp-registration.h')
core_sources = files(
  'core/tp-error.c',
  'core/tp-pose.c',          # rigid transforms, rotations
  'core/tp-camera.c',        # lens model, undistortion
  'core/tp-camera-cv.cpp',   # cv::FileStorage bridge: camera files
  'core/tp-detect.c',        # libapriltag wrapper
  'core/tp-refine.c',        # sub-pixel corner fit
  'core/tp-profile.c',       # the frame's clipped edge profile with the tags' geometry (internal)
  'core/tp-lut.c',           # tag look-up table
  'core/tp-pnp.c',           # solvers, per tag and joint
  'core/tp-pnp-cv.cpp',      # OpenCV solvePnP bridge
  'core/tp-fusion.c',        # MAD fusion, moving average
  'core/tp-covariance.c',    # pose uncertainty from the corners' noise
  'core/tp-posecsv.c',       # the pose table (CSV)
  'core/tp-mechcsv.c',       # the mechanism's own pose table (CSV)
  'core/tp-registration.c')  # camera and array in the mechanism's frames
# The core as a static archive too: unit tests of internal functions link it.
tagpose_core_static = static_library('tagpose-core', core_sources,
  include_directories : [core_inc],
  dependencies : [glib_dep, apriltag_dep, opencv_dep, m_dep, threads_dep, tp_internal_dep],
  pic : true,
  gnu_symbol_visibility : 'hidden')
libtagpose = shared_library('tagpose',
  link_whole : [tagpose_core_static],
  dependencies : [glib_dep, apriltag_dep, opencv_dep, m_dep, threads_dep, tp_internal_dep],
  gnu_symbol_visibility : 'hidden',
  link_args : tp_link_args,
  link_depends : tp_version_script,
  version : meson.project_version(),
  install : true)
tagpose_dep = declare_dependency(link_with : libtagpose,
  include_directories : core_inc,
  dependencies : [glib_dep, m_dep])
# Internal functions (bridges, family table) for the unit tests that check them.
tagpose_internal_test_dep = declare_dependency(link_with : tagpose_core_static,
  include_directories : [core_inc, internal_inc],
  dependencies : [glib_dep, apriltag_dep, opencv_dep, m_dep, threads_dep, tp_internal_dep])
install_headers(core_headers, subdir : 'tagpose')
pkg.generate(libtagpose,
  name : 'tagpose',
  description : 'tagpose measuring core: AprilTag-array pose to the micrometre',
  subdirs : [''],
  requires : ['glib-2.0'],
  requires_private : ['apriltag', 'opencv4'])

# ---- simulation ----
sim_inc = include_directories('sim')
have_sim = png_dep.found()
tagpose_sim_dep = disabler()
if have_sim
  libtagpose_sim = shared_library('tagpose-sim',
    files('sim/tp-render.c', 'sim/tp-png.c', 'sim/tp-trajectory.c',
      'sim/tp-mechanism.c'),   # a simulated hexapod: motion, readings, their CSV (issue 12)
    include_directories : [core_inc, sim_inc],
    dependencies : [tagpose_dep, png_dep, apriltag_dep, m_dep, threads_dep, tp_internal_dep],
    gnu_symbol_visibility : 'hidden',
    link_args : tp_link_args,
    link_depends : tp_version_script,
    version : meson.project_version(),
    install : true)
  tagpose_sim_dep = declare_dependency(link_with : libtagpose_sim,
    include_directories : sim_inc, dependencies : [tagpose_dep])
  install_headers(files('sim/tagpose/tagpose-sim.h', 'sim/tagpose/tp-render.h',
    'sim/tagpose/tp-trajectory.h', 'sim/tagpose/tp-mechanism.h'), subdir : 'tagpose')
  pkg.generate(libtagpose_sim,
    name : 'tagpose-sim',
    description : 'tagpose simulation: area-exact renders of tag arrays, trajectories, PNG files',
    subdirs : [''],
    requires : ['tagpose'])
endif

# ---- set-up ----
setup_inc = include_directories('setup')
have_calibration = ceres_dep.found() and have_sim   # calibration images are read by libtagpose-sim
have_drawings = cairo_dep.found() and not get_option('drawings').disabled()
setup_sources = files('setup/tp-design.c')   # paper eqs. 3-10: sizing camera, lens and array
setup_headers = files('setup/tagpose/tagpose-setup.h', 'setup/tagpose/tp-design.h')
setup_deps = [tagpose_dep, apriltag_dep, m_dep, tp_internal_dep]
setup_cpp_args = []
# Imports of apriltag_ros tags files and OpenCV aruco boards: YAML and JSON through libyaml.
setup_sources += files('setup/tp-import.c')
setup_headers += files('setup/tagpose/tp-import.h')
setup_deps += [dependency('yaml-0.1')]
if have_drawings
  setup_sources += files('setup/tp-arraydoc.c')   # printable SVG/PDF of an array (cairo)
  setup_headers += files('setup/tagpose/tp-arraydoc.h')
  setup_deps += [cairo_dep]
endif
if have_calibration
  setup_sources += files(
    'setup/tp-calib.c',          # camera and array calibration (eq. 17)
    'setup/tp-calib-cv.cpp',     # cv::calibrateCamera bridge
    'setup/tp-calib-ceres.cpp',  # Ceres bundle bridge
    'setup/tp-register.c',       # camera and array in the mechanism's frames (issue 12)
    'setup/tp-register-cv.cpp',  # cv::calibrateRobotWorldHandEye bridge
    'setup/tp-register-ceres.cpp')  # its Ceres refinement and covariance
  setup_headers += files('setup/tagpose/tp-calib.h', 'setup/tagpose/tp-register.h')
  # Meson's CMake lookup finds Debian's static libceres.a but drops its SuiteSparse and
  # CXSparse link interface (LINK_ONLY targets): name those libraries here.
  foreach name : ['cholmod', 'spqr', 'cxsparse']
    setup_deps += cc.find_library(name, required : true)
  endforeach
  setup_deps += [ceres_dep, opencv_dep, tagpose_sim_dep]
endif
libtagpose_setup = shared_library('tagpose-setup', setup_sources,
  include_directories : [core_inc, setup_inc],
  dependencies : setup_deps,
  gnu_symbol_visibility : 'hidden',
  link_args : tp_link_args,
  link_depends : tp_version_script,
  version : meson.project_version(),
  install : true)
tagpose_setup_dep = declare_dependency(link_with : libtagpose_setup,
  include_directories : setup_inc, dependencies : [tagpose_dep])
install_headers(setup_headers, subdir : 'tagpose')
pkg.generate(libtagpose_setup,
  name : 'tagpose-setup',
  description : 'tagpose set-up: design (eqs. 3-10), array drawings, calibration',
  subdirs : [''],
  requires : ['tagpose'])

# ---- evaluation ----
eval_inc = include_directories('eval')
have_eval = cairo_dep.found() and not get_option('evaluation').disabled()
tagpose_eval_dep = disabler()
if have_eval
  libtagpose_eval = shared_library('tagpose-eval',
    files('eval/tp-steps.c', 'eval/tp-plot.c',
      'eval/tp-compare.c'),   # measured vs the mechanism's stream (Table 2, Figs. 19, 20)
    include_directories : [core_inc, eval_inc],
    dependencies : [tagpose_dep, cairo_dep, m_dep, tp_internal_dep],
    gnu_symbol_visibility : 'hidden',
    link_args : tp_link_args,
    link_depends : tp_version_script,
    version : meson.project_version(),
    install : true)
  tagpose_eval_dep = declare_dependency(link_with : libtagpose_eval,
    include_directories : eval_inc, dependencies : [tagpose_dep])
  install_headers(files('eval/tagpose/tagpose-eval.h', 'eval/tagpose/tp-steps.h',
    'eval/tagpose/tp-plot.h', 'eval/tagpose/tp-compare.h'), subdir : 'tagpose')
  pkg.generate(libtagpose_eval,
    name : 'tagpose-eval',
    description : 'tagpose evaluation: ISO 230-2 minimal incremental motion, comparison with the mechanism, plots',
    subdirs : [''],
    requires : ['tagpose'])
endif
