/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-pnp-cv.h — the OpenCV solvePnP bridge (tp-pnp-cv.cpp), internal to libtagpose. */
#pragma once

#include <tagpose/tp-pnp.h>

G_BEGIN_DECLS

/* cv::SolvePnPMethod values for the solver table in tp-pnp.c (C cannot see OpenCV's enum);
 * tp-pnp-cv.cpp checks each against OpenCV's at compile time. */
enum {
  TP_CV_SOLVEPNP_ITERATIVE = 0,
  TP_CV_SOLVEPNP_EPNP = 1,
  TP_CV_SOLVEPNP_IPPE = 6,
  TP_CV_SOLVEPNP_IPPE_SQUARE = 7,
  TP_CV_SOLVEPNP_SQPNP = 8,
};

/* Low level: the OpenCV solvers (bridge in tp-pnp-cv.cpp) on @n points @obj (n×3, object frame)
 * seen at ideal pinhole pixels @uv (n×2, already undistorted, OpenCV convention) by camera
 * matrix @K (row-major). For TP_SOLVER_IPPE_SQUARE @obj must be a square tag's corners
 * (tp_tag_corner_local order). @out receives object -> camera. @ambiguity (may be NULL) receives
 * err(best)/err(second) for two-solution solvers, else 0. OpenCV exceptions become errors.
 * @out is not checked (it may be non-finite): callers pass it through tp_pnp_check_pose.
 * The method is the solver table's opencv_flag (tp_solver_info); a solver without one
 * (TP_SOLVER_APRILTAG) is not an OpenCV solver and fails. */
gboolean tp_pnp_cv_solve (TpSolver solver, const double K[9], const double *obj,
    const double *uv, int n, TpPose *out, double *ambiguity, GError **error);

G_END_DECLS
