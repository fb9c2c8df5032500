/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-camera.c — pinhole camera with OpenCV's distortion model (projection and its inverse).
 *
 * The model is cv::projectPoints': normalised point (x, y) = (X/Z, Y/Z), then
 *   r2 = x² + y², radial = (1 + k1 r2 + k2 r2² + k3 r2³) / (1 + k4 r2 + k5 r2² + k6 r2³)
 *   xd = x·radial + 2 p1 x y + p2 (r2 + 2x²) + s1 r2 + s2 r2²
 *   yd = y·radial + p1 (r2 + 2y²) + 2 p2 x y + s3 r2 + s4 r2²
 * then the sensor tilt (tx, ty), then u = fx·xd + cx, v = fy·yd + cy (skew is ignored, as
 * OpenCV does). Loading (tp-camera-cv.cpp) is separate so this file stays plain C.
 */
#include <tagpose/tp-camera.h>

#include <math.h>
#include <string.h>

/* Index of each coefficient in TpCamera.dist (OpenCV order). */
enum { K1, K2, P1, P2, K3, K4, K5, K6, S1, S2, S3, S4, TAU_X, TAU_Y };

/* Newton's method stops when the distorted estimate is this close to the target, in
 * normalised units (near double precision; 1e-14 is 1e-10 px at fx = 1e4). */
#define UNDISTORT_TOLERANCE 1e-14
#define UNDISTORT_MAX_ITERATIONS 50
/* A point whose residual stays above this (normalised) has no inverse: NaN. */
#define UNDISTORT_FAIL_RESIDUAL 1e-9

void
tp_camera_init_pinhole (TpCamera *cam, int width, int height,
    double fx, double fy, double cx, double cy)
{
  memset (cam, 0, sizeof (*cam));
  cam->width = width;
  cam->height = height;
  cam->K[0] = fx;
  cam->K[2] = cx;
  cam->K[4] = fy;
  cam->K[5] = cy;
  cam->K[8] = 1.0;
}

gboolean
tp_camera_has_distortion (const TpCamera *cam)
{
  for (int i = 0; i < cam->n_dist; i++)
    if (cam->dist[i] != 0.0)
      return TRUE;
  return FALSE;
}

/* The coefficients padded with zeros to the full 14. */
static void
full_coefficients (const TpCamera *cam, double k[TP_CAMERA_MAX_DIST])
{
  int n = CLAMP (cam->n_dist, 0, TP_CAMERA_MAX_DIST);
  memset (k, 0, sizeof (double) * TP_CAMERA_MAX_DIST);
  memcpy (k, cam->dist, sizeof (double) * n);
}

gboolean
tp_camera_same_model (const TpCamera *a, const TpCamera *b)
{
  double ka[TP_CAMERA_MAX_DIST], kb[TP_CAMERA_MAX_DIST];

  if (a->width != b->width || a->height != b->height)
    return FALSE;
  for (int i = 0; i < 9; i++)
    if (!(fabs (a->K[i] - b->K[i]) <= 1e-9 * MAX (1.0, fabs (a->K[i]))))
      return FALSE;
  full_coefficients (a, ka);
  full_coefficients (b, kb);
  for (int i = 0; i < TP_CAMERA_MAX_DIST; i++)
    if (!(fabs (ka[i] - kb[i]) <= 1e-12))
      return FALSE;
  return TRUE;
}

/* OpenCV's computeTiltProjectionMatrix: the homography of a sensor tilted by tau_x, tau_y
 * (radians), applied to distorted normalised points. */
static void
tilt_matrix (double tau_x, double tau_y, double M[9])
{
  double cx = cos (tau_x), sx = sin (tau_x), cy = cos (tau_y), sy = sin (tau_y);
  /* Rxy = Ry(tau_y) · Rx(tau_x) with OpenCV's sign convention. */
  double Rxy[9] = {
    cy, sy * sx, -sy * cx,
    0, cx, sx,
    sy, -cy * sx, cy * cx,
  };
  double P[9] = {
    Rxy[8], 0, -Rxy[2],
    0, Rxy[8], -Rxy[5],
    0, 0, 1,
  };
  for (int r = 0; r < 3; r++)
    for (int c = 0; c < 3; c++)
      M[3 * r + c] = P[3 * r] * Rxy[c] + P[3 * r + 1] * Rxy[3 + c] + P[3 * r + 2] * Rxy[6 + c];
}

/* Applies the homography @M to (x, y, 1) and dehomogenises. */
static void
apply_homography (const double M[9], double x, double y, double out[2])
{
  double w = M[6] * x + M[7] * y + M[8];
  double inv = w != 0.0 ? 1.0 / w : 1.0;
  out[0] = (M[0] * x + M[1] * y + M[2]) * inv;
  out[1] = (M[3] * x + M[4] * y + M[5]) * inv;
}

/* Inverse of a 3×3 matrix (the tilt homography is always invertible for |tau| < 90°). */
static void
invert3 (const double M[9], double out[9])
{
  double c00 = M[4] * M[8] - M[5] * M[7];
  double c01 = M[5] * M[6] - M[3] * M[8];
  double c02 = M[3] * M[7] - M[4] * M[6];
  double inv_det = 1.0 / (M[0] * c00 + M[1] * c01 + M[2] * c02);
  out[0] = c00 * inv_det;
  out[1] = (M[2] * M[7] - M[1] * M[8]) * inv_det;
  out[2] = (M[1] * M[5] - M[2] * M[4]) * inv_det;
  out[3] = c01 * inv_det;
  out[4] = (M[0] * M[8] - M[2] * M[6]) * inv_det;
  out[5] = (M[2] * M[3] - M[0] * M[5]) * inv_det;
  out[6] = c02 * inv_det;
  out[7] = (M[1] * M[6] - M[0] * M[7]) * inv_det;
  out[8] = (M[0] * M[4] - M[1] * M[3]) * inv_det;
}

/* Lens distortion of the normalised point (x, y) into @xd, without tilt. When @J is not NULL
 * it receives the Jacobian d(xd)/d(x, y), row-major 2×2. */
static void
distort_normalised (const double k[TP_CAMERA_MAX_DIST], double x, double y, double xd[2],
    double J[4])
{
  double r2 = x * x + y * y;
  double num = 1.0 + r2 * (k[K1] + r2 * (k[K2] + r2 * k[K3]));
  double den = 1.0 + r2 * (k[K4] + r2 * (k[K5] + r2 * k[K6]));
  double radial = num / den;
  double xy = x * y;

  xd[0] = x * radial + 2.0 * k[P1] * xy + k[P2] * (r2 + 2.0 * x * x)
      + r2 * (k[S1] + k[S2] * r2);
  xd[1] = y * radial + k[P1] * (r2 + 2.0 * y * y) + 2.0 * k[P2] * xy
      + r2 * (k[S3] + k[S4] * r2);

  if (J != NULL) {
    double dnum = k[K1] + r2 * (2.0 * k[K2] + 3.0 * k[K3] * r2);
    double dden = k[K4] + r2 * (2.0 * k[K5] + 3.0 * k[K6] * r2);
    double dradial = (dnum * den - num * dden) / (den * den);   /* d radial / d r2 */
    double dprism_x = k[S1] + 2.0 * k[S2] * r2;                 /* d(s1 r2 + s2 r2²) / d r2 */
    double dprism_y = k[S3] + 2.0 * k[S4] * r2;

    J[0] = radial + 2.0 * x * x * dradial + 2.0 * k[P1] * y + 6.0 * k[P2] * x
        + 2.0 * x * dprism_x;
    J[1] = 2.0 * x * y * dradial + 2.0 * k[P1] * x + 2.0 * k[P2] * y + 2.0 * y * dprism_x;
    J[2] = 2.0 * x * y * dradial + 2.0 * k[P1] * x + 2.0 * k[P2] * y + 2.0 * x * dprism_y;
    J[3] = radial + 2.0 * y * y * dradial + 6.0 * k[P1] * y + 2.0 * k[P2] * x
        + 2.0 * y * dprism_y;
  }
}

void
tp_camera_project (const TpCamera *cam, const TpPose *pose,
    const double *pts, int n, double *uv)
{
  double k[TP_CAMERA_MAX_DIST], tilt[9];
  gboolean distorted = tp_camera_has_distortion (cam);
  gboolean tilted;

  full_coefficients (cam, k);
  tilted = k[TAU_X] != 0.0 || k[TAU_Y] != 0.0;
  if (tilted)
    tilt_matrix (k[TAU_X], k[TAU_Y], tilt);

  for (int i = 0; i < n; i++) {
    double X[3], d[2];

    if (pose != NULL)
      tp_pose_apply (pose, &pts[3 * i], X);
    else
      memcpy (X, &pts[3 * i], sizeof (X));

    if (!(X[2] > 0.0)) {
      uv[2 * i] = uv[2 * i + 1] = NAN;
      continue;
    }
    d[0] = X[0] / X[2];
    d[1] = X[1] / X[2];
    if (distorted) {
      distort_normalised (k, d[0], d[1], d, NULL);
      if (tilted)
        apply_homography (tilt, d[0], d[1], d);
    }
    uv[2 * i] = cam->K[0] * d[0] + cam->K[2];
    uv[2 * i + 1] = cam->K[4] * d[1] + cam->K[5];
  }
}

/* Inverts distort_normalised by Newton's method, started at the distorted point (exact for
 * no distortion). A backtracking step keeps it from diverging under strong distortion.
 * Returns FALSE when no inverse is found (beyond the fold of an over-distorted lens). */
static gboolean
undistort_normalised (const double k[TP_CAMERA_MAX_DIST], const double target[2], double out[2])
{
  double x = target[0], y = target[1], f[2], J[4];
  double residual;

  distort_normalised (k, x, y, f, J);
  residual = hypot (f[0] - target[0], f[1] - target[1]);

  for (int it = 0; it < UNDISTORT_MAX_ITERATIONS && residual > UNDISTORT_TOLERANCE; it++) {
    double ex = target[0] - f[0], ey = target[1] - f[1];
    double det = J[0] * J[3] - J[1] * J[2];
    double dx, dy, step = 1.0, trial_residual = INFINITY;

    if (det == 0.0 || !isfinite (det))
      break;
    dx = (J[3] * ex - J[1] * ey) / det;
    dy = (J[0] * ey - J[2] * ex) / det;

    for (int halving = 0; halving < 30; halving++, step *= 0.5) {
      double tx = x + step * dx, ty = y + step * dy, tf[2], tJ[4];
      distort_normalised (k, tx, ty, tf, tJ);
      trial_residual = hypot (tf[0] - target[0], tf[1] - target[1]);
      if (trial_residual < residual) {
        x = tx;
        y = ty;
        memcpy (f, tf, sizeof (f));
        memcpy (J, tJ, sizeof (J));
        break;
      }
    }
    if (!(trial_residual < residual))
      break;
    residual = trial_residual;
  }

  out[0] = x;
  out[1] = y;
  return residual <= UNDISTORT_FAIL_RESIDUAL;
}

/* Pixels to undistorted normalised coordinates; @out receives NaN where there is no inverse. */
static void
pixels_to_normalised (const TpCamera *cam, const double *uv, int n, double *out)
{
  double k[TP_CAMERA_MAX_DIST], untilt[9];
  gboolean distorted = tp_camera_has_distortion (cam);
  gboolean tilted;

  full_coefficients (cam, k);
  tilted = k[TAU_X] != 0.0 || k[TAU_Y] != 0.0;
  if (tilted) {
    double tilt[9];
    tilt_matrix (k[TAU_X], k[TAU_Y], tilt);
    invert3 (tilt, untilt);
  }

  for (int i = 0; i < n; i++) {
    double d[2] = {
      (uv[2 * i] - cam->K[2]) / cam->K[0],
      (uv[2 * i + 1] - cam->K[5]) / cam->K[4],
    };
    if (distorted) {
      if (tilted)
        apply_homography (untilt, d[0], d[1], d);
      if (!undistort_normalised (k, d, d))
        d[0] = d[1] = NAN;
    }
    out[2 * i] = d[0];
    out[2 * i + 1] = d[1];
  }
}

void
tp_camera_undistort_points (const TpCamera *cam, const double *uv, int n, double *uv_out)
{
  pixels_to_normalised (cam, uv, n, uv_out);
  for (int i = 0; i < n; i++) {
    uv_out[2 * i] = cam->K[0] * uv_out[2 * i] + cam->K[2];
    uv_out[2 * i + 1] = cam->K[4] * uv_out[2 * i + 1] + cam->K[5];
  }
}

void
tp_camera_pixel_to_ray (const TpCamera *cam, double u, double v, double ray[2])
{
  double uv[2] = { u, v };
  pixels_to_normalised (cam, uv, 1, ray);
}
