/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-pnp.c — PnP per tag and over the whole array; libapriltag's solver and our own
 * N-point orthogonal iteration. The OpenCV solvers live in tp-pnp-cv.cpp. */
#include <tagpose/tp-pnp.h>
#include "tp-pnp-cv.h"
#include "tp-maths.h"
#include <tagpose/tp-error.h>

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <apriltag/apriltag.h>
#include <apriltag/apriltag_pose.h>

/* Orthogonal iteration hands over to Newton once an update moves no element of R by more
 * than TP_OI_SWITCH (or after TP_OI_MAX_ITER updates); Newton stops when its step is below
 * TP_NEWTON_TOL rad or no longer lowers the error. */
#define TP_OI_SWITCH 1e-3
#define TP_OI_MAX_ITER 10000
#define TP_NEWTON_TOL 1e-12
#define TP_NEWTON_MAX_ITER 50
/* Object points whose thickness off their best-fit plane is below this fraction of their
 * extent are seeded by a homography; thicker sets by the per-tag median pose. */
#define TP_PLANAR_FLATNESS 1e-2

/* ---- the solver table ---------------------------------------------------------------------
 *
 * One row per TpSolver: what tp_solver_info() reports, and how each mode runs it. A row with
 * no function of its own runs OpenCV's method info.opencv_flag through the bridge
 * (tp_pnp_cv_solve). Joint mode runs the row info.joint_solver names. Adding a solver: a
 * TpSolver value before TP_SOLVER_COUNT, one row here and, for an own implementation, its
 * function (docs/SOLVERS.md). The element's `solver` enum is built from this table. */

typedef struct JointTag JointTag;

/* Per tag: tag_in_camera from the undistorted corners @uv (ideal pinhole px) of @tag. */
typedef gboolean (*SolveTagFunc) (const TpCamera *cam, const TpLutTag *tag,
    const double uv[4][2], TpPose *tag_in_camera, double *ambiguity, GError **error);
/* Joint: array_in_camera from @n corners @obj (array frame) seen at @uv (undistorted px) of
 * the active @tags. */
typedef gboolean (*SolveJointFunc) (const TpCamera *cam, const JointTag *tags, int n_tags,
    const double *obj, const double *uv, int n, TpPose *pose, GError **error);

typedef struct {
  TpSolverInfo info;
  SolveTagFunc solve_tag;       /* own per-tag solve; NULL: OpenCV's info.opencv_flag */
  SolveJointFunc solve_joint;   /* own joint solve; NULL: OpenCV's info.opencv_flag */
} SolverRow;

static gboolean solve_tag_libapriltag (const TpCamera *cam, const TpLutTag *tag,
    const double uv[4][2], TpPose *tag_in_camera, double *ambiguity, GError **error);
static gboolean solve_joint_oi (const TpCamera *cam, const JointTag *tags, int n_tags,
    const double *obj, const double *uv, int n, TpPose *pose, GError **error);
static gboolean solve_tag_epnp (const TpCamera *cam, const TpLutTag *tag,
    const double uv[4][2], TpPose *tag_in_camera, double *ambiguity, GError **error);
static gboolean solve_joint_epnp (const TpCamera *cam, const JointTag *tags, int n_tags,
    const double *obj, const double *uv, int n, TpPose *pose, GError **error);

static const SolverRow solver_table[TP_SOLVER_COUNT] = {
  [TP_SOLVER_APRILTAG] = {
    .info = { .solver = TP_SOLVER_APRILTAG, .name = "apriltag",
      .description = "libapriltag homography + orthogonal iteration",
      .opencv_flag = -1, .joint_solver = TP_SOLVER_APRILTAG, .per_tag = TRUE, .joint = TRUE,
      .min_points = 4 },
    .solve_tag = solve_tag_libapriltag,    /* libapriltag's estimate_tag_pose */
    .solve_joint = solve_joint_oi,         /* our N-point orthogonal iteration + Newton */
  },
  [TP_SOLVER_SQPNP] = {
    .info = { .solver = TP_SOLVER_SQPNP, .name = "sqpnp", .description = "OpenCV SQPnP",
      .opencv_flag = TP_CV_SOLVEPNP_SQPNP, .joint_solver = TP_SOLVER_SQPNP, .per_tag = TRUE,
      .joint = TRUE, .min_points = 3, .two_solutions = TRUE },
  },
  [TP_SOLVER_EPNP] = {
    .info = { .solver = TP_SOLVER_EPNP, .name = "epnp",
      .description = "EPnP (its planar form on coplanar points, else OpenCV's)",
      .opencv_flag = TP_CV_SOLVEPNP_EPNP, .joint_solver = TP_SOLVER_EPNP, .per_tag = TRUE,
      .joint = TRUE, .min_points = 4 },
    .solve_tag = solve_tag_epnp,           /* coplanar points: EPnP's planar form (ours) */
    .solve_joint = solve_joint_epnp,       /* else OpenCV's EPnP */
  },
  [TP_SOLVER_IPPE] = {
    .info = { .solver = TP_SOLVER_IPPE, .name = "ippe",
      .description = "OpenCV IPPE, best of both solutions",
      .opencv_flag = TP_CV_SOLVEPNP_IPPE, .joint_solver = TP_SOLVER_IPPE, .per_tag = TRUE,
      .joint = TRUE, .min_points = 4, .planar_only = TRUE, .two_solutions = TRUE },
  },
  [TP_SOLVER_IPPE_SQUARE] = {
    /* IPPE-square needs one square; over the array it is IPPE on all points. */
    .info = { .solver = TP_SOLVER_IPPE_SQUARE, .name = "ippe-square",
      .description = "OpenCV IPPE for squares (IPPE in joint mode)",
      .opencv_flag = TP_CV_SOLVEPNP_IPPE_SQUARE, .joint_solver = TP_SOLVER_IPPE,
      .per_tag = TRUE, .joint = TRUE, .min_points = 4, .planar_only = TRUE,
      .square_only = TRUE, .two_solutions = TRUE },
  },
  [TP_SOLVER_ITERATIVE] = {
    .info = { .solver = TP_SOLVER_ITERATIVE, .name = "iterative",
      .description = "OpenCV Levenberg-Marquardt",
      .opencv_flag = TP_CV_SOLVEPNP_ITERATIVE, .joint_solver = TP_SOLVER_ITERATIVE,
      .per_tag = TRUE, .joint = TRUE, .min_points = 4 },
  },
};

int
tp_solver_count (void)
{
  return TP_SOLVER_COUNT;
}

const TpSolverInfo *
tp_solver_info (TpSolver s)
{
  if ((int) s < 0 || s >= TP_SOLVER_COUNT)
    return NULL;
  return &solver_table[s].info;
}

const char *
tp_solver_name (TpSolver s)
{
  const TpSolverInfo *info = tp_solver_info (s);
  return info != NULL ? info->name : "(invalid)";
}

gboolean
tp_solver_from_name (const char *name, TpSolver *out)
{
  if (name == NULL)
    return FALSE;
  for (int i = 0; i < TP_SOLVER_COUNT; i++)
    if (strcmp (solver_table[i].info.name, name) == 0) {
      *out = (TpSolver) i;
      return TRUE;
    }
  return FALSE;
}

void
tp_joint_params_init (TpJointParams *p)
{
  p->reject_px = 1.0;
  p->reject_factor = 5.0;
  p->max_rounds = 3;
  p->max_rms_px = TP_PNP_DEFAULT_MAX_RMS_PX;
}

/* ---- the validity check every solver's result passes ------------------------------------- */

static const char *const verdict_names[TP_POSE_VERDICT_COUNT] = {
  [TP_POSE_VALID] = "valid",
  [TP_POSE_NO_SOLUTION] = "no-solution",
  [TP_POSE_NOT_FINITE] = "not-finite",
  [TP_POSE_BEHIND_CAMERA] = "behind-camera",
  [TP_POSE_RMS_TOO_LARGE] = "rms",
};

const char *
tp_pose_verdict_name (TpPoseVerdict v)
{
  if ((int) v < 0 || v >= TP_POSE_VERDICT_COUNT)
    return "(invalid)";
  return verdict_names[v];
}

TpPoseVerdict
tp_pnp_check_pose (const TpCamera *cam, const TpPose *pose, const double *obj,
    const double *uv, int n, double max_rms_px, double *rms_px)
{
  double c[3] = { 0, 0, 0 }, extent = 0.0, rms;

  g_return_val_if_fail (cam != NULL && pose != NULL && obj != NULL && uv != NULL && n > 0,
      TP_POSE_NO_SOLUTION);
  if (rms_px != NULL)
    *rms_px = INFINITY;
  if (!tp_maths_pose_is_finite (pose))
    return TP_POSE_NOT_FINITE;

  /* "In front" relative to the points' own size, so that it holds in any LUT unit. */
  for (int i = 0; i < n; i++)
    for (int k = 0; k < 3; k++)
      c[k] += obj[3 * i + k] / n;
  for (int i = 0; i < n; i++) {
    double d[3] = { obj[3 * i] - c[0], obj[3 * i + 1] - c[1], obj[3 * i + 2] - c[2] };
    extent = MAX (extent, sqrt (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]));
  }
  for (int i = 0; i < n; i++) {
    const double *p = obj + 3 * i;
    double z = pose->R[6] * p[0] + pose->R[7] * p[1] + pose->R[8] * p[2] + pose->t[2];
    if (!(z > TP_PNP_MIN_DEPTH_RATIO * extent))
      return TP_POSE_BEHIND_CAMERA;
  }

  /* The RMS of this pose, whatever the solver minimised on its way there. */
  rms = tp_reprojection_rms (cam, pose, obj, uv, n);
  if (rms_px != NULL)
    *rms_px = rms;
  if (!isfinite (rms) || !(rms <= max_rms_px))
    return TP_POSE_RMS_TOO_LARGE;
  return TP_POSE_VALID;
}

/* Sets @error for a pose @pose of @n points refused with @verdict (its RMS @rms_px, the bound
 * @max_rms_px), prefixed by @what ("tag 3", "joint solve of 6 tags"). */
static void
set_verdict_error (GError **error, const char *what, TpSolver solver, TpPoseVerdict verdict,
    const TpPose *pose, double rms_px, double max_rms_px)
{
  switch (verdict) {
    case TP_POSE_NOT_FINITE:
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "%s: solver %s: invalid pose (not-finite): t = (%g, %g, %g)", what,
          tp_solver_name (solver), pose->t[0], pose->t[1], pose->t[2]);
      break;
    case TP_POSE_BEHIND_CAMERA:
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "%s: solver %s: invalid pose (behind-camera): object points at or behind the camera, "
          "t = (%g, %g, %g)", what, tp_solver_name (solver), pose->t[0], pose->t[1],
          pose->t[2]);
      break;
    default:
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "%s: solver %s: invalid pose (rms): reprojection RMS %g px exceeds %g px, "
          "t = (%g, %g, %g)", what, tp_solver_name (solver), rms_px, max_rms_px, pose->t[0],
          pose->t[1], pose->t[2]);
      break;
  }
}

double
tp_reprojection_rms (const TpCamera *cam, const TpPose *pose,
    const double *obj, const double *uv, int n)
{
  double sum = 0.0;

  if (n <= 0)
    return 0.0;
  for (int i = 0; i < n; i++) {
    double p[2];
    tp_camera_project (cam, pose, obj + 3 * i, 1, p);
    if (!isfinite (p[0]) || !isfinite (p[1]))
      return INFINITY;
    sum += (p[0] - uv[2 * i]) * (p[0] - uv[2 * i]) + (p[1] - uv[2 * i + 1]) * (p[1] - uv[2 * i + 1]);
  }
  return sqrt (sum / n);
}

static double
norm3 (const double a[3])
{
  return sqrt (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
}

/* ---- geometry helpers -------------------------------------------------------------------- */

/* Pixel -> normalised ray (x, y); skew is ignored, as in the camera model and OpenCV. */
static void
pixel_to_ray (const double K[9], const double uv[2], double ray[2])
{
  ray[0] = (uv[0] - K[2]) / K[0];
  ray[1] = (uv[1] - K[5]) / K[4];
}

/* ---- libapriltag per tag ----------------------------------------------------------------- */

/* libapriltag's estimate_tag_pose (homography init, orthogonal iteration, Schweighofer–Pinz
 * second minimum, best kept) on one tag. Its frame is ours: x right, y down, z into the tag,
 * corners as tp_tag_corner_local. */
static gboolean
solve_tag_apriltag (const double K[9], double size, const double uv[4][2], TpPose *out,
    GError **error)
{
  apriltag_detection_t det;
  double H[9];

  memset (&det, 0, sizeof det);
  /* Its pixel origin does not matter as long as cx, cy use the same one: OpenCV's here. */
  memcpy (det.p, uv, sizeof det.p);
  if (!tp_maths_quad_homography (det.p, H)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "solver apriltag: the corners do not define a homography");
    return FALSE;
  }
  tp_maths_quad_center (det.p, det.c);
  /* libapriltag's estimate_tag_pose aborts (an assertion in matd_multiply, a NULL from one of
   * its solves) on a tag that subtends less than ~1.4e-4 rad (measured at f = 100, 1000,
   * 13742, 100000 px: a 1.75 px tag at the paper's focal length): refuse below 5e-4 rad, 6.9 px
   * there, smaller than any tag libapriltag decodes. */
  {
    double extent = 0.0;
    for (int i = 0; i < 2; i++)
      extent = MAX (extent, hypot ((uv[i + 2][0] - uv[i][0]) / K[0],
          (uv[i + 2][1] - uv[i][1]) / K[4]));
    if (!(extent >= TP_PNP_APRILTAG_MIN_EXTENT_RAD)) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "solver apriltag: the tag subtends %.3g rad, less than the %.3g rad libapriltag's "
          "pose solver survives", extent, TP_PNP_APRILTAG_MIN_EXTENT_RAD);
      return FALSE;
    }
  }

  matd_t *Hm = malloc (sizeof (matd_t) + 9 * sizeof (double));
  Hm->nrows = 3;
  Hm->ncols = 3;
  memcpy (Hm->data, H, sizeof H);
  det.H = Hm;

  apriltag_detection_info_t info = {
    .det = &det, .tagsize = size, .fx = K[0], .fy = K[4], .cx = K[2], .cy = K[5],
  };
  apriltag_pose_t pose;
  estimate_tag_pose (&info, &pose);
  memcpy (out->R, pose.R->data, sizeof out->R);
  memcpy (out->t, pose.t->data, sizeof out->t);
  free (pose.R);
  free (pose.t);
  free (Hm);

  if (!tp_maths_pose_is_finite (out)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE, "solver apriltag: no finite pose");
    return FALSE;
  }
  return TRUE;
}

/* The table's per-tag function of TP_SOLVER_APRILTAG. */
static gboolean
solve_tag_libapriltag (const TpCamera *cam, const TpLutTag *tag, const double uv[4][2],
    TpPose *tag_in_camera, double *ambiguity, GError **error)
{
  *ambiguity = 0.0;
  return solve_tag_apriltag (cam->K, tag->size, uv, tag_in_camera, error);
}

/* ---- N-point orthogonal iteration (Lu, Hager, Mjolsness 2000) ------------------------------ */

/* Object-space collinearity error of n points on their rays: e_i = (I - V_i)(R p_i + t), V_i the
 * projector on ray i. With the optimal translation substituted, t(R) = T·vec(R) (row-major). */
typedef struct {
  const double *obj;   /* n×3, borrowed */
  int n;
  double *V;           /* n 3×3 projectors */
  double *pc;          /* n×3 centred object points */
  double T[27];        /* 3×9 */
} OiProblem;

static gboolean
oi_problem_init (OiProblem *pb, const double *obj, const double *rays, int n)
{
  double M1[9], W[27] = { 0 }, pmean[3] = { 0 };

  pb->obj = obj;
  pb->n = n;
  pb->V = g_new (double, 9 * n);
  pb->pc = g_new (double, 3 * n);
  for (int j = 0; j < 9; j++)
    M1[j] = j / 3 == j % 3 ? 1.0 : 0.0;
  for (int i = 0; i < n; i++) {
    const double v[3] = { rays[2 * i], rays[2 * i + 1], 1.0 }, *p = obj + 3 * i;
    double vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2], *Vi = pb->V + 9 * i;
    for (int j = 0; j < 9; j++) {
      Vi[j] = v[j / 3] * v[j % 3] / vv;
      M1[j] -= Vi[j] / n;
    }
    /* W = mean((V_i - I)·P_i), P_i·vec(R) = R·p_i. */
    for (int a = 0; a < 3; a++)
      for (int j = 0; j < 3; j++)
        for (int k = 0; k < 3; k++)
          W[9 * a + 3 * j + k] += (Vi[3 * a + j] - (a == j)) * p[k] / n;
    for (int j = 0; j < 3; j++)
      pmean[j] += p[j] / n;
  }
  for (int i = 0; i < n; i++)
    for (int j = 0; j < 3; j++)
      pb->pc[3 * i + j] = obj[3 * i + j] - pmean[j];

  /* T = (I - mean V)^-1 · W, column by column. */
  for (int c = 0; c < 9; c++) {
    double A[9], x[3] = { W[c], W[9 + c], W[18 + c] };
    memcpy (A, M1, sizeof A);
    if (!tp_maths_solve_linear (A, x, 3))
      return FALSE;
    for (int a = 0; a < 3; a++)
      pb->T[9 * a + c] = x[a];
  }
  return TRUE;
}

static void
oi_problem_clear (OiProblem *pb)
{
  g_free (pb->V);
  g_free (pb->pc);
}

static void
oi_translation (const OiProblem *pb, const double R[9], double t[3])
{
  for (int a = 0; a < 3; a++) {
    t[a] = 0.0;
    for (int c = 0; c < 9; c++)
      t[a] += pb->T[9 * a + c] * R[c];
  }
}

/* x - V·x, the component of @x off the ray of projector @V. */
static void
off_ray (const double V[9], const double x[3], double out[3])
{
  for (int a = 0; a < 3; a++)
    out[a] = x[a] - (V[3 * a] * x[0] + V[3 * a + 1] * x[1] + V[3 * a + 2] * x[2]);
}

/* The object-space error sum_i |e_i|^2 at rotation @R (and t(R)). */
static double
oi_error (const OiProblem *pb, const double R[9])
{
  double t[3], E = 0.0;
  oi_translation (pb, R, t);
  for (int i = 0; i < pb->n; i++) {
    double x[3], e[3];
    tp_rot_apply (R, pb->obj + 3 * i, x);
    for (int a = 0; a < 3; a++)
      x[a] += t[a];
    off_ray (pb->V + 9 * i, x, e);
    E += e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
  }
  return E;
}


/* One orthogonal-iteration update of @R: project the points on their rays, then the best
 * rotation onto those projections. Returns the largest change of an element of R. */
static double
oi_step (const OiProblem *pb, double R[9], double *q)
{
  double t[3], qmean[3] = { 0 }, Rn[9], dR = 0.0;
  int n = pb->n;

  oi_translation (pb, R, t);
  for (int i = 0; i < n; i++) {
    const double *Vi = pb->V + 9 * i;
    double x[3];
    tp_rot_apply (R, pb->obj + 3 * i, x);
    for (int a = 0; a < 3; a++)
      x[a] += t[a];
    for (int a = 0; a < 3; a++) {
      q[3 * i + a] = Vi[3 * a] * x[0] + Vi[3 * a + 1] * x[1] + Vi[3 * a + 2] * x[2];
      qmean[a] += q[3 * i + a] / n;
    }
  }
  for (int i = 0; i < n; i++)
    for (int a = 0; a < 3; a++)
      q[3 * i + a] -= qmean[a];
  tp_maths_best_rotation (pb->pc, q, n, Rn);
  for (int j = 0; j < 9; j++)
    dR = MAX (dR, fabs (Rn[j] - R[j]));
  memcpy (R, Rn, sizeof Rn);
  return dR;
}

/* Tries R <- Rot(w)·R; keeps it if it lowers the error @E. */
static gboolean
try_rotation_step (const OiProblem *pb, const double w[3], double R[9], double *E)
{
  double Rw[9], Rn[9], En;

  tp_rot_from_rvec (w, Rw);
  tp_maths_mat3_mul (Rw, R, Rn);
  En = oi_error (pb, Rn);
  if (!(En < *E))
    return FALSE;
  memcpy (R, Rn, sizeof Rn);
  *E = En;
  return TRUE;
}

/* One (damped) Newton step on the object-space error over R <- Rot(w)·R (t = t(R) throughout).
 * With residuals r(w) = e(Rot(w)·R): gradient sum J^T e, Hessian sum (J^T J + e·d²e), where
 * dRot/dw_k = [e_k]× and d²Rot/dw_k dw_l = ([e_k]×[e_l]× + [e_l]×[e_k]×)/2 at w = 0.
 * Returns |w| of the step taken, or 0 when no step lowers the error. */
static double
newton_step (const OiProblem *pb, double R[9], double *E)
{
  static const double gen[3][9] = {   /* [e_k]× */
    { 0, 0, 0, 0, 0, -1, 0, 1, 0 },
    { 0, 0, 1, 0, 0, 0, -1, 0, 0 },
    { 0, -1, 0, 1, 0, 0, 0, 0, 0 },
  };
  double GR[3][9], SR[9][9], dt[3][3], d2t[9][3], t[3];
  double JJ[9] = { 0 }, ES[9] = { 0 }, g[3] = { 0 };

  oi_translation (pb, R, t);
  for (int k = 0; k < 3; k++) {
    tp_maths_mat3_mul (gen[k], R, GR[k]);
    oi_translation (pb, GR[k], dt[k]);   /* dt/dw_k = T·vec([e_k]× R) */
  }
  for (int k = 0; k < 3; k++)
    for (int l = 0; l < 3; l++) {
      double a[9], b[9];
      tp_maths_mat3_mul (gen[k], GR[l], a);
      tp_maths_mat3_mul (gen[l], GR[k], b);
      for (int j = 0; j < 9; j++)
        SR[3 * k + l][j] = 0.5 * (a[j] + b[j]);
      oi_translation (pb, SR[3 * k + l], d2t[3 * k + l]);
    }

  for (int i = 0; i < pb->n; i++) {
    const double *Vi = pb->V + 9 * i, *p = pb->obj + 3 * i;
    double x[3], e[3], J[3][3];
    for (int k = 0; k < 3; k++) {
      double d[3];
      tp_rot_apply (GR[k], p, d);
      for (int a = 0; a < 3; a++)
        d[a] += dt[k][a];
      off_ray (Vi, d, J[k]);
    }
    tp_rot_apply (R, p, x);
    for (int a = 0; a < 3; a++)
      x[a] += t[a];
    off_ray (Vi, x, e);
    for (int k = 0; k < 3; k++) {
      g[k] += J[k][0] * e[0] + J[k][1] * e[1] + J[k][2] * e[2];
      for (int l = 0; l < 3; l++) {
        double s[3];
        JJ[3 * k + l] += J[k][0] * J[l][0] + J[k][1] * J[l][1] + J[k][2] * J[l][2];
        /* e is already off the ray, so e·(I - V)·y = e·y. */
        tp_rot_apply (SR[3 * k + l], p, s);
        ES[3 * k + l] += e[0] * (s[0] + d2t[3 * k + l][0]) + e[1] * (s[1] + d2t[3 * k + l][1])
            + e[2] * (s[2] + d2t[3 * k + l][2]);
      }
    }
  }

  /* Levenberg–Marquardt safeguard: where the Hessian is indefinite (far from the minimum, with
   * large residuals) or the step overshoots, damp it towards gradient descent until it helps. */
  double max_diag = MAX (MAX (JJ[0] + ES[0], JJ[4] + ES[4]), JJ[8] + ES[8]), mu = 0.0;
  for (int attempt = 0; attempt < 12; attempt++) {
    double H[9], w[3] = { -g[0], -g[1], -g[2] };
    for (int j = 0; j < 9; j++)
      H[j] = JJ[j] + ES[j] + (j % 4 == 0 ? mu : 0.0);
    if (tp_maths_solve_linear (H, w, 3) && g[0] * w[0] + g[1] * w[1] + g[2] * w[2] < 0
        && try_rotation_step (pb, w, R, E))
      return norm3 (w);
    mu = mu == 0.0 ? 1e-6 * fabs (max_diag) : 10 * mu;
  }
  return 0.0;
}

/* Minimises the object-space error from the rotation of @pose; @pose receives the result.
 * Orthogonal iteration converges globally but only linearly, and slowly (thousands of updates)
 * when the view is nearly affine as with a long lens; so once its updates are small, Newton
 * steps on the same error finish the job. FALSE if the rays are degenerate. */
static gboolean
orthogonal_iteration (const double *obj, const double *rays, int n, TpPose *pose)
{
  OiProblem pb;
  double *q = g_new (double, 3 * n), E;
  gboolean ok = oi_problem_init (&pb, obj, rays, n);

  for (int iter = 0; ok && iter < TP_OI_MAX_ITER; iter++)
    if (oi_step (&pb, pose->R, q) < TP_OI_SWITCH)
      break;
  if (ok) {
    E = oi_error (&pb, pose->R);
    for (int iter = 0; iter < TP_NEWTON_MAX_ITER; iter++)
      if (newton_step (&pb, pose->R, &E) < TP_NEWTON_TOL)
        break;
    oi_translation (&pb, pose->R, pose->t);
  }
  oi_problem_clear (&pb);
  g_free (q);
  return ok;
}

/* ---- seeds for the joint orthogonal iteration -------------------------------------------- */

/* Best-fit plane of @n points: centroid @c, rows of @B = in-plane axes e1, e2 and normal
 * e1 × e2; returns the thickness / extent ratio (0 for coplanar points). */
static double
plane_fit (const double *obj, int n, double c[3], double B[9])
{
  double C[9] = { 0 }, evals[3], evecs[9];

  c[0] = c[1] = c[2] = 0.0;
  for (int i = 0; i < n; i++)
    for (int j = 0; j < 3; j++)
      c[j] += obj[3 * i + j] / n;
  for (int i = 0; i < n; i++)
    for (int j = 0; j < 3; j++)
      for (int k = 0; k < 3; k++)
        C[3 * j + k] += (obj[3 * i + j] - c[j]) * (obj[3 * i + k] - c[k]);
  tp_maths_sym_eigen (C, 3, evals, evecs);
  for (int j = 0; j < 3; j++) {
    B[j] = evecs[3 * j + 2];
    B[3 + j] = evecs[3 * j + 1];
  }
  tp_maths_cross3 (B, B + 3, B + 6);
  return evals[2] > 0 ? sqrt (MAX (evals[0], 0.0) / evals[2]) : 0.0;
}

/* Pose of coplanar points from the DLT homography (Hartley-normalised) between their plane
 * coordinates and their rays: H ~ [r1 r2 t]. @c and @B come from plane_fit(). */
static gboolean
seed_homography (const double *obj, const double *rays, int n, const double c[3],
    const double B[9], TpPose *out)
{
  double AtA[81] = { 0 }, evals[9], evecs[81];
  double *ab = g_new (double, 2 * n);
  double so = 0.0, sr = 0.0, mx = 0.0, my = 0.0;

  for (int i = 0; i < n; i++) {
    double d[3] = { obj[3 * i] - c[0], obj[3 * i + 1] - c[1], obj[3 * i + 2] - c[2] };
    ab[2 * i] = B[0] * d[0] + B[1] * d[1] + B[2] * d[2];
    ab[2 * i + 1] = B[3] * d[0] + B[4] * d[1] + B[5] * d[2];
    so += ab[2 * i] * ab[2 * i] + ab[2 * i + 1] * ab[2 * i + 1];
    mx += rays[2 * i] / n;
    my += rays[2 * i + 1] / n;
  }
  for (int i = 0; i < n; i++)
    sr += (rays[2 * i] - mx) * (rays[2 * i] - mx) + (rays[2 * i + 1] - my) * (rays[2 * i + 1] - my);
  if (!(so > 0.0) || !(sr > 0.0)) {
    g_free (ab);
    return FALSE;
  }
  /* Scale both sets to an RMS distance of sqrt(2) from their centroids. */
  so = sqrt (2.0 * n / so);
  sr = sqrt (2.0 * n / sr);

  for (int i = 0; i < n; i++) {
    double X = so * ab[2 * i], Y = so * ab[2 * i + 1];
    double x = sr * (rays[2 * i] - mx), y = sr * (rays[2 * i + 1] - my);
    double r0[9] = { 0, 0, 0, -X, -Y, -1, y * X, y * Y, y };
    double r1[9] = { X, Y, 1, 0, 0, 0, -x * X, -x * Y, -x };
    for (int j = 0; j < 9; j++)
      for (int k = 0; k < 9; k++)
        AtA[9 * j + k] += r0[j] * r0[k] + r1[j] * r1[k];
  }
  g_free (ab);
  tp_maths_sym_eigen (AtA, 9, evals, evecs);
  if (!(evals[1] > 1e-12 * evals[8]))
    return FALSE;

  /* H = Tr^-1 · Hn · To with To = diag(so, so, 1), Tr^-1 = [1/sr 0 mx; 0 1/sr my; 0 0 1]. */
  double Hn[9], H[9];
  for (int j = 0; j < 9; j++)
    Hn[j] = evecs[9 * j];
  for (int col = 0; col < 3; col++) {
    double f = col < 2 ? so : 1.0;
    H[col] = f * (Hn[col] / sr + mx * Hn[6 + col]);
    H[3 + col] = f * (Hn[3 + col] / sr + my * Hn[6 + col]);
    H[6 + col] = f * Hn[6 + col];
  }

  double h1[3] = { H[0], H[3], H[6] }, h2[3] = { H[1], H[4], H[7] };
  double lambda = 2.0 / (norm3 (h1) + norm3 (h2));
  if (lambda * H[8] < 0)
    lambda = -lambda;   /* the plane lies in front of the camera */
  double r1[3], r2[3], r3[3], t[3], Rp[9];
  for (int j = 0; j < 3; j++) {
    r1[j] = lambda * h1[j];
    r2[j] = lambda * h2[j];
    t[j] = lambda * H[3 * j + 2];
  }
  tp_maths_cross3 (r1, r2, r3);
  for (int j = 0; j < 3; j++) {
    Rp[3 * j] = r1[j];
    Rp[3 * j + 1] = r2[j];
    Rp[3 * j + 2] = r3[j];
  }
  tp_rot_orthonormalize (Rp);

  /* X_cam = Rp·B·(X - c) + t. */
  for (int j = 0; j < 3; j++)
    for (int k = 0; k < 3; k++)
      out->R[3 * j + k] = Rp[3 * j] * B[k] + Rp[3 * j + 1] * B[3 + k] + Rp[3 * j + 2] * B[6 + k];
  double Rc[3];
  tp_rot_apply (out->R, c, Rc);
  for (int j = 0; j < 3; j++)
    out->t[j] = t[j] - Rc[j];
  return tp_maths_pose_is_finite (out);
}

/* ---- EPnP, planar case -------------------------------------------------------------------- *
 *
 * OpenCV's EPnP always uses 4 control points from the points' principal axes; on coplanar points
 * the fourth coincides with the centroid, its barycentric basis is singular and the pose hangs on
 * rounding (the array head-on came out at z = 3·10^7 mm). Lepetit, Moreno-Noguer & Fua (2009,
 * §3.4) give EPnP's planar form: 3 control points in the plane, M of 2n × 9, the control points'
 * camera coordinates in the span of M's N = 1..3 smallest right singular vectors, the betas from
 * the 3 inter-control distances (N = 1, 2 in closed form, then Gauss–Newton over 3 betas), the
 * pose by a rigid fit; the solution that reprojects best is kept, as OpenCV does. */

/* Camera coordinates @pc (n×3) of the points from those of the control points @X (3×3). */
static void
epnp_points (const double *alpha, int n, const double X[9], double *pc)
{
  for (int i = 0; i < n; i++)
    for (int k = 0; k < 3; k++)
      pc[3 * i + k] = alpha[3 * i] * X[k] + alpha[3 * i + 1] * X[3 + k]
          + alpha[3 * i + 2] * X[6 + k];
}

/* The pose for the control points' camera coordinates @X (turned to put the points in front),
 * and its reprojection error (sum of squares, normalised image units); INFINITY if none. */
static double
epnp_pose (const double *obj, const double *alpha, const double *rays, int n, double X[9],
    double *pc, TpPose *pose)
{
  double zsum = 0.0, err = 0.0;

  epnp_points (alpha, n, X, pc);
  for (int i = 0; i < n; i++)
    zsum += pc[3 * i + 2];
  if (zsum < 0.0) {
    for (int k = 0; k < 9; k++)
      X[k] = -X[k];
    for (int i = 0; i < 3 * n; i++)
      pc[i] = -pc[i];
  }
  tp_maths_rigid_fit (obj, pc, n, pose->R, pose->t);
  if (!tp_maths_pose_is_finite (pose))
    return INFINITY;
  for (int i = 0; i < n; i++) {
    double x[3];
    tp_pose_apply (pose, obj + 3 * i, x);
    if (!(x[2] > 0.0))
      return INFINITY;
    err += (x[0] / x[2] - rays[2 * i]) * (x[0] / x[2] - rays[2 * i])
        + (x[1] / x[2] - rays[2 * i + 1]) * (x[1] / x[2] - rays[2 * i + 1]);
  }
  return err;
}

/* Control-point differences of null vector @k: D[k][pair] = V_k[a] - V_k[b] for the pairs
 * (0, 1), (0, 2), (1, 2). */
static const int epnp_pairs[3][2] = { {0, 1}, {0, 2}, {1, 2} };

static void
epnp_combine (const double V[3][9], const double *beta, int nb, double X[9])
{
  for (int k = 0; k < 9; k++) {
    X[k] = 0.0;
    for (int b = 0; b < nb; b++)
      X[k] += beta[b] * V[b][k];
  }
}

/* Gauss–Newton on the 3 betas: |Σ β_k ΔV_k|² = d² for the 3 control-point pairs. */
static void
epnp_gauss_newton (const double D[3][3][3], const double d2[3], double beta[3])
{
  for (int it = 0; it < 10; it++) {
    double J[9], r[3];
    for (int p = 0; p < 3; p++) {
      double v[3] = { 0, 0, 0 };
      for (int b = 0; b < 3; b++)
        for (int a = 0; a < 3; a++)
          v[a] += beta[b] * D[b][p][a];
      r[p] = -(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] - d2[p]);
      for (int b = 0; b < 3; b++)
        J[3 * p + b] = 2.0 * (v[0] * D[b][p][0] + v[1] * D[b][p][1] + v[2] * D[b][p][2]);
    }
    if (!tp_maths_solve_linear (J, r, 3))
      return;
    for (int b = 0; b < 3; b++)
      beta[b] += r[b];
  }
}

/* EPnP on @n >= 4 coplanar points @obj with rays @rays (normalised image coordinates). */
static gboolean
solve_epnp_planar (const double *obj, const double *rays, int n, TpPose *out, GError **error)
{
  double c[3], B[9], scale = 0.0, MtM[81] = { 0 }, evals[9], evecs[81], V[3][9];
  double ctrl[3][3], D[3][3][3], d2[3], best = INFINITY;
  double *alpha = g_new (double, 3 * n), *pc = g_new (double, 3 * n);

  plane_fit (obj, n, c, B);
  for (int i = 0; i < n; i++) {
    double d[3] = { obj[3 * i] - c[0], obj[3 * i + 1] - c[1], obj[3 * i + 2] - c[2] };
    alpha[3 * i + 1] = B[0] * d[0] + B[1] * d[1] + B[2] * d[2];
    alpha[3 * i + 2] = B[3] * d[0] + B[4] * d[1] + B[5] * d[2];
    scale += (alpha[3 * i + 1] * alpha[3 * i + 1] + alpha[3 * i + 2] * alpha[3 * i + 2]) / n;
  }
  scale = sqrt (scale);
  if (!(scale > 0.0)) {
    g_free (alpha);
    g_free (pc);
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "solver epnp: the %d object points coincide", n);
    return FALSE;
  }
  /* Control points: the centroid and one RMS radius along each in-plane axis. */
  for (int k = 0; k < 3; k++) {
    ctrl[0][k] = c[k];
    ctrl[1][k] = c[k] + scale * B[k];
    ctrl[2][k] = c[k] + scale * B[3 + k];
  }
  for (int i = 0; i < n; i++) {
    alpha[3 * i + 1] /= scale;
    alpha[3 * i + 2] /= scale;
    alpha[3 * i] = 1.0 - alpha[3 * i + 1] - alpha[3 * i + 2];
    for (int row = 0; row < 2; row++) {
      double m[9] = { 0 };
      for (int j = 0; j < 3; j++) {
        m[3 * j + row] = alpha[3 * i + j];
        m[3 * j + 2] = -alpha[3 * i + j] * rays[2 * i + row];
      }
      for (int a = 0; a < 9; a++)
        for (int b = 0; b < 9; b++)
          MtM[9 * a + b] += m[a] * m[b];
    }
  }
  tp_maths_sym_eigen (MtM, 9, evals, evecs);
  for (int b = 0; b < 3; b++)
    for (int k = 0; k < 9; k++)
      V[b][k] = evecs[9 * k + b];
  for (int p = 0; p < 3; p++) {
    const int a = epnp_pairs[p][0], b = epnp_pairs[p][1];
    d2[p] = 0.0;
    for (int k = 0; k < 3; k++) {
      d2[p] += (ctrl[a][k] - ctrl[b][k]) * (ctrl[a][k] - ctrl[b][k]);
      for (int v = 0; v < 3; v++)
        D[v][p][k] = V[v][3 * a + k] - V[v][3 * b + k];
    }
  }

  /* Candidate betas: N = 1 and N = 2 in closed form, each refined over 3 betas. */
  double cand[4][3] = { { 0 } };
  {
    double num = 0.0, den = 0.0;
    for (int p = 0; p < 3; p++) {
      double l = sqrt (D[0][p][0] * D[0][p][0] + D[0][p][1] * D[0][p][1] + D[0][p][2] * D[0][p][2]);
      num += l * sqrt (d2[p]);
      den += l * l;
    }
    cand[0][0] = den > 0.0 ? num / den : 0.0;
  }
  {
    /* |β1 Δ1 + β2 Δ2|² = d² is linear in (β1², β1β2, β2²). */
    double A[9], rhs[3];
    for (int p = 0; p < 3; p++) {
      const double *u = D[0][p], *w = D[1][p];
      A[3 * p] = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
      A[3 * p + 1] = 2.0 * (u[0] * w[0] + u[1] * w[1] + u[2] * w[2]);
      A[3 * p + 2] = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
      rhs[p] = d2[p];
    }
    if (tp_maths_solve_linear (A, rhs, 3)) {
      double b1 = sqrt (fabs (rhs[0])), b2 = sqrt (fabs (rhs[2]));
      cand[1][0] = b1;
      cand[1][1] = rhs[1] * b1 >= 0.0 ? b2 : -b2;
    }
  }
  for (int k = 0; k < 2; k++) {
    memcpy (cand[2 + k], cand[k], sizeof cand[k]);
    epnp_gauss_newton (D, d2, cand[2 + k]);
  }
  for (int k = 0; k < 4; k++) {
    double X[9], err;
    TpPose pose;
    epnp_combine (V, cand[k], 3, X);
    err = epnp_pose (obj, alpha, rays, n, X, pc, &pose);
    if (err < best) {
      best = err;
      *out = pose;
    }
  }
  g_free (alpha);
  g_free (pc);
  if (!isfinite (best)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "solver epnp: no planar solution for %d points", n);
    return FALSE;
  }
  return TRUE;
}

/* EPnP: its planar form on coplanar points (any plane), else OpenCV's. @uv ideal pinhole px. */
static gboolean
solve_epnp (const double K[9], const double *obj, const double *uv, int n, TpPose *out,
    GError **error)
{
  double c[3], B[9];
  double *rays;
  gboolean ok;

  if (n < 4 || plane_fit (obj, n, c, B) >= TP_PLANAR_FLATNESS)
    return tp_pnp_cv_solve (TP_SOLVER_EPNP, K, obj, uv, n, out, NULL, error);
  rays = g_new (double, 2 * n);
  for (int i = 0; i < n; i++)
    pixel_to_ray (K, uv + 2 * i, rays + 2 * i);
  ok = solve_epnp_planar (obj, rays, n, out, error);
  g_free (rays);
  return ok;
}

static gboolean
solve_tag_epnp (const TpCamera *cam, const TpLutTag *tag, const double uv[4][2],
    TpPose *tag_in_camera, double *ambiguity, GError **error)
{
  double obj[4][3];

  for (int i = 0; i < 4; i++)
    tp_tag_corner_local (tag->size, i, obj[i]);
  return solve_epnp (cam->K, obj[0], uv[0], 4, tag_in_camera, error);
}

static gboolean
solve_joint_epnp (const TpCamera *cam, const JointTag *tags, int n_tags, const double *obj,
    const double *uv, int n, TpPose *pose, GError **error)
{
  return solve_epnp (cam->K, obj, uv, n, pose, error);
}

/* ---- per tag ----------------------------------------------------------------------------- */

static gboolean
check_solver (TpSolver solver, GError **error)
{
  if ((int) solver < 0 || solver >= TP_SOLVER_COUNT) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "solver: %d is not a solver", solver);
    return FALSE;
  }
  return TRUE;
}

/* Undistorts the 4 corners of tag @id into @uv and checks they form a convex quadrilateral. */
static gboolean
undistort_quad (const TpCamera *cam, int id, const double corners[4][2], double uv[4][2],
    GError **error)
{
  tp_camera_undistort_points (cam, corners[0], 4, uv[0]);
  if (!tp_maths_quad_is_convex ((const double (*)[2]) uv, NULL)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "tag %d: the corners are not a convex quadrilateral", id);
    return FALSE;
  }
  return TRUE;
}

/* tag_in_camera of one tag from its undistorted corners @uv. */
static gboolean
solve_tag_pose (TpSolver solver, const TpCamera *cam, const TpLutTag *tag,
    const double uv[4][2], TpPose *tag_in_camera, double *ambiguity, GError **error)
{
  double obj[4][3];

  const SolverRow *row = &solver_table[solver];

  *ambiguity = 0.0;
  if (row->solve_tag != NULL)
    return row->solve_tag (cam, tag, uv, tag_in_camera, ambiguity, error);
  for (int i = 0; i < 4; i++)
    tp_tag_corner_local (tag->size, i, obj[i]);
  return tp_pnp_cv_solve (solver, cam->K, obj[0], uv[0], 4, tag_in_camera, ambiguity, error);
}

static void
array_from_tag (const TpLutTag *tag, const TpPose *tag_in_camera, TpPose *array_in_camera)
{
  TpPose array_in_tag;
  tp_pose_invert (&tag->tag_in_array, &array_in_tag);
  tp_pose_compose (tag_in_camera, &array_in_tag, array_in_camera);
}

gboolean
tp_pnp_solve_tag (TpSolver solver, const TpCamera *cam, const TpLutTag *tag,
    const double corners[4][2], TpTagPose *out, GError **error)
{
  return tp_pnp_solve_tag_full (solver, cam, tag, corners, TP_PNP_DEFAULT_MAX_RMS_PX, out,
      error);
}

gboolean
tp_pnp_solve_tag_full (TpSolver solver, const TpCamera *cam, const TpLutTag *tag,
    const double corners[4][2], double max_rms_px, TpTagPose *out, GError **error)
{
  double uv[4][2], obj[4][3];
  TpTagPose res;
  char *what;

  g_return_val_if_fail (cam != NULL && tag != NULL && corners != NULL && out != NULL, FALSE);

  out->verdict = TP_POSE_NO_SOLUTION;
  if (!(max_rms_px > 0.0)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "max-rms-px: %g is not a positive bound", max_rms_px);
    return FALSE;
  }
  if (!check_solver (solver, error) || !undistort_quad (cam, tag->id, corners, uv, error))
    return FALSE;
  if (!solve_tag_pose (solver, cam, tag, uv, &res.tag_in_camera, &res.ambiguity, error)) {
    g_prefix_error (error, "tag %d: ", tag->id);
    return FALSE;
  }
  for (int i = 0; i < 4; i++)
    tp_tag_corner_local (tag->size, i, obj[i]);
  res.verdict = tp_pnp_check_pose (cam, &res.tag_in_camera, obj[0], corners[0], 4, max_rms_px,
      &res.rms_px);
  if (res.verdict != TP_POSE_VALID) {
    what = g_strdup_printf ("tag %d", tag->id);
    set_verdict_error (error, what, solver, res.verdict, &res.tag_in_camera, res.rms_px,
        max_rms_px);
    g_free (what);
    out->verdict = res.verdict;
    return FALSE;
  }
  array_from_tag (tag, &res.tag_in_camera, &res.array_in_camera);
  res.tag_id = tag->id;
  tp_maths_quad_center (corners, res.center_px);   /* written even if they do not cross */
  res.weight = tag->weight;
  res.has_cov = FALSE;
  for (int i = 0; i < TP_COV_SIZE; i++)
    res.cov[i] = NAN;
  memset (res.cov_shared, 0, sizeof res.cov_shared);
  *out = res;
  return TRUE;
}

gboolean
tp_pnp_tag_covariance (const TpCamera *cam, const TpLutTag *tag, const TpDetection *det,
    double sigma_px, TpTagPose *pose)
{
  g_return_val_if_fail (cam != NULL && tag != NULL && det != NULL && pose != NULL, FALSE);
  pose->has_cov = tp_detections_pose_covariance (cam, &pose->array_in_camera, &tag->corners[0][0],
      &det, 1, sigma_px, pose->cov, pose->cov_shared);
  if (!pose->has_cov)
    memset (pose->cov_shared, 0, sizeof pose->cov_shared);
  return pose->has_cov;
}

double
tp_pnp_pooled_sigma (const TpTagPose *poses, int n)
{
  double ssr = 0.0;

  if (n <= 0 || poses == NULL)
    return NAN;
  for (int i = 0; i < n; i++)
    ssr += 4.0 * poses[i].rms_px * poses[i].rms_px;
  return sqrt (ssr / (2.0 * n));
}

/* ---- joint ------------------------------------------------------------------------------- */

/* A detection matched to its LUT tag during a joint solve. */
struct JointTag {
  const TpDetection *det;   /* borrowed */
  const TpLutTag *tag;      /* borrowed */
  double uv[4][2];          /* undistorted corners, px */
  double rms;               /* corner RMS at the current pose, px (distorted image) */
  gboolean active;          /* still in the solve */
};

/* For object points far from a plane: the array pose of the tag whose per-tag (libapriltag)
 * array pose is nearest the component-wise median translation. */
static gboolean
seed_tag_median (const TpCamera *cam, const JointTag *tags, int n_tags, TpPose *out,
    GError **error)
{
  TpPose *poses = g_new (TpPose, n_tags);
  double *coord = g_new (double, n_tags), med[3];
  int n = 0, best = -1;
  double best_d = INFINITY;

  for (int i = 0; i < n_tags; i++) {
    TpPose tag_in_camera;
    if (!tags[i].active
        || !solve_tag_apriltag (cam->K, tags[i].tag->size, tags[i].uv, &tag_in_camera, NULL))
      continue;
    array_from_tag (tags[i].tag, &tag_in_camera, &poses[n++]);
  }
  for (int j = 0; j < 3 && n > 0; j++) {
    for (int i = 0; i < n; i++)
      coord[i] = poses[i].t[j];
    med[j] = tp_maths_median (coord, n);
  }
  for (int i = 0; i < n; i++) {
    double d[3] = { poses[i].t[0] - med[0], poses[i].t[1] - med[1], poses[i].t[2] - med[2] };
    if (norm3 (d) < best_d) {
      best_d = norm3 (d);
      best = i;
    }
  }
  if (best >= 0)
    *out = poses[best];
  else
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "solver apriltag: no tag gives a seed pose for the joint solve");
  g_free (poses);
  g_free (coord);
  return best >= 0;
}

/* Joint orthogonal iteration over the active tags, seeded by a homography when the points
 * are (nearly) coplanar, else by the per-tag median. */
static gboolean
solve_joint_oi (const TpCamera *cam, const JointTag *tags, int n_tags, const double *obj,
    const double *uv, int n, TpPose *pose, GError **error)
{
  double *rays = g_new (double, 2 * n), c[3], B[9];
  gboolean ok;

  for (int i = 0; i < n; i++)
    pixel_to_ray (cam->K, uv + 2 * i, rays + 2 * i);
  if (plane_fit (obj, n, c, B) < TP_PLANAR_FLATNESS) {
    ok = seed_homography (obj, rays, n, c, B, pose);
    if (!ok)
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "solver apriltag: the corners do not define a homography");
  } else {
    ok = seed_tag_median (cam, tags, n_tags, pose, error);
  }
  if (ok && (!orthogonal_iteration (obj, rays, n, pose) || !tp_maths_pose_is_finite (pose))) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "solver apriltag: orthogonal iteration failed on %d points", n);
    ok = FALSE;
  }
  g_free (rays);
  return ok;
}

/* Solves the pose over all active tags. */
static gboolean
solve_active (TpSolver solver, const TpCamera *cam, const JointTag *tags, int n_tags,
    TpPose *pose, GError **error)
{
  double *obj = g_new (double, 12 * n_tags), *uv = g_new (double, 8 * n_tags);
  int n = 0;
  gboolean ok;

  for (int i = 0; i < n_tags; i++) {
    if (!tags[i].active)
      continue;
    memcpy (obj + 3 * n, tags[i].tag->corners, sizeof tags[i].tag->corners);
    memcpy (uv + 2 * n, tags[i].uv, sizeof tags[i].uv);
    n += 4;
  }
  /* The row joint mode runs (ippe-square: ippe). */
  const SolverRow *row = &solver_table[solver_table[solver].info.joint_solver];
  if (row->solve_joint != NULL)
    ok = row->solve_joint (cam, tags, n_tags, obj, uv, n, pose, error);
  else
    ok = tp_pnp_cv_solve (row->info.solver, cam->K, obj, uv, n, pose, NULL, error);
  g_free (obj);
  g_free (uv);
  return ok;
}

/* Sets the RMS of every active tag at @pose; returns their median. */
static double
update_rms (const TpCamera *cam, const TpPose *pose, JointTag *tags, int n_tags)
{
  double *rms = g_new (double, n_tags), med;
  int n = 0;

  for (int i = 0; i < n_tags; i++)
    if (tags[i].active) {
      tags[i].rms = tp_reprojection_rms (cam, pose, tags[i].tag->corners[0],
          tags[i].det->corners[0], 4);
      rms[n++] = tags[i].rms;
    }
  med = tp_maths_median (rms, n);
  g_free (rms);
  return med;
}

/* The pose to judge the tags by when some fit badly. The least-squares pose over all tags
 * spreads a bad tag's error over the good ones (a 20 px shift leaves it with barely twice
 * their RMS), so take instead the solve with one tag left out under which the other tags fit
 * best (lowest median RMS). Needs 3 active tags; else, or if no such solve succeeds, @ref is
 * left as it is. */
static void
reference_pose (TpSolver solver, const TpCamera *cam, JointTag *tags, int n_tags, TpPose *ref)
{
  double best = INFINITY;
  int n_active = 0;

  for (int i = 0; i < n_tags; i++)
    n_active += tags[i].active;
  if (n_active < 3)
    return;
  for (int i = 0; i < n_tags; i++) {
    TpPose pose;
    gboolean ok;
    if (!tags[i].active)
      continue;
    tags[i].active = FALSE;
    ok = solve_active (solver, cam, tags, n_tags, &pose, NULL);
    if (ok) {
      double med = update_rms (cam, &pose, tags, n_tags);
      if (med < best) {
        best = med;
        *ref = pose;
      }
    }
    tags[i].active = TRUE;
  }
}

/* Rejects active tags whose RMS at @pose exceeds max(reject_px, reject_factor·median);
 * returns how many. */
static int
reject_outliers (const TpCamera *cam, const TpPose *pose, const TpJointParams *params,
    JointTag *tags, int n_tags)
{
  double threshold = MAX (params->reject_px,
      params->reject_factor * update_rms (cam, pose, tags, n_tags));
  int n_rejected = 0;

  for (int i = 0; i < n_tags; i++)
    if (tags[i].active && tags[i].rms > threshold) {
      tags[i].active = FALSE;
      n_rejected++;
    }
  return n_rejected;
}

static gboolean
check_joint_params (const TpJointParams *p, GError **error)
{
  /* reject_factor >= 1 keeps at least the better half of the tags in every round. */
  if (!(p->reject_px >= 0.0) || !(p->reject_factor >= 1.0) || p->max_rounds < 1
      || !(p->max_rms_px > 0.0)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "joint parameters: need reject-px >= 0, reject-factor >= 1, max-rounds >= 1 and "
        "max-rms-px > 0 (got %g, %g, %d, %g)", p->reject_px, p->reject_factor, p->max_rounds,
        p->max_rms_px);
    return FALSE;
  }
  return TRUE;
}

gboolean
tp_pnp_solve_joint (TpSolver solver, const TpCamera *cam, const TpLut *lut,
    const TpJointParams *params, const TpDetection *dets, int n, TpJointPose *out,
    gboolean *used, GError **error)
{
  JointTag *tags;
  int n_tags = 0, n_rejected = 0;
  gboolean ok = TRUE;
  TpPose pose;

  g_return_val_if_fail (cam != NULL && lut != NULL && params != NULL && out != NULL, FALSE);
  g_return_val_if_fail (n >= 0 && (n == 0 || dets != NULL), FALSE);

  out->verdict = TP_POSE_NO_SOLUTION;
  if (!check_solver (solver, error) || !check_joint_params (params, error))
    return FALSE;

  tags = g_new0 (JointTag, MAX (n, 1));
  for (int i = 0; i < n && ok; i++) {
    const TpLutTag *tag = tp_lut_find (lut, dets[i].id);
    if (tag == NULL)
      continue;
    tags[n_tags].det = &dets[i];
    tags[n_tags].tag = tag;
    tags[n_tags].active = TRUE;
    ok = undistort_quad (cam, tag->id, dets[i].corners, tags[n_tags].uv, error);
    n_tags++;
  }
  if (ok && n_tags == 0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND,
        "joint solve: none of the %d detections is a tag of the LUT", n);
    ok = FALSE;
  }

  /* Solve; if some tag fits worse than reject_px, judge all by a reference pose that no single
   * tag can drag, reject, solve again. */
  for (int round = 0; ok; round++) {
    double worst = 0.0;
    TpPose ref;
    ok = solve_active (solver, cam, tags, n_tags, &pose, error);
    if (!ok)
      break;
    update_rms (cam, &pose, tags, n_tags);
    for (int i = 0; i < n_tags; i++)
      if (tags[i].active)
        worst = MAX (worst, tags[i].rms);
    if (round == params->max_rounds || worst <= params->reject_px)
      break;
    ref = pose;
    reference_pose (solver, cam, tags, n_tags, &ref);
    int r = reject_outliers (cam, &ref, params, tags, n_tags);
    if (r == 0)
      break;
    n_rejected += r;
  }

  if (ok) {
    /* The check over the kept corners; its RMS is the returned pose's own (the tags' RMS may
     * last have been computed at a reference pose). */
    double *obj = g_new (double, 12 * n_tags), *uv = g_new (double, 8 * n_tags), rms;
    int n_used = 0;
    TpPoseVerdict verdict;

    for (int i = 0; i < n_tags; i++) {
      if (!tags[i].active)
        continue;
      memcpy (obj + 12 * n_used, tags[i].tag->corners, sizeof tags[i].tag->corners);
      memcpy (uv + 8 * n_used, tags[i].det->corners, sizeof tags[i].det->corners);
      n_used++;
    }
    verdict = tp_pnp_check_pose (cam, &pose, obj, uv, 4 * n_used, params->max_rms_px, &rms);
    if (verdict == TP_POSE_VALID) {
      const TpDetection **used_dets = g_new (const TpDetection *, MAX (n_used, 1));
      for (int i = 0, k = 0; i < n_tags; i++)
        if (tags[i].active)
          used_dets[k++] = tags[i].det;
      out->has_cov = tp_detections_pose_covariance (cam, &pose, obj, used_dets, n_used, NAN,
          out->cov, NULL);
      g_free (used_dets);
    }
    g_free (obj);
    g_free (uv);
    if (verdict != TP_POSE_VALID) {
      char *what = g_strdup_printf ("joint solve of %d tags", n_used);
      set_verdict_error (error, what, solver, verdict, &pose, rms, params->max_rms_px);
      g_free (what);
      out->verdict = verdict;
      ok = FALSE;
    } else {
      if (used) {
        memset (used, 0, sizeof (gboolean) * n);
        for (int i = 0; i < n_tags; i++)
          if (tags[i].active)
            used[tags[i].det - dets] = TRUE;
      }
      out->array_in_camera = pose;
      out->rms_px = rms;
      out->n_used = n_used;
      out->n_rejected = n_rejected;
      out->verdict = TP_POSE_VALID;
    }
  }
  g_free (tags);
  return ok;
}

gboolean
tp_pnp_solve_points (TpSolver solver, const TpCamera *cam, const double *obj, const double *uv,
    int n, TpPose *out, GError **error)
{
  double *ideal;
  gboolean ok;

  g_return_val_if_fail (cam != NULL && obj != NULL && uv != NULL && out != NULL, FALSE);
  if (n < 4) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "a pose needs at least 4 points (got %d)", n);
    return FALSE;
  }
  ideal = g_new (double, 2 * n);
  tp_camera_undistort_points (cam, uv, n, ideal);
  ok = tp_pnp_cv_solve (solver, cam->K, obj, ideal, n, out, NULL, error);
  g_free (ideal);
  if (ok) {
    double rms;
    TpPoseVerdict verdict = tp_pnp_check_pose (cam, out, obj, uv, n, INFINITY, &rms);
    if (verdict != TP_POSE_VALID) {
      char *what = g_strdup_printf ("pose of %d points", n);
      set_verdict_error (error, what, solver, verdict, out, rms, INFINITY);
      g_free (what);
      ok = FALSE;
    }
  }
  return ok;
}
