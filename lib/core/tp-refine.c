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
#include "tp-maths.h"

#define DEFAULT_WIDTH_AT_BORDER 8.0   /* tag36h11 */
#define DEFAULT_MAX_HALFWIDTH_PX 3.0  /* 3.5 sigma of a 0.8 px blur and the pixel box */
#define DEFAULT_SAMPLE_STEP_PX 1.5
#define DEFAULT_END_MODULES 0.5
#define DEFAULT_MIN_CONTRAST 10.0
#define DEFAULT_MAX_PASSES 2

#define MIN_MODULE_PX 2.5             /* below this the window (0.4 module) is under a pixel */
#define WINDOW_MODULES 0.4            /* keeps the window off the next module edge */
#define LEVEL_MODULES 0.5             /* levels around the middle of the border modules, */
#define LEVEL_SPREAD_MODULES 0.3      /* over this much of them, */
#define MAX_LEVEL_PAIRS 8             /* in at most this many points per sample and side */
#define CONVERGED_PX 1e-4
#define MIN_RISE_FRACTION 0.25        /* a window that holds less of the step is too short */
#define MIN_SAMPLES 4                 /* per edge, before and after rejection */
#define REJECT_SIGMAS 3.0
#define MAD_TO_SIGMA 1.4826
#define REJECT_FLOOR_PX 1e-3          /* noise-free edges: do not cut into quantisation ripple */

/* Corner i of the tag square [-1, 1]² in libapriltag's order. */
static const double tag_corner[4][2] = { { -1, 1 }, { 1, 1 }, { 1, -1 }, { -1, -1 } };

/* A borrowed 8-bit image. */
typedef struct {
  const guint8 *data;
  int width, height, stride;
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
} EdgeSample;

/* What one edge measurement gives. */
typedef struct {
  Line line;              /* the fitted edge, ideal px */
  double halfwidth_px;    /* the window's reach across the edge, px */
  int n_used, n_rejected;
  double residual_rms_px;
  double contrast;        /* |outer - inner| at mid-edge, DN */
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

/* TRUE when @p lies within the hull of the pixel centres. */
static inline gboolean
point_in_plane (const Plane *im, const double p[2])
{
  return p[0] >= 0.0 && p[1] >= 0.0 && p[0] <= im->width - 1 && p[1] <= im->height - 1;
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

/* Which points of a run c + k·a_axis are read: the window |k| <= n_half and the level pairs
 * ±(level_lo + j·level_step), j = 0..n_pairs-1. */
typedef struct {
  int axis;               /* 0: along the row, 1: along the column */
  double sign;            /* +1 when the outer side is at +k */
  int n_half;
  int level_lo, level_step, n_pairs;
  gboolean level_on_flat; /* the level points lie where the profile is flat */
} RunShape;

/* The farthest point of a run, in steps from its centre. */
static int
run_half_length (const RunShape *rs)
{
  return MAX (rs->n_half, rs->level_lo + (rs->n_pairs - 1) * rs->level_step);
}

/* The bilinear value at fractions @f along and @g across from pixel @p. */
static inline double
run_point (const guint8 *p, gssize along, gssize across, double f, double g)
{
  return (1.0 - f) * ((1.0 - g) * p[0] + g * p[across])
      + f * ((1.0 - g) * p[along] + g * p[along + across]);
}

/* Reads the run at @c into @e: the window sum S, its rise R and the level means. The bilinear
 * weights are the same at every point of a run. FALSE when its pixels leave the image. */
static gboolean
axis_run (const Plane *im, const double c[2], const RunShape *rs, EdgeSample *e)
{
  const int half = run_half_length (rs), n = rs->n_half;
  const int dims[2] = { im->width, im->height };
  const gssize along = rs->axis == 0 ? 1 : im->stride;
  const gssize across = rs->axis == 0 ? im->stride : 1;
  double lo = c[rs->axis] - half, side = c[1 - rs->axis], f, g, col, sum = 0.0;
  double first = 0.0, last = 0.0, low_side = 0.0, high_side = 0.0;
  const guint8 *q, *r;
  int i0, j0;

  if (!(lo >= 0.0 && side >= 0.0))
    return FALSE;
  i0 = (int) lo;
  j0 = (int) side;
  if (i0 + 2 * half + 1 > dims[rs->axis] - 1 || j0 + 1 > dims[1 - rs->axis] - 1)
    return FALSE;
  f = lo - i0;
  g = side - j0;
  /* q: the pixel at or before the run's centre; point k lies between q[k·along] and
   * q[(k + 1)·along] and the same in the next row (or column). */
  q = im->data + (gssize) (i0 + half) * along + (gssize) j0 * across;

  r = q - n * along;
  col = (1.0 - g) * r[0] + g * r[across];
  for (int k = -n; k <= n; k++) {
    double next, v;
    r += along;
    next = (1.0 - g) * r[0] + g * r[across];
    v = (1.0 - f) * col + f * next;
    sum += v;
    if (k == -n)
      first = v;
    col = next;
    last = v;
  }
  e->sum = sum - 0.5 * (first + last);
  e->rise = rs->sign * (last - first);

  for (int j = 0; j < rs->n_pairs; j++) {
    int k = rs->level_lo + j * rs->level_step;
    low_side += run_point (q - k * along, along, across, f, g);
    high_side += run_point (q + k * along, along, across, f, g);
  }
  e->inner = (rs->sign > 0.0 ? low_side : high_side) / rs->n_pairs;
  e->outer = (rs->sign > 0.0 ? high_side : low_side) / rs->n_pairs;
  return TRUE;
}

/* Locates edge @edge (corner edge -> edge + 1) of the ideal quad @quad with homography @H. */
static gboolean
measure_edge (const Plane *im, const TpRefineParams *p, const double H[9],
    const double quad[4][2], int edge, EdgeFit *fit, GError **error)
{
  const double *T0 = tag_corner[edge], *T1 = tag_corner[(edge + 1) % 4];
  /* The square is centred on the origin: the edge's midpoint is its outward normal. */
  const double nt[2] = { 0.5 * (T0[0] + T1[0]), 0.5 * (T0[1] + T1[1]) };
  const double module_tag = 2.0 / p->width_at_border;
  const double end_modules = p->end_modules / p->width_at_border;
  const double *a = quad[edge], *b = quad[(edge + 1) % 4];
  double d[2] = { b[0] - a[0], b[1] - a[1] }, len = hypot (d[0], d[1]), n[2], centre[2];
  double module_px = INFINITY, across, L, end, in0, in1, out0, out1, rise = 0.0, limit;
  double sum_sq = 0.0;
  RunShape rs;
  int n_samples, n_keep = 0;
  EdgeSample *s;
  double *res;
  gboolean *keep, ok = TRUE;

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
        "quad edge %d: module of %.2f px, below the %.1f px refinement needs", edge, module_px,
        MIN_MODULE_PX);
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
  rs.n_half = MAX (1, (int) floor (L / across));
  L = rs.n_half * across;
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
  if (!(end < 0.45)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "quad edge %d: %.1f px is too short for the %.1f px window", edge, len, L);
    return FALSE;
  }

  n_samples = MAX (MIN_SAMPLES, (int) ceil (len * (1.0 - 2.0 * end) / p->sample_step_px) + 1);
  s = g_new (EdgeSample, n_samples);
  keep = g_new (gboolean, n_samples);
  res = g_new (double, n_samples);

  for (int i = 0; i < n_samples && ok; i++) {
    EdgeSample *e = &s[i];
    double t = end + (1.0 - 2.0 * end) * i / (n_samples - 1), c[3][2];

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
  if (!ok) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "quad edge %d is too close to the image border to refine", edge);
    goto fail;
  }

  /* Levels vary slowly along an edge (illumination): a straight-line fit of each side. The
   * fitted contrast must keep its sign and size all along (linear: check the ends), and the
   * window must hold a fair part of the step. */
  fit_levels (s, n_samples, FALSE, rs.level_on_flat, &in0, &in1);
  fit_levels (s, n_samples, TRUE, rs.level_on_flat, &out0, &out1);
  fit->contrast = fabs (0.5 * (out0 + out1) - 0.5 * (in0 + in1));
  if (!(fabs (out0 - in0) >= p->min_contrast && fabs (out1 - in1) >= p->min_contrast
          && (out0 - in0) * (out1 - in1) > 0.0)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "quad edge %d: outer minus inner level runs from %+.1f to %+.1f DN, needs at least "
        "%.1f DN of one sign", edge, out0 - in0, out1 - in1, p->min_contrast);
    goto fail;
  }
  if (!(rise / (0.5 * (out0 + out1) - 0.5 * (in0 + in1)) >= MIN_RISE_FRACTION)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
        "quad edge %d: the %.1f px window holds too little of the edge (blur too wide)", edge,
        L);
    goto fail;
  }

  for (int i = 0; i < n_samples; i++) {
    EdgeSample *e = &s[i];
    double mid = 0.5 * (in0 + out0 + e->t * (in1 - in0 + out1 - out0));
    double offset = (2.0 * rs.n_half * mid - e->sum) / rise;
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
        "quad edge %d: only %d of %d edge samples are consistent with a line", edge, n_keep,
        n_samples);
    goto fail;
  }
  fit_line (s, keep, n_samples, &fit->line);
  for (int i = 0; i < n_samples; i++)
    if (keep[i]) {
      double r = fit->line.n[0] * s[i].point[0] + fit->line.n[1] * s[i].point[1] - fit->line.c;
      sum_sq += r * r;
    }
  fit->halfwidth_px = L;
  fit->n_used = n_keep;
  fit->n_rejected = n_samples - n_keep;
  fit->residual_rms_px = sqrt (sum_sq / n_keep);
  g_free (s);
  g_free (keep);
  g_free (res);
  return TRUE;

fail:
  g_free (s);
  g_free (keep);
  g_free (res);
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

static gboolean
check_args (const guint8 *data, int width, int height, int stride, const double corners[4][2],
    const TpRefineParams *p, GError **error)
{
  if (data == NULL || corners == NULL || p == NULL) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "refine: NULL %s", data == NULL ? "image" : corners == NULL ? "corners" : "settings");
    return FALSE;
  }
  if (width < 2 || height < 2 || stride < width) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "refine: bad image size %d×%d or stride %d", width, height, stride);
    return FALSE;
  }
  if (!(p->width_at_border >= 3.0 && p->max_halfwidth_px > 0.0 && p->sample_step_px > 0.0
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

gboolean
tp_refine_quad (const guint8 *data, int width, int height, int stride, double corners[4][2],
    const TpRefineParams *params, TpRefineStats *stats, GError **error)
{
  const Plane im = { data, width, height, stride };
  TpRefineParams p;
  double quad[4][2], out[4][2], max_shift = 0.0, halfwidth = INFINITY;
  EdgeFit fits[4];
  int pass;

  if (!check_args (data, width, height, stride, (const double (*)[2]) corners, params, error))
    return FALSE;

  /* A camera without distortion maps ideal pixels to themselves. */
  p = *params;
  if (p.camera != NULL && !tp_camera_has_distortion (p.camera))
    p.camera = NULL;
  if (p.camera != NULL)
    tp_camera_undistort_points (p.camera, &corners[0][0], 4, &quad[0][0]);
  else
    memcpy (quad, corners, sizeof (quad));

  for (pass = 0; pass < p.max_passes; pass++) {
    double H[9], next[4][2], moved = 0.0;

    if (!tp_maths_quad_is_convex ((const double (*)[2]) quad, NULL)
        || !tp_quad_homography ((const double (*)[2]) quad, H)) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "quad (%.2f, %.2f) (%.2f, %.2f) (%.2f, %.2f) (%.2f, %.2f) is not a convex quad%s",
          corners[0][0], corners[0][1], corners[1][0], corners[1][1], corners[2][0],
          corners[2][1], corners[3][0], corners[3][1], pass > 0 ? " after refinement" : "");
      return FALSE;
    }
    for (int e = 0; e < 4; e++)
      if (!measure_edge (&im, &p, H, (const double (*)[2]) quad, e, &fits[e], error))
        return FALSE;
    for (int c = 0; c < 4; c++) {
      if (!intersect (&fits[(c + 3) % 4].line, &fits[c].line, next[c])) {
        g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
            "refine: the edges at corner %d are parallel", c);
        return FALSE;
      }
      moved = MAX (moved, hypot (next[c][0] - quad[c][0], next[c][1] - quad[c][1]));
    }
    memcpy (quad, next, sizeof (quad));
    if (moved < CONVERGED_PX) {
      pass++;
      break;
    }
  }

  memcpy (out, quad, sizeof (out));
  ideal_to_image (p.camera, &out[0][0], 4, &out[0][0]);
  for (int e = 0; e < 4; e++)
    halfwidth = MIN (halfwidth, fits[e].halfwidth_px);
  for (int c = 0; c < 4; c++) {
    double shift = hypot (out[c][0] - corners[c][0], out[c][1] - corners[c][1]);
    if (!(shift <= halfwidth)) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_DEGENERATE,
          "refine: corner %d would move by %.2f px, more than the %.2f px window: the seed "
          "is too far off or the quad is not a tag", c, shift, halfwidth);
      return FALSE;
    }
    max_shift = MAX (max_shift, shift);
  }

  memcpy (corners, out, sizeof (out));
  if (stats != NULL) {
    stats->passes = pass;
    stats->max_shift_px = max_shift;
    for (int e = 0; e < 4; e++) {
      stats->n_used[e] = fits[e].n_used;
      stats->n_rejected[e] = fits[e].n_rejected;
      stats->residual_rms_px[e] = fits[e].residual_rms_px;
      stats->contrast[e] = fits[e].contrast;
    }
  }
  return TRUE;
}
