/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-profile.c — the frame's clipped edge profile and its tags' geometry, fitted together
 * (tp-profile.h says what and why).
 *
 * Unknowns: per tag its four corners (8, px), per pixel axis the profile's knots (NB values,
 * DN). A sample is one pixel row (a boundary nearer vertical, read along x) or column, at
 * 2·TP_PROFILE_HALF_PX + 1 pixels about where the current homography puts the boundary. Its
 * pixel i has the model E_axis(pol·(i − x_line)), x_line the boundary's crossing of the row,
 * pol +1 when white lies towards +i; E is linear between knots. The normal equations are an
 * arrowhead: the profile's block is banded (each pixel touches two knots, the curvature penalty
 * five), each tag's block is 8×8, and they couple. The profile is eliminated by banded
 * Cholesky solves (the Schur complement over the tags), then the tags' 8T × 8T system is
 * solved densely. Levenberg–Marquardt takes a step only when it lowers the cost. The curvature
 * weight starts stiff (SMOOTH_START) and is quartered each step down to SMOOTH: a free profile at
 * once would absorb the start's errors into its shape (each boundary's samples define it on
 * their own phase grid) and the geometry would stay where it started. SMOOTH was set on three
 * head-on poses at ×2 and ×4 and held on three others (tests/test-profile.c), then lowered
 * from 10 to 5: it biases z (a stiff profile misplaces the clip's kink, the same on every
 * edge), −0.32 → −0.14 µm on the worst of test-imaging's head-on poses without noise, at some
 * cost in x/y noise; 3 raised x/y past 0.05 µm at ×4. Quartering instead of halving took 13
 * steps down to 8 and changed no figure of the tests by more than 5 %. The start's
 * profile is the best one at the start's geometry, and no step moves a corner by more than
 * MAX_STEP_PX: where the boundaries sit at few sub-pixel phases, a profile binned from the
 * pixels is a staircase whose curvature penalty drove the first step, and that step threw a
 * noise-free tag's corners 1e11 px away (tests/test-profile.c, test_one_tag). */
#include "tp-profile.h"

#include <math.h>
#include <string.h>

#include <tagpose/tp-error.h>
#include <tagpose/tp-refine.h>
#include "tp-maths.h"

#define HALF TP_PROFILE_HALF_PX
#define N_PIX (2 * HALF + 1)
#define U_MAX (HALF + 1.0)                       /* the profile's reach, px */
#define NB ((int) (2.0 * U_MAX / TP_PROFILE_KNOT_PX + 0.5) + 1)
#define CELL_FROM 0.3                            /* the middle of each module's boundary: */
#define CELL_TO 0.7                              /* away from the modules' corners */
#define SMOOTH 5                                /* curvature weight, per DN² of residual */
#define SMOOTH_START 1e4                         /* continuation: from a stiff profile */
#define SMOOTH_RATE 0.25                         /* per step, down to SMOOTH */
#define DAMPING 0.1                              /* Levenberg's, relative to the diagonal */
#define MAX_ITERATIONS 100
#define MAX_ATTEMPTS 8                           /* damping raised tenfold each */
#define CONVERGED_PX 1e-4
#define MAX_STEP_PX 0.25                         /* the longest corner step taken */
#define STEP_PX 1e-3                             /* for the corners' finite differences */
#define MIN_SAMPLES 16

/* Tag @k's homography with its corners unmoved, within homographies()'s @Hs. */
#define UNMOVED(Hs, k) ((Hs) + 9 * (9 * (k) + 8))
#define MAX_RMS_SHARE 0.05                       /* of the pixels' span: the model holds */

/* One pixel row or column across a boundary. */
typedef struct {
  int tag;
  int axis;              /* 0: read along x (row @q), 1: along y (column @q) */
  double T0[2], T1[2];   /* the boundary's grid line in the tag square, end to end */
  int pol;               /* +1: white towards +i */
  int q;                 /* the row (axis 0) or column (axis 1) */
  int i0;                /* first pixel along it */
  double P0[2], D[2];    /* the window's middle pixel in ideal pixels, and the ideal-pixel step
                            of one image pixel along the axis there (the lens is affine over
                            the window) */
  double v[N_PIX];       /* the pixels, DN */
} Sample;

/* Where the boundary, the ideal-pixel line through @H(T0), @H(T1), crosses the sample's row
 * (axis 0) or column (axis 1), in image pixels along it. */
static double
crossing (const double H[9], const Sample *s)
{
  double a[2], b[2], e[2];

  tp_maths_homography_apply (H, s->T0[0], s->T0[1], a);
  tp_maths_homography_apply (H, s->T1[0], s->T1[1], b);
  e[0] = b[0] - a[0];
  e[1] = b[1] - a[1];
  /* P0 + t·D on the line: e × (P0 + t·D − a) = 0 */
  return s->i0 + HALF + (e[0] * (a[1] - s->P0[1]) - e[1] * (a[0] - s->P0[0]))
      / (e[0] * s->D[1] - e[1] * s->D[0]);
}

/* Ideal pixels → image pixels (adds @cam's distortion; NULL: the same), @n points in place. */
static void
ideal_to_image (const TpCamera *cam, double *pts, int n)
{
  double *rays;

  if (cam == NULL)
    return;
  rays = g_new (double, 3 * n);
  for (int i = 0; i < n; i++) {
    rays[3 * i] = (pts[2 * i] - cam->K[2]) / cam->K[0];
    rays[3 * i + 1] = (pts[2 * i + 1] - cam->K[5]) / cam->K[4];
    rays[3 * i + 2] = 1.0;
  }
  tp_camera_project (cam, NULL, rays, n, pts);
  g_free (rays);
}

/* The samples of tag @t (index @k; its corners in ideal pixels) into @out (grown), their
 * P0 and D left for set_lens. FALSE when its homography is degenerate. */
static gboolean
tag_samples (const guint8 *data, int width, int height, int stride, int bits, const TpCamera *cam,
    const double corners[4][2], const TpProfileTag *t, int k, GArray *out)
{
  const int w = t->width_at_border;
  double H[9];

  if (!tp_quad_homography (corners, H))
    return FALSE;
  for (int family = 0; family < 2; family++)       /* 0: tag lines X = const, 1: Y = const */
    for (int j = 0; j <= w; j++) {
      const double L = -1.0 + 2.0 * j / w;
      double T0[2], T1[2], AB[2][2];
      int axis;
      T0[family] = T1[family] = L;
      T0[1 - family] = -1.0;
      T1[1 - family] = 1.0;
      tp_maths_homography_apply (H, T0[0], T0[1], AB[0]);
      tp_maths_homography_apply (H, T1[0], T1[1], AB[1]);
      ideal_to_image (cam, &AB[0][0], 2);
      /* A boundary nearer vertical is read along rows. */
      axis = fabs (AB[1][1] - AB[0][1]) >= fabs (AB[1][0] - AB[0][0]) ? 0 : 1;
      for (int m = 0; m < w; m++) {
        /* The modules before (−) and after (+) the line in cell m; outside is white. */
        const int bx0 = family == 0 ? j - 1 : m, by0 = family == 0 ? m : j - 1;
        const int bx1 = family == 0 ? j : m, by1 = family == 0 ? m : j;
        const gboolean w0 = bx0 < 0 || by0 < 0 || t->modules[by0 * w + bx0] != 0;
        const gboolean w1 = bx1 >= w || by1 >= w || t->modules[by1 * w + bx1] != 0;
        double P[2], C[2][2], lo, hi, probe[2][2];
        int pol;
        if (w0 == w1)
          continue;
        /* Which way along the run is white: the image of a point a little to its side. */
        P[family] = L + (w1 ? 0.25 : -0.25) * 2.0 / w;
        P[1 - family] = -1.0 + (m + 0.5) * 2.0 / w;
        tp_maths_homography_apply (H, P[0], P[1], probe[0]);
        P[family] = L;
        tp_maths_homography_apply (H, P[0], P[1], probe[1]);
        ideal_to_image (cam, &probe[0][0], 2);
        pol = probe[0][axis] > probe[1][axis] ? 1 : -1;
        /* The middle of the cell along the line. */
        P[1 - family] = -1.0 + (m + CELL_FROM) * 2.0 / w;
        tp_maths_homography_apply (H, P[0], P[1], C[0]);
        P[1 - family] = -1.0 + (m + CELL_TO) * 2.0 / w;
        tp_maths_homography_apply (H, P[0], P[1], C[1]);
        ideal_to_image (cam, &C[0][0], 2);
        lo = MIN (C[0][1 - axis], C[1][1 - axis]);
        hi = MAX (C[0][1 - axis], C[1][1 - axis]);
        for (int q = (int) ceil (lo); q <= (int) floor (hi); q++) {
          Sample s;
          /* Where the image of the cell's middle crosses the row: straight enough here. */
          const double x = C[0][axis] + (C[1][axis] - C[0][axis]) * (q - C[0][1 - axis])
              / (C[1][1 - axis] - C[0][1 - axis]);
          s.tag = k;
          s.axis = axis;
          memcpy (s.T0, T0, sizeof T0);
          memcpy (s.T1, T1, sizeof T1);
          s.pol = pol;
          s.q = q;
          s.i0 = (int) lround (x) - HALF;
          if (q < 0 || q >= (axis == 0 ? height : width) || s.i0 < 0
              || s.i0 + N_PIX > (axis == 0 ? width : height))
            continue;
          for (int d = 0; d < N_PIX; d++) {
            const int px = axis == 0 ? s.i0 + d : q, py = axis == 0 ? q : s.i0 + d;
            const guint8 *row = data + (gsize) py * stride;
            s.v[d] = bits == 0 ? row[px] : ((const guint16 *) row)[px];
          }
          g_array_append_val (out, s);
        }
      }
    }
  return TRUE;
}

/* Each sample's window middle in ideal pixels and the ideal step of one pixel along its axis
 * (@cam NULL: the image pixels themselves). */
static void
set_lens (const TpCamera *cam, GArray *samples)
{
  const guint n = samples->len;
  double *pts;

  if (cam == NULL) {
    for (guint s = 0; s < n; s++) {
      Sample *sm = &g_array_index (samples, Sample, s);
      const int ic = sm->i0 + HALF;
      sm->P0[0] = sm->axis == 0 ? ic : sm->q;
      sm->P0[1] = sm->axis == 0 ? sm->q : ic;
      sm->D[0] = sm->axis == 0 ? 1.0 : 0.0;
      sm->D[1] = sm->axis == 0 ? 0.0 : 1.0;
    }
    return;
  }
  pts = g_new (double, 6 * (gsize) n);   /* the middle and a pixel either side */
  for (guint s = 0; s < n; s++) {
    const Sample *sm = &g_array_index (samples, Sample, s);
    for (int e = -1; e <= 1; e++) {
      double *p = pts + 6 * s + 2 * (e + 1);
      const double ic = sm->i0 + HALF + e;
      p[0] = sm->axis == 0 ? ic : sm->q;
      p[1] = sm->axis == 0 ? sm->q : ic;
    }
  }
  tp_camera_undistort_points (cam, pts, 3 * (int) n, pts);
  for (guint s = 0; s < n; s++) {
    Sample *sm = &g_array_index (samples, Sample, s);
    const double *p = pts + 6 * s;
    memcpy (sm->P0, p + 2, sizeof sm->P0);
    sm->D[0] = 0.5 * (p[4] - p[0]);
    sm->D[1] = 0.5 * (p[5] - p[1]);
  }
  g_free (pts);
}

/* The widest circular span of sub-pixel phase, px, that none of @samples' boundaries (at the
 * homographies @Hs) sits at, PHASE_BINS bins per pixel, the worse of the two axes. */
#define PHASE_BINS 20
static double
phase_gap (const GArray *samples, const double *Hs)
{
  guint count[2][PHASE_BINS] = { { 0 } };
  double worst = 0.0;

  for (guint s = 0; s < samples->len; s++) {
    const Sample *sm = &g_array_index (samples, Sample, s);
    const double x = sm->pol * crossing (UNMOVED (Hs, sm->tag), sm);
    const int b = (int) floor ((x - floor (x)) * PHASE_BINS) % PHASE_BINS;
    count[sm->axis][b]++;
  }
  for (int a = 0; a < 2; a++) {
    int run = 0, longest = 0;
    for (int b = 0; b < 2 * PHASE_BINS; b++) {
      run = count[a][b % PHASE_BINS] == 0 ? run + 1 : 0;
      longest = MAX (longest, MIN (run, PHASE_BINS));
    }
    worst = MAX (worst, (double) longest / PHASE_BINS);
  }
  return worst;
}

/* The knot left of distance @u and the weight of the one right of it. */
static inline int
knot (double u, double *f)
{
  const double x = (u + U_MAX) / TP_PROFILE_KNOT_PX;
  int k = (int) floor (x);

  k = CLAMP (k, 0, NB - 2);
  *f = CLAMP (x - k, 0.0, 1.0);
  return k;
}

/* Banded Cholesky of the symmetric @A (n×n, band @p: A[i][j] = band[i][j − i + p] for
 * |i − j| <= p, stored (2p + 1) per row) in place into its lower factor; FALSE when not
 * positive definite. */
#define BAND 2
static gboolean
band_cholesky (double *a, int n)
{
  const int wd = 2 * BAND + 1;

  for (int i = 0; i < n; i++)
    for (int j = MAX (0, i - BAND); j <= i; j++) {
      double sum = a[i * wd + j - i + BAND];
      for (int k = MAX (0, i - BAND); k < j; k++)
        sum -= a[i * wd + k - i + BAND] * a[j * wd + k - j + BAND];
      if (i == j) {
        if (!(sum > 0.0))
          return FALSE;
        a[i * wd + BAND] = sqrt (sum);
      } else
        a[i * wd + j - i + BAND] = sum / a[j * wd + BAND];
    }
  return TRUE;
}

/* Solves L·Lᵀ·x = b in place for the factor of band_cholesky. */
static void
band_solve (const double *a, int n, double *b)
{
  const int wd = 2 * BAND + 1;

  for (int i = 0; i < n; i++) {
    double sum = b[i];
    for (int k = MAX (0, i - BAND); k < i; k++)
      sum -= a[i * wd + k - i + BAND] * b[k];
    b[i] = sum / a[i * wd + BAND];
  }
  for (int i = n - 1; i >= 0; i--) {
    double sum = b[i];
    for (int k = i + 1; k <= MIN (n - 1, i + BAND); k++)
      sum -= a[k * wd + i - k + BAND] * b[k];
    b[i] = sum / a[i * wd + BAND];
  }
}

/* The homographies of the @n tags at corners @theta (8 each) and with each corner coordinate
 * moved by STEP_PX: @Hs[9·(9k + p)], p = 8 unmoved (UNMOVED). FALSE when one is degenerate. */
static gboolean
homographies (const double *theta, int n, double *Hs)
{
  for (int k = 0; k < n; k++)
    for (int p = 0; p <= 8; p++) {
      double c[8];
      memcpy (c, theta + 8 * k, sizeof c);
      if (p < 8)
        c[p] += STEP_PX;
      if (!tp_quad_homography ((const double (*)[2]) c, Hs + 9 * (9 * k + p)))
        return FALSE;
    }
  return TRUE;
}

/* The profile's curvature penalty, SMOOTH·Σ (E[q−1] − 2E[q] + E[q+1])² over both axes. */
static double
penalty (const double *E, double smooth)
{
  double sum = 0.0;

  for (int a = 0; a < 2; a++)
    for (int q = 1; q < NB - 1; q++) {
      const double dd = E[a * NB + q - 1] - 2.0 * E[a * NB + q] + E[a * NB + q + 1];
      sum += dd * dd;
    }
  return smooth * sum;
}

/* The pixels' Σ r² at the unmoved homographies of @Hs and profile @E. */
static double
residual_sum (const GArray *samples, const double *Hs, const double *E)
{
  double sum = 0.0;

  for (guint s = 0; s < samples->len; s++) {
    const Sample *sm = &g_array_index (samples, Sample, s);
    const double x = crossing (UNMOVED (Hs, sm->tag), sm);
    const double *Ea = E + sm->axis * NB;
    for (int d = 0; d < N_PIX; d++) {
      double f;
      const int kk = knot (sm->pol * (sm->i0 + d - x), &f);
      const double r = sm->v[d] - ((1.0 - f) * Ea[kk] + f * Ea[kk + 1]);
      sum += r * r;
    }
  }
  return sum;
}

/* One pixel's share of the profile's normal equations: weights 1 − @f and @f on knots @kk and
 * @kk + 1 into the band @npp of its axis, and @value times them into @rhs. */
static inline void
add_pixel (double *npp, double *rhs, int kk, double f, double value)
{
  rhs[kk] += (1.0 - f) * value;
  rhs[kk + 1] += f * value;
  npp[kk * (2 * BAND + 1) + BAND] += (1.0 - f) * (1.0 - f);
  npp[(kk + 1) * (2 * BAND + 1) + BAND] += f * f;
  npp[(kk + 1) * (2 * BAND + 1) + BAND - 1] += (1.0 - f) * f;   /* (kk + 1, kk) */
  npp[kk * (2 * BAND + 1) + BAND + 1] += (1.0 - f) * f;         /* (kk, kk + 1) */
}

/* The curvature penalty's normal equations, @smooth·DᵀD, added to the band @npp of one axis and,
 * unless @Ea is NULL, its gradient at @Ea, −@smooth·DᵀD·Ea, to @gp. */
static void
add_penalty (double *npp, double *gp, const double *Ea, double smooth)
{
  static const double c[3] = { 1.0, -2.0, 1.0 };

  for (int q = 1; q < NB - 1; q++) {
    const double dd = Ea != NULL ? Ea[q - 1] - 2.0 * Ea[q] + Ea[q + 1] : 0.0;
    for (int u = 0; u < 3; u++) {
      if (Ea != NULL)
        gp[q - 1 + u] -= smooth * c[u] * dd;
      for (int v = 0; v < 3; v++)
        npp[(q - 1 + u) * (2 * BAND + 1) + (v - u) + BAND] += smooth * c[u] * c[v];
    }
  }
}

/* The profile @E (2·NB) that minimises the pixels' Σ r² plus the curvature penalty at @smooth
 * with the boundaries where the unmoved homographies of @Hs put them; @band is scratch
 * (2·NB·(2·BAND + 1)). FALSE when the system is singular. */
static gboolean
profile_alone (const GArray *samples, const double *Hs, double smooth, double *band, double *E)
{
  memset (band, 0, sizeof (double) * 2 * NB * (2 * BAND + 1));
  memset (E, 0, sizeof (double) * 2 * NB);
  for (guint s = 0; s < samples->len; s++) {
    const Sample *sm = &g_array_index (samples, Sample, s);
    const double x = crossing (UNMOVED (Hs, sm->tag), sm);
    double *npp = band + sm->axis * NB * (2 * BAND + 1), *rhs = E + sm->axis * NB;
    for (int d = 0; d < N_PIX; d++) {
      double f;
      const int kk = knot (sm->pol * (sm->i0 + d - x), &f);
      add_pixel (npp, rhs, kk, f, sm->v[d]);
    }
  }
  for (int a = 0; a < 2; a++) {
    double *npp = band + a * NB * (2 * BAND + 1);
    add_penalty (npp, NULL, NULL, smooth);
    for (int q = 0; q < NB; q++)
      npp[q * (2 * BAND + 1) + BAND] += 1e-9;
    if (!band_cholesky (npp, NB))
      return FALSE;
    band_solve (npp, NB, E + a * NB);
  }
  return TRUE;
}

gboolean
tp_profile_fit (const void *data, int width, int height, int stride, int bits,
    const TpCamera *camera, TpProfileTag *tags, int n, TpProfileStats *stats, GError **error)
{
  GArray *samples = g_array_new (FALSE, FALSE, sizeof (Sample));
  double *ideal0 = NULL;   /* the start's corners in ideal pixels */
  const int nt = 8 * n;
  double *theta = NULL, *E = NULL, *Ntt = NULL, *Ntp = NULL, *Npt = NULL, *Npp = NULL, *gt = NULL;
  double *Hs = NULL, *Y = NULL, *y = NULL, rms = NAN, last = INFINITY;
  double *Ntt0 = NULL, *Npp0 = NULL, *gt0 = NULL, *gp0 = NULL, *theta1 = NULL, *E1 = NULL;
  double *Hs1 = NULL, gap = NAN;
  gboolean ok = FALSE;
  int it = 0;

  if (data == NULL || tags == NULL || n <= 0 || width < 2 || height < 2 || bits < 0 || bits > 16
      || stride < width * (bits == 0 ? 1 : 2)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "profile fit: bad arguments");
    goto out;
  }
  if (camera != NULL && !tp_camera_has_distortion (camera))
    camera = NULL;
  ideal0 = g_new (double, nt);
  for (int k = 0; k < n; k++) {
    if (camera != NULL)
      tp_camera_undistort_points (camera, &tags[k].corners[0][0], 4, ideal0 + 8 * k);
    else
      memcpy (ideal0 + 8 * k, tags[k].corners, 8 * sizeof (double));
    if (tags[k].modules == NULL || tags[k].width_at_border < 3 || tags[k].width_at_border > 16
        || !tag_samples (data, width, height, stride, bits, camera,
            (const double (*)[2]) (ideal0 + 8 * k), &tags[k], k, samples)) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "profile fit: tag %d has no usable quad or module map", k);
      goto out;
    }
  }
  if (samples->len < MIN_SAMPLES) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "profile fit: %u pixel rows across boundaries, too few", samples->len);
    goto out;
  }
  set_lens (camera, samples);

  theta = g_memdup2 (ideal0, sizeof (double) * nt);
  E = g_new0 (double, 2 * NB);
  Hs = g_new (double, 9 * 9 * n);
  Ntt = g_new (double, (gsize) nt * nt);
  Ntp = g_new (double, (gsize) 2 * nt * NB);
  Npt = g_new (double, (gsize) 2 * nt * NB);
  Npp = g_new (double, 2 * NB * (2 * BAND + 1));
  gt = g_new (double, nt);
  Y = g_new (double, (gsize) 2 * nt * NB);
  y = g_new (double, 2 * NB);

  /* The start: the profile that fits the pixels best at the start's boundaries, as stiff as
   * the continuation starts. (A profile binned from the pixels is a staircase where the
   * boundaries sit at few phases, and its curvature penalty would drive the first steps.) */
  if (!homographies (theta, n, Hs))
    goto degenerate;
  gap = phase_gap (samples, Hs);
  if (!profile_alone (samples, Hs, SMOOTH_START, Npp, E))
    goto degenerate;

  /* Levenberg–Marquardt: a step is taken only when it lowers the cost (pixels' Σ r² plus the
   * penalty); otherwise the damping grows tenfold and the step is tried again. */
  {
    const gsize band_size = 2 * NB * (2 * BAND + 1);
    double lambda = DAMPING, smooth = SMOOTH_START;

    Ntt0 = g_new (double, (gsize) nt * nt);
    Npp0 = g_new (double, band_size);
    gt0 = g_new (double, nt);
    gp0 = g_new (double, 2 * NB);
    theta1 = g_new (double, nt);
    E1 = g_new (double, 2 * NB);
    Hs1 = g_new (double, 9 * 9 * n);
    for (it = 0; it < MAX_ITERATIONS; it++) {
      double sum_sq = 0.0, cost, move = 0.0;
      gboolean accepted = FALSE;

      memset (Ntt0, 0, sizeof (double) * (gsize) nt * nt);
      memset (Npt, 0, sizeof (double) * (gsize) 2 * nt * NB);
      memset (Npp0, 0, sizeof (double) * band_size);
      memset (gt0, 0, sizeof (double) * nt);
      memset (gp0, 0, sizeof (double) * 2 * NB);
      for (guint s = 0; s < samples->len; s++) {
        const Sample *sm = &g_array_index (samples, Sample, s);
        const double *Hk = Hs + 9 * 9 * sm->tag;   /* its 9 homographies */
        const double x = crossing (UNMOVED (Hs, sm->tag), sm);
        double dx[8];
        double *ntt = Ntt0 + (gsize) (8 * sm->tag) * nt + 8 * sm->tag;
        /* knot-major while summing: a pixel's 8 terms share a cache line */
        double *npt = Npt + (gsize) sm->axis * nt * NB + 8 * sm->tag;
        double *npp = Npp0 + sm->axis * NB * (2 * BAND + 1);
        const double *Ea = E + sm->axis * NB;
        double slope_sq = 0.0, slope_r = 0.0;
        for (int p = 0; p < 8; p++)
          dx[p] = (crossing (Hk + 9 * p, sm) - x) / STEP_PX;
        /* dm/dθ = E'·du/dθ = −pol·E'·dx/dθ, u = pol·(i − x): the corners' Jacobian of a pixel is
         * the sample's dx/dθ times a number, so their normal equations are summed per sample. */
        for (int d = 0; d < N_PIX; d++) {
          double f, r, slope, g;
          const int kk = knot (sm->pol * (sm->i0 + d - x), &f);
          const double m = (1.0 - f) * Ea[kk] + f * Ea[kk + 1];
          slope = (Ea[kk + 1] - Ea[kk]) / TP_PROFILE_KNOT_PX;
          r = sm->v[d] - m;
          sum_sq += r * r;
          g = -slope * sm->pol;
          slope_sq += g * g;
          slope_r += g * r;
          for (int p = 0; p < 8; p++) {
            npt[(gsize) kk * nt + p] += g * dx[p] * (1.0 - f);
            npt[(gsize) (kk + 1) * nt + p] += g * dx[p] * f;
          }
          add_pixel (npp, gp0 + sm->axis * NB, kk, f, r);
        }
        for (int p = 0; p < 8; p++) {
          gt0[8 * sm->tag + p] += dx[p] * slope_r;
          for (int q = 0; q < 8; q++)
            ntt[p * nt + q] += slope_sq * dx[p] * dx[q];
        }
      }
      for (int a = 0; a < 2; a++)
        for (int q = 0; q < NB; q++)
          for (int i = 0; i < nt; i++)
            Ntp[(gsize) a * nt * NB + (gsize) i * NB + q] = Npt[(gsize) a * nt * NB + (gsize) q * nt + i];
      cost = sum_sq + penalty (E, smooth);
      /* The curvature penalty's share. */
      for (int a = 0; a < 2; a++)
        add_penalty (Npp0 + a * NB * (2 * BAND + 1), gp0 + a * NB, E + a * NB, smooth);
      for (int attempt = 0; attempt < MAX_ATTEMPTS && !accepted; attempt++, lambda *= 10.0) {
        double trial;
        memcpy (Ntt, Ntt0, sizeof (double) * (gsize) nt * nt);
        memcpy (Npp, Npp0, sizeof (double) * band_size);
        memcpy (gt, gt0, sizeof (double) * nt);
        for (int i = 0; i < nt; i++)
          Ntt[i * nt + i] *= 1.0 + lambda;
        for (int i = 0; i < 2 * NB; i++)
          Npp[i * (2 * BAND + 1) + BAND] = Npp[i * (2 * BAND + 1) + BAND] * (1.0 + lambda)
              + 1e-9;
        /* Eliminate the profile: S = Ntt − Σ Ntp·Npp⁻¹·Npt, rhs = gt − Σ Ntp·Npp⁻¹·gp. */
        for (int a = 0; a < 2; a++) {
          double *npp = Npp + a * NB * (2 * BAND + 1);
          if (!band_cholesky (npp, NB))
            goto degenerate;
          memcpy (y + a * NB, gp0 + a * NB, NB * sizeof (double));
          band_solve (npp, NB, y + a * NB);
          for (int i = 0; i < nt; i++) {
            double *yi = Y + (gsize) a * nt * NB + (gsize) i * NB;
            memcpy (yi, Ntp + (gsize) a * nt * NB + (gsize) i * NB, NB * sizeof (double));
            band_solve (npp, NB, yi);
          }
        }
        for (int i = 0; i < nt; i++)
          for (int a = 0; a < 2; a++) {
            const double *ni = Ntp + (gsize) a * nt * NB + (gsize) i * NB;
            for (int q = 0; q < NB; q++)
              gt[i] -= ni[q] * y[a * NB + q];
            for (int j = 0; j <= i; j++) {
              const double *yj = Y + (gsize) a * nt * NB + (gsize) j * NB;
              double sum = 0.0;
              for (int q = 0; q < NB; q++)
                sum += ni[q] * yj[q];
              Ntt[i * nt + j] -= sum;
              if (j != i)
                Ntt[j * nt + i] = Ntt[i * nt + j];
            }
          }
        if (!tp_maths_solve_linear (Ntt, gt, nt))
          goto degenerate;
        /* gt is the corners' step; the profile's is y − Y·step. */
        move = 0.0;
        for (int i = 0; i < nt; i++) {
          theta1[i] = theta[i] + gt[i];
          move = MAX (move, fabs (gt[i]));
        }
        for (int a = 0; a < 2; a++)
          for (int q = 0; q < NB; q++) {
            double step = y[a * NB + q];
            for (int i = 0; i < nt; i++)
              step -= Y[(gsize) a * nt * NB + (gsize) i * NB + q] * gt[i];
            E1[a * NB + q] = E[a * NB + q] + step;
          }
        /* A trust region: the start is within a fraction of a pixel, so a longer step is the
         * linearisation failing (a profile still free to absorb it), not progress. */
        if (!isfinite (move) || move > MAX_STEP_PX || !homographies (theta1, n, Hs1))
          continue;
        trial = residual_sum (samples, Hs1, E1) + penalty (E1, smooth);
        if (trial < cost) {
          double *swap;
          swap = theta; theta = theta1; theta1 = swap;
          swap = E; E = E1; E1 = swap;
          swap = Hs; Hs = Hs1; Hs1 = swap;
          accepted = TRUE;
          lambda = MAX (lambda * 0.03, 1e-6);   /* ×10 by the loop's increment */
        }
      }
      if (smooth > SMOOTH) {
        /* Continuation: a stiff profile first, so that the geometry explains what it can. */
        smooth = MAX (SMOOTH, smooth * SMOOTH_RATE);
        continue;
      }
      if (!accepted) {
        last = 0.0;   /* no step lowers the cost: at its minimum */
        break;
      }
      last = move;
      if (move < CONVERGED_PX) {
        it++;
        break;
      }
    }
  }
  if (!(last < CONVERGED_PX * 10.0)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "profile fit: still moving %.2g px after %d steps", last, it);
    goto out;
  }
  /* Whether the model holds: the pixels must sit on the profile (sharp drawn edges, or light
   * that differs from tag to tag, do not), and the fit must end below where the start's
   * corners with their best profile are (the continuation can lead elsewhere on a flat cost). */
  {
    double start_cost, fit_sum, span = INFINITY;
    memcpy (theta1, ideal0, sizeof (double) * nt);
    if (!homographies (theta1, n, Hs1) || !profile_alone (samples, Hs1, SMOOTH, Npp, E1))
      goto degenerate;
    start_cost = residual_sum (samples, Hs1, E1) + penalty (E1, SMOOTH);
    fit_sum = residual_sum (samples, Hs, E);
    if (fit_sum + penalty (E, SMOOTH) >= start_cost) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "profile fit: ended no better than its start");
      goto out;
    }
    rms = sqrt (fit_sum / ((double) samples->len * N_PIX));
    {
      double lo[2] = { INFINITY, INFINITY }, hi[2] = { -INFINITY, -INFINITY };
      for (guint s = 0; s < samples->len; s++) {
        const Sample *sm = &g_array_index (samples, Sample, s);
        for (int d = 0; d < N_PIX; d++) {
          lo[sm->axis] = MIN (lo[sm->axis], sm->v[d]);
          hi[sm->axis] = MAX (hi[sm->axis], sm->v[d]);
        }
      }
      span = MIN (hi[0] - lo[0], hi[1] - lo[1]);
    }
    if (!(rms <= MAX_RMS_SHARE * span)) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "profile fit: the pixels are %.1f DN off the profile, over %.0f %% of the edges' "
          "%.0f DN: one smooth profile does not describe these edges", rms,
          100.0 * MAX_RMS_SHARE, span);
      goto out;
    }
  }
  ideal_to_image (camera, theta, 4 * n);
  for (int k = 0; k < n; k++)
    memcpy (tags[k].corners, theta + 8 * k, 8 * sizeof (double));
  if (stats != NULL) {
    stats->iterations = it;
    stats->n_samples = (int) samples->len;
    stats->rms_dn = rms;
    stats->last_move_px = last;
    stats->phase_gap_px = gap;
  }
  ok = TRUE;
  goto out;

degenerate:
  g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
      "profile fit: the system became degenerate at step %d", it);
out:
  g_array_unref (samples);
  g_free (ideal0);
  g_free (theta);
  g_free (E);
  g_free (Hs);
  g_free (Ntt);
  g_free (Ntp);
  g_free (Npt);
  g_free (Npp);
  g_free (gt);
  g_free (Y);
  g_free (y);
  g_free (Ntt0);
  g_free (Npp0);
  g_free (gt0);
  g_free (gp0);
  g_free (theta1);
  g_free (E1);
  g_free (Hs1);
  return ok;
}
