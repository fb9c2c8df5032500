/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-compare.c — measured poses against the mechanism's stream: loading, registration,
 * alignment, the static (Table 2), dynamic (Fig. 19) and drift (Fig. 20) reports. */
#define G_LOG_DOMAIN "tagpose"

#include <tagpose/tp-compare.h>
#include <tagpose/tp-error.h>
#include <tagpose/tp-mechcsv.h>
#include <tagpose/tp-plot.h>
#include <tagpose/tp-posecsv.h>
#include <tagpose/tp-steps.h>
#include "tp-maths.h"

#include <math.h>
#include <string.h>

#define N_AXES 6

static gboolean
is_rotation (int axis)
{
  return axis >= TP_AXIS_RX;
}

/* @v moved by whole turns to within 180° of @near. */
static double
unwrap_deg (double v, double near)
{
  return v + 360.0 * round ((near - v) / 360.0);
}


/* ---- streams ------------------------------------------------------------------------------ */

static TpCompareStream *
stream_new (const char *path, int n, int n_extra)
{
  TpCompareStream *s = g_new0 (TpCompareStream, 1);
  int m = MAX (n, 1);

  s->path = g_strdup (path);
  s->n = n;
  s->frame = g_new (gint64, m);
  s->t_ns = g_new (gint64, m);
  s->value = g_new0 (double, N_AXES * m);
  s->quat = g_new0 (double, 4 * m);
  s->line = g_new0 (guint, m);
  s->n_extra = n_extra;
  s->extra_name = g_new0 (char *, n_extra + 1);
  s->extra = g_new0 (double, MAX (n_extra * n, 1));
  return s;
}

void
tp_compare_stream_free (TpCompareStream *s)
{
  if (s == NULL)
    return;
  g_free (s->path);
  g_free (s->frame);
  g_free (s->t_ns);
  g_free (s->value);
  g_free (s->quat);
  g_free (s->line);
  g_strfreev (s->extra_name);
  g_free (s->extra);
  g_free (s);
}

int
tp_compare_stream_extra_index (const TpCompareStream *s, const char *name)
{
  g_return_val_if_fail (s != NULL, -1);
  for (int k = 0; name != NULL && k < s->n_extra; k++)
    if (strcmp (s->extra_name[k], name) == 0)
      return k;
  return -1;
}

/* Sets sample @i of @s from @pose (mm): its six values (angles unwrapped against sample i − 1)
 * and quaternion. */
static void
stream_set_pose (TpCompareStream *s, int i, const TpPose *pose)
{
  double euler[3];
  double *v = &s->value[N_AXES * i];

  tp_pose_to_xyz_euler_deg (pose, v, euler);
  for (int k = 0; k < 3; k++)
    v[3 + k] = i > 0 ? unwrap_deg (euler[k], s->value[N_AXES * (i - 1) + 3 + k]) : euler[k];
  tp_rot_to_quat (pose->R, &s->quat[4 * i]);
}

/* has_frames and has_times from the samples. */
static void
stream_finish (TpCompareStream *s)
{
  s->has_frames = s->has_times = s->n > 0;
  for (int i = 0; i < s->n; i++) {
    s->has_frames = s->has_frames && s->frame[i] >= 0;
    s->has_times = s->has_times && s->t_ns[i] != TP_COMPARE_NO_TIME;
  }
}

/* "PATH:LINE: " or, without a line, "PATH: row I: ". g_free() it. */
static char *
where (const TpCompareStream *s, int i)
{
  if (s->line[i] > 0)
    return g_strdup_printf ("%s:%u: ", s->path, s->line[i]);
  return g_strdup_printf ("%s: row %d: ", s->path, i);
}

/* ---- the mechanism CSV (tp-mechcsv.h) ------------------------------------------------------ */

static TpCompareStream *
mech_csv_load (const char *path, GError **error)
{
  char **names = NULL;
  GArray *rows = tp_mech_csv_load (path, &names, error);
  TpCompareStream *s = NULL;

  if (rows == NULL)
    return NULL;
  if (rows->len == 0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s:1: no samples after the header",
        path);
    goto out;
  }
  s = stream_new (path, (int) rows->len, (int) g_strv_length (names));
  for (int k = 0; k < s->n_extra; k++)
    s->extra_name[k] = g_strdup (names[k]);
  for (int i = 0; i < s->n; i++) {
    const TpMechRow *r = &g_array_index (rows, TpMechRow, i);
    s->frame[i] = r->has_frame ? (gint64) MIN (r->frame, (guint64) G_MAXINT64) : -1;
    s->t_ns[i] = r->has_t ? r->t_ns : TP_COMPARE_NO_TIME;
    s->line[i] = r->line;
    stream_set_pose (s, i, &r->pose);
    memcpy (&s->extra[s->n_extra * i], r->extra, sizeof (double) * s->n_extra);
  }
  stream_finish (s);
out:
  g_array_unref (rows);
  g_strfreev (names);
  return s;
}

TpCompareStream *
tp_compare_mechanism_load (const char *path, GError **error)
{
  g_return_val_if_fail (path != NULL, NULL);
  return mech_csv_load (path, error);
}

/* ---- the measured stream ---------------------------------------------------------------- */

void
tp_compare_platform_in_base (const TpPose *camera_in_base, const TpPose *array_in_camera,
    const TpPose *array_in_platform, TpPose *out)
{
  TpPose p = *array_in_camera;

  if (camera_in_base != NULL)
    tp_pose_compose (camera_in_base, &p, &p);
  if (array_in_platform != NULL) {
    TpPose inv;
    tp_pose_invert (array_in_platform, &inv);
    tp_pose_compose (&p, &inv, &p);
  }
  *out = p;
}

/* The measured stream of @rows with @lines[i] the source line of rows[i] (NULL: unknown). */
static TpCompareStream *
measured_from_rows (const GArray *rows, const guint *lines, const char *label, double unit_in_mm,
    const TpPose *camera_in_base, const TpPose *array_in_platform, GError **error)
{
  TpCompareStream *s;
  int n = 0;

  if (!(unit_in_mm > 0.0) || !isfinite (unit_in_mm)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "%s: unit_in_mm must be > 0 (got %g)", label, unit_in_mm);
    return NULL;
  }
  for (guint i = 0; i < rows->len; i++)
    n += g_array_index (rows, TpPoseRow, i).valid;
  s = stream_new (label, n, 0);
  n = 0;
  for (guint i = 0; i < rows->len; i++) {
    const TpPoseRow *row = &g_array_index (rows, TpPoseRow, i);
    TpPose pose;
    if (!row->valid)
      continue;
    pose = row->pose;
    for (int k = 0; k < 3; k++)
      pose.t[k] *= unit_in_mm;
    tp_compare_platform_in_base (camera_in_base, &pose, array_in_platform, &pose);
    s->frame[n] = (gint64) MIN (row->frame, (guint64) G_MAXINT64);
    s->t_ns[n] = row->pts_ns >= 0 ? row->pts_ns : TP_COMPARE_NO_TIME;
    s->line[n] = lines != NULL ? lines[i] : 0;
    stream_set_pose (s, n, &pose);
    n++;
  }
  /* Times must increase: pairing by time needs an order. */
  for (int i = 0, prev = -1; i < s->n; i++) {
    if (s->t_ns[i] == TP_COMPARE_NO_TIME)
      continue;
    if (prev >= 0 && s->t_ns[i] <= s->t_ns[prev]) {
      char *at = where (s, i), *before = s->line[prev] > 0
          ? g_strdup_printf ("line %u", s->line[prev]) : g_strdup_printf ("row %d", prev);
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%spts_ns %" G_GINT64_FORMAT
          " is not after the previous pose's, %" G_GINT64_FORMAT " (%s): times must increase",
          at, s->t_ns[i], s->t_ns[prev], before);
      g_free (at);
      g_free (before);
      tp_compare_stream_free (s);
      return NULL;
    }
    prev = i;
  }
  stream_finish (s);
  return s;
}

TpCompareStream *
tp_compare_measured_from_rows (const GArray *rows, const char *label, double unit_in_mm,
    const TpPose *camera_in_base, const TpPose *array_in_platform, GError **error)
{
  g_return_val_if_fail (rows != NULL, NULL);
  return measured_from_rows (rows, NULL, label != NULL ? label : "measured", unit_in_mm,
      camera_in_base, array_in_platform, error);
}

/* The line of each data row of the pose table @path: tp_pose_csv_load_full skips blank lines
 * (blank after dropping trailing blanks), so row k is the k-th other line after the header.
 * NULL if the file cannot be read again. */
static guint *
pose_csv_row_lines (const char *path, guint n_rows)
{
  char *contents = NULL;
  gsize len = 0;
  guint *lines, line = 1, k = 0;
  const char *p, *end;

  if (!g_file_get_contents (path, &contents, &len, NULL))
    return NULL;
  lines = g_new0 (guint, MAX (n_rows, 1));
  p = memchr (contents, '\n', len);
  end = contents + len;
  while (p != NULL && k < n_rows) {
    const char *start = p + 1, *nl = memchr (start, '\n', (gsize) (end - start));
    const char *stop = nl != NULL ? nl : end;
    gboolean blank = TRUE;
    line++;
    for (const char *c = start; blank && c < stop; c++)
      blank = g_ascii_isspace (*c);
    if (!blank)
      lines[k++] = line;
    p = nl;
  }
  g_free (contents);
  return lines;
}

TpCompareStream *
tp_compare_measured_load (const char *path, double unit_in_mm, const TpPose *camera_in_base,
    const TpPose *array_in_platform, char **warning, GError **error)
{
  GArray *rows;
  guint *lines;
  TpCompareStream *s;

  g_return_val_if_fail (path != NULL, NULL);
  rows = tp_pose_csv_load_full (path, TP_POSE_CSV_LOAD_DEFAULT, warning, error);
  if (rows == NULL)
    return NULL;
  lines = pose_csv_row_lines (path, rows->len);
  s = measured_from_rows (rows, lines, path, unit_in_mm, camera_in_base, array_in_platform,
      error);
  g_free (lines);
  g_array_unref (rows);
  return s;
}

/* ---- resampling ---------------------------------------------------------------------------- */

/* The mechanism samples with a time, as seconds on the measured clock (since @origin_ns, moved
 * by @offset_s). Plain value type over borrowed arrays. */
typedef struct {
  const TpCompareStream *s;
  int n;
  int *index;         /* n sample indices */
  double *t;          /* n times, s */
} TimeIndex;

static void
time_index_init (TimeIndex *ti, const TpCompareStream *s, gint64 origin_ns, double offset_s)
{
  ti->s = s;
  ti->n = 0;
  ti->index = g_new (int, MAX (s->n, 1));
  ti->t = g_new (double, MAX (s->n, 1));
  for (int i = 0; i < s->n; i++)
    if (s->t_ns[i] != TP_COMPARE_NO_TIME) {
      ti->index[ti->n] = i;
      ti->t[ti->n] = (double) (s->t_ns[i] - origin_ns) * 1e-9 + offset_s;
      ti->n++;
    }
}

static void
time_index_clear (TimeIndex *ti)
{
  g_free (ti->index);
  g_free (ti->t);
}

/* The k with t[k] <= @t < t[k + 1] (0 <= k < n - 1; k = n - 2 at t = t[n - 1]), or -1 outside
 * [t[0], t[n - 1]] or with fewer than 2 samples. */
static int
time_index_find (const TimeIndex *ti, double t)
{
  int lo = 0, hi;

  if (ti->n < 2 || !(t >= ti->t[0]) || !(t <= ti->t[ti->n - 1]))
    return -1;
  hi = ti->n - 1;
  while (hi - lo > 1) {
    int mid = (lo + hi) / 2;
    if (ti->t[mid] <= t)
      lo = mid;
    else
      hi = mid;
  }
  return lo;
}

/* Axis @axis of the mechanism at @t by linear interpolation; NaN outside. */
static double
time_index_axis (const TimeIndex *ti, int axis, double t)
{
  int k = time_index_find (ti, t);
  double f, v0, v1;

  if (k < 0)
    return NAN;
  f = (t - ti->t[k]) / (ti->t[k + 1] - ti->t[k]);
  v0 = ti->s->value[N_AXES * ti->index[k] + axis];
  v1 = ti->s->value[N_AXES * ti->index[k + 1] + axis];
  return v0 + f * (v1 - v0);
}

/* Spherical interpolation from @q0 to @q1 (unit, w x y z) at @f in [0, 1]. */
static void
quat_slerp (const double q0[4], const double q1[4], double f, double out[4])
{
  double b[4], dot = 0.0, w0, w1, norm = 0.0;

  for (int k = 0; k < 4; k++)
    dot += q0[k] * q1[k];
  for (int k = 0; k < 4; k++)
    b[k] = dot < 0.0 ? -q1[k] : q1[k];   /* the shorter way round */
  dot = fabs (dot);
  if (dot > 1.0 - 1e-12) {
    w0 = 1.0 - f;   /* nearly equal: linear, then normalised */
    w1 = f;
  } else {
    double theta = acos (dot), st = sin (theta);
    w0 = sin ((1.0 - f) * theta) / st;
    w1 = sin (f * theta) / st;
  }
  for (int k = 0; k < 4; k++) {
    out[k] = w0 * q0[k] + w1 * b[k];
    norm += out[k] * out[k];
  }
  norm = sqrt (norm);
  for (int k = 0; k < 4; k++)
    out[k] /= norm;
}

/* The mechanism's six values and extra columns at @t between samples k and k + 1 of @ti:
 * translations and extras linear, the rotation by slerp (its Euler angles unwrapped to the
 * linear interpolation of the samples' angles). */
static void
time_index_sample (const TimeIndex *ti, int k, double t, double value[N_AXES], double *extra)
{
  const TpCompareStream *s = ti->s;
  int i0 = ti->index[k], i1 = ti->index[k + 1];
  double f = (t - ti->t[k]) / (ti->t[k + 1] - ti->t[k]), q[4], R[9], e[3];
  const double *v0 = &s->value[N_AXES * i0], *v1 = &s->value[N_AXES * i1];

  for (int a = 0; a < N_AXES; a++)
    value[a] = v0[a] + f * (v1[a] - v0[a]);
  quat_slerp (&s->quat[4 * i0], &s->quat[4 * i1], f, q);
  tp_rot_from_quat (q, R);
  tp_rot_to_euler (R, &e[0], &e[1], &e[2]);
  for (int a = 0; a < 3; a++)
    value[3 + a] = unwrap_deg (e[a] * 180.0 / G_PI, value[3 + a]);
  for (int c = 0; c < s->n_extra; c++) {
    double x0 = s->extra[s->n_extra * i0 + c], x1 = s->extra[s->n_extra * i1 + c];
    extra[c] = x0 + f * (x1 - x0);
  }
}

/* The median of the intervals of @ti, s (0 with fewer than 2 samples). */
static double
time_index_median_interval (const TimeIndex *ti)
{
  double *d, med;

  if (ti->n < 2)
    return 0.0;
  d = g_new (double, ti->n - 1);
  for (int k = 0; k + 1 < ti->n; k++)
    d[k] = ti->t[k + 1] - ti->t[k];
  med = tp_maths_median (d, ti->n - 1);
  g_free (d);
  return med;
}

/* ---- the delay fit ------------------------------------------------------------------------- */

typedef struct {
  const TimeIndex *mech;
  int axis;
  int n;
  const double *t, *y;   /* measured samples */
} DelayFit;

/* Mean squared residual of y ≈ a + b·m(t − d) for delay @d; @a, @b out. */
static double
delay_cost (const DelayFit *f, double d, double *a, double *b)
{
  double sm = 0.0, sy = 0.0, smm = 0.0, smy = 0.0, syy = 0.0, n = f->n, cov, var, r;

  for (int i = 0; i < f->n; i++) {
    double m = time_index_axis (f->mech, f->axis, f->t[i] - d);
    sm += m;
    sy += f->y[i];
    smm += m * m;
    smy += m * f->y[i];
    syy += f->y[i] * f->y[i];
  }
  var = smm - sm * sm / n;
  cov = smy - sm * sy / n;
  *b = var > 0.0 ? cov / var : 0.0;
  *a = (sy - *b * sm) / n;
  r = syy - sy * sy / n - *b * cov;
  return MAX (r, 0.0) / n;
}

gboolean
tp_compare_fit_delay (const TpCompareStream *measured, const TpCompareStream *mechanism,
    TpAxis axis, double offset_s, double from_s, double to_s, double max_delay_s,
    double *delay_s, double *gain, double *rms, GError **error)
{
  TimeIndex mech;
  DelayFit fit;
  GArray *t, *y;
  gint64 origin = 0;
  double lo, hi, best = G_MAXDOUBLE, best_d = 0.0, a, b, m_min = G_MAXDOUBLE, m_max = -G_MAXDOUBLE;
  const int grid = 200;
  gboolean ok = FALSE;

  g_return_val_if_fail (measured != NULL && mechanism != NULL, FALSE);
  if (axis < TP_AXIS_X || axis >= TP_N_AXES || !(max_delay_s > 0.0) || !isfinite (max_delay_s)
      || !isfinite (offset_s)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "delay fit: bad axis, offset or max delay (%g s; must be > 0)", max_delay_s);
    return FALSE;
  }
  for (int i = 0; i < measured->n; i++)
    if (measured->t_ns[i] != TP_COMPARE_NO_TIME) {
      origin = measured->t_ns[i];
      break;
    }
  time_index_init (&mech, mechanism, origin, offset_s);
  t = g_array_new (FALSE, FALSE, sizeof (double));
  y = g_array_new (FALSE, FALSE, sizeof (double));
  /* Only samples that pair for every delay tried: the cost then compares like with like. */
  for (int i = 0; mech.n >= 2 && i < measured->n; i++) {
    double ti, yi;
    if (measured->t_ns[i] == TP_COMPARE_NO_TIME)
      continue;
    ti = (double) (measured->t_ns[i] - origin) * 1e-9;
    if (ti < from_s || ti > to_s || ti - max_delay_s < mech.t[0]
        || ti + max_delay_s > mech.t[mech.n - 1])
      continue;
    yi = measured->value[N_AXES * i + axis];
    g_array_append_val (t, ti);
    g_array_append_val (y, yi);
  }
  if (t->len < 4) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND, "delay fit: %u measured samples "
        "of %s pair with %s over ±%g s of delay; at least 4 are needed", t->len, measured->path,
        mechanism->path, max_delay_s);
    goto out;
  }
  fit.mech = &mech;
  fit.axis = axis;
  fit.n = (int) t->len;
  fit.t = (const double *) t->data;
  fit.y = (const double *) y->data;
  for (int i = 0; i < fit.n; i++) {
    double m = time_index_axis (&mech, axis, fit.t[i]);
    m_min = MIN (m_min, m);
    m_max = MAX (m_max, m);
  }
  if (!(m_max - m_min > 1e-9)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND, "delay fit: %s does not move "
        "along %s there: no delay to find", mechanism->path, tp_axis_name (axis));
    goto out;
  }
  for (int k = 0; k <= grid; k++) {
    double d = -max_delay_s + 2.0 * max_delay_s * k / grid, c = delay_cost (&fit, d, &a, &b);
    if (c < best) {
      best = c;
      best_d = d;
    }
  }
  /* Golden section within a grid cell either side of the best grid point. */
  lo = best_d - 2.0 * max_delay_s / grid;
  hi = best_d + 2.0 * max_delay_s / grid;
  {
    const double g = (sqrt (5.0) - 1.0) / 2.0;
    double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo);
    double f1 = delay_cost (&fit, x1, &a, &b), f2 = delay_cost (&fit, x2, &a, &b);
    for (int it = 0; it < 80 && hi - lo > 1e-9; it++) {
      if (f1 <= f2) {
        hi = x2;
        x2 = x1;
        f2 = f1;
        x1 = hi - g * (hi - lo);
        f1 = delay_cost (&fit, x1, &a, &b);
      } else {
        lo = x1;
        x1 = x2;
        f1 = f2;
        x2 = lo + g * (hi - lo);
        f2 = delay_cost (&fit, x2, &a, &b);
      }
    }
    if (MIN (f1, f2) < best) {
      best_d = f1 <= f2 ? x1 : x2;
      best = MIN (f1, f2);
    }
  }
  best = delay_cost (&fit, best_d, &a, &b);
  if (delay_s != NULL)
    *delay_s = best_d;
  if (gain != NULL)
    *gain = b;
  if (rms != NULL)
    *rms = sqrt (best);
  ok = TRUE;

out:
  g_array_unref (t);
  g_array_unref (y);
  time_index_clear (&mech);
  return ok;
}

/* ---- alignment ----------------------------------------------------------------------------- */

void
tp_compare_align_params_init (TpCompareAlignParams *p)
{
  memset (p, 0, sizeof (*p));
  p->mode = TP_COMPARE_ALIGN_AUTO;
  p->max_delay_s = 0.5;
}

void
tp_compare_aligned_free (TpCompareAligned *a)
{
  if (a == NULL)
    return;
  g_free (a->index);
  g_free (a->t);
  g_free (a->measured);
  g_free (a->mechanism);
  g_free (a->delta);
  g_strfreev (a->extra_name);
  g_free (a->extra);
  g_free (a);
}

static gint64
first_time (const TpCompareStream *s)
{
  for (int i = 0; i < s->n; i++)
    if (s->t_ns[i] != TP_COMPARE_NO_TIME)
      return s->t_ns[i];
  return TP_COMPARE_NO_TIME;
}

static gint64
last_time (const TpCompareStream *s)
{
  for (int i = s->n - 1; i >= 0; i--)
    if (s->t_ns[i] != TP_COMPARE_NO_TIME)
      return s->t_ns[i];
  return TP_COMPARE_NO_TIME;
}

/* "frames F0..F1" of the samples with a frame, or "no frames". g_free() it. */
static char *
frame_span (const TpCompareStream *s)
{
  gint64 lo = G_MAXINT64, hi = -1;
  for (int i = 0; i < s->n; i++)
    if (s->frame[i] >= 0) {
      lo = MIN (lo, s->frame[i]);
      hi = MAX (hi, s->frame[i]);
    }
  if (hi < 0)
    return g_strdup ("no frame numbers");
  return g_strdup_printf ("frames %" G_GINT64_FORMAT "..%" G_GINT64_FORMAT, lo, hi);
}

/* "t = A .. B s" on the measured clock (since @origin, moved by @offset), or "no times". */
static char *
time_span (const TpCompareStream *s, gint64 origin, double offset_s)
{
  gint64 t0 = first_time (s), t1 = last_time (s);
  if (t0 == TP_COMPARE_NO_TIME)
    return g_strdup ("no time stamps");
  return g_strdup_printf ("t = %.6f .. %.6f s", (double) (t0 - origin) * 1e-9 + offset_s,
      (double) (t1 - origin) * 1e-9 + offset_s);
}

/* The axis the mechanism moves most along: translations in mm and rotations in degrees
 * compared as they are (a hexapod's travel is of the same order in both). */
static TpAxis
most_moving_axis (const TpCompareStream *s)
{
  double best = -1.0;
  TpAxis axis = TP_AXIS_X;

  for (int a = 0; a < N_AXES; a++) {
    double lo = G_MAXDOUBLE, hi = -G_MAXDOUBLE;
    for (int i = 0; i < s->n; i++) {
      lo = MIN (lo, s->value[N_AXES * i + a]);
      hi = MAX (hi, s->value[N_AXES * i + a]);
    }
    if (hi - lo > best) {
      best = hi - lo;
      axis = (TpAxis) a;
    }
  }
  return axis;
}

TpCompareAligned *
tp_compare_align (const TpCompareStream *measured, const TpCompareStream *mechanism,
    const TpCompareAlignParams *params, GError **error)
{
  TpCompareAlignParams p;
  TpCompareAligned *a;
  TimeIndex mech = { 0 };
  GHashTable *frames = NULL;
  double max_gap = 0.0;
  int n_extra = mechanism->n_extra, n = 0;

  g_return_val_if_fail (measured != NULL && mechanism != NULL, NULL);
  if (params != NULL)
    p = *params;
  else
    tp_compare_align_params_init (&p);
  if (p.mode == TP_COMPARE_ALIGN_AUTO)
    p.mode = mechanism->has_frames ? TP_COMPARE_ALIGN_FRAME : TP_COMPARE_ALIGN_TIME;
  if (!isfinite (p.offset_s)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "offset: not finite");
    return NULL;
  }
  if (p.mode == TP_COMPARE_ALIGN_FRAME && p.estimate_offset) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "the offset is estimated "
        "only when pairing by time (%s has frame numbers: pairing by frame)", mechanism->path);
    return NULL;
  }
  if (p.mode == TP_COMPARE_ALIGN_FRAME && !mechanism->has_frames) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "%s: not every row has a frame number: cannot align by frame", mechanism->path);
    return NULL;
  }
  if (p.mode == TP_COMPARE_ALIGN_TIME) {
    if (first_time (mechanism) == TP_COMPARE_NO_TIME || first_time (measured) == TP_COMPARE_NO_TIME) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "%s: no time stamps "
          "(%s): cannot align by time", first_time (mechanism) == TP_COMPARE_NO_TIME
          ? mechanism->path : measured->path, first_time (mechanism) == TP_COMPARE_NO_TIME
          ? "t_ns" : "pts_ns");
      return NULL;
    }
  }

  a = g_new0 (TpCompareAligned, 1);
  a->mode = p.mode;
  a->offset_axis = TP_N_AXES;
  a->origin_ns = first_time (measured) != TP_COMPARE_NO_TIME ? first_time (measured) : 0;
  if (p.mode == TP_COMPARE_ALIGN_TIME && p.estimate_offset) {
    TpAxis axis = most_moving_axis (mechanism);
    double delay = 0.0;
    if (!tp_compare_fit_delay (measured, mechanism, axis, p.offset_s, -INFINITY, INFINITY,
            p.max_delay_s, &delay, NULL, NULL, error)) {
      g_prefix_error (error, "estimating the offset on %s: ", tp_axis_name (axis));
      tp_compare_aligned_free (a);
      return NULL;
    }
    p.offset_s += delay;
    a->offset_axis = axis;
  }
  a->offset_s = p.offset_s;
  a->index = g_new (int, MAX (measured->n, 1));
  a->t = g_new (double, MAX (measured->n, 1));
  a->measured = g_new (double, N_AXES * MAX (measured->n, 1));
  a->mechanism = g_new (double, N_AXES * MAX (measured->n, 1));
  a->delta = g_new (double, N_AXES * MAX (measured->n, 1));
  a->n_extra = n_extra;
  a->extra_name = g_strdupv (mechanism->extra_name);
  a->extra = g_new0 (double, MAX (n_extra * measured->n, 1));

  if (p.mode == TP_COMPARE_ALIGN_TIME) {
    time_index_init (&mech, mechanism, a->origin_ns, p.offset_s);
    max_gap = p.max_gap_s == 0.0 ? 10.0 * time_index_median_interval (&mech)
        : p.max_gap_s < 0.0 ? INFINITY : p.max_gap_s;
  } else {
    frames = g_hash_table_new (g_int64_hash, g_int64_equal);
    for (int i = 0; i < mechanism->n; i++)
      g_hash_table_insert (frames, &mechanism->frame[i], GINT_TO_POINTER (i + 1));
  }

  for (int i = 0; i < measured->n; i++) {
    double t = measured->t_ns[i] != TP_COMPARE_NO_TIME
        ? (double) (measured->t_ns[i] - a->origin_ns) * 1e-9 : NAN;
    double *mv = &a->mechanism[N_AXES * n], *ex = &a->extra[n_extra * n];

    if (p.mode == TP_COMPARE_ALIGN_TIME) {
      int k = isnan (t) ? -1 : time_index_find (&mech, t);
      /* no pair across a gap, unless on a mechanism sample itself (f = 0 or 1) */
      if (k < 0 || (mech.t[k + 1] - mech.t[k] > max_gap && t != mech.t[k]
              && t != mech.t[k + 1]))
        continue;
      time_index_sample (&mech, k, t, mv, ex);
    } else {
      int j = measured->frame[i] < 0 ? 0
          : GPOINTER_TO_INT (g_hash_table_lookup (frames, &measured->frame[i]));
      if (j == 0)
        continue;
      memcpy (mv, &mechanism->value[N_AXES * (j - 1)], sizeof (double) * N_AXES);
      memcpy (ex, &mechanism->extra[n_extra * (j - 1)], sizeof (double) * n_extra);
    }
    a->index[n] = i;
    a->t[n] = t;
    for (int ax = 0; ax < N_AXES; ax++) {
      double m = measured->value[N_AXES * i + ax];
      a->measured[N_AXES * n + ax] = m;
      a->delta[N_AXES * n + ax] = is_rotation (ax) ? tp_angle_wrap_deg (m - mv[ax]) : m - mv[ax];
    }
    n++;
  }
  a->n = n;
  a->n_unpaired = measured->n - n;
  if (frames != NULL)
    g_hash_table_destroy (frames);
  time_index_clear (&mech);

  if (n == 0) {
    char *m_span = p.mode == TP_COMPARE_ALIGN_TIME ? time_span (measured, a->origin_ns, 0.0)
        : frame_span (measured);
    char *k_span = p.mode == TP_COMPARE_ALIGN_TIME
        ? time_span (mechanism, a->origin_ns, p.offset_s) : frame_span (mechanism);
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND, "no overlap by %s: %s has %d "
        "poses at %s, %s has %d samples at %s%s", p.mode == TP_COMPARE_ALIGN_TIME ? "time"
        : "frame", measured->path, measured->n, m_span, mechanism->path, mechanism->n, k_span,
        p.mode == TP_COMPARE_ALIGN_TIME ? " (measured clock, offset applied)" : "");
    g_free (m_span);
    g_free (k_span);
    tp_compare_aligned_free (a);
    return NULL;
  }
  return a;
}

/* ---- small statistics ---------------------------------------------------------------------- */

/* Least-squares line y ≈ c + s·x over @n points; @se the slope's standard error (NaN for
 * n < 3), @resid the residual standard deviation (n − 2). FALSE when x does not spread. */
static gboolean
line_fit (const double *x, const double *y, int n, double *slope, double *se,
    double *intercept, double *resid)
{
  double mx = 0.0, my = 0.0, sxx = 0.0, sxy = 0.0, ssr = 0.0;

  *slope = *se = *intercept = *resid = NAN;
  if (n < 2)
    return FALSE;
  for (int i = 0; i < n; i++) {
    mx += x[i];
    my += y[i];
  }
  mx /= n;
  my /= n;
  for (int i = 0; i < n; i++) {
    double dx = x[i] - mx;
    sxx += dx * dx;
    sxy += dx * (y[i] - my);
  }
  if (!(sxx > 0.0))
    return FALSE;
  *slope = sxy / sxx;
  *intercept = my - *slope * mx;
  for (int i = 0; i < n; i++) {
    double r = y[i] - *intercept - *slope * x[i];
    ssr += r * r;
  }
  if (n >= 3) {
    *resid = sqrt (ssr / (n - 2));
    *se = *resid / sqrt (sxx);
  }
  return TRUE;
}

/* ---- static poses ------------------------------------------------------------------------ */

void
tp_compare_static_params_init (TpCompareStaticParams *p)
{
  memset (p, 0, sizeof (*p));
  p->tol_mm = 0.001;
  p->tol_deg = 0.001;
  p->trim = 1;
  p->min_samples = 3;
}

void
tp_compare_static_free (TpCompareStaticReport *r)
{
  if (r == NULL)
    return;
  g_free (r->pose);
  g_free (r);
}

/* TRUE when pair @j's mechanism pose belongs to the pose that starts at pair @first. */
static gboolean
same_pose (const TpCompareAligned *a, const TpCompareStaticParams *p, int column, int first,
    int j)
{
  if (column >= 0) {
    double v0 = a->extra[a->n_extra * first + column], v = a->extra[a->n_extra * j + column];
    return v == v0;   /* an index column: interpolation across a change gives another value */
  }
  for (int ax = 0; ax < N_AXES; ax++) {
    double d = fabs (a->mechanism[N_AXES * j + ax] - a->mechanism[N_AXES * first + ax]);
    if (!(d <= (is_rotation (ax) ? p->tol_deg : p->tol_mm)))
      return FALSE;
  }
  return TRUE;
}

TpCompareStaticReport *
tp_compare_static (const TpCompareAligned *a, const TpCompareStaticParams *params,
    GError **error)
{
  TpCompareStaticParams p;
  TpCompareStaticReport *r;
  GArray *poses;
  int column = -1;
  double pooled[N_AXES] = { 0 }, sum_sq[N_AXES] = { 0 };
  int dof = 0;

  g_return_val_if_fail (a != NULL, NULL);
  if (params != NULL)
    p = *params;
  else
    tp_compare_static_params_init (&p);
  if (!(p.tol_mm >= 0.0) || !(p.tol_deg >= 0.0) || p.trim < 0 || p.min_samples < 2) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "static poses: tolerances "
        "must be >= 0, trim >= 0 and min_samples >= 2 (got %g mm, %g deg, %d, %d)", p.tol_mm,
        p.tol_deg, p.trim, p.min_samples);
    return NULL;
  }
  if (p.group_column != NULL) {
    for (int k = 0; k < a->n_extra; k++)
      if (strcmp (a->extra_name[k], p.group_column) == 0)
        column = k;
    if (column < 0) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "static poses: the "
          "mechanism has no column '%s'", p.group_column);
      return NULL;
    }
  }

  poses = g_array_new (FALSE, TRUE, sizeof (TpCompareStaticPose));
  for (int first = 0; first < a->n;) {
    int end = first + 1, from, to;
    while (end < a->n && same_pose (a, &p, column, first, end))
      end++;
    from = first + p.trim;
    to = end - p.trim;
    if (to - from >= p.min_samples) {
      TpCompareStaticPose pose = { 0 };
      int n = to - from;
      pose.first = from;
      pose.count = n;
      pose.t_from = a->t[from];
      pose.t_to = a->t[to - 1];
      for (int ax = 0; ax < N_AXES; ax++) {
        double sm = 0.0, sd = 0.0, sdd = 0.0;
        for (int j = from; j < to; j++) {
          double d = a->delta[N_AXES * j + ax];
          sm += a->mechanism[N_AXES * j + ax];
          sd += d;
          sdd += d * d;
        }
        pose.mechanism[ax] = sm / n;
        pose.mean[ax] = sd / n;
        pose.rms[ax] = sqrt (sdd / n);
        {
          double ss = 0.0;
          for (int j = from; j < to; j++) {
            double e = a->delta[N_AXES * j + ax] - pose.mean[ax];
            ss += e * e;
          }
          pose.std[ax] = sqrt (ss / (n - 1));
          pooled[ax] += ss;
        }
        sum_sq[ax] += sdd;
      }
      dof += n - 1;
      g_array_append_val (poses, pose);
    }
    first = end;
  }
  if (poses->len == 0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND, "static poses: none with %d "
        "pairs after dropping %d at each end (%d pairs; the mechanism's pose constant within "
        "%g mm and %g deg%s%s)", p.min_samples, p.trim, a->n, p.tol_mm, p.tol_deg,
        column >= 0 ? ", or column " : "", column >= 0 ? p.group_column : "");
    g_array_unref (poses);
    return NULL;
  }

  r = g_new0 (TpCompareStaticReport, 1);
  r->n_poses = (int) poses->len;
  r->pose = (TpCompareStaticPose *) g_array_free (poses, FALSE);
  for (int k = 0; k < r->n_poses; k++)
    r->n_samples += r->pose[k].count;
  for (int ax = 0; ax < N_AXES; ax++) {
    double resid;
    r->rms[ax] = sqrt (sum_sq[ax] / r->n_samples);
    r->std[ax] = sqrt (pooled[ax] / dof);
    r->scale[ax] = r->scale_se[ax] = r->scale_offset[ax] = NAN;
    if (r->n_poses >= 3) {
      double lo = G_MAXDOUBLE, hi = -G_MAXDOUBLE;
      for (int k = 0; k < r->n_poses; k++) {
        lo = MIN (lo, r->pose[k].mechanism[ax]);
        hi = MAX (hi, r->pose[k].mechanism[ax]);
      }
      /* a spread of at least 10 tolerances, else the slope is noise over nothing */
      if (hi - lo > 10.0 * MAX (is_rotation (ax) ? p.tol_deg : p.tol_mm, 1e-9)) {
        double *x = g_new (double, r->n_poses), *y = g_new (double, r->n_poses);
        for (int k = 0; k < r->n_poses; k++) {
          x[k] = r->pose[k].mechanism[ax];
          y[k] = r->pose[k].mean[ax];
        }
        line_fit (x, y, r->n_poses, &r->scale[ax], &r->scale_se[ax], &r->scale_offset[ax],
            &resid);
        g_free (x);
        g_free (y);
      }
    }
  }
  return r;
}

/* Text tables show lengths in µm (of mm) and angles in mdeg (of degrees): both × 1000. */
#define text_scale(axis) 1000.0

static const char *const delta_names[N_AXES] = { "dx", "dy", "dz", "drx", "dry", "drz" };

void
tp_compare_static_to_text (const TpCompareStaticReport *r, GString *out)
{
  g_return_if_fail (r != NULL && out != NULL);
  g_string_append_printf (out, "Static poses (paper Table 2): %d poses, %d pairs; "
      "d = measured - mechanism; x, y, z in um, rx, ry, rz in mdeg\n\n", r->n_poses,
      r->n_samples);
  g_string_append_printf (out, "%4s %6s  %-50s", "pose", "pairs",
      "mechanism [x, y, z (mm), rx, ry, rz (deg)]");
  for (int ax = 0; ax < N_AXES; ax++)
    g_string_append_printf (out, " %9s%-3s %8s", "rms ", delta_names[ax], "std");
  g_string_append_c (out, '\n');
  for (int k = 0; k < r->n_poses; k++) {
    const TpCompareStaticPose *p = &r->pose[k];
    char pose[64];
    g_snprintf (pose, sizeof pose, "[%.3f, %.3f, %.3f, %.3f, %.3f, %.3f]", p->mechanism[0],
        p->mechanism[1], p->mechanism[2], p->mechanism[3], p->mechanism[4], p->mechanism[5]);
    g_string_append_printf (out, "%4d %6d  %-50s", k + 1, p->count, pose);
    for (int ax = 0; ax < N_AXES; ax++)
      g_string_append_printf (out, " %12.3f %8.3f", p->rms[ax] * text_scale (ax),
          p->std[ax] * text_scale (ax));
    g_string_append_c (out, '\n');
  }
  g_string_append_printf (out, "%4s %6d  %-50s", "all", r->n_samples,
      "(rms over all pairs, std pooled within poses)");
  for (int ax = 0; ax < N_AXES; ax++)
    g_string_append_printf (out, " %12.3f %8.3f", r->rms[ax] * text_scale (ax),
        r->std[ax] * text_scale (ax));
  g_string_append (out, "\n\nmean d per pose (the bias; rms^2 = mean^2 + (n-1)/n std^2)\n");
  g_string_append_printf (out, "%4s %6s", "pose", "pairs");
  for (int ax = 0; ax < N_AXES; ax++)
    g_string_append_printf (out, " %12s", delta_names[ax]);
  g_string_append_c (out, '\n');
  for (int k = 0; k < r->n_poses; k++) {
    g_string_append_printf (out, "%4d %6d", k + 1, r->pose[k].count);
    for (int ax = 0; ax < N_AXES; ax++)
      g_string_append_printf (out, " %12.3f", r->pose[k].mean[ax] * text_scale (ax));
    g_string_append_c (out, '\n');
  }
  g_string_append (out, "\nscale: slope of the poses' mean d against the mechanism's value on "
      "the same axis (d = offset + scale * value)\n");
  for (int ax = 0; ax < N_AXES; ax++) {
    if (isnan (r->scale[ax])) {
      g_string_append_printf (out, "  %-3s n/a (fewer than 3 poses, or no spread)\n",
          tp_axis_name ((TpAxis) ax));
      continue;
    }
    g_string_append_printf (out, "  %-3s %+10.4f %% +- %.4f %%   offset %+.3f %s\n",
        tp_axis_name ((TpAxis) ax), 100.0 * r->scale[ax], 100.0 * r->scale_se[ax],
        r->scale_offset[ax] * text_scale (ax), is_rotation (ax) ? "mdeg" : "um");
  }
}

/* ---- steps --------------------------------------------------------------------------------- */

void
tp_compare_step_params_init (TpCompareStepParams *p)
{
  memset (p, 0, sizeof (*p));
  p->axis = TP_AXIS_X;
  p->tol = 0.001;
  p->min_samples = 3;
  p->min_duration_s = 0.1;
  p->max_delay_s = 0.5;
}

void
tp_compare_steps_free (TpCompareStepReport *r)
{
  if (r == NULL)
    return;
  g_free (r->step);
  g_free (r);
}

/* A series of one axis: samples with a time. */
typedef struct {
  int n;
  double *t, *v;
} Series;

static void
series_init (Series *s, const TpCompareStream *stream, int axis, gint64 origin, double offset_s)
{
  s->n = 0;
  s->t = g_new (double, MAX (stream->n, 1));
  s->v = g_new (double, MAX (stream->n, 1));
  for (int i = 0; i < stream->n; i++)
    if (stream->t_ns[i] != TP_COMPARE_NO_TIME) {
      s->t[s->n] = (double) (stream->t_ns[i] - origin) * 1e-9 + offset_s;
      s->v[s->n] = stream->value[N_AXES * i + axis];
      s->n++;
    }
}

static void
series_clear (Series *s)
{
  g_free (s->t);
  g_free (s->v);
}

typedef struct {
  int first, count;
  double mean, std;
} Plateau;

/* Plateaus of @s: runs of samples within @tol of their running mean, at least @min_len
 * samples and @min_duration s long; neighbours whose levels differ by no more than @tol are
 * merged (a noise spike split them). */
static GArray *
find_plateaus (const Series *s, double tol, int min_len, double min_duration)
{
  GArray *out = g_array_new (FALSE, FALSE, sizeof (Plateau));
  int start = 0;

  while (start < s->n) {
    double sum = s->v[start];
    int end = start + 1;
    while (end < s->n && fabs (s->v[end] - sum / (end - start)) <= tol) {
      sum += s->v[end];
      end++;
    }
    if (end - start >= min_len && s->t[end - 1] - s->t[start] >= min_duration) {
      Plateau p = { start, end - start, sum / (end - start), 0.0 };
      double ss = 0.0;
      for (int i = start; i < end; i++)
        ss += (s->v[i] - p.mean) * (s->v[i] - p.mean);
      p.std = sqrt (ss / (p.count - 1));
      if (out->len > 0) {
        Plateau *q = &g_array_index (out, Plateau, out->len - 1);
        if (fabs (q->mean - p.mean) <= tol) {
          /* merge the two runs' statistics (not the samples between them) */
          int n = q->count + p.count;
          double mean = (q->count * q->mean + p.count * p.mean) / n;
          double ss2 = (q->count - 1) * q->std * q->std + (p.count - 1) * p.std * p.std
              + q->count * (q->mean - mean) * (q->mean - mean)
              + p.count * (p.mean - mean) * (p.mean - mean);
          q->count = p.first + p.count - q->first;   /* span, for the window */
          q->mean = mean;
          q->std = sqrt (ss2 / (n - 1));
          start = end;
          continue;
        }
      }
      g_array_append_val (out, p);
    }
    start = end;
  }
  return out;
}

/* The time @s reaches the fraction @f of the way from @before to @after, scanning samples
 * [@i0, @i1] (the last of the plateau before to the first after), interpolated linearly
 * between the samples either side of the first crossing. */
static double
crossing_time (const Series *s, int i0, int i1, double before, double after, double f)
{
  double range = after - before;

  for (int i = i0; i <= i1; i++) {
    double u = (s->v[i] - before) / range;
    if (u >= f) {
      double u0;
      if (i == i0)
        return s->t[i];
      u0 = (s->v[i - 1] - before) / range;
      return s->t[i - 1] + (f - u0) / (u - u0) * (s->t[i] - s->t[i - 1]);
    }
  }
  return NAN;
}

/* One step between consecutive plateaus @a and @b of @s. */
typedef struct {
  const Plateau *a, *b;
  double t10, t50, t90, from, to;
  gboolean used;
} FoundStep;

static GArray *
find_steps (const Series *s, GArray *plateaus, double min_step)
{
  GArray *steps = g_array_new (FALSE, TRUE, sizeof (FoundStep));

  for (guint k = 0; k + 1 < plateaus->len; k++) {
    const Plateau *a = &g_array_index (plateaus, Plateau, k);
    const Plateau *b = &g_array_index (plateaus, Plateau, k + 1);
    int i0 = a->first + a->count - 1, i1 = b->first;
    FoundStep st = { .a = a, .b = b };
    if (fabs (b->mean - a->mean) < min_step)
      continue;
    st.t10 = crossing_time (s, i0, i1, a->mean, b->mean, 0.1);
    st.t50 = crossing_time (s, i0, i1, a->mean, b->mean, 0.5);
    st.t90 = crossing_time (s, i0, i1, a->mean, b->mean, 0.9);
    st.from = s->t[i0];
    st.to = s->t[i1];
    g_array_append_val (steps, st);
  }
  return steps;
}

TpCompareStepReport *
tp_compare_steps (const TpCompareStream *measured, const TpCompareStream *mechanism,
    const TpCompareAlignParams *align, const TpCompareStepParams *params, GError **error)
{
  TpCompareStepParams p;
  TpCompareStepReport *r = NULL;
  Series ms, ks;
  GArray *mp = NULL, *kp = NULL, *msteps = NULL, *ksteps = NULL, *out;
  double offset = align != NULL ? align->offset_s : 0.0, mtol, min_step;
  gint64 origin;

  g_return_val_if_fail (measured != NULL && mechanism != NULL, NULL);
  if (params != NULL)
    p = *params;
  else
    tp_compare_step_params_init (&p);
  if (p.axis < TP_AXIS_X || p.axis >= TP_N_AXES || !(p.tol > 0.0) || !(p.measured_tol >= 0.0)
      || !(p.min_step >= 0.0) || p.min_samples < 2 || !(p.min_duration_s >= 0.0)
      || !(p.max_delay_s > 0.0) || !isfinite (offset)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "steps: bad parameters "
        "(tol %g > 0, measured tol %g >= 0, min step %g >= 0, min samples %d >= 2, min "
        "duration %g s >= 0, max delay %g s > 0)", p.tol, p.measured_tol, p.min_step,
        p.min_samples, p.min_duration_s, p.max_delay_s);
    return NULL;
  }
  origin = first_time (measured);
  if (origin == TP_COMPARE_NO_TIME || first_time (mechanism) == TP_COMPARE_NO_TIME) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "%s: no time stamps: steps "
        "are timed, both streams need them", origin == TP_COMPARE_NO_TIME ? measured->path
        : mechanism->path);
    return NULL;
  }
  series_init (&ms, measured, p.axis, origin, 0.0);
  series_init (&ks, mechanism, p.axis, origin, offset);
  mtol = p.measured_tol > 0.0 ? p.measured_tol
      : MAX (p.tol, 6.0 * tp_steps_noise_estimate (ms.v, ms.n));
  min_step = p.min_step > 0.0 ? p.min_step : 20.0 * p.tol;
  kp = find_plateaus (&ks, p.tol, p.min_samples, p.min_duration_s);
  mp = find_plateaus (&ms, mtol, p.min_samples, p.min_duration_s);
  ksteps = find_steps (&ks, kp, min_step);
  msteps = find_steps (&ms, mp, MAX (min_step, 2.0 * mtol));

  out = g_array_new (FALSE, TRUE, sizeof (TpCompareStep));
  for (guint k = 0; k < ksteps->len; k++) {
    FoundStep *ks_step = &g_array_index (ksteps, FoundStep, k);
    double sign = ks_step->b->mean > ks_step->a->mean ? 1.0 : -1.0, best = G_MAXDOUBLE;
    FoundStep *match = NULL;
    TpCompareStep st;
    double fit_from, fit_to, dur;

    for (guint j = 0; j < msteps->len; j++) {
      FoundStep *m = &g_array_index (msteps, FoundStep, j);
      double d = fabs (m->t50 - ks_step->t50);
      if (m->used || (m->b->mean > m->a->mean ? 1.0 : -1.0) != sign
          || m->t50 < ks_step->from - p.max_delay_s || m->t50 > ks_step->to + p.max_delay_s)
        continue;
      if (d < best) {
        best = d;
        match = m;
      }
    }
    if (match == NULL)
      continue;
    match->used = TRUE;
    memset (&st, 0, sizeof st);
    st.mech_before = ks_step->a->mean;
    st.mech_after = ks_step->b->mean;
    st.mech_size = st.mech_after - st.mech_before;
    st.meas_before = match->a->mean;
    st.meas_after = match->b->mean;
    st.meas_size = st.meas_after - st.meas_before;
    st.meas_n_before = match->a->count;
    st.meas_n_after = match->b->count;
    st.meas_size_se = sqrt (match->a->std * match->a->std / match->a->count
        + match->b->std * match->b->std / match->b->count);
    st.deviation = st.meas_size / st.mech_size - 1.0;
    st.window_from = MIN (ks_step->from, match->from);
    st.window_to = MAX (ks_step->to, match->to);
    st.mech_t10 = ks_step->t10;
    st.mech_t50 = ks_step->t50;
    st.mech_t90 = ks_step->t90;
    st.meas_t10 = match->t10;
    st.meas_t50 = match->t50;
    st.meas_t90 = match->t90;
    st.mech_rise = st.mech_t90 - st.mech_t10;
    st.meas_rise = st.meas_t90 - st.meas_t10;
    st.delay_crossing = st.meas_t50 - st.mech_t50;
    /* The fit sees the motion and as much of the plateaus either side as it lasts, within the
     * plateaus of both streams. */
    dur = st.window_to - st.window_from;
    fit_from = MAX (st.window_from - dur - p.max_delay_s,
        MAX (ms.t[match->a->first], ks.t[ks_step->a->first]));
    fit_to = MIN (st.window_to + dur + p.max_delay_s,
        MIN (ms.t[match->b->first + match->b->count - 1],
            ks.t[ks_step->b->first + ks_step->b->count - 1]));
    if (!tp_compare_fit_delay (measured, mechanism, p.axis, offset, fit_from, fit_to,
            p.max_delay_s, &st.delay_fit, &st.gain_fit, &st.fit_rms, NULL))
      st.delay_fit = st.gain_fit = st.fit_rms = NAN;
    g_array_append_val (out, st);
  }

  if (out->len == 0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND, "steps in %s: %u in %s "
        "(plateaus within %g, steps of at least %g), %u in %s (plateaus within %g), none "
        "paired", tp_axis_name (p.axis), ksteps->len, mechanism->path, p.tol, min_step,
        msteps->len, measured->path, mtol);
    g_array_unref (out);
    goto done;
  }
  r = g_new0 (TpCompareStepReport, 1);
  r->axis = p.axis;
  r->offset_s = offset;
  r->origin_ns = origin;
  r->n_steps = (int) out->len;
  r->step = (TpCompareStep *) g_array_free (out, FALSE);
  r->n_mech_steps = (int) ksteps->len;
  r->n_meas_steps = (int) msteps->len;
  r->measured_tol = mtol;

done:
  g_array_unref (ksteps);
  g_array_unref (msteps);
  g_array_unref (kp);
  g_array_unref (mp);
  series_clear (&ms);
  series_clear (&ks);
  return r;
}

void
tp_compare_steps_to_text (const TpCompareStepReport *r, GString *out)
{
  gboolean rot;
  const char *unit;

  g_return_if_fail (r != NULL && out != NULL);
  rot = is_rotation (r->axis);
  unit = rot ? "deg" : "mm";
  g_string_append_printf (out, "Steps in %s (paper 5.5, Fig. 19): %d paired (%d in the "
      "mechanism's stream, %d in the measured); times on the measured clock, the mechanism's "
      "moved by the offset %+.3f ms; delay > 0: the measured stream is late\n\n",
      tp_axis_name (r->axis), r->n_steps, r->n_mech_steps, r->n_meas_steps, 1e3 * r->offset_s);
  g_string_append_printf (out, "%4s %14s %14s %11s %11s %10s %10s %10s %10s %10s %10s\n",
      "step", "mechanism", "found", "deviation", "+-", "t50", "rise mech", "rise meas",
      "delay t50", "delay fit", "fit gain-1");
  g_string_append_printf (out, "%4s %14s %14s %11s %11s %10s %10s %10s %10s %10s %10s\n", "",
      unit, unit, "%", "%", "s", "ms", "ms", "ms", "ms", "%");
  for (int k = 0; k < r->n_steps; k++) {
    const TpCompareStep *s = &r->step[k];
    g_string_append_printf (out, "%4d %14.6f %14.6f %+11.4f %11.4f %10.4f %10.2f %10.2f "
        "%+10.3f %+10.3f %+10.4f\n", k + 1, s->mech_size, s->meas_size, 100.0 * s->deviation,
        100.0 * s->meas_size_se / fabs (s->mech_size), s->mech_t50, 1e3 * s->mech_rise,
        1e3 * s->meas_rise, 1e3 * s->delay_crossing, 1e3 * s->delay_fit,
        100.0 * (s->gain_fit - 1.0));
  }
  g_string_append (out, "\n");
  for (int k = 0; k < r->n_steps; k++) {
    const TpCompareStep *s = &r->step[k];
    g_string_append_printf (out, "step %d: mechanism %.6f -> %.6f %s, measured %.6f -> %.6f %s "
        "(%d and %d samples); 10/50/90 %%: mechanism %.4f/%.4f/%.4f s, measured "
        "%.4f/%.4f/%.4f s; fit residual %.3f %s; total delay (offset + fit) %+.3f ms\n",
        k + 1, s->mech_before, s->mech_after, unit, s->meas_before, s->meas_after, unit,
        s->meas_n_before, s->meas_n_after, s->mech_t10, s->mech_t50, s->mech_t90,
        s->meas_t10, s->meas_t50, s->meas_t90, s->fit_rms * 1000.0, rot ? "mdeg" : "um",
        1e3 * (r->offset_s + s->delay_fit));
  }
}

/* ---- drift --------------------------------------------------------------------------------- */

void
tp_compare_drift_free (TpCompareDriftReport *r)
{
  if (r == NULL)
    return;
  g_free (r->column);
  g_free (r);
}

TpCompareDriftReport *
tp_compare_drift (const TpCompareAligned *a, const char *column, GError **error)
{
  TpCompareDriftReport *r;
  int c = -1, n = 0;
  double *t, *x, *d;

  g_return_val_if_fail (a != NULL, NULL);
  if (column != NULL) {
    for (int k = 0; k < a->n_extra; k++)
      if (strcmp (a->extra_name[k], column) == 0)
        c = k;
    if (c < 0) {
      GString *names = g_string_new (NULL);
      for (int k = 0; k < a->n_extra; k++)
        g_string_append_printf (names, "%s%s", k > 0 ? ", " : "", a->extra_name[k]);
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "drift: the mechanism has "
          "no column '%s' (it has: %s)", column, names->len > 0 ? names->str : "none");
      g_string_free (names, TRUE);
      return NULL;
    }
  }
  t = g_new (double, MAX (a->n, 1));
  x = g_new (double, MAX (a->n, 1));
  d = g_new (double, N_AXES * MAX (a->n, 1));
  for (int i = 0; i < a->n; i++) {
    if (isnan (a->t[i]) || (c >= 0 && isnan (a->extra[a->n_extra * i + c])))
      continue;   /* no time, or the column left empty at this sample */
    t[n] = a->t[i];
    x[n] = c >= 0 ? a->extra[a->n_extra * i + c] : a->t[i];
    memcpy (&d[N_AXES * n], &a->delta[N_AXES * i], sizeof (double) * N_AXES);
    n++;
  }
  r = g_new0 (TpCompareDriftReport, 1);
  r->n = n;
  r->column = g_strdup (column);
  if (n < 3) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND, "drift: %d pairs with a time; "
        "at least 3 are needed", n);
    goto fail;
  }
  r->column_min = G_MAXDOUBLE;
  r->column_max = -G_MAXDOUBLE;
  for (int i = 0; i < n; i++) {
    r->column_min = MIN (r->column_min, x[i]);
    r->column_max = MAX (r->column_max, x[i]);
  }
  r->t_from = t[0];
  r->t_to = t[n - 1];
  for (int ax = 0; ax < N_AXES; ax++) {
    double ic, resid, first = 0.0;
    int n_first = MIN (10, n);
    {
      double *y = g_new (double, n);
      for (int i = 0; i < n; i++)
        y[i] = d[N_AXES * i + ax];
      line_fit (t, y, n, &r->slope_time[ax], &r->slope_time_se[ax], &ic, &resid);
      if (c < 0)
        r->resid_std[ax] = resid;
      else if (!line_fit (x, y, n, &r->slope_column[ax], &r->slope_column_se[ax], &ic,
              &r->resid_std[ax])) {
        g_free (y);
        g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND, "drift: column '%s' is "
            "constant (%g) over the pairs", column, x[0]);
        goto fail;
      }
      r->delta_min[ax] = G_MAXDOUBLE;
      r->delta_max[ax] = -G_MAXDOUBLE;
      for (int i = 0; i < n; i++) {
        r->delta_min[ax] = MIN (r->delta_min[ax], y[i]);
        r->delta_max[ax] = MAX (r->delta_max[ax], y[i]);
        if (i < n_first)
          first += y[i];
      }
      r->delta_first[ax] = first / n_first;
      g_free (y);
    }
    if (c < 0) {
      r->slope_column[ax] = r->slope_time[ax];
      r->slope_column_se[ax] = r->slope_time_se[ax];
    }
  }
  if (!(r->t_to > r->t_from)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND, "drift: no time span");
    goto fail;
  }
  g_free (t);
  g_free (x);
  g_free (d);
  return r;

fail:
  g_free (t);
  g_free (x);
  g_free (d);
  tp_compare_drift_free (r);
  return NULL;
}

void
tp_compare_drift_to_text (const TpCompareDriftReport *r, GString *out)
{
  const char *col;

  g_return_if_fail (r != NULL && out != NULL);
  col = r->column != NULL ? r->column : "time";
  g_string_append_printf (out, "Drift (paper 5.6, Fig. 20): %d pairs over %.4f h", r->n,
      (r->t_to - r->t_from) / 3600.0);
  if (r->column != NULL)
    g_string_append_printf (out, ", %s from %.4g to %.4g", r->column, r->column_min,
        r->column_max);
  g_string_append (out, "; d = measured - mechanism, um (x, y, z) and mdeg (rx, ry, rz)\n\n");
  g_string_append_printf (out, "%-4s %12s %12s %12s %12s", "axis", "d start", "d min", "d max",
      "span");
  if (r->column != NULL)
    g_string_append_printf (out, " %16s %10s", "per unit", "+-");
  g_string_append_printf (out, " %12s %10s %10s\n", "per hour", "+-", "resid std");
  for (int ax = 0; ax < N_AXES; ax++) {
    double s = text_scale (ax);
    g_string_append_printf (out, "%-4s %12.3f %12.3f %12.3f %12.3f", tp_axis_name ((TpAxis) ax),
        r->delta_first[ax] * s, r->delta_min[ax] * s, r->delta_max[ax] * s,
        (r->delta_max[ax] - r->delta_min[ax]) * s);
    if (r->column != NULL)
      g_string_append_printf (out, " %+16.4f %10.4f", r->slope_column[ax] * s,
          r->slope_column_se[ax] * s);
    g_string_append_printf (out, " %+12.4f %10.4f %10.3f\n", r->slope_time[ax] * s * 3600.0,
        r->slope_time_se[ax] * s * 3600.0, r->resid_std[ax] * s);
  }
  if (r->column != NULL)
    g_string_append_printf (out, "(per unit: um or mdeg per unit of %s, the least-squares slope "
        "of d against it; resid std about that fit)\n", col);
}

/* ---- plots --------------------------------------------------------------------------------- */

static const double axis_rgb[3][3] = {
  { 0.85, 0.1, 0.1 }, { 0.1, 0.6, 0.1 }, { 0.1, 0.25, 0.9 },
};

gboolean
tp_compare_plot_steps_png (const char *path, const TpCompareStream *measured,
    const TpCompareStream *mechanism, const TpCompareStepReport *r, const char *title,
    GError **error)
{
  Series ms, ks;
  double from, to, margin, scale, big = 0.0, ref = 0.0;
  double *mx, *my, *kx, *ky;
  int nm = 0, nk = 0;
  gboolean rot, ok;
  const char *unit;
  char *y_label;
  TpPlotParams params;

  g_return_val_if_fail (path != NULL && measured != NULL && mechanism != NULL && r != NULL
      && r->n_steps > 0, FALSE);
  rot = is_rotation (r->axis);
  for (int k = 0; k < r->n_steps; k++)
    big = MAX (big, fabs (r->step[k].mech_size));
  /* Fig. 19 shows millimetres; small steps are clearer in µm (mdeg) about the first level. */
  if (big >= 0.1) {
    scale = 1.0;
    unit = rot ? "°" : "mm";
  } else {
    scale = 1000.0;
    unit = rot ? "mdeg" : "µm";
    ref = r->n_steps > 0 ? r->step[0].mech_before : 0.0;
  }
  from = r->step[0].window_from;
  to = r->step[r->n_steps - 1].window_to;
  margin = MAX (to - from, 0.2);
  from -= margin;
  to += margin;
  series_init (&ms, measured, r->axis, r->origin_ns, 0.0);
  series_init (&ks, mechanism, r->axis, r->origin_ns, r->offset_s);
  mx = g_new (double, MAX (ms.n, 1));
  my = g_new (double, MAX (ms.n, 1));
  kx = g_new (double, MAX (ks.n, 1));
  ky = g_new (double, MAX (ks.n, 1));
  for (int i = 0; i < ms.n; i++)
    if (ms.t[i] >= from && ms.t[i] <= to) {
      mx[nm] = ms.t[i];
      my[nm++] = (ms.v[i] - ref) * scale;
    }
  for (int i = 0; i < ks.n; i++)
    if (ks.t[i] >= from && ks.t[i] <= to) {
      kx[nk] = ks.t[i];
      ky[nk++] = (ks.v[i] - ref) * scale;
    }
  y_label = ref != 0.0 ? g_strdup_printf ("%s − %.4f (%s)", tp_axis_name (r->axis), ref,
      unit) : g_strdup_printf ("%s (%s)", tp_axis_name (r->axis), unit);
  {
    const TpPlotSeries series[] = {
      { .x = kx, .y = ky, .n = nk, .rgb = { 0, 0, 0 }, .line_width = 2.0,
        .label = "mechanism" },
      { .x = mx, .y = my, .n = nm, .rgb = { 0.85, 0.1, 0.1 }, .line_width = 1.5,
        .label = "measured" },
    };
    tp_plot_params_init (&params);
    params.title = title;
    params.x_label = "time (s)";
    params.y_label = y_label;
    ok = tp_plot_write_png (path, &params, series, G_N_ELEMENTS (series), error);
  }
  g_free (y_label);
  g_free (mx);
  g_free (my);
  g_free (kx);
  g_free (ky);
  series_clear (&ms);
  series_clear (&ks);
  return ok;
}

gboolean
tp_compare_plot_drift_png (const char *path, const TpCompareAligned *a,
    const TpCompareDriftReport *r, const char *title, GError **error)
{
  int c = -1, n = 0;
  double *x, *y[3], fx[2], fy[3][2], x_scale;
  char *labels[3], *fit_labels[3], *x_label;
  TpPlotParams params;
  TpPlotSeries series[6];
  gboolean ok;

  g_return_val_if_fail (path != NULL && a != NULL && r != NULL, FALSE);
  for (int k = 0; r->column != NULL && k < a->n_extra; k++)
    if (strcmp (a->extra_name[k], r->column) == 0)
      c = k;
  /* without a column: time in hours */
  x_scale = c >= 0 ? 1.0 : 1.0 / 3600.0;
  x = g_new (double, MAX (a->n, 1));
  for (int k = 0; k < 3; k++)
    y[k] = g_new (double, MAX (a->n, 1));
  for (int i = 0; i < a->n; i++) {
    if (isnan (a->t[i]) || (c >= 0 && isnan (a->extra[a->n_extra * i + c])))
      continue;
    x[n] = (c >= 0 ? a->extra[a->n_extra * i + c] : a->t[i]) * x_scale;
    for (int k = 0; k < 3; k++)
      y[k][n] = (a->delta[N_AXES * i + k] - r->delta_first[k]) * 1000.0;
    n++;
  }
  fx[0] = c >= 0 ? r->column_min : r->t_from * x_scale;
  fx[1] = c >= 0 ? r->column_max : r->t_to * x_scale;
  for (int k = 0; k < 3; k++) {
    double per_x = r->slope_column[k] / x_scale, x0 = 0.0, y0 = 0.0;
    /* the fit line through the data's centroid, shifted like the data */
    for (int i = 0; i < n; i++) {
      x0 += x[i];
      y0 += y[k][i];
    }
    x0 /= n;
    y0 /= n;
    fy[k][0] = y0 + per_x * 1000.0 * (fx[0] - x0);
    fy[k][1] = y0 + per_x * 1000.0 * (fx[1] - x0);
    labels[k] = g_strdup_printf ("Δ%s", tp_axis_name ((TpAxis) k));
    fit_labels[k] = g_strdup_printf ("fit: %+.3f µm per %s", per_x * 1000.0,
        c >= 0 ? r->column : "hour");
    series[2 * k] = (TpPlotSeries) { .x = x, .y = y[k], .n = n, .line_width = 1.0,
      .label = labels[k] };
    series[2 * k + 1] = (TpPlotSeries) { .x = fx, .y = fy[k], .n = 2, .line_width = 2.5,
      .label = fit_labels[k] };
    for (int j = 0; j < 3; j++) {
      series[2 * k].rgb[j] = axis_rgb[k][j];
      series[2 * k + 1].rgb[j] = 0.5 * axis_rgb[k][j];
    }
  }
  x_label = c >= 0 ? g_strdup (r->column) : g_strdup ("time (h)");
  tp_plot_params_init (&params);
  params.title = title;
  params.x_label = x_label;
  params.y_label = "deviation from the start, measured − mechanism (µm)";
  ok = tp_plot_write_png (path, &params, series, G_N_ELEMENTS (series), error);
  for (int k = 0; k < 3; k++) {
    g_free (y[k]);
    g_free (labels[k]);
    g_free (fit_labels[k]);
  }
  g_free (x_label);
  g_free (x);
  return ok;
}

gboolean
tp_compare_plot_static_png (const char *path, const TpCompareAligned *a,
    const TpCompareStaticReport *r, const char *title, GError **error)
{
  int n, m = 0;
  double *x, *y[3];
  TpPlotSeries series[3];
  TpPlotParams params;
  static const char *const labels[3] = { "Δx", "Δy", "Δz" };
  gboolean ok;

  g_return_val_if_fail (path != NULL && a != NULL && r != NULL, FALSE);
  n = r->n_samples + r->n_poses;
  x = g_new (double, n);
  for (int k = 0; k < 3; k++)
    y[k] = g_new (double, n);
  /* the poses' pairs side by side, a gap (NaN) between poses */
  for (int p = 0; p < r->n_poses; p++) {
    for (int j = r->pose[p].first; j < r->pose[p].first + r->pose[p].count; j++) {
      x[m] = j;
      for (int k = 0; k < 3; k++)
        y[k][m] = a->delta[N_AXES * j + k] * 1000.0;
      m++;
    }
    x[m] = r->pose[p].first + r->pose[p].count;
    for (int k = 0; k < 3; k++)
      y[k][m] = NAN;
    m++;
  }
  for (int k = 0; k < 3; k++) {
    series[k] = (TpPlotSeries) { .x = x, .y = y[k], .n = m, .line_width = 1.5,
      .label = labels[k] };
    memcpy (series[k].rgb, axis_rgb[k], sizeof series[k].rgb);
  }
  tp_plot_params_init (&params);
  params.title = title;
  params.x_label = "pair (measured sample)";
  params.y_label = "measured − mechanism (µm)";
  ok = tp_plot_write_png (path, &params, series, 3, error);
  for (int k = 0; k < 3; k++)
    g_free (y[k]);
  g_free (x);
  return ok;
}
