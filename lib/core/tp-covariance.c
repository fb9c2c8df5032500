/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-covariance.c — first-order covariance of a solved pose (tp-covariance.h). */
#include "tagpose/tp-covariance.h"

#include <math.h>
#include <string.h>

#include "tp-maths.h"

#define DEG_PER_RAD (180.0 / G_PI)

/* Central-difference steps: far above rounding (pixels ~1e3, relative 1e-16), far below the
 * scale on which the projection bends. */
#define STEP_LENGTH 1e-5   /* LUT units */
#define STEP_ANGLE 1e-7    /* rad */

static void
pose_from_params (const double p[6], TpPose *pose)
{
  tp_rot_from_euler (p[3], p[4], p[5], pose->R);
  memcpy (pose->t, p, 3 * sizeof (double));
}

/* J (2n × 6, row-major, px per LUT unit and px per rad) of the projection of @obj at @pose
 * with respect to (x, y, z, rx, ry, rz). FALSE when a point does not project. */
static gboolean
projection_jacobian (const TpCamera *cam, const TpPose *pose, const double *obj, int n,
    double *J)
{
  double p0[6], xyz[3], euler_deg[3];
  double *uv_plus = g_new (double, 4 * n), *uv_minus = uv_plus + 2 * n;
  gboolean ok = TRUE;

  tp_pose_to_xyz_euler_deg (pose, xyz, euler_deg);
  for (int k = 0; k < 3; k++) {
    p0[k] = xyz[k];
    p0[3 + k] = euler_deg[k] / DEG_PER_RAD;
  }
  for (int j = 0; j < 6 && ok; j++) {
    double p[6], h = j < 3 ? STEP_LENGTH : STEP_ANGLE;
    TpPose moved;

    memcpy (p, p0, sizeof p);
    p[j] = p0[j] + h;
    pose_from_params (p, &moved);
    tp_camera_project (cam, &moved, obj, n, uv_plus);
    p[j] = p0[j] - h;
    pose_from_params (p, &moved);
    tp_camera_project (cam, &moved, obj, n, uv_minus);
    for (int i = 0; i < 2 * n; i++) {
      J[6 * i + j] = (uv_plus[i] - uv_minus[i]) / (2.0 * h);
      if (!isfinite (J[6 * i + j]))
        ok = FALSE;
    }
  }
  g_free (uv_plus);
  return ok;
}

/* @inv = @A⁻¹ for the symmetric positive definite 6×6 @A, through the eigen-decomposition of
 * A scaled to a unit diagonal (lengths and angles differ by orders of magnitude). FALSE when
 * A is singular to 1e-12 of its largest eigenvalue. */
static gboolean
invert_spd6 (const double A[36], double inv[36])
{
  double d[6], S[36], evals[6], evecs[36];

  for (int i = 0; i < 6; i++) {
    if (!(A[7 * i] > 0.0) || !isfinite (A[7 * i]))
      return FALSE;
    d[i] = 1.0 / sqrt (A[7 * i]);
  }
  for (int i = 0; i < 6; i++)
    for (int j = 0; j < 6; j++)
      S[6 * i + j] = d[i] * A[6 * i + j] * d[j];
  tp_maths_sym_eigen (S, 6, evals, evecs);
  if (!(evals[0] > 1e-12 * evals[5]))
    return FALSE;
  for (int i = 0; i < 6; i++)
    for (int j = 0; j < 6; j++) {
      double s = 0.0;
      for (int k = 0; k < 6; k++)
        s += evecs[6 * i + k] * evecs[6 * j + k] / evals[k];
      inv[6 * i + j] = d[i] * s * d[j];
    }
  return TRUE;
}

gboolean
tp_pose_covariance (const TpCamera *cam, const TpPose *pose, const double *obj, int n,
    const double *point_cov, int n_blocks, double sigma_px, const double *shared,
    double cov[TP_COV_SIZE], double shared_move[6])
{
  double *J, A[36] = { 0 }, Ainv[36], M[36] = { 0 }, T[36];
  double M_abs[36] = { 0 };   /* M with every product's absolute value: the rounding's scale */
  int m;

  g_return_val_if_fail (cam != NULL && pose != NULL && obj != NULL && cov != NULL, FALSE);
  for (int i = 0; i < TP_COV_SIZE; i++)
    cov[i] = NAN;
  if (shared_move != NULL)
    for (int i = 0; i < 6; i++)
      shared_move[i] = shared != NULL ? NAN : 0.0;
  if (n < 3 || (point_cov != NULL && (n_blocks <= 0 || n % n_blocks != 0)))
    return FALSE;
  m = point_cov != NULL ? n / n_blocks : 1;

  J = g_new (double, 12 * n);
  if (!projection_jacobian (cam, pose, obj, n, J)) {
    g_free (J);
    return FALSE;
  }
  for (int r = 0; r < 2 * n; r++)
    for (int i = 0; i < 6; i++)
      for (int j = i; j < 6; j++)
        A[6 * i + j] += J[6 * r + i] * J[6 * r + j];
  for (int i = 0; i < 6; i++)
    for (int j = 0; j < i; j++)
      A[6 * i + j] = A[6 * j + i];
  if (!invert_spd6 (A, Ainv)) {
    g_free (J);
    return FALSE;
  }

  if (point_cov == NULL) {
    for (int i = 0; i < 36; i++) {
      M[i] = sigma_px * sigma_px * A[i];
      M_abs[i] = fabs (M[i]);
    }
  } else {
    /* M = Σ_b J_bᵀ·C_b·J_b over the blocks (rows 2bm .. 2bm + 2m − 1 of J). */
    int w = 2 * m;
    double *CJ = g_new (double, 12 * w), *CJ_abs = CJ + 6 * w;   /* one block for both */
    for (int b = 0; b < n_blocks; b++) {
      const double *C = point_cov + (gsize) b * w * w, *Jb = J + (gsize) 6 * w * b;
      for (int r = 0; r < w; r++)
        for (int j = 0; j < 6; j++) {
          double s = 0.0, s_abs = 0.0;
          for (int k = 0; k < w; k++) {
            s += C[w * r + k] * Jb[6 * k + j];
            s_abs += fabs (C[w * r + k] * Jb[6 * k + j]);
          }
          CJ[6 * r + j] = s;
          CJ_abs[6 * r + j] = s_abs;
        }
      for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++) {
          double s = 0.0, s_abs = 0.0;
          for (int r = 0; r < w; r++) {
            s += Jb[6 * r + i] * CJ[6 * r + j];
            s_abs += fabs (Jb[6 * r + i]) * CJ_abs[6 * r + j];
          }
          M[6 * i + j] += s;
          M_abs[6 * i + j] += s_abs;
        }
    }
    g_free (CJ);
  }
  if (shared != NULL) {
    double g[6] = { 0 };
    for (int r = 0; r < 2 * n; r++)
      for (int j = 0; j < 6; j++)
        g[j] += J[6 * r + j] * shared[r];
    for (int i = 0; i < 6; i++)
      for (int j = 0; j < 6; j++) {
        M[6 * i + j] += g[i] * g[j];
        M_abs[6 * i + j] += fabs (g[i] * g[j]);
      }
    if (shared_move != NULL)
      for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int k = 0; k < 6; k++)
          s += Ainv[6 * i + k] * g[k];
        shared_move[i] = s * (i >= 3 ? DEG_PER_RAD : 1.0);
      }
  }
  g_free (J);

  /* cov = A⁻¹·M·A⁻¹, then the angles to degrees. */
  for (int i = 0; i < 6; i++)
    for (int j = 0; j < 6; j++) {
      double s = 0.0;
      for (int k = 0; k < 6; k++)
        s += Ainv[6 * i + k] * M[6 * k + j];
      T[6 * i + j] = s;
    }
  for (int i = 0; i < 6; i++)
    for (int j = 0; j < 6; j++) {
      double s = 0.0;
      for (int k = 0; k < 6; k++)
        s += T[6 * i + k] * Ainv[6 * k + j];
      cov[6 * i + j] = s * (i >= 3 ? DEG_PER_RAD : 1.0) * (j >= 3 ? DEG_PER_RAD : 1.0);
    }
  /* Exactly symmetric, whatever the rounding of the products. */
  for (int i = 0; i < 6; i++)
    for (int j = 0; j < i; j++)
      cov[6 * i + j] = cov[6 * j + i] = 0.5 * (cov[6 * i + j] + cov[6 * j + i]);
  /* A variance below 0 is the rounding of one near 0 when it is within the products' rounding
   * error (a few ulp of their absolute sum, |A⁻¹|·|M|·|A⁻¹| with |M| from the absolute
   * products; 1e-10 of it covers sums of up to ~10⁵ terms): it is 0. Beyond that the corners'
   * covariance was not one, and there is none. */
  for (int i = 0; i < 6; i++) {
    double scale = 0.0, unit = i >= 3 ? DEG_PER_RAD * DEG_PER_RAD : 1.0;
    if (cov[7 * i] >= 0.0 || isnan (cov[7 * i]))
      continue;
    for (int k = 0; k < 6; k++)
      for (int l = 0; l < 6; l++)
        scale += fabs (Ainv[6 * i + k]) * M_abs[6 * k + l] * fabs (Ainv[6 * l + i]);
    if (-cov[7 * i] <= 1e-10 * scale * unit) {
      cov[7 * i] = 0.0;
    } else {
      for (int k = 0; k < TP_COV_SIZE; k++)
        cov[k] = NAN;
      if (shared_move != NULL)
        for (int k = 0; k < 6; k++)
          shared_move[k] = NAN;
      return FALSE;
    }
  }
  /* Noise beyond any real one can overflow: no covariance rather than an infinite one. */
  for (int i = 0; i < TP_COV_SIZE; i++)
    if (!isfinite (cov[i])) {
      for (int k = 0; k < TP_COV_SIZE; k++)
        cov[k] = NAN;
      if (shared_move != NULL)
        for (int k = 0; k < 6; k++)
          shared_move[k] = NAN;
      return FALSE;
    }
  if (shared_move != NULL)
    for (int k = 0; k < 6; k++)
      if (!isfinite (shared_move[k])) {
        for (int j = 0; j < TP_COV_SIZE; j++)
          cov[j] = NAN;
        return FALSE;
      }
  return TRUE;
}

/* G (8×8): the corners' move (u0, v0, u1, ..) for the offsets o (8) of the edges along their
 * outward normals, o[2e] that of edge e at corner e, o[2e + 1] at corner e + 1. Corner c moves
 * by d with n_{c-1}·d = o[2(c-1) + 1] and n_c·d = o[2c]. FALSE when a corner is not finite or
 * adjacent edges are parallel. */
static gboolean
corner_move_matrix (const double corners[4][2], double G[8][8])
{
  double n[4][2], centre[2] = { 0, 0 };

  memset (G, 0, 64 * sizeof (double));
  for (int c = 0; c < 4; c++) {
    if (!isfinite (corners[c][0]) || !isfinite (corners[c][1]))
      return FALSE;
    centre[0] += 0.25 * corners[c][0];
    centre[1] += 0.25 * corners[c][1];
  }
  for (int e = 0; e < 4; e++) {
    const double *a = corners[e], *b = corners[(e + 1) % 4];
    double dx = b[0] - a[0], dy = b[1] - a[1], len = hypot (dx, dy);
    if (!(len > 0.0))
      return FALSE;
    n[e][0] = -dy / len;
    n[e][1] = dx / len;
    if (n[e][0] * (a[0] - centre[0]) + n[e][1] * (a[1] - centre[1]) < 0.0) {
      n[e][0] = -n[e][0];
      n[e][1] = -n[e][1];
    }
  }
  for (int c = 0; c < 4; c++) {
    int p = (c + 3) % 4;
    double det = n[p][0] * n[c][1] - n[p][1] * n[c][0];
    if (!(fabs (det) > 1e-9))
      return FALSE;
    /* N = [n_p; n_c], N⁻¹ = [n_c1 -n_p1; -n_c0 n_p0] / det. */
    G[2 * c][2 * p + 1] = n[c][1] / det;
    G[2 * c][2 * c] = -n[p][1] / det;
    G[2 * c + 1][2 * p + 1] = -n[c][0] / det;
    G[2 * c + 1][2 * c] = n[p][0] / det;
  }
  return TRUE;
}

gboolean
tp_corner_outward_move (const double corners[4][2], double move[8])
{
  double G[8][8];

  if (!corner_move_matrix (corners, G))
    return FALSE;
  for (int i = 0; i < 8; i++) {
    move[i] = 0.0;
    for (int k = 0; k < 8; k++)
      move[i] += G[i][k];
  }
  return TRUE;
}

gboolean
tp_corner_covariance (const double corners[4][2], const double edge_cov[4][3],
    double shift_var, double cov[64])
{
  double G[8][8], S[8][8] = { { 0 } };

  for (int i = 0; i < 64; i++)
    cov[i] = NAN;
  if (!(shift_var >= 0.0) || !isfinite (shift_var) || !corner_move_matrix (corners, G))
    return FALSE;
  /* The offsets' covariance S: one 2×2 block per edge, plus the common outward shift. */
  for (int e = 0; e < 4; e++) {
    for (int k = 0; k < 3; k++)
      if (!isfinite (edge_cov[e][k]))
        return FALSE;
    /* A covariance: non-negative variances, a correlation within ±1. */
    if (!(edge_cov[e][0] >= 0.0 && edge_cov[e][1] >= 0.0
            && edge_cov[e][2] * edge_cov[e][2] <= edge_cov[e][0] * edge_cov[e][1] * (1.0 + 1e-9)))
      return FALSE;
    S[2 * e][2 * e] = edge_cov[e][0];
    S[2 * e + 1][2 * e + 1] = edge_cov[e][1];
    S[2 * e][2 * e + 1] = S[2 * e + 1][2 * e] = edge_cov[e][2];
  }
  for (int i = 0; i < 8; i++)
    for (int j = 0; j < 8; j++)
      S[i][j] += shift_var;
  /* cov = G·S·Gᵀ. */
  for (int i = 0; i < 8; i++)
    for (int j = 0; j < 8; j++) {
      double s = 0.0;
      for (int k = 0; k < 8; k++)
        for (int l = 0; l < 8; l++)
          s += G[i][k] * S[k][l] * G[j][l];
      cov[8 * i + j] = s;
    }
  return TRUE;
}

gboolean
tp_detections_pose_covariance (const TpCamera *cam, const TpPose *pose, const double *obj,
    const TpDetection *const *dets, int m, double sigma_px, double cov[TP_COV_SIZE],
    double shared_move[6])
{
  gboolean edges = m > 0, any_shared = FALSE, ok;
  double *blocks, *shared, *ideal;
  TpCamera pinhole;

  g_return_val_if_fail (cam != NULL && pose != NULL && obj != NULL && dets != NULL, FALSE);
  if (m <= 0 || m > G_MAXINT / 128) {
    for (int i = 0; i < TP_COV_SIZE; i++)
      cov[i] = NAN;
    return FALSE;
  }
  for (int i = 0; i < m && edges; i++)
    for (int e = 0; e < 4; e++)
      for (int k = 0; k < 3; k++)
        edges = edges && isfinite (dets[i]->edge_cov[e][k]);

  if (!edges) {
    double *uv = g_new (double, 8 * m);
    for (int i = 0; i < m; i++)
      memcpy (uv + 8 * i, dets[i]->corners, sizeof dets[i]->corners);
    if (!(sigma_px >= 0.0))
      sigma_px = tp_pose_residual_sigma (cam, pose, obj, uv, 4 * m);
    g_free (uv);
    if (!isfinite (sigma_px)) {
      for (int i = 0; i < TP_COV_SIZE; i++)
        cov[i] = NAN;
      return FALSE;
    }
    return tp_pose_covariance (cam, pose, obj, 4 * m, NULL, 0, sigma_px, NULL, cov,
        shared_move);
  }

  /* The edges were fitted in undistorted pixels: there the corners' covariance holds, and the
   * projection is the camera's pinhole part. */
  blocks = g_new (double, 64 * m + 8 * m + 8 * m);
  shared = blocks + 64 * m;
  ideal = shared + 8 * m;
  for (int i = 0; i < m; i++)
    tp_camera_undistort_points (cam, &dets[i]->corners[0][0], 4, ideal + 8 * i);
  ok = TRUE;
  for (int i = 0; i < m && ok; i++) {
    const TpDetection *d = dets[i];
    const double (*c)[2] = (const double (*)[2]) (ideal + 8 * i);
    double move[8];
    ok = tp_corner_covariance (c, (const double (*)[3]) d->edge_cov,
        d->bloom_own_sd_px * d->bloom_own_sd_px, blocks + 64 * i)
        && tp_corner_outward_move (c, move);
    for (int k = 0; k < 8 && ok; k++)
      shared[8 * i + k] = d->bloom_shared_sd_px * move[k];
    any_shared = any_shared || d->bloom_shared_sd_px != 0.0;
  }
  pinhole = *cam;
  pinhole.n_dist = 0;
  memset (pinhole.dist, 0, sizeof pinhole.dist);
  if (ok)
    ok = tp_pose_covariance (&pinhole, pose, obj, 4 * m, blocks, m, 0.0,
        any_shared ? shared : NULL, cov, shared_move);
  else
    for (int i = 0; i < TP_COV_SIZE; i++)
      cov[i] = NAN;
  g_free (blocks);
  return ok;
}

double
tp_pose_residual_sigma (const TpCamera *cam, const TpPose *pose, const double *obj,
    const double *uv, int n)
{
  double sum = 0.0;

  g_return_val_if_fail (cam != NULL && pose != NULL, NAN);
  if (n <= 3 || obj == NULL || uv == NULL)
    return NAN;
  for (int i = 0; i < n; i++) {
    double p[2];
    tp_camera_project (cam, pose, obj + 3 * i, 1, p);
    sum += (p[0] - uv[2 * i]) * (p[0] - uv[2 * i]) + (p[1] - uv[2 * i + 1]) * (p[1] - uv[2 * i + 1]);
  }
  return sqrt (sum / (2 * n - 6));
}

void
tp_pose_covariance_sigmas (const double cov[TP_COV_SIZE], double sigma[6])
{
  for (int i = 0; i < 6; i++)
    sigma[i] = cov[7 * i] >= 0.0 && isfinite (cov[7 * i]) ? sqrt (cov[7 * i]) : NAN;
}
