/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-pnp-cv.cpp — the OpenCV solvePnP bridge behind a C API. */
#include "tp-pnp-cv.h"
#include <tagpose/tp-error.h>

#include <cmath>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

static_assert ((int) TP_CV_SOLVEPNP_ITERATIVE == (int) cv::SOLVEPNP_ITERATIVE, "OpenCV's SOLVEPNP_ITERATIVE");
static_assert ((int) TP_CV_SOLVEPNP_EPNP == (int) cv::SOLVEPNP_EPNP, "OpenCV's SOLVEPNP_EPNP");
static_assert ((int) TP_CV_SOLVEPNP_IPPE == (int) cv::SOLVEPNP_IPPE, "OpenCV's SOLVEPNP_IPPE");
static_assert ((int) TP_CV_SOLVEPNP_IPPE_SQUARE == (int) cv::SOLVEPNP_IPPE_SQUARE,
    "OpenCV's SOLVEPNP_IPPE_SQUARE");
static_assert ((int) TP_CV_SOLVEPNP_SQPNP == (int) cv::SOLVEPNP_SQPNP, "OpenCV's SOLVEPNP_SQPNP");

/* The OpenCV method of @solver from the solver table. */
static bool
cv_flag (TpSolver solver, int *flag)
{
  const TpSolverInfo *info = tp_solver_info (solver);

  if (info == NULL || info->opencv_flag < 0)
    return false;
  *flag = info->opencv_flag;
  return true;
}

gboolean
tp_pnp_cv_solve (TpSolver solver, const double K[9], const double *obj,
    const double *uv, int n, TpPose *out, double *ambiguity, GError **error)
{
  int flag;

  if (!cv_flag (solver, &flag)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "solver: '%s' is not an OpenCV solver", tp_solver_name (solver));
    return FALSE;
  }
  if (n < 3) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "solver %s: %d points are too few", tp_solver_name (solver), n);
    return FALSE;
  }

  try {
    /* Headers over the caller's arrays: OpenCV only reads them. */
    cv::Mat obj_m (n, 3, CV_64F, const_cast<double *> (obj));
    cv::Mat uv_m (n, 2, CV_64F, const_cast<double *> (uv));
    cv::Mat K_m (3, 3, CV_64F, const_cast<double *> (K));
    std::vector<cv::Mat> rvecs, tvecs;
    cv::Mat errs;

    int n_sol = cv::solvePnPGeneric (obj_m, uv_m, K_m, cv::noArray (), rvecs, tvecs, false,
        (cv::SolvePnPMethod) flag, cv::noArray (), cv::noArray (), errs);
    if (n_sol < 1) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "solver %s: no solution for %d points", tp_solver_name (solver), n);
      return FALSE;
    }

    errs.convertTo (errs, CV_64F);
    int best = 0;
    for (int i = 1; i < n_sol; i++)
      if (errs.at<double> (i) < errs.at<double> (best))
        best = i;
    if (ambiguity) {
      *ambiguity = 0.0;
      if (n_sol >= 2) {
        int second = best == 0 ? 1 : 0;
        double e_best = errs.at<double> (best), e_second = errs.at<double> (second);
        /* Two exact solutions are fully ambiguous. */
        *ambiguity = e_second > 0 ? e_best / e_second : 1.0;
      }
    }

    cv::Mat R;
    cv::Rodrigues (rvecs[best], R);
    R.convertTo (R, CV_64F);
    cv::Mat t;
    tvecs[best].convertTo (t, CV_64F);
    for (int i = 0; i < 9; i++)
      out->R[i] = R.at<double> (i / 3, i % 3);
    for (int i = 0; i < 3; i++)
      out->t[i] = t.at<double> (i);
  } catch (const cv::Exception &e) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_FAILED, "solver %s: OpenCV: %s",
        tp_solver_name (solver), e.what ());
    return FALSE;
  }

  /* A non-finite pose is returned as it is: tp_pnp_check_pose judges every solver's result
   * (finite, in front, RMS), and counts it as such. */
  return TRUE;
}
