/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-pnp.h — Perspective-n-Point solvers, per tag or joint over the array.
 *
 * Corners come in OpenCV pixel convention and are undistorted first (tp_camera_undistort_points),
 * so every solver sees an ideal pinhole camera. Lengths are in LUT units.
 */
#pragma once

#include <tagpose/tp-export.h>
#include <glib.h>
#include <tagpose/tp-pose.h>
#include <tagpose/tp-camera.h>
#include <tagpose/tp-lut.h>
#include <tagpose/tp-detect.h>

G_BEGIN_DECLS

/* Solver names as used by the `solver` property: "apriltag", "sqpnp", "epnp", "ippe",
 * "ippe-square", "iterative". The values are stable; what each one is and supports comes from
 * one table in tp-pnp.c (tp_solver_info(), docs/SOLVERS.md "Adding a solver"). */
typedef enum {
  TP_SOLVER_APRILTAG = 0,  /* libapriltag estimate_tag_pose (homography + orthogonal iteration);
                              joint mode: our own N-point orthogonal iteration (Lu et al. 2000) */
  TP_SOLVER_SQPNP,         /* OpenCV SOLVEPNP_SQPNP */
  TP_SOLVER_EPNP,          /* OpenCV SOLVEPNP_EPNP (unreliable on coplanar points, docs/SOLVERS.md) */
  TP_SOLVER_IPPE,          /* OpenCV SOLVEPNP_IPPE, both solutions, best kept */
  TP_SOLVER_IPPE_SQUARE,   /* OpenCV SOLVEPNP_IPPE_SQUARE per tag; IPPE over all points in joint mode */
  TP_SOLVER_ITERATIVE,     /* OpenCV SOLVEPNP_ITERATIVE (Levenberg–Marquardt) */
  TP_SOLVER_COUNT
} TpSolver;

typedef enum {
  TP_PNP_PER_TAG = 0,      /* one solve per tag, each mapped to an array pose through the LUT */
  TP_PNP_JOINT,            /* one solve over all corners of all tags in the LUT */
} TpPnpMode;

/* One row of the solver table: what a solver is and what it supports. Static, owned by the
 * library; fields may be added at the end, so only ever use it through tp_solver_info(). */
typedef struct {
  TpSolver solver;          /* its value (the row's index) */
  const char *name;         /* "sqpnp": tp_solver_name(), the pnp element's enum nick */
  const char *description;  /* one line, the pnp element's enum value name */
  int opencv_flag;          /* the cv::SolvePnPMethod value it runs (per tag and in
                               tp_pnp_solve_points), or -1: its own implementation
                               (libapriltag's per tag, tagpose's joint) */
  TpSolver joint_solver;    /* the solver joint mode runs: itself, or another (ippe-square: ippe) */
  gboolean per_tag;         /* usable per tag (TP_PNP_PER_TAG) */
  gboolean joint;           /* usable over all corners (TP_PNP_JOINT) */
  int min_points;           /* fewest points its method accepts (one tag gives 4) */
  gboolean planar_only;     /* needs coplanar object points */
  gboolean square_only;     /* needs the 4 corners of one square, in tag order */
  gboolean two_solutions;   /* may return two solutions: per tag, `ambiguity` is then set */
} TpSolverInfo;

/* Number of solvers, TP_SOLVER_COUNT: the values 0 .. count - 1 are all valid. */
TP_API int tp_solver_count (void);
/* The table row of @s (static), or NULL if @s is not a solver. */
TP_API const TpSolverInfo *tp_solver_info (TpSolver s);
/* Static name of @s ("apriltag", ...); "(invalid)" if @s is not a solver. */
TP_API const char *tp_solver_name (TpSolver s);
/* Parses a solver name; FALSE if unknown. */
TP_API gboolean tp_solver_from_name (const char *name, TpSolver *out);

/* Result of one per-tag solve. Plain value type. */
typedef struct {
  int tag_id;               /* tag id */
  TpPose tag_in_camera;     /* pose of the tag frame in the camera */
  TpPose array_in_camera;   /* the array pose this tag implies: tag_in_camera ∘ tag_in_array⁻¹ */
  double rms_px;            /* reprojection RMS of the 4 corners, px (distorted image) */
  double ambiguity;         /* err(best)/err(second) for two-solution solvers, else 0 */
  double center_px[2];      /* detected tag centre, px (for eq. 11 weighting) */
  double weight;            /* the LUT weight of the tag */
} TpTagPose;

/* Solves one tag. @corners are OpenCV pixels in libapriltag order. */
TP_API gboolean tp_pnp_solve_tag (TpSolver solver, const TpCamera *cam, const TpLutTag *tag,
    const double corners[4][2], TpTagPose *out, GError **error);

/* Settings of the joint solve's outlier handling. When a tag's corner RMS exceeds reject_px,
 * all tags are judged at a reference pose that one bad tag cannot drag (the leave-one-tag-out
 * solve that fits the others best, with >= 3 tags): those whose RMS there exceeds
 * max(reject_px, reject_factor·median) are rejected and the pose solved again. */
typedef struct {
  double reject_px;       /* px, >= 0 */
  double reject_factor;   /* >= 1, so that the better half of the tags is always kept */
  int max_rounds;         /* rejection rounds, >= 1 */
} TpJointParams;

/* Defaults: reject_px 1.0, reject_factor 5, max_rounds 3. */
TP_API void tp_joint_params_init (TpJointParams *p);

/* Result of a joint solve. Plain value type. */
typedef struct {
  TpPose array_in_camera;  /* pose of the array in the camera */
  double rms_px;           /* reprojection RMS over the used corners, px */
  int n_used;              /* tags in the final solve */
  int n_rejected;          /* tags rejected by residual */
} TpJointPose;

/* Solves one pose from all detections whose id is in @lut. @used (length @n, caller-owned, may
 * be NULL) receives TRUE for tags kept in the final solve. Fails (with error) when no detection
 * is a known tag, when a known tag's corners are degenerate, or when the solver fails. */
TP_API gboolean tp_pnp_solve_joint (TpSolver solver, const TpCamera *cam, const TpLut *lut,
    const TpJointParams *params, const TpDetection *dets, int n, TpJointPose *out,
    gboolean *used, GError **error);

/* Pose of an object from @n of its points @obj (n×3, object frame, LUT units) seen at @uv (n×2,
 * px in the distorted image, OpenCV convention): distortion removed with @cam, then one of
 * OpenCV's solvers (not TP_SOLVER_APRILTAG, which is for tags). @out receives object -> camera.
 * For calibration and registration code that has points rather than detections. */
TP_API gboolean tp_pnp_solve_points (TpSolver solver, const TpCamera *cam, const double *obj,
    const double *uv, int n, TpPose *out, GError **error);

/* Reprojection RMS (px, distorted image) of @n object points @obj (n×3, array frame) seen at
 * @pose against @uv (n×2). */
TP_API double tp_reprojection_rms (const TpCamera *cam, const TpPose *pose,
    const double *obj, const double *uv, int n);

G_END_DECLS
