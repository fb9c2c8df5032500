/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-refine.c — sub-pixel quad refinement: per-sample step centroids, TLS lines, intersections.
 *
 * Geometry lives in "ideal" pixels (distortion removed, tp_camera_undistort_points), where the
 * tag's edges are straight. Each edge of the current quad is sampled along its length, away
 * from the corners; the homography of the quad gives the module size across the edge.
 *
 * Locating the edge. At each sample a run of pixel-spaced points c + k·a goes along the pixel
 * axis a nearest to the edge normal (the row for a steep edge, the column for a flat one), read
 * bilinearly; along a row the interpolation weights are the same at every point. Its middle,
 * k = -n..n, is the window: trapezoidal sum S and rise R = I(n) - I(-n) (outer minus inner
 * end). Pairs of points at ±k in the middle of the two border modules (the black border inside,
 * the white ring outside; swapped for reversed-border families) give the mid-level m, fitted
 * along the edge as a straight line (illumination). The offset of the edge along ±a is
 *   e = (2n·m - S) / R,
 * a Newton step towards S = 2n·m, which holds when the window is centred on the step. That
 * root is exact for a straight edge in an area-sampled image under any symmetric blur, at any
 * angle and sub-pixel phase: with unit steps the trapezoidal sum of the interpolated row is the
 * plain sum of its pixels once the blur has died out at the window's ends, a pixel is its area
 * coverage, so the sum is where the edge crosses the row's centre line; interpolating between
 * two rows and blurring across rows only average crossings of a straight line symmetrically.
 * Centred, the result also does not depend on R, nor to first order on the window being
 * truncated; the passes re-centre the windows. (The 50 % crossing of a linearly interpolated
 * profile, or a window read along the normal, keeps a phase error of up to ~0.04 px or
 * ~0.01 px per sample, which does not average out along an axis-aligned edge.)
 *
 * The levels must come from the flat of the border modules: m is off by whatever blur from the
 * next edges (the data bits) reaches them, and e by 2n/R times that. Modules narrower than
 * twice the blur allowance have no flat; they are read in their middle and averaged along the
 * edge, and the accuracy degrades (0.005 px RMS at 5.5 px per module, 0.02 px at 4.5 px, for
 * a 0.8 px blur).
 */
#include <tagpose/tp-refine.h>

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <tagpose/tp-error.h>
#include "tp-family.h"
#include "tp-maths.h"

#define DEFAULT_WIDTH_AT_BORDER 8.0   /* tag36h11 */
#define DEFAULT_MAX_HALFWIDTH_PX 3.0  /* 3.5 sigma of a 0.8 px blur and the pixel box */
#define DEFAULT_SAMPLE_STEP_PX 1.5
#define DEFAULT_END_MODULES 0.5
#define DEFAULT_MIN_CONTRAST 10.0
#define DEFAULT_MAX_PASSES 2

#define MIN_MODULE_PX 2.5             /* below this the window (0.4 module) is under a pixel */
#define WINDOW_MODULES 0.4            /* keeps the window off the next module edge */
#define WINDOW_MAX_HALF 15            /* run steps: TP_REFINE_MAX_HALFWIDTH_PX · sqrt 2 */
#define LEVEL_MODULES 0.5             /* levels around the middle of the border modules, */
#define LEVEL_SPREAD_MODULES 0.3      /* over this much of them, */
#define MAX_LEVEL_PAIRS 8             /* in at most this many points per sample and side */
#define CONVERGED_PX 1e-4
#define NEXT_MOVE_PX 1e-5             /* or the next pass would move less than this */
#define EXTRA_PASSES TP_REFINE_EXTRA_PASSES
#define SETTLED_FRACTION 0.05         /* settled: the last pass moved less than this of the window */
#define SEED_MODULES TP_REFINE_SEED_MODULES
#define INNER_MAX_PASSES 4            /* inner border edges: re-centring passes, */
#define INNER_CONVERGED_PX 1e-3       /* until the window moves less than this */
#define MIN_RISE_FRACTION 0.25        /* a window that holds less of the step is too short */
#define MIN_SAMPLES 4                 /* per edge, before and after rejection */
#define REJECT_SIGMAS 3.0
#define MAD_TO_SIGMA 1.4826
#define REJECT_FLOOR_PX 1e-3          /* noise-free edges: do not cut into quantisation ripple */

/* Corner i of the tag square [-1, 1]² in libapriltag's order. */
static const double tag_corner[4][2] = { { -1, 1 }, { 1, 1 }, { 1, -1 }, { -1, -1 } };

/* A borrowed 8- or 16-bit image. */
typedef struct {
  const guint8 *data;
  int width, height;
  gssize stride;          /* pixels per row */
  gboolean wide;          /* 16-bit pixels (host order) */
  double scale;           /* 8-bit DN per pixel value: 1, or 255 / (2^bits - 1) when wide */
} Plane;

/* A line n·p = c with |n| = 1, in ideal pixels. */
typedef struct {
  double n[2];
  double c;
} Line;

/* One edge sample. */
typedef struct {
  double t;           /* position along the edge, 0..1 from corner i to corner i + 1 */
  double centre[2];   /* on the current line, ideal px */
  double ideal_step[2]; /* ideal px per image px along the run, inner to outer side */
  double sum;         /* S: trapezoidal sum over the window, DN·px */
  double rise;        /* R: outer minus inner end of the window, DN */
  double inner, outer;  /* means of the level points on either side, DN */
  double point[2];    /* located edge point, ideal px */
  double noise_w0;    /* Σ w² over the window's unclipped pixels (w: a pixel's weight in S) */
  double noise_w1;    /* Σ w²·value over them, DN: with a noise variance α + β·value per
                         pixel, Var S = α·w0 + β·w1 */
  double level_w;     /* the variance of a level read per pixel variance: the bilinear
                         weights' Σ w² over its n_pairs points, / n_pairs² */
} EdgeSample;

/* What one edge measurement gives. */
typedef struct {
  Line line;              /* the fitted edge, ideal px */
  double halfwidth_px;    /* the window's reach across the edge, px */
  int n_used, n_rejected;
  double residual_rms_px;
  double contrast;        /* |outer - inner| at mid-edge, DN */
  double level_slope[2];  /* change of the inner and the outer level along the edge, DN per
                             ideal px from its first end to its second */
  double direction[2];    /* unit vector from the first end to the second, ideal px */
  double centroid[2];     /* mean of the kept samples' points, ideal px (on the line) */
  double length;          /* ideal px */
  double middle[2];       /* the edge's middle, ideal px */
  double level_mean[2];   /* the inner and the outer level at the edge's middle, DN */
  double sample_var;      /* noise variance of one sample's point across the edge, px², from
                             the pixels' noise (sample_noise_var), not the residuals */
  double end_cov[3];      /* the line's offset (along line.n) at the edge's first and second
                             end: variances and covariance, ideal px² (TpRefineStats.edge_cov) */
} EdgeFit;

void
tp_refine_params_init (TpRefineParams *p)
{
  p->width_at_border = DEFAULT_WIDTH_AT_BORDER;
  p->max_halfwidth_px = DEFAULT_MAX_HALFWIDTH_PX;
  p->sample_step_px = DEFAULT_SAMPLE_STEP_PX;
  p->end_modules = DEFAULT_END_MODULES;
  p->min_contrast = DEFAULT_MIN_CONTRAST;
  p->max_passes = DEFAULT_MAX_PASSES;
  p->camera = NULL;
  p->modules = NULL;
}

gboolean
tp_refine_modules_for (const char *family_name, int id, guint8 modules[TP_REFINE_MAX_MODULES],
    int *width_at_border)
{
  const TpFamily *entry = tp_family_find (family_name);
  apriltag_family_t *f;
  gboolean ok;

  if (entry == NULL)
    return FALSE;
  f = entry->create ();
  ok = tp_family_modules (f, id, modules, TP_REFINE_MAX_MODULES, width_at_border);
  entry->destroy (f);
  return ok;
}

static gboolean quad_at_bloom (const Line lines[4], const double centre[2], double delta,
    double quad[4][2], double H[9]);
static void ideal_to_image (const TpCamera *cam, const double *ideal, int n, double *image);

gboolean
tp_refine_move_edges (double corners[4][2], const TpCamera *camera, double distance_px)
{
  double quad[4][2], H[9], centre[2];
  Line lines[4];

  if (camera != NULL && !tp_camera_has_distortion (camera))
    camera = NULL;
  if (camera != NULL)
    tp_camera_undistort_points (camera, &corners[0][0], 4, &quad[0][0]);
  else
    memcpy (quad, corners, sizeof (quad));
  if (!tp_quad_homography ((const double (*)[2]) quad, H))
    return FALSE;
  tp_maths_homography_apply (H, 0.0, 0.0, centre);
  for (int e = 0; e < 4; e++) {
    const double *a = quad[e], *b = quad[(e + 1) % 4];
    double len = hypot (b[0] - a[0], b[1] - a[1]);
    if (!(len > 0.0))
      return FALSE;
    lines[e].n[0] = (b[1] - a[1]) / len;
    lines[e].n[1] = -(b[0] - a[0]) / len;
    lines[e].c = lines[e].n[0] * a[0] + lines[e].n[1] * a[1];
  }
  if (!quad_at_bloom (lines, centre, distance_px, quad, H))
    return FALSE;
  ideal_to_image (camera, &quad[0][0], 4, &quad[0][0]);
  memcpy (corners, quad, sizeof (quad));
  return TRUE;
}

gboolean
tp_quad_homography (const double corners[4][2], double H[9])
{
  return tp_maths_quad_homography (corners, H);
}

gboolean
tp_quad_center (const double corners[4][2], double center[2])
{
  double c[2];

  if (!tp_maths_quad_center (corners, c))
    return FALSE;
  center[0] = c[0];
  center[1] = c[1];
  return TRUE;
}

double
tp_quad_axis_sweep_px (const double corners[4][2])
{
  double least = INFINITY;

  for (int e = 0; e < 4; e++) {
    const double dx = fabs (corners[(e + 1) % 4][0] - corners[e][0]);
    const double dy = fabs (corners[(e + 1) % 4][1] - corners[e][1]);
    /* length·|sin θ| to the nearer axis: the smaller of the two components */
    if (!isfinite (dx) || !isfinite (dy))
      return NAN;
    least = MIN (least, MIN (dx, dy));
  }
  return least;
}

/* Ideal pixels -> image pixels (adds @cam's distortion). @ideal may alias @image. */
static void
ideal_to_image (const TpCamera *cam, const double *ideal, int n, double *image)
{
  double rays[3 * 4];

  if (cam == NULL) {
    memmove (image, ideal, sizeof (double) * 2 * n);
    return;
  }
  g_assert (n <= 4);
  for (int i = 0; i < n; i++) {
    rays[3 * i] = (ideal[2 * i] - cam->K[2]) / cam->K[0];
    rays[3 * i + 1] = (ideal[2 * i + 1] - cam->K[5]) / cam->K[4];
    rays[3 * i + 2] = 1.0;
  }
  tp_camera_project (cam, NULL, rays, n, image);
}

/* Fills @line with the total least-squares line through the @keep-ed points of @s. */
static void
fit_line (const EdgeSample *s, const gboolean *keep, int n, Line *line)
{
  double m[2] = { 0, 0 }, sxx = 0, sxy = 0, syy = 0, angle;
  int k = 0;

  for (int i = 0; i < n; i++)
    if (keep[i]) {
      m[0] += s[i].point[0];
      m[1] += s[i].point[1];
      k++;
    }
  m[0] /= k;
  m[1] /= k;
  for (int i = 0; i < n; i++)
    if (keep[i]) {
      double dx = s[i].point[0] - m[0], dy = s[i].point[1] - m[1];
      sxx += dx * dx;
      sxy += dx * dy;
      syy += dy * dy;
    }
  /* Direction of largest spread; the normal is perpendicular to it. */
  angle = 0.5 * atan2 (2.0 * sxy, sxx - syy);
  line->n[0] = -sin (angle);
  line->n[1] = cos (angle);
  line->c = line->n[0] * m[0] + line->n[1] * m[1];
}

/* The least-squares line a + b·t (@linear) or constant through the samples' inner (or @outer)
 * levels, evaluated at t = 0 and t = 1. */
static void
fit_levels (const EdgeSample *s, int n, gboolean outer, gboolean linear, double *v0, double *v1)
{
  double st = 0, sv = 0, stt = 0, stv = 0, a, b, den;
  for (int i = 0; i < n; i++) {
    double v = outer ? s[i].outer : s[i].inner;
    st += s[i].t;
    sv += v;
    stt += s[i].t * s[i].t;
    stv += s[i].t * v;
  }
  den = n * stt - st * st;
  b = linear && den > 0.0 ? (n * stv - st * sv) / den : 0.0;
  a = (sv - b * st) / n;
  *v0 = a;
  *v1 = a + b;
}

/* The noise of fit_levels' result: the variances of the fitted level at t = 0 and t = 1 and
 * their covariance (DN²), from the reads' scatter about the fit @v0, @v1. */
static void
levels_cov (const EdgeSample *s, int n, gboolean outer, gboolean linear, double v0, double v1,
    double cov[3], double *read_var)
{
  double st = 0, stt = 0, ss = 0, var, den;
  int dof = n - (linear ? 2 : 1);

  for (int i = 0; i < n; i++) {
    double r = (outer ? s[i].outer : s[i].inner) - (v0 + s[i].t * (v1 - v0));
    st += s[i].t;
    stt += s[i].t * s[i].t;
    ss += r * r;
  }
  var = dof > 0 ? ss / dof : NAN;
  if (read_var != NULL)
    *read_var = var;
  den = n * stt - st * st;
  if (!linear || !(den > 0.0)) {
    cov[0] = cov[1] = cov[2] = var / n;
    return;
  }
  /* (XᵀX)⁻¹ = [stt, -st; -st, n] / den for the design rows (1, t); the value at t is a + b·t. */
  cov[0] = var * stt / den;
  cov[1] = var * (stt - 2.0 * st + n) / den;
  cov[2] = var * (stt - st) / den;
}

/* The mean noise variance of the samples' located points along the run (run steps²): the
 * pixels' noise is modelled as α + β·value (read and shot noise), fitted to the scatter of the
 * inner and the outer level reads (at levels @in0..@in1, @out0..@out1, DN); a side whose reads
 * do not scatter (clipped) gives the other side's noise everywhere. The reads' scatter also
 * holds the levels' real variation along the edge beyond the fitted line (the data modules'
 * blur where a module is too small to read on its flat), which only makes this larger. The edge's
 * own pixel-phase ripple, which the residuals hold too, is a bias that averages out along it,
 * not noise. */
static double
sample_noise_var (const EdgeSample *s, const gboolean *keep, int n, gboolean linear,
    double in0, double in1, double out0, double out1, double rise)
{
  double lw = 0.0, cov[3], var_read[2], level[2], alpha, beta, sum = 0.0;
  int k = 0;

  for (int i = 0; i < n; i++)
    lw += s[i].level_w / n;
  levels_cov (s, n, FALSE, linear, in0, in1, cov, &var_read[0]);
  levels_cov (s, n, TRUE, linear, out0, out1, cov, &var_read[1]);
  level[0] = 0.5 * (in0 + in1);
  level[1] = 0.5 * (out0 + out1);
  for (int j = 0; j < 2; j++)
    var_read[j] = lw > 0.0 ? var_read[j] / lw : NAN;
  if (!(var_read[0] > 0.0) || !(var_read[1] > 0.0) || fabs (level[1] - level[0]) < 1.0) {
    alpha = MAX (var_read[0] > 0.0 ? var_read[0] : 0.0, var_read[1] > 0.0 ? var_read[1] : 0.0);
    beta = 0.0;
  } else {
    beta = (var_read[1] - var_read[0]) / (level[1] - level[0]);
    alpha = var_read[0] - beta * level[0];
  }
  for (int i = 0; i < n; i++)
    if (keep[i]) {
      sum += MAX (0.0, alpha * s[i].noise_w0 + beta * s[i].noise_w1);
      k++;
    }
  return k > 0 ? sum / k / (rise * rise) : NAN;
}

/* Which points of a run c + k·a_axis are read: the window |k| <= n_half and the level pairs
 * ±(level_lo + j·level_step), j = 0..n_pairs-1. */
typedef struct {
  int axis;               /* 0: along the row, 1: along the column */
  double sign;            /* +1 when the outer side is at +k */
  int n_half;
  int level_lo, level_step, n_pairs;
  gboolean level_on_flat; /* the level points lie where the profile is flat */
  double point_weight[2 * WINDOW_MAX_HALF + 3];  /* [k + n_half + 1]: point k's weight in S, 1
                                                    (0.5 at k = ±n_half, 0 beyond) */
  gboolean noise;         /* fill the samples' noise weights */
} RunShape;

/* The farthest point of a run, in steps from its centre. */
static int
run_half_length (const RunShape *rs)
{
  return MAX (rs->n_half, rs->level_lo + (rs->n_pairs - 1) * rs->level_step);
}

/* Pixel @i of @base, 8- or 16-bit. Always inlined with a constant @wide, so that each of the
 * two run readers below is as plain as if written for its pixel type (the 8-bit one is the hot
 * path of every frame). */
G_ALWAYS_INLINE static inline double
pixel (const guint8 *base, gssize i, const gboolean wide)
{
  return wide ? (double) ((const guint16 *) (gconstpointer) base)[i] : (double) base[i];
}

/* Reads the run at @c into @e: the window sum S, its rise R and the level means, in pixel
 * values. The bilinear weights are the same at every point of a run. FALSE when its pixels
 * leave the image. */
G_ALWAYS_INLINE static inline gboolean
axis_run_any (const Plane *im, const double c[2], const RunShape *rs, EdgeSample *e,
    const gboolean wide)
{
  const int half = run_half_length (rs), n = rs->n_half;
  const int dims[2] = { im->width, im->height };
  const gssize along = rs->axis == 0 ? 1 : im->stride;
  const gssize across = rs->axis == 0 ? im->stride : 1;
  const guint8 *base = im->data;
  double lo = c[rs->axis] - half, side = c[1 - rs->axis], f, g, col, sum = 0.0;
  double first = 0.0, last = 0.0, low_side = 0.0, high_side = 0.0;
  double px[2][2 * WINDOW_MAX_HALF + 2];
  gssize q, r;
  int i0, j0;

  if (!(lo >= 0.0 && side >= 0.0))
    return FALSE;
  i0 = (int) lo;
  j0 = (int) side;
  if (i0 + 2 * half + 1 > dims[rs->axis] - 1 || j0 + 1 > dims[1 - rs->axis] - 1)
    return FALSE;
  f = lo - i0;
  g = side - j0;
  /* q: the pixel at or before the run's centre; point k lies between pixels q + k·along and
   * q + (k + 1)·along and the same in the next row (or column). */
  q = (gssize) (i0 + half) * along + (gssize) j0 * across;

  /* The window's columns j = -n .. n + 1 (two pixels each), read once for S, R and the noise. */
  g_assert (n <= WINDOW_MAX_HALF);
  r = q - n * along;
  for (int j = 0; j <= 2 * n + 1; j++, r += along) {
    px[0][j] = pixel (base, r, wide);
    px[1][j] = pixel (base, r + across, wide);
  }
  col = (1.0 - g) * px[0][0] + g * px[1][0];
  for (int k = -n; k <= n; k++) {
    double next, v;
    next = (1.0 - g) * px[0][k + n + 1] + g * px[1][k + n + 1];
    v = (1.0 - f) * col + f * next;
    sum += v;
    if (k == -n)
      first = v;
    col = next;
    last = v;
  }
  e->sum = sum - 0.5 * (first + last);
  e->rise = rs->sign * (last - first);

  /* The noise weights: point k is (1 − f)·column k + f·column k + 1 and S weighs the points
   * 1 (0.5 at either end), so column j carries a_j = (1 − f)·t_j + f·t_(j−1); a pixel at
   * either clip (0, the largest value) carries no noise. */
  if (rs->noise) {
    const double top = wide ? 255.0 / im->scale : 255.0;
    double w0 = 0.0, w1 = 0.0, gg[2] = { (1.0 - g) * (1.0 - g), g * g };
    for (int j = -n; j <= n + 1; j++) {
      const double tj = rs->point_weight[j + n + 1], tp = rs->point_weight[j + n];
      double a = (1.0 - f) * tj + f * tp, a2 = a * a;
      const double v0 = px[0][j + n], v1 = px[1][j + n];
      /* branch-free: a pixel's share is 0 or 1 */
      const double m0 = (double) (v0 != 0.0 && v0 < top - 0.5) * gg[0];
      const double m1 = (double) (v1 != 0.0 && v1 < top - 0.5) * gg[1];
      w0 += a2 * (m0 + m1);
      w1 += a2 * (m0 * v0 + m1 * v1);
    }
    e->noise_w0 = w0;
    e->noise_w1 = w1 * im->scale;   /* values in 8-bit DN, as the levels */
    e->level_w = ((1.0 - f) * (1.0 - f) + f * f) * (gg[0] + gg[1]) / rs->n_pairs;
  }

  /* The level points' bilinear weights are the same at each: the four pixels' sums (whole
   * numbers, exact) are weighted once. */
  {
    double lo_px[4] = { 0.0, 0.0, 0.0, 0.0 }, hi_px[4] = { 0.0, 0.0, 0.0, 0.0 };
    for (int j = 0; j < rs->n_pairs; j++) {
      const int k = rs->level_lo + j * rs->level_step;
      const gssize pl = q - k * along, ph = q + k * along;
      lo_px[0] += pixel (base, pl, wide);
      lo_px[1] += pixel (base, pl + across, wide);
      lo_px[2] += pixel (base, pl + along, wide);
      lo_px[3] += pixel (base, pl + along + across, wide);
      hi_px[0] += pixel (base, ph, wide);
      hi_px[1] += pixel (base, ph + across, wide);
      hi_px[2] += pixel (base, ph + along, wide);
      hi_px[3] += pixel (base, ph + along + across, wide);
    }
    low_side = (1.0 - f) * ((1.0 - g) * lo_px[0] + g * lo_px[1])
        + f * ((1.0 - g) * lo_px[2] + g * lo_px[3]);
    high_side = (1.0 - f) * ((1.0 - g) * hi_px[0] + g * hi_px[1])
        + f * ((1.0 - g) * hi_px[2] + g * hi_px[3]);
  }
  e->inner = (rs->sign > 0.0 ? low_side : high_side) / rs->n_pairs;
  e->outer = (rs->sign > 0.0 ? high_side : low_side) / rs->n_pairs;
  return TRUE;
}

static gboolean
axis_run_u8 (const Plane *im, const double c[2], const RunShape *rs, EdgeSample *e)
{
  return axis_run_any (im, c, rs, e, FALSE);
}

/* The 16-bit run, its sums and levels then in 8-bit DN: what they are compared with
 * (min_contrast) is on that scale. */
static gboolean
axis_run_u16 (const Plane *im, const double c[2], const RunShape *rs, EdgeSample *e)
{
  if (!axis_run_any (im, c, rs, e, TRUE))
    return FALSE;
  e->sum *= im->scale;
  e->rise *= im->scale;
  e->inner *= im->scale;
  e->outer *= im->scale;
  return TRUE;
}

static gboolean
axis_run (const Plane *im, const double c[2], const RunShape *rs, EdgeSample *e)
{
  return im->wide ? axis_run_u16 (im, c, rs, e) : axis_run_u8 (im, c, rs, e);
}

/* A straight black/white boundary of the tag to locate: an edge of the quad, or a stretch of
 * the inner edge of the black border. */
typedef struct {
  const char *what;        /* "quad edge" or "inner border edge", for errors */
  int index;               /* its side, 0..3 */
  const double *T0, *T1;   /* end points in the tag square [-1, 1]² */
  const double *a, *b;     /* the same in ideal px */
  const double (*t)[2];    /* stretches to sample, as fractions 0..1 of a -> b */
  int n_t;
  double end;              /* least distance of a sample from a stretch's ends, fraction of
                              a -> b */
  const double *gradient;  /* NULL, or the tag's illumination: the inner and the outer side's
                              level gradients, DN per ideal px (4 values: inner x, y, outer x, y) */
} Segment;

/* Locates the boundary @seg of the ideal quad with homography @H; its noise (sample_var,
 * end_cov; NaN otherwise) only with @noise, a third of the work: a pass whose fit cannot be the
 * last goes without. On failure @misplaced (may be NULL) says whether the window may have
 * missed the edge (too little contrast or rise, the samples off a line) rather than the edge
 * being unusable wherever the window is (too short, modules too small, the image border). */
static gboolean
measure_edge (const Plane *im, const TpRefineParams *p, const double H[9], const Segment *seg,
    gboolean noise, EdgeFit *fit, gboolean *misplaced, GError **error)
{
  const double *T0 = seg->T0, *T1 = seg->T1;
  /* The square is centred on the origin: on a side, the outward normal is the sign of the
   * coordinate that stays constant. */
  const double nt[2] = {
    T0[0] == T1[0] ? copysign (1.0, T0[0]) : 0.0, T0[1] == T1[1] ? copysign (1.0, T0[1]) : 0.0,
  };
  const double module_tag = 2.0 / p->width_at_border;
  const double end_modules = seg->end;
  const int edge = seg->index;
  const double *a = seg->a, *b = seg->b;
  double d[2] = { b[0] - a[0], b[1] - a[1] }, len = hypot (d[0], d[1]), n[2], centre[2];
  double module_px = INFINITY, across, L, end, in0, in1, out0, out1, rise = 0.0, limit;
  double sum_sq = 0.0, slopes = 0.0, k_mean = 0.0;
  RunShape rs;
  int n_samples = 0, n_keep = 0, i_sample = 0;
  EdgeSample *s;
  double *res;
  gboolean *keep, ok = TRUE, dummy;

  if (misplaced == NULL)
    misplaced = &dummy;
  *misplaced = FALSE;
  /* Outward normal: away from the tag centre. */
  n[0] = d[1] / len;
  n[1] = -d[0] / len;
  tp_maths_homography_apply (H, 0.0, 0.0, centre);
  if (n[0] * (a[0] - centre[0]) + n[1] * (a[1] - centre[1]) < 0.0) {
    n[0] = -n[0];
    n[1] = -n[1];
  }

  /* The module across the edge, perpendicular to it (perspective varies it along the edge:
   * the smaller end). */
  for (int k = 0; k < 2; k++) {
    double t = k == 0 ? end_modules : 1.0 - end_modules, m0[2], m1[2];
    double Tx = T0[0] + t * (T1[0] - T0[0]), Ty = T0[1] + t * (T1[1] - T0[1]);
    tp_maths_homography_apply (H, Tx - 0.5 * module_tag * nt[0], Ty - 0.5 * module_tag * nt[1], m0);
    tp_maths_homography_apply (H, Tx + 0.5 * module_tag * nt[0], Ty + 0.5 * module_tag * nt[1], m1);
    module_px = MIN (module_px, fabs ((m1[0] - m0[0]) * n[0] + (m1[1] - m0[1]) * n[1]));
  }
  if (!(module_px >= MIN_MODULE_PX)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "%s %d: module of %.2f px, below the %.1f px refinement needs", seg->what, edge,
        module_px, MIN_MODULE_PX);
    return FALSE;
  }

  /* The run goes along the pixel axis nearest to the normal, in whole pixels. The window
   * reaches at most L across the edge. The levels are read in pairs over the middle of either
   * border module, on its flat: at least the blur allowance (max_halfwidth_px) from its edges.
   * A module too small for that is read in its middle, and then the data bits' blur reaches
   * the reads, differently along the edge: the levels are averaged rather than fitted as a
   * line. The run leans along the edge by up to its half-length·|n_other|, so the samples keep
   * that plus L from the corners. */
  rs.axis = fabs (n[0]) >= fabs (n[1]) ? 0 : 1;
  rs.sign = n[rs.axis] > 0.0 ? 1.0 : -1.0;
  across = fabs (n[rs.axis]);
  L = MIN (p->max_halfwidth_px, WINDOW_MODULES * module_px);
  rs.noise = noise;
  rs.n_half = MAX (1, (int) floor (L / across));
  L = rs.n_half * across;
  for (int k = -rs.n_half - 1; k <= rs.n_half + 1; k++)
    rs.point_weight[k + rs.n_half + 1] = abs (k) < rs.n_half ? 1.0 : abs (k) == rs.n_half ? 0.5 : 0.0;
  {
    int lo = MAX ((int) ceil (p->max_halfwidth_px / across),
        (int) round ((LEVEL_MODULES - 0.5 * LEVEL_SPREAD_MODULES) * module_px / across));
    int hi = MIN ((int) floor ((module_px - p->max_halfwidth_px) / across),
        (int) round ((LEVEL_MODULES + 0.5 * LEVEL_SPREAD_MODULES) * module_px / across));
    rs.level_on_flat = hi >= lo;
    if (!rs.level_on_flat)
      lo = hi = MAX (1, (int) round (LEVEL_MODULES * module_px / across));
    rs.level_lo = lo;
    rs.level_step = (hi - lo) / MAX_LEVEL_PAIRS + 1;
    rs.n_pairs = (hi - lo) / rs.level_step + 1;
  }
  end = MAX (end_modules, (run_half_length (&rs) * fabs (n[1 - rs.axis]) + L) / len);
  if (seg->n_t == 1 && !(end < 0.45 * (seg->t[0][1] - seg->t[0][0]))) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "%s %d: %.1f px is too short for the %.1f px window", seg->what, edge, len, L);
    return FALSE;
  }

  /* Evenly spaced samples over each stretch, kept @end from its ends; a single stretch (a quad
   * edge) gets at least MIN_SAMPLES. */
  for (int j = 0; j < seg->n_t; j++) {
    double usable = seg->t[j][1] - seg->t[j][0] - 2.0 * end;
    if (usable > 0.0)
      n_samples += seg->n_t == 1 ? MAX (MIN_SAMPLES, (int) ceil (len * usable / p->sample_step_px) + 1)
          : (int) ceil (len * usable / p->sample_step_px) + 1;
  }
  if (n_samples < MIN_SAMPLES) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "%s %d: too short for the %.1f px window", seg->what, edge, L);
    return FALSE;
  }
  /* One block: the samples, their residuals and their keep flags. */
  s = g_malloc ((sizeof (EdgeSample) + sizeof (double) + sizeof (gboolean)) * (gsize) n_samples);
  res = (double *) (s + n_samples);
  keep = (gboolean *) (res + n_samples);

  for (int j = 0; j < seg->n_t && ok; j++) {
    double t0 = seg->t[j][0] + end, usable = seg->t[j][1] - seg->t[j][0] - 2.0 * end;
    int n_stretch;
    if (!(usable > 0.0))
      continue;
    n_stretch = seg->n_t == 1 ? MAX (MIN_SAMPLES, (int) ceil (len * usable / p->sample_step_px) + 1)
        : (int) ceil (len * usable / p->sample_step_px) + 1;
  for (int i = 0; i < n_stretch && ok; i++) {
    EdgeSample *e = &s[i_sample++];
    double t = t0 + usable * i / (n_stretch - 1), c[3][2];

    e->t = t;
    e->centre[0] = a[0] + t * d[0];
    e->centre[1] = a[1] + t * d[1];
    e->ideal_step[rs.axis] = rs.sign;
    e->ideal_step[1 - rs.axis] = 0.0;
    memcpy (c[0], e->centre, sizeof (c[0]));
    if (p->camera != NULL) {
      /* The distortion is affine over the run: step back through its Jacobian. */
      double J[4], det, v[2] = { e->ideal_step[0], e->ideal_step[1] };
      c[1][0] = e->centre[0] + 1.0;
      c[1][1] = e->centre[1];
      c[2][0] = e->centre[0];
      c[2][1] = e->centre[1] + 1.0;
      ideal_to_image (p->camera, &c[0][0], 3, &c[0][0]);
      J[0] = c[1][0] - c[0][0];
      J[1] = c[2][0] - c[0][0];
      J[2] = c[1][1] - c[0][1];
      J[3] = c[2][1] - c[0][1];
      det = J[0] * J[3] - J[1] * J[2];
      e->ideal_step[0] = (J[3] * v[0] - J[1] * v[1]) / det;
      e->ideal_step[1] = (J[0] * v[1] - J[2] * v[0]) / det;
    }
    ok = axis_run (im, c[0], &rs, e);
    if (ok)
      rise += e->rise / n_samples;
  }
  }
  if (!ok) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "%s %d is too close to the image border to refine", seg->what, edge);
    goto fail;
  }

  /* Levels vary slowly along an edge (illumination): a straight-line fit of each side. The
   * fitted contrast must keep its sign and size all along (linear: check the ends), and the
   * window must hold a fair part of the step. */
  *misplaced = TRUE;
  fit_levels (s, n_samples, FALSE, rs.level_on_flat, &in0, &in1);
  fit_levels (s, n_samples, TRUE, rs.level_on_flat, &out0, &out1);
  fit->contrast = fabs (0.5 * (out0 + out1) - 0.5 * (in0 + in1));
  fit->level_slope[0] = (in1 - in0) / len;
  fit->level_slope[1] = (out1 - out0) / len;
  fit->direction[0] = d[0] / len;
  fit->direction[1] = d[1] / len;
  fit->level_mean[0] = 0.5 * (in0 + in1);
  fit->level_mean[1] = 0.5 * (out0 + out1);
  fit->middle[0] = a[0] + 0.5 * d[0];
  fit->middle[1] = a[1] + 0.5 * d[1];
  fit->length = len;
  if (!(fabs (out0 - in0) >= p->min_contrast && fabs (out1 - in1) >= p->min_contrast
          && (out0 - in0) * (out1 - in1) > 0.0)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "%s %d: outer minus inner level runs from %+.1f to %+.1f DN, needs at least "
        "%.1f DN of one sign", seg->what, edge, out0 - in0, out1 - in1, p->min_contrast);
    goto fail;
  }
  if (!(rise / (0.5 * (out0 + out1) - 0.5 * (in0 + in1)) >= MIN_RISE_FRACTION)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "%s %d: the %.1f px window holds too little of the edge (blur too wide)", seg->what,
        edge, L);
    goto fail;
  }

  /* Illumination that changes across the edge (vignetting, glare, a lamp to one side): the
   * levels' slope away from the edge on either side, one per edge, moves the mid-level from
   * where it is read (k_mean steps off the edge) to the edge, and adds the slopes' share to
   * the window sum of a centred step: S = 2n·m + (slope_in + slope_out)·n²/2. */
  if (seg->gradient != NULL) {
    /* One run step goes rs.sign along the axis, outwards: the outer level changes by
     * G_out·step, the inner one (read inwards) by -G_in·step. */
    slopes = rs.sign * (seg->gradient[2 + rs.axis] - seg->gradient[rs.axis]);
    k_mean = rs.level_lo + 0.5 * (rs.n_pairs - 1) * rs.level_step;
  }
  for (int i = 0; i < n_samples; i++) {
    EdgeSample *e = &s[i];
    double mid = 0.5 * (in0 + out0 + e->t * (in1 - in0 + out1 - out0)) - 0.5 * slopes * k_mean;
    double offset = (2.0 * rs.n_half * mid + 0.5 * slopes * rs.n_half * rs.n_half - e->sum)
        / rise;
    e->point[0] = e->centre[0] + offset * e->ideal_step[0];
    e->point[1] = e->centre[1] + offset * e->ideal_step[1];
    keep[i] = TRUE;
  }

  /* One rejection round at 3 robust sigmas (median absolute residual: the upper median,
   * element n/2, as it always was here). */
  fit_line (s, keep, n_samples, &fit->line);
  for (int i = 0; i < n_samples; i++)
    res[i] = fabs (fit->line.n[0] * s[i].point[0] + fit->line.n[1] * s[i].point[1]
        - fit->line.c);
  limit = MAX (REJECT_SIGMAS * MAD_TO_SIGMA * tp_maths_select (res, n_samples, n_samples / 2),
      REJECT_FLOOR_PX);
  for (int i = 0; i < n_samples; i++) {
    keep[i] = fabs (fit->line.n[0] * s[i].point[0] + fit->line.n[1] * s[i].point[1]
        - fit->line.c) <= limit;
    n_keep += keep[i];
  }
  if (n_keep < MAX (MIN_SAMPLES, n_samples / 2)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "%s %d: only %d of %d edge samples are consistent with a line", seg->what, edge,
        n_keep, n_samples);
    goto fail;
  }
  fit_line (s, keep, n_samples, &fit->line);
  for (int i = 0; i < n_samples; i++)
    if (keep[i]) {
      double r = fit->line.n[0] * s[i].point[0] + fit->line.n[1] * s[i].point[1] - fit->line.c;
      sum_sq += r * r;
    }
  fit->centroid[0] = fit->centroid[1] = 0.0;
  for (int i = 0; i < n_samples; i++)
    if (keep[i]) {
      fit->centroid[0] += s[i].point[0] / n_keep;
      fit->centroid[1] += s[i].point[1] / n_keep;
    }
  fit->halfwidth_px = L;
  fit->n_used = n_keep;
  fit->n_rejected = n_samples - n_keep;
  fit->residual_rms_px = sqrt (sum_sq / n_keep);
  fit->sample_var = NAN;
  for (int j = 0; j < 3; j++)
    fit->end_cov[j] = NAN;
  if (noise) {
    /* The TLS line's offset at the centroid and its tilt are independent, of variances
     * σ²/n and σ²/Σs² (s along the line from the centroid, σ² from the residuals with n − 2
     * degrees of freedom); its offset at a point s along it is offset + s·tilt. The fitted
     * levels' noise moves every sample alike: the mid-level m enters each sample's offset as
     * 2·n_half·m / rise run steps, across·that perpendicular to the edge. */
    double var, ss = 0.0, s_end[2];
    double in_cov[3], out_cov[3], k = 2.0 * rs.n_half * across / rise;
    levels_cov (s, n_samples, FALSE, rs.level_on_flat, in0, in1, in_cov, NULL);
    levels_cov (s, n_samples, TRUE, rs.level_on_flat, out0, out1, out_cov, NULL);
    var = sample_noise_var (s, keep, n_samples, rs.level_on_flat, in0, in1, out0, out1, rise)
        * across * across;
    fit->sample_var = var;
    for (int i = 0; i < n_samples; i++)
      if (keep[i]) {
        double along = fit->direction[0] * (s[i].point[0] - fit->centroid[0])
            + fit->direction[1] * (s[i].point[1] - fit->centroid[1]);
        ss += along * along;
      }
    s_end[0] = fit->direction[0] * (a[0] - fit->centroid[0])
        + fit->direction[1] * (a[1] - fit->centroid[1]);
    s_end[1] = s_end[0] + len;
    for (int j = 0; j < 3; j++)
      fit->end_cov[j] = var / n_keep + 0.25 * k * k * (in_cov[j] + out_cov[j])
          + s_end[j == 1] * s_end[j != 0] * var / ss;
  }
  g_free (s);
  return TRUE;

fail:
  g_free (s);
  return FALSE;
}

/* Intersection of two lines; FALSE when (nearly) parallel. */
static gboolean
intersect (const Line *a, const Line *b, double out[2])
{
  double den = a->n[0] * b->n[1] - a->n[1] * b->n[0];
  if (!(fabs (den) > 1e-6))
    return FALSE;
  out[0] = (a->c * b->n[1] - b->c * a->n[1]) / den;
  out[1] = (a->n[0] * b->c - b->n[0] * a->c) / den;
  return TRUE;
}

/* The light over a tag, from its four edges: each edge's level fits give the inner (black
 * border) and the outer (white ring) level's slope along the edge at its middle; least squares
 * over the four directions give either level's gradient at the tag's centre. Read along edges
 * hundreds of px long, it is far less noisy than the levels' slope across one edge would be.
 * The light's curvature, which turns the gradient across opposite edges by different amounts,
 * is taken from the model of vignetting: light = L0·(1 - v·r²) about the principal point @pp,
 * whose gradient -2·L0·v·r points along r and whose second derivatives are -2·L0·v in every
 * direction, so C = (G·r / |r|²)·I. A tag's own curvature along its edges would be closer to
 * the data, but glare from its modules bends those levels in ways the light does not. Near
 * the principal point the ratio is not defined and the curvature is left out. */
typedef struct {
  double centre[2];       /* ideal px */
  double G[2][2];         /* [side][axis]: gradient at the centre, DN per ideal px */
  double C[2];            /* [side]: second derivative in every direction, DN per ideal px² */
} TagLight;

/* Fills @light from @fits. FALSE when the edge directions do not span the plane. */
static gboolean
tag_light (const EdgeFit fits[4], const double pp[2], TagLight *light)
{
  double A[3] = { 0, 0, 0 }, b[2][2] = { { 0, 0 }, { 0, 0 } }, det, r[2], r2, size = 0.0;
  double white = 0.0, black = 0.0;

  light->centre[0] = light->centre[1] = 0.0;
  for (int e = 0; e < 4; e++) {
    const double *u = fits[e].direction;
    light->centre[0] += fits[e].middle[0] / 4;
    light->centre[1] += fits[e].middle[1] / 4;
    size += fits[e].length / 4;
    black += fits[e].level_mean[0] / 4;
    white += fits[e].level_mean[1] / 4;
    A[0] += u[0] * u[0];
    A[1] += u[0] * u[1];
    A[2] += u[1] * u[1];
    for (int side = 0; side < 2; side++) {
      b[side][0] += u[0] * fits[e].level_slope[side];
      b[side][1] += u[1] * fits[e].level_slope[side];
    }
  }
  det = A[0] * A[2] - A[1] * A[1];
  if (!(det > 1e-6))
    return FALSE;
  for (int side = 0; side < 2; side++) {
    light->G[side][0] = (A[2] * b[side][0] - A[1] * b[side][1]) / det;
    light->G[side][1] = (A[0] * b[side][1] - A[1] * b[side][0]) / det;
  }
  r[0] = light->centre[0] - pp[0];
  r[1] = light->centre[1] - pp[1];
  r2 = r[0] * r[0] + r[1] * r[1];
  light->C[0] = light->C[1] = 0.0;
  if (r2 > size * size) {
    /* From the white ring's gradient (the black border's is that in the ratio of the levels,
     * and noisier). */
    light->C[1] = (light->G[1][0] * r[0] + light->G[1][1] * r[1]) / r2;
    light->C[0] = white != 0.0 ? light->C[1] * black / white : 0.0;
  }
  return TRUE;
}

/* The gradients at @point as Segment.gradient wants them (inner x, y, outer x, y); @swap for
 * the inner border edge, whose inner side is the white data and outer side the black border. */
static void
light_at (const TagLight *light, const double point[2], gboolean swap, double gradient[4])
{
  double dx = point[0] - light->centre[0], dy = point[1] - light->centre[1];

  for (int side = 0; side < 2; side++) {
    int slot = swap ? 1 - side : side;
    gradient[2 * slot] = light->G[side][0] + light->C[side] * dx;
    gradient[2 * slot + 1] = light->G[side][1] + light->C[side] * dy;
  }
}

/* ---- bloom: the outer and inner edges of the black border ---- */

/* The quad whose edges are @lines moved @delta px outwards (away from @centre), and its
 * homography. FALSE when adjacent edges are parallel. */
static gboolean
quad_at_bloom (const Line lines[4], const double centre[2], double delta, double quad[4][2],
    double H[9])
{
  Line moved[4];

  for (int e = 0; e < 4; e++) {
    moved[e] = lines[e];
    /* The centre is on the side where n·p - c has the sign s; outwards is -s·n. */
    moved[e].c -= delta * (lines[e].n[0] * centre[0] + lines[e].n[1] * centre[1] > lines[e].c
        ? 1.0 : -1.0);
  }
  for (int c = 0; c < 4; c++)
    if (!intersect (&moved[(c + 3) % 4], &moved[c], quad[c]))
      return FALSE;
  return tp_quad_homography ((const double (*)[2]) quad, H);
}

/* One measured inner edge of the black border: the mean of its samples, and where it lies in
 * the tag square. */
typedef struct {
  double point[2];      /* mean of the kept samples, ideal px */
  double S0[2], S1[2];  /* the inner edge's ends in the tag square */
  double weight;        /* samples used */
} InnerEdge;

/* How far each measured inner edge is, outwards, from where a border of one module under the
 * outer edges moved @delta outwards puts the true one, minus @delta (the bloom moves it
 * outwards by @delta): zero at the true @delta. One residual per edge, at the mean of its
 * samples (a short stretch fixes its distance well, its direction poorly), px, in @r. */
static gboolean
bloom_residuals (const Line outer[4], const double centre[2], const InnerEdge *inner, int n,
    double delta, double *r)
{
  double quad[4][2], H[9];

  if (!quad_at_bloom (outer, centre, delta, quad, H))
    return FALSE;
  for (int k = 0; k < n; k++) {
    double X0[2], X1[2], nrm[2], len, dist;
    tp_maths_homography_apply (H, inner[k].S0[0], inner[k].S0[1], X0);
    tp_maths_homography_apply (H, inner[k].S1[0], inner[k].S1[1], X1);
    len = hypot (X1[0] - X0[0], X1[1] - X0[1]);
    nrm[0] = (X1[1] - X0[1]) / len;
    nrm[1] = -(X1[0] - X0[0]) / len;
    /* Oriented away from the centre. */
    if (nrm[0] * (centre[0] - X0[0]) + nrm[1] * (centre[1] - X0[1]) > 0.0) {
      nrm[0] = -nrm[0];
      nrm[1] = -nrm[1];
    }
    dist = nrm[0] * (inner[k].point[0] - X0[0]) + nrm[1] * (inner[k].point[1] - X0[1]);
    r[k] = dist - delta;
  }
  return TRUE;
}

/* Measures the inner edge of the black border where white data modules meet it, and solves
 * for the bloom δ. On success @quad holds the outer edges moved back by δ. FALSE (nothing
 * changed) when no inner edge could be measured or the fit fails. */
static gboolean
remove_bloom (const Plane *im, const TpRefineParams *p, const EdgeFit outer_fits[4],
    const TagLight *light, double quad[4][2], double *bloom_px, double *bloom_sigma_px,
    int n_inner_used[4])
{
  double var_sum = 0.0, n_sum = 0.0;
  const int w = (int) p->width_at_border, n_data = w - 2;
  const double k = 1.0 - 2.0 / w;   /* the inner edge, in the tag square */
  Line outer[4];
  InnerEdge inner[4];
  int n_inner = 0;
  double H[9], centre[2], delta = 0.0, next[4][2];

  if (!tp_quad_homography ((const double (*)[2]) quad, H))
    return FALSE;
  tp_maths_homography_apply (H, 0.0, 0.0, centre);
  for (int e = 0; e < 4; e++)
    outer[e] = outer_fits[e].line;

  for (int e = 0; e < 4; e++) {
    const double *c0 = tag_corner[e], *c1 = tag_corner[(e + 1) % 4];
    const double S0[2] = { k * c0[0], k * c0[1] }, S1[2] = { k * c1[0], k * c1[1] };
    const double nt[2] = { c0[0] == c1[0] ? c0[0] : 0.0, c0[1] == c1[1] ? c0[1] : 0.0 };
    double a[2], b[2], d[2], t[16][2], tag_t[16][2];
    int n_t = 0;
    EdgeFit fit;

    tp_maths_homography_apply (H, S0[0], S0[1], a);
    tp_maths_homography_apply (H, S1[0], S1[1], b);
    d[0] = b[0] - a[0];
    d[1] = b[1] - a[1];
    /* Runs of white modules next to the border, as fractions of a -> b in the image. */
    for (int j = 0; j < n_data; j++) {
      double f = (j + 0.5) / n_data, P[2];
      int bx, by;
      P[0] = S0[0] + f * (S1[0] - S0[0]) - nt[0] / w;   /* half a module inwards */
      P[1] = S0[1] + f * (S1[1] - S0[1]) - nt[1] / w;
      bx = (int) floor ((P[0] + 1.0) * 0.5 * w);
      by = (int) floor ((P[1] + 1.0) * 0.5 * w);
      if (!p->modules[by * w + bx])
        continue;
      for (int side = 0; side < 2; side++) {
        double g = (double) (j + side) / n_data, T[2], X[2];
        T[0] = S0[0] + g * (S1[0] - S0[0]);
        T[1] = S0[1] + g * (S1[1] - S0[1]);
        tp_maths_homography_apply (H, T[0], T[1], X);
        g = ((X[0] - a[0]) * d[0] + (X[1] - a[1]) * d[1]) / (d[0] * d[0] + d[1] * d[1]);
        if (side == 0 && n_t > 0 && tag_t[n_t - 1][1] == (double) j / n_data)
          n_t--;   /* the run goes on */
        else if (side == 0) {
          t[n_t][0] = g;
          tag_t[n_t][0] = (double) j / n_data;
        } else {
          t[n_t][1] = g;
          tag_t[n_t++][1] = (double) (j + 1) / n_data;
        }
      }
    }
    n_inner_used[e] = 0;
    if (n_t == 0)
      continue;
    {
      /* The window starts where the outer edges put the inner one, off the measured edge by
       * the bloom (twice it, counted from the outer edges); like the outer edges it is
       * re-centred on its own measurement until it stays. */
      double a1[2] = { a[0], a[1] }, b1[2] = { b[0], b[1] };
      gboolean measured = FALSE;
      /* Strong over-exposure moves the inner edge out by δ and the outer ones in by δ: the
       * window starts 2δ off it, beyond its half-width L when δ > L/2 (exposure ×8: δ 1.8 px,
       * L 3 px). When the first window misses the edge it is moved along the normal by ±L,
       * ±2L, ... (outwards first: over-exposure) while it stays off the next module edges. */
      const double len_ab = hypot (d[0], d[1]), module_img = len_ab / n_data;
      double normal[2] = { -d[1] / len_ab, d[0] / len_ab };
      const double L_window = MIN (p->max_halfwidth_px, WINDOW_MODULES * module_img);
      int shift_index = 0;
      if ((0.5 * (a[0] + b[0]) - centre[0]) * normal[0]
          + (0.5 * (a[1] + b[1]) - centre[1]) * normal[1] < 0.0) {
        normal[0] = -normal[0];
        normal[1] = -normal[1];
      }
      for (int pass = 0; pass < INNER_MAX_PASSES; pass++) {
        double gradient[4];
        const double middle[2] = { 0.5 * (a1[0] + b1[0]), 0.5 * (a1[1] + b1[1]) };
        const Segment seg = { "inner border edge", e, S0, S1, a1, b1, (const double (*)[2]) t,
            n_t, p->end_modules / n_data, light != NULL ? gradient : NULL };
        if (light != NULL)
          light_at (light, middle, TRUE, gradient);
        double moved = 0.0;
        gboolean misplaced;
        /* The first pass never ends the loop (below): it goes without the noise. */
        if (!measure_edge (im, p, H, &seg, pass > 0, &fit, &misplaced, NULL)) {
          double shift;
          measured = FALSE;
          if (pass > 0 || !misplaced)
            break;
          /* the next start: +L, −L, +2L, −2L, ... from the first one */
          shift_index++;
          shift = ((shift_index + 1) / 2) * L_window * (shift_index % 2 == 1 ? 1.0 : -1.0);
          if (!(fabs (shift) + L_window <= 0.5 * module_img))
            break;
          for (int j = 0; j < 2; j++) {
            a1[j] = a[j] + shift * normal[j];
            b1[j] = b[j] + shift * normal[j];
          }
          pass--;
          continue;
        }
        measured = TRUE;
        for (int j = 0; j < 2; j++) {
          double *X = j == 0 ? a1 : b1;
          double off = fit.line.n[0] * X[0] + fit.line.n[1] * X[1] - fit.line.c;
          /* A window that holds only the step's tail divides by its small rise and
           * overshoots: it can tell no more than that the edge is beyond it. */
          off = CLAMP (off, -L_window, L_window);
          X[0] -= off * fit.line.n[0];
          X[1] -= off * fit.line.n[1];
          moved = MAX (moved, fabs (off));
        }
        if (moved < INNER_CONVERGED_PX && pass > 0)
          break;
      }
      if (!measured)
        continue;
    }
    memcpy (inner[n_inner].point, fit.centroid, sizeof (fit.centroid));
    memcpy (inner[n_inner].S0, S0, sizeof (S0));
    memcpy (inner[n_inner].S1, S1, sizeof (S1));
    inner[n_inner].weight = fit.n_used;
    /* δ is about the samples' weighted mean: its variance is Σ n·σ² / (Σ n)², σ² the samples'
     * noise (their residuals also hold the pixel-phase ripple, a bias that averages out). */
    var_sum += fit.n_used * fit.sample_var;
    n_sum += fit.n_used;
    n_inner++;
    n_inner_used[e] = fit.n_used;
  }
  if (n_inner == 0)
    return FALSE;

  /* δ by Gauss–Newton on the residuals, which are nearly linear in it. */
  for (int iter = 0; iter < 3; iter++) {
    const double h = 0.05;
    double r0[4], r1[4], num = 0.0, den = 0.0;
    if (!bloom_residuals (outer, centre, inner, n_inner, delta, r0)
        || !bloom_residuals (outer, centre, inner, n_inner, delta + h, r1))
      return FALSE;
    for (int j = 0; j < n_inner; j++) {
      double g = (r1[j] - r0[j]) / h, wgt = inner[j].weight;
      num += wgt * r0[j] * g;
      den += wgt * g * g;
    }
    if (!(den > 0.0))
      return FALSE;
    delta -= num / den;
  }
  if (!isfinite (delta) || !quad_at_bloom (outer, centre, delta, next, H))
    return FALSE;
  memcpy (quad, next, sizeof (next));
  *bloom_px = delta;
  *bloom_sigma_px = sqrt (var_sum) / n_sum;
  return TRUE;
}

/* @bytes_per_pixel 1 or 2; @stride in bytes. */
static gboolean
check_args (const void *data, int width, int height, int stride, int bytes_per_pixel,
    const double corners[4][2], const TpRefineParams *p, GError **error)
{
  if (data == NULL || corners == NULL || p == NULL) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "refine: NULL %s", data == NULL ? "image" : corners == NULL ? "corners" : "settings");
    return FALSE;
  }
  if (width < 2 || height < 2 || width > G_MAXINT / bytes_per_pixel
      || stride < width * bytes_per_pixel || stride % bytes_per_pixel != 0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "refine: bad image size %d×%d or stride %d bytes for %d-byte pixels", width, height,
        stride, bytes_per_pixel);
    return FALSE;
  }
  if (((guintptr) data) % bytes_per_pixel != 0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "refine: 16-bit image data at an odd address");
    return FALSE;
  }
  if (!(p->width_at_border >= 3.0 && p->max_halfwidth_px > 0.0
          && p->max_halfwidth_px <= TP_REFINE_MAX_HALFWIDTH_PX && p->sample_step_px > 0.0
          && p->end_modules >= 0.0 && p->end_modules <= 0.4 * p->width_at_border
          && p->min_contrast >= 0.0
          && p->max_passes >= 1)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "refine: bad settings (width_at_border %g, max_halfwidth_px %g, sample_step_px %g, "
        "end_modules %g, min_contrast %g, max_passes %d)", p->width_at_border,
        p->max_halfwidth_px, p->sample_step_px, p->end_modules, p->min_contrast,
        p->max_passes);
    return FALSE;
  }
  for (int i = 0; i < 4; i++)
    if (!isfinite (corners[i][0]) || !isfinite (corners[i][1])) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "refine: corner %d is not finite", i);
      return FALSE;
    }
  return TRUE;
}

static gboolean refine_plane (const Plane *im, double corners[4][2],
    const TpRefineParams *params, TpRefineStats *stats, GError **error);

gboolean
tp_refine_quad (const guint8 *data, int width, int height, int stride, double corners[4][2],
    const TpRefineParams *params, TpRefineStats *stats, GError **error)
{
  const Plane im = { data, width, height, stride, FALSE, 1.0 };

  if (!check_args (data, width, height, stride, 1, (const double (*)[2]) corners, params, error))
    return FALSE;
  return refine_plane (&im, corners, params, stats, error);
}

gboolean
tp_refine_quad_u16 (const guint16 *data, int width, int height, int stride_bytes,
    int significant_bits, double corners[4][2], const TpRefineParams *params,
    TpRefineStats *stats, GError **error)
{
  const Plane im = { (const guint8 *) data, width, height, stride_bytes / 2, TRUE,
    255.0 / ((1 << CLAMP (significant_bits, 1, 16)) - 1) };

  if (!check_args (data, width, height, stride_bytes, 2, (const double (*)[2]) corners, params,
          error))
    return FALSE;
  if (significant_bits < 1 || significant_bits > 16) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "refine: %d significant bits is not in 1..16", significant_bits);
    return FALSE;
  }
  return refine_plane (&im, corners, params, stats, error);
}

static gboolean
refine_plane (const Plane *image, double corners[4][2], const TpRefineParams *params,
    TpRefineStats *stats, GError **error)
{
  const Plane im = *image;
  const int width = im.width, height = im.height;
  TpRefineParams p;
  double quad[4][2], out[4][2], max_shift = 0.0, halfwidth = INFINITY, bloom = NAN;
  double bloom_sigma = NAN, pp[2], last_moved = INFINITY;
  gboolean last_held = TRUE;   /* the last pass moved a corner by its window's reach */
  TagLight light;
  EdgeFit fits[4];
  int pass, n_inner_used[4] = { 0 };

  /* The principal point: the centre of vignetting (the image's centre without a camera). */
  pp[0] = params->camera != NULL ? params->camera->K[2] : 0.5 * (width - 1);
  pp[1] = params->camera != NULL ? params->camera->K[5] : 0.5 * (height - 1);
  /* A camera without distortion maps ideal pixels to themselves. */
  p = *params;
  if (p.camera != NULL && !tp_camera_has_distortion (p.camera))
    p.camera = NULL;
  if (p.camera != NULL)
    tp_camera_undistort_points (p.camera, &corners[0][0], 4, &quad[0][0]);
  else
    memcpy (quad, corners, sizeof (quad));

  /* Passes: max_passes, and more (up to EXTRA_PASSES) while the quad still moves by more than
   * SETTLED_FRACTION of the window, each corner by at most the window per pass (a window that
   * holds only the step's tail overshoots: strong over-exposure moves libapriltag's quad by
   * more than the window, e.g. 3.6 px at exposure ×8). */
  for (pass = 0; pass < p.max_passes + EXTRA_PASSES; pass++) {
    double H[9], next[4][2], moved = 0.0;
    /* From the second pass on, the light the first one saw over the tag. */
    const gboolean lit = pass > 0 && tag_light (fits, pp, &light);

    if (!tp_maths_quad_is_convex ((const double (*)[2]) quad, NULL)
        || !tp_quad_homography ((const double (*)[2]) quad, H)) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "quad (%.2f, %.2f) (%.2f, %.2f) (%.2f, %.2f) (%.2f, %.2f) is not a convex quad%s",
          corners[0][0], corners[0][1], corners[1][0], corners[1][1], corners[2][0],
          corners[2][1], corners[3][0], corners[3][1], pass > 0 ? " after refinement" : "");
      return FALSE;
    }
    for (int e = 0; e < 4; e++) {
      static const double whole[1][2] = { { 0.0, 1.0 } };
      const double middle[2] = {
        0.5 * (quad[e][0] + quad[(e + 1) % 4][0]), 0.5 * (quad[e][1] + quad[(e + 1) % 4][1]),
      };
      double gradient[4];
      const Segment seg = {
        "quad edge", e, tag_corner[e], tag_corner[(e + 1) % 4], quad[e], quad[(e + 1) % 4],
        whole, 1, p.end_modules / p.width_at_border, lit ? gradient : NULL,
      };
      if (lit)
        light_at (&light, middle, FALSE, gradient);
      /* The loop never ends on the first pass (it ends lit, or after all of them): the
       * others need the noise. */
      if (!measure_edge (&im, &p, H, &seg, pass > 0, &fits[e], NULL, error))
        return FALSE;
    }
    for (int c = 0; c < 4; c++) {
      if (!intersect (&fits[(c + 3) % 4].line, &fits[c].line, next[c])) {
        g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
            "refine: the edges at corner %d are parallel", c);
        return FALSE;
      }
      {
        double hw = MIN (fits[(c + 3) % 4].halfwidth_px, fits[c].halfwidth_px);
        double dx = next[c][0] - quad[c][0], dy = next[c][1] - quad[c][1], m = hypot (dx, dy);
        if (m > hw) {
          next[c][0] = quad[c][0] + dx * hw / m;
          next[c][1] = quad[c][1] + dy * hw / m;
        }
        moved = MAX (moved, MIN (m, hw));
      }
    }
    memcpy (quad, next, sizeof (quad));
    {
      /* Converged: this pass moved less than CONVERGED_PX, or the passes contract so fast that
       * the next would move less than NEXT_MOVE_PX: each pass is a Newton step, its move about
       * the last one's times their ratio (a pass held at the window tells nothing of that). On
       * the paper's frames the second pass moves ~1e-3 px after a first of ~0.1 px, and the
       * third, ~1e-5 px, is saved: a sixth of the fit's edge measurements. */
      const gboolean converged = lit && (moved < CONVERGED_PX
          || (!last_held && moved * moved < NEXT_MOVE_PX * last_moved));
      double reach = INFINITY;
      for (int e = 0; e < 4; e++)
        reach = MIN (reach, fits[e].halfwidth_px);
      last_moved = moved;
      last_held = !(moved < reach);
      if (converged) {
        pass++;
        break;
      }
    }
    if (pass + 1 >= p.max_passes && lit && moved < SETTLED_FRACTION * fits[0].halfwidth_px) {
      pass++;
      break;
    }
  }
  for (int e = 0; e < 4; e++)
    halfwidth = MIN (halfwidth, fits[e].halfwidth_px);
  if (!(last_moved < SETTLED_FRACTION * halfwidth)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "refine: the edges did not settle (still moving %.2f px after %d passes): the seed "
        "is too far off or the quad is not a tag", last_moved, pass);
    return FALSE;
  }
  /* The measured edges (before the bloom is removed) against the seed: within SEED_MODULES of
   * a module, or the windows walked to some other edge. */
  {
    double side = INFINITY, limit;
    for (int e = 0; e < 4; e++)
      side = MIN (side, hypot (quad[(e + 1) % 4][0] - quad[e][0],
          quad[(e + 1) % 4][1] - quad[e][1]));
    limit = MAX (halfwidth, SEED_MODULES * side / p.width_at_border);
    for (int c = 0; c < 4; c++) {
      double m[2], shift;
      memcpy (m, quad[c], sizeof m);
      ideal_to_image (p.camera, m, 1, m);
      shift = hypot (m[0] - corners[c][0], m[1] - corners[c][1]);
      if (!(shift <= limit)) {
        g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
            "refine: corner %d would move by %.2f px, more than %.2f px (%.2g of a module): "
            "the seed is too far off or the quad is not a tag", c, shift, limit, SEED_MODULES);
        return FALSE;
      }
    }
  }

  if (p.modules != NULL
      && !remove_bloom (&im, &p, fits, tag_light (fits, pp, &light) ? &light : NULL, quad,
          &bloom, &bloom_sigma, n_inner_used))
    bloom = bloom_sigma = NAN;

  memcpy (out, quad, sizeof (out));
  ideal_to_image (p.camera, &out[0][0], 4, &out[0][0]);
  for (int c = 0; c < 4; c++)
    max_shift = MAX (max_shift, hypot (out[c][0] - corners[c][0], out[c][1] - corners[c][1]));

  memcpy (corners, out, sizeof (out));
  if (stats != NULL) {
    stats->passes = pass;
    stats->max_shift_px = max_shift;
    stats->bloom_px = bloom;
    stats->bloom_sigma_px = bloom_sigma;
    memcpy (stats->n_inner_used, n_inner_used, sizeof (n_inner_used));
    for (int e = 0; e < 4; e++) {
      stats->n_used[e] = fits[e].n_used;
      stats->n_rejected[e] = fits[e].n_rejected;
      stats->residual_rms_px[e] = fits[e].residual_rms_px;
      stats->contrast[e] = fits[e].contrast;
      memcpy (stats->edge_cov[e], fits[e].end_cov, sizeof (stats->edge_cov[e]));
    }
  }
  return TRUE;
}
