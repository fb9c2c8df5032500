/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-maths.c — the numerical kernels the libraries share (see tp-maths.h). */
#include "tp-maths.h"

#include <math.h>
#include <string.h>

/* ---- eigen-decomposition ---------------------------------------------------------------- */

/* Jacobi stops when the off-diagonal sum of squares is below this fraction of the diagonal's
 * (off-diagonal elements ~1e-17 of the diagonal: converged to rounding), when a sweep no
 * longer lowers it (every rotation lowers it in exact arithmetic, so that is rounding noise,
 * as with repeated eigenvalues), or after SYM_EIGEN_MAX_SWEEPS sweeps (it converges
 * quadratically: 2–7 are typical). */
#define SYM_EIGEN_TOL 1e-34
#define SYM_EIGEN_MAX_SWEEPS 100

void
tp_maths_sym_eigen (double *A, int n, double *evals, double *evecs)
{
  double last_off = INFINITY;

  for (int i = 0; i < n * n; i++)
    evecs[i] = (i / n == i % n) ? 1.0 : 0.0;

  for (int sweep = 0; sweep < SYM_EIGEN_MAX_SWEEPS; sweep++) {
    double off = 0.0, diag = 0.0;
    for (int p = 0; p < n; p++) {
      diag += A[p * n + p] * A[p * n + p];
      for (int q = p + 1; q < n; q++)
        off += A[p * n + q] * A[p * n + q];
    }
    if (off <= SYM_EIGEN_TOL * diag || off == 0.0 || !(off < last_off))
      break;
    last_off = off;
    for (int p = 0; p < n; p++)
      for (int q = p + 1; q < n; q++) {
        double apq = A[p * n + q];
        if (apq == 0.0)
          continue;
        /* The (p, q) plane rotation J = [c s; -s c] that zeroes A[p][q]: A <- Jᵀ·A·J,
         * V <- V·J. For a huge theta, t = 1/(2θ) without overflowing θ². */
        double theta = (A[q * n + q] - A[p * n + p]) / (2.0 * apq);
        double t = fabs (theta) > 1e150 ? 0.5 / theta
            : (theta >= 0 ? 1.0 : -1.0) / (fabs (theta) + sqrt (theta * theta + 1.0));
        double c = 1.0 / sqrt (t * t + 1.0), s = t * c;
        for (int k = 0; k < n; k++) {
          double akp = A[k * n + p], akq = A[k * n + q];
          A[k * n + p] = c * akp - s * akq;
          A[k * n + q] = s * akp + c * akq;
        }
        for (int k = 0; k < n; k++) {
          double apk = A[p * n + k], aqk = A[q * n + k];
          A[p * n + k] = c * apk - s * aqk;
          A[q * n + k] = s * apk + c * aqk;
        }
        for (int k = 0; k < n; k++) {
          double vkp = evecs[k * n + p], vkq = evecs[k * n + q];
          evecs[k * n + p] = c * vkp - s * vkq;
          evecs[k * n + q] = s * vkp + c * vkq;
        }
      }
  }

  /* Sort ascending, columns along (selection sort: n is small). */
  for (int i = 0; i < n; i++)
    evals[i] = A[i * n + i];
  for (int i = 0; i < n; i++) {
    int m = i;
    for (int j = i + 1; j < n; j++)
      if (evals[j] < evals[m])
        m = j;
    if (m == i)
      continue;
    double tmp = evals[i];
    evals[i] = evals[m];
    evals[m] = tmp;
    for (int k = 0; k < n; k++) {
      tmp = evecs[k * n + i];
      evecs[k * n + i] = evecs[k * n + m];
      evecs[k * n + m] = tmp;
    }
  }
}

/* ---- rotations ---------------------------------------------------------------------------- */

void
tp_maths_quat_to_rot (const double q[4], double R[9])
{
  double n = sqrt (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  double w, x, y, z;

  if (n == 0.0) {
    static const double identity[9] = { 1, 0, 0, 0, 1, 0, 0, 0, 1 };
    memcpy (R, identity, sizeof identity);
    return;
  }
  w = q[0] / n;
  x = q[1] / n;
  y = q[2] / n;
  z = q[3] / n;

  R[0] = 1 - 2 * (y * y + z * z);
  R[1] = 2 * (x * y - w * z);
  R[2] = 2 * (x * z + w * y);
  R[3] = 2 * (x * y + w * z);
  R[4] = 1 - 2 * (x * x + z * z);
  R[5] = 2 * (y * z - w * x);
  R[6] = 2 * (x * z - w * y);
  R[7] = 2 * (y * z + w * x);
  R[8] = 1 - 2 * (x * x + y * y);
}

void
tp_maths_rotation_from_correlation (const double M[9], double R[9])
{
  /* tr(R(q)ᵀ·M) = qᵀ·N·q over unit quaternions q (Horn 1987, Bar-Itzhack 2000): the top
   * eigenvector of the symmetric N. */
  double N[16] = {
    M[0] + M[4] + M[8], M[7] - M[5], M[2] - M[6], M[3] - M[1],
    M[7] - M[5], M[0] - M[4] - M[8], M[1] + M[3], M[2] + M[6],
    M[2] - M[6], M[1] + M[3], M[4] - M[0] - M[8], M[5] + M[7],
    M[3] - M[1], M[2] + M[6], M[5] + M[7], M[8] - M[0] - M[4],
  };
  double evals[4], evecs[16], q[4];

  tp_maths_sym_eigen (N, 4, evals, evecs);
  for (int i = 0; i < 4; i++)
    q[i] = evecs[4 * i + 3];
  tp_maths_quat_to_rot (q, R);
}

void
tp_maths_best_rotation (const double *a, const double *b, int n, double R[9])
{
  double M[9] = { 0 };

  for (int i = 0; i < n; i++)
    for (int r = 0; r < 3; r++)
      for (int c = 0; c < 3; c++)
        M[3 * r + c] += b[3 * i + r] * a[3 * i + c];
  tp_maths_rotation_from_correlation (M, R);
}

void
tp_maths_rigid_fit (const double *src, const double *dst, int n, double R[9], double t[3])
{
  double cs[3] = { 0 }, cd[3] = { 0 }, M[9] = { 0 };

  for (int i = 0; i < n; i++)
    for (int a = 0; a < 3; a++) {
      cs[a] += src[3 * i + a];
      cd[a] += dst[3 * i + a];
    }
  for (int a = 0; a < 3; a++) {
    cs[a] /= n;
    cd[a] /= n;
  }
  for (int i = 0; i < n; i++)
    for (int r = 0; r < 3; r++)
      for (int c = 0; c < 3; c++)
        M[3 * r + c] += (dst[3 * i + r] - cd[r]) * (src[3 * i + c] - cs[c]);
  tp_maths_rotation_from_correlation (M, R);
  for (int a = 0; a < 3; a++)
    t[a] = cd[a] - (R[3 * a] * cs[0] + R[3 * a + 1] * cs[1] + R[3 * a + 2] * cs[2]);
}

/* ---- homographies of quads ---------------------------------------------------------------- */

/* Three consecutive corners count as collinear below this fraction of the squared quad size. */
#define COLLINEAR_EPS 1e-9

/* The z component of (b - a) × (c - a). */
static double
cross2 (const double a[2], const double b[2], const double c[2])
{
  return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
}

gboolean
tp_maths_quad_homography (const double quad[4][2], double H[9])
{
  const double *p0 = quad[0], *p1 = quad[1], *p2 = quad[2], *p3 = quad[3];
  double scale = 0.0, sx, sy, den, g, h, M[9];

  for (int i = 0; i < 4; i++) {
    double dx = quad[(i + 1) % 4][0] - quad[i][0];
    double dy = quad[(i + 1) % 4][1] - quad[i][1];
    if (!isfinite (dx) || !isfinite (dy))
      return FALSE;
    scale = MAX (scale, dx * dx + dy * dy);
  }
  for (int i = 0; i < 4; i++)
    if (!(fabs (cross2 (quad[i], quad[(i + 1) % 4], quad[(i + 2) % 4])) > COLLINEAR_EPS * scale))
      return FALSE;

  /* Heckbert's mapping of the unit square (a, b): (0,0), (1,0), (1,1), (0,1) -> corners 0..3. */
  sx = p0[0] - p1[0] + p2[0] - p3[0];
  sy = p0[1] - p1[1] + p2[1] - p3[1];
  den = (p1[0] - p2[0]) * (p3[1] - p2[1]) - (p3[0] - p2[0]) * (p1[1] - p2[1]);
  g = (sx * (p3[1] - p2[1]) - (p3[0] - p2[0]) * sy) / den;
  h = ((p1[0] - p2[0]) * sy - sx * (p1[1] - p2[1])) / den;
  M[0] = p1[0] - p0[0] + g * p1[0];
  M[1] = p3[0] - p0[0] + h * p3[0];
  M[2] = p0[0];
  M[3] = p1[1] - p0[1] + g * p1[1];
  M[4] = p3[1] - p0[1] + h * p3[1];
  M[5] = p0[1];
  M[6] = g;
  M[7] = h;
  M[8] = 1.0;

  /* Composed with a = (x + 1)/2, b = (1 - y)/2: H = M·S, S = [0.5 0 0.5; 0 -0.5 0.5; 0 0 1],
   * then scaled to H[8] = 1. */
  for (int r = 0; r < 3; r++) {
    double a = M[3 * r], b = M[3 * r + 1], c = M[3 * r + 2];
    H[3 * r] = 0.5 * a;
    H[3 * r + 1] = -0.5 * b;
    H[3 * r + 2] = 0.5 * (a + b) + c;
  }
  for (int k = 0; k < 8; k++)
    H[k] /= H[8];
  H[8] = 1.0;
  return TRUE;
}

gboolean
tp_maths_homography_4pt (const double src[4][2], const double dst[4][2], double H[9])
{
  double Hs[9], Hd[9], A[9], s;

  if (!tp_maths_quad_homography (src, Hs) || !tp_maths_quad_homography (dst, Hd))
    return FALSE;
  /* Hs⁻¹ up to scale: its adjugate. */
  A[0] = Hs[4] * Hs[8] - Hs[5] * Hs[7];
  A[1] = Hs[2] * Hs[7] - Hs[1] * Hs[8];
  A[2] = Hs[1] * Hs[5] - Hs[2] * Hs[4];
  A[3] = Hs[5] * Hs[6] - Hs[3] * Hs[8];
  A[4] = Hs[0] * Hs[8] - Hs[2] * Hs[6];
  A[5] = Hs[2] * Hs[3] - Hs[0] * Hs[5];
  A[6] = Hs[3] * Hs[7] - Hs[4] * Hs[6];
  A[7] = Hs[1] * Hs[6] - Hs[0] * Hs[7];
  A[8] = Hs[0] * Hs[4] - Hs[1] * Hs[3];
  for (int r = 0; r < 3; r++)
    for (int c = 0; c < 3; c++)
      H[3 * r + c] = Hd[3 * r] * A[c] + Hd[3 * r + 1] * A[3 + c] + Hd[3 * r + 2] * A[6 + c];
  s = H[8];
  if (!(fabs (s) > 0.0) || !isfinite (s))
    return FALSE;
  for (int k = 0; k < 8; k++)
    H[k] /= s;
  H[8] = 1.0;
  return TRUE;
}

void
tp_maths_homography_apply (const double H[9], double x, double y, double out[2])
{
  double w = H[6] * x + H[7] * y + H[8];
  out[0] = (H[0] * x + H[1] * y + H[2]) / w;
  out[1] = (H[3] * x + H[4] * y + H[5]) / w;
}

gboolean
tp_maths_quad_center (const double quad[4][2], double center[2])
{
  const double *a = quad[0], *b = quad[1], *c = quad[2], *d = quad[3];
  double r[2] = { c[0] - a[0], c[1] - a[1] }, s[2] = { d[0] - b[0], d[1] - b[1] };
  double den = r[0] * s[1] - r[1] * s[0];
  /* a + t·r = b + u·s */
  double t = ((b[0] - a[0]) * s[1] - (b[1] - a[1]) * s[0]) / den;
  double u = ((b[0] - a[0]) * r[1] - (b[1] - a[1]) * r[0]) / den;

  center[0] = a[0] + t * r[0];
  center[1] = a[1] + t * r[1];
  return fabs (den) > 0.0 && t >= 0.0 && t <= 1.0 && u >= 0.0 && u <= 1.0;
}

gboolean
tp_maths_quad_is_convex (const double quad[4][2], int *bad_corner)
{
  double area = 0.0;
  int sign;

  for (int i = 0; i < 4; i++)
    if (!isfinite (quad[i][0]) || !isfinite (quad[i][1])) {
      if (bad_corner != NULL)
        *bad_corner = 0;
      return FALSE;
    }
  /* Twice the signed area (shoelace), as the sum of the triangles 0-1-2 and 0-2-3. */
  area = cross2 (quad[0], quad[1], quad[2]) + cross2 (quad[0], quad[2], quad[3]);
  sign = area > 0.0 ? 1 : area < 0.0 ? -1 : 0;
  for (int i = 0; i < 4; i++) {
    double z = cross2 (quad[i], quad[(i + 1) % 4], quad[(i + 2) % 4]);
    int s = z > 0.0 ? 1 : z < 0.0 ? -1 : 0;
    if (s == 0 || s != sign) {
      if (bad_corner != NULL)
        *bad_corner = (i + 1) % 4;
      return FALSE;
    }
  }
  return TRUE;
}

/* ---- order statistics -------------------------------------------------------------------- */

/* a < b in the order ascending, NaN after +inf. */
static inline gboolean
less (double a, double b)
{
  return a < b || (isnan (b) && !isnan (a));
}

double
tp_maths_select (double *v, int n, int k)
{
  int lo = 0, hi = n - 1;

  g_return_val_if_fail (v != NULL && k >= 0 && k < n, NAN);
  /* Hoare partitioning around the middle element; the loop keeps v[lo..hi] holding the
   * k-th smallest, everything left of lo below it and right of hi above it. */
  while (lo < hi) {
    double pivot = v[lo + (hi - lo) / 2];
    int i = lo, j = hi;
    while (i <= j) {
      while (less (v[i], pivot))
        i++;
      while (less (pivot, v[j]))
        j--;
      if (i <= j) {
        double tmp = v[i];
        v[i++] = v[j];
        v[j--] = tmp;
      }
    }
    if (k <= j)
      hi = j;
    else if (k >= i)
      lo = i;
    else
      break;   /* j < k < i: v[k] equals the pivot */
  }
  return v[k];
}

double
tp_maths_median (double *v, int n)
{
  double upper, lower;

  if (n <= 0)
    return NAN;
  upper = tp_maths_select (v, n, n / 2);
  if (n % 2)
    return upper;
  /* After selection v[0 .. n/2 - 1] holds the lower half: the lower middle is its largest. */
  lower = v[0];
  for (int i = 1; i < n / 2; i++)
    if (less (lower, v[i]))
      lower = v[i];
  return 0.5 * (lower + upper);
}

/* ---- the frame's bloom ------------------------------------------------------------------- */

static gboolean
bloom_measured (double own, double sigma)
{
  return isfinite (own) && sigma > 0.0;
}

gboolean
tp_maths_pool_bloom (int n, const double *own, const double *sigma, double *pooled,
    double *shared_sd, double *own_sd)
{
  double sum_w = 0.0, sum_wd = 0.0, mean, sum_sq = 0.0, sum_var = 0.0, spread;
  int n_measured = 0;

  for (int i = 0; i < n; i++) {
    if (!bloom_measured (own[i], sigma[i]))
      continue;
    sum_w += 1.0 / (sigma[i] * sigma[i]);
    sum_wd += own[i] / (sigma[i] * sigma[i]);
    n_measured++;
  }
  if (n_measured == 0)
    return FALSE;
  mean = sum_wd / sum_w;
  for (int i = 0; i < n; i++) {
    if (!bloom_measured (own[i], sigma[i]))
      continue;
    sum_sq += (own[i] - mean) * (own[i] - mean);
    sum_var += sigma[i] * sigma[i];
  }
  /* Method of moments: the scatter beyond the noise. */
  spread = n_measured > 1 ? MAX (0.0, sum_sq / (n_measured - 1) - sum_var / n_measured)
      : INFINITY;

  for (int i = 0; i < n; i++) {
    /* pooled = (1 − keep)·mean + keep·own: its error is (1 − keep)·(the mean's, shared by
     * every tag, of variance 1/Σw) + keep·(the tag's own); the mean's share of the own error
     * is left out (small once a few tags measured). */
    double keep = 0.0;
    if (bloom_measured (own[i], sigma[i]))
      keep = isinf (spread) ? 1.0 : spread / (spread + sigma[i] * sigma[i]);
    pooled[i] = keep == 1.0 ? own[i] : mean + (keep > 0.0 ? (own[i] - mean) * keep : 0.0);
    if (shared_sd != NULL)
      shared_sd[i] = (1.0 - keep) / sqrt (sum_w);
    if (own_sd != NULL)
      own_sd[i] = keep > 0.0 ? keep * sigma[i] : 0.0;
  }
  return TRUE;
}

/* ---- poses ------------------------------------------------------------------------------- */

gboolean
tp_maths_pose_is_finite (const TpPose *p)
{
  for (int i = 0; i < 9; i++)
    if (!isfinite (p->R[i]))
      return FALSE;
  return isfinite (p->t[0]) && isfinite (p->t[1]) && isfinite (p->t[2]);
}

/* ---- small dense linear algebra ---------------------------------------------------------- */

/* Solves A·x = b in place (A n×n row-major, destroyed; b becomes x) by Gaussian elimination
 * with partial pivoting. FALSE if A is singular to working precision. */
gboolean
tp_maths_solve_linear (double *A, double *b, int n)
{
  double scale = 0.0;
  for (int i = 0; i < n * n; i++)
    scale = MAX (scale, fabs (A[i]));
  if (!(scale > 0.0))
    return FALSE;

  for (int c = 0; c < n; c++) {
    int piv = c;
    for (int r = c + 1; r < n; r++)
      if (fabs (A[r * n + c]) > fabs (A[piv * n + c]))
        piv = r;
    if (fabs (A[piv * n + c]) <= 1e-14 * scale)
      return FALSE;
    if (piv != c) {
      for (int k = 0; k < n; k++) {
        double tmp = A[c * n + k];
        A[c * n + k] = A[piv * n + k];
        A[piv * n + k] = tmp;
      }
      double tmp = b[c];
      b[c] = b[piv];
      b[piv] = tmp;
    }
    for (int r = c + 1; r < n; r++) {
      double f = A[r * n + c] / A[c * n + c];
      for (int k = c; k < n; k++)
        A[r * n + k] -= f * A[c * n + k];
      b[r] -= f * b[c];
    }
  }
  for (int r = n - 1; r >= 0; r--) {
    double s = b[r];
    for (int k = r + 1; k < n; k++)
      s -= A[r * n + k] * b[k];
    b[r] = s / A[r * n + r];
  }
  return TRUE;
}
