/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-steps.c — minimal incremental motion: staircase positions, eqs. 19–23, verdicts, Fig. 18. */
#include <tagpose/tp-steps.h>
#include <tagpose/tp-error.h>
#include <tagpose/tp-fusion.h>
#include <tagpose/tp-plot.h>
#include <tagpose/tp-posecsv.h>
#include "tp-maths.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

gboolean
tp_steps_axis_from_name (const char *name, TpStepsAxis *axis)
{
  return tp_axis_from_name (name, axis);
}

const char *
tp_steps_axis_name (TpStepsAxis axis)
{
  g_return_val_if_fail (axis >= TP_STEPS_AXIS_X && axis <= TP_STEPS_AXIS_RZ, "?");
  return tp_axis_name (axis);
}

gboolean
tp_steps_axis_is_rotation (TpStepsAxis axis)
{
  return axis >= TP_STEPS_AXIS_RX;
}

double
tp_steps_axis_value (const TpPose *pose, TpStepsAxis axis)
{
  double euler[3];

  if (!tp_steps_axis_is_rotation (axis))
    return pose->t[axis];
  tp_pose_to_xyz_euler_deg (pose, NULL, euler);
  return euler[axis - TP_STEPS_AXIS_RX];
}

/* @v moved by whole turns to within 180° of @near. */
static double
unwrap_deg (double v, double near)
{
  return v + 360.0 * round ((near - v) / 360.0);
}

TpStepsSeries *
tp_steps_series_new (const GArray *rows, TpStepsAxis axis, int window)
{
  TpStepsSeries *s;
  TpMovingAverage *mavg;
  gboolean angle = tp_steps_axis_is_rotation (axis);

  g_return_val_if_fail (rows != NULL && window >= 1, NULL);
  s = g_new0 (TpStepsSeries, 1);
  s->value = g_new (double, MAX (rows->len, 1));
  s->mavg = g_new (double, MAX (rows->len, 1));
  s->row = g_new (guint, MAX (rows->len, 1));
  s->n_rows = rows->len;
  s->window = window;
  mavg = tp_mavg_new (window);
  for (guint i = 0; i < rows->len; i++) {
    const TpPoseRow *row = &g_array_index (rows, TpPoseRow, i);
    TpPose avg;
    double v, m;
    if (!row->valid)
      continue;
    v = tp_steps_axis_value (&row->pose, axis);
    tp_mavg_push (mavg, &row->pose, &avg);
    m = tp_steps_axis_value (&avg, axis);
    if (angle) {
      if (s->n > 0)
        v = unwrap_deg (v, s->value[s->n - 1]);
      m = unwrap_deg (m, v);
    }
    s->value[s->n] = v;
    s->mavg[s->n] = m;
    s->row[s->n] = i;
    s->n++;
  }
  tp_mavg_free (mavg);
  return s;
}

void
tp_steps_series_free (TpStepsSeries *s)
{
  if (s == NULL)
    return;
  g_free (s->value);
  g_free (s->mavg);
  g_free (s->row);
  g_free (s);
}

GArray *
tp_steps_plateaus_staircase (const TpStepsSeries *s, int steps, int images, GError **error)
{
  GArray *plateaus;
  int n_positions = 2 * steps + 1, k = 0;

  g_return_val_if_fail (s != NULL, NULL);
  if (steps < 1 || images < 2 || steps > G_MAXINT / 4 || images > G_MAXINT / n_positions) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "a staircase needs at least 1 step and 2 images per position (got %d steps, %d images)",
        steps, images);
    return NULL;
  }
  if (s->n_rows != (guint) (n_positions * images)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "%u rows, but %d steps forward and back with %d images per position make "
        "(2·%d + 1)·%d = %d rows", s->n_rows, steps, images, steps, images,
        n_positions * images);
    return NULL;
  }
  plateaus = g_array_sized_new (FALSE, FALSE, sizeof (TpStepsPlateau), n_positions);
  for (int j = 0; j < n_positions; j++) {
    TpStepsPlateau p = { .first = k, .count = 0, .level = j <= steps ? j : 2 * steps - j };
    while (k < s->n && s->row[k] < (guint) ((j + 1) * images))
      k++;
    p.count = k - p.first;
    if (p.count < 2) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
          "position %d (rows %d..%d) has %d pose(s); at least 2 are needed", j, j * images,
          (j + 1) * images - 1, p.count);
      g_array_unref (plateaus);
      return NULL;
    }
    g_array_append_val (plateaus, p);
  }
  return plateaus;
}

double
tp_steps_noise_estimate (const double *x, int n)
{
  double *d, med, sigma;

  if (n < 3)
    return 0.0;
  d = g_new (double, n - 1);
  for (int k = 0; k < n - 1; k++)
    d[k] = x[k + 1] - x[k];
  med = tp_maths_median (d, n - 1);
  for (int k = 0; k < n - 1; k++)
    d[k] = fabs (d[k] - med);
  sigma = 1.4826 * tp_maths_median (d, n - 1) / G_SQRT2;
  g_free (d);
  return sigma;
}

/* Sum of squared deviations from the mean of samples [a, b), from prefix sums. */
static double
piece_cost (const double *s1, const double *s2, int a, int b)
{
  double sum = s1[b] - s1[a];
  return MAX (0.0, s2[b] - s2[a] - sum * sum / (b - a));
}

GArray *
tp_steps_find_plateaus (const double *x, int n, int min_len, GError **error)
{
  double *s1, *s2, *best, sigma, lo = INFINITY, hi = -INFINITY, penalty;
  int *start, *dies;
  GArray *candidates, *plateaus;
  int n_pieces = 0, origin = 0;

  if (x == NULL || n < 0 || min_len < 2) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "plateau search needs a series and a shortest plateau of at least 2 samples (got %d)",
        min_len);
    return NULL;
  }
  for (int k = 0; k < n; k++) {
    if (!isfinite (x[k])) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "sample %d is not finite", k);
      return NULL;
    }
    lo = MIN (lo, x[k]);
    hi = MAX (hi, x[k]);
  }
  if (n < 3 * min_len || hi == lo) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND,
        "no staircase in %d samples: %s", n, n < 3 * min_len
        ? "too few for 3 plateaus" : "the value never changes");
    return NULL;
  }

  /* Prefix sums about x[0]: the series may sit far from zero (z ~ 73 mm, steps of µm). */
  s1 = g_new0 (double, n + 1);
  s2 = g_new0 (double, n + 1);
  for (int k = 0; k < n; k++) {
    double d = x[k] - x[0];
    s1[k + 1] = s1[k] + d;
    s2[k + 1] = s2[k] + d * d;
  }
  /* A noiseless series (identical frames) still gets a positive scale. */
  sigma = MAX (tp_steps_noise_estimate (x, n), 1e-9 * (hi - lo));
  penalty = 3.0 * log (n) * sigma * sigma;

  /* Optimal partitioning: best[t] = min over starts τ of best[τ] + cost(τ, t) + penalty. PELT
   * drops τ once best[τ] + cost(τ, t) > best[t] for some t: then t beats τ for every end
   * T >= t + min_len, the first end where t may start a piece. */
  best = g_new (double, n + 1);
  start = g_new (int, n + 1);
  dies = g_new (int, n + 1);
  candidates = g_array_new (FALSE, FALSE, sizeof (int));
  best[0] = -penalty;
  for (int t = 0; t <= n; t++)
    dies[t] = G_MAXINT;
  g_array_append_val (candidates, origin);
  for (int t = 1; t <= n; t++) {
    best[t] = INFINITY;
    start[t] = -1;
    for (guint c = 0; c < candidates->len; c++) {
      int tau = g_array_index (candidates, int, c);
      double f;
      if (t - tau < min_len)
        continue;
      f = best[tau] + piece_cost (s1, s2, tau, t) + penalty;
      if (f < best[t]) {
        best[t] = f;
        start[t] = tau;
      }
    }
    for (guint c = 0; c < candidates->len;) {
      int tau = g_array_index (candidates, int, c);
      if (t - tau >= min_len && isfinite (best[t]) && dies[tau] == G_MAXINT
          && best[tau] + piece_cost (s1, s2, tau, t) > best[t])
        dies[tau] = t + min_len;
      if (t >= dies[tau])
        g_array_remove_index_fast (candidates, c);
      else
        c++;
    }
    if (isfinite (best[t]))
      g_array_append_val (candidates, t);
  }

  /* Walk back from the end, then number the pieces front to back. */
  for (int t = n; t > 0; t = start[t])
    n_pieces++;
  plateaus = g_array_sized_new (FALSE, FALSE, sizeof (TpStepsPlateau), n_pieces);
  g_array_set_size (plateaus, n_pieces);
  for (int t = n, j = n_pieces - 1; t > 0; t = start[t], j--) {
    TpStepsPlateau *p = &g_array_index (plateaus, TpStepsPlateau, j);
    p->first = start[t];
    p->count = t - start[t];
  }
  for (int j = 0; j < n_pieces; j++) {
    TpStepsPlateau *p = &g_array_index (plateaus, TpStepsPlateau, j);
    if (j == 0) {
      p->level = 0;
    } else {
      const TpStepsPlateau *q = p - 1;
      double rise = (s1[p->first + p->count] - s1[p->first]) / p->count
          - (s1[q->first + q->count] - s1[q->first]) / q->count;
      p->level = q->level + (rise >= 0 ? 1 : -1);
    }
  }
  g_array_unref (candidates);
  g_free (dies);
  g_free (start);
  g_free (best);
  g_free (s1);
  g_free (s2);
  if (n_pieces < 3) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_NOT_FOUND,
        "found %d plateau(s) in %d samples: no staircase (noise %g)", n_pieces, n, sigma);
    g_array_unref (plateaus);
    return NULL;
  }
  return plateaus;
}

/* Mean and sample standard deviation (1/(m-1)) of @v[0..m), m >= 2. */
static void
mean_and_deviation (const double *v, int m, double *mean, double *dev)
{
  double sum = 0.0, sq = 0.0;
  for (int k = 0; k < m; k++)
    sum += v[k];
  *mean = sum / m;
  for (int k = 0; k < m; k++)
    sq += (v[k] - *mean) * (v[k] - *mean);
  *dev = sqrt (sq / (m - 1));
}

static gboolean
check_plateaus (int n, const TpStepsPlateau *p, int n_p, GError **error)
{
  if (p == NULL || n_p < 3) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "a staircase needs at least 3 positions (got %d)", p ? n_p : 0);
    return FALSE;
  }
  for (int j = 0; j < n_p; j++) {
    int end_before = j > 0 ? p[j - 1].first + p[j - 1].count : 0;
    if (p[j].count < 2 || p[j].first < end_before || p[j].count > n - p[j].first) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
          "position %d (samples %d, count %d) is not a run of at least 2 samples inside "
          "0..%d after the one before", j, p[j].first, p[j].count, n - 1);
      return FALSE;
    }
  }
  return TRUE;
}

TpStepsResult *
tp_steps_evaluate (const double *x, const double *mavg, int n, int window,
    const TpStepsPlateau *p, int n_p, double step, GError **error)
{
  TpStepsResult *r;
  double sum = 0.0, sq = 0.0, level_mean = 0.0, value_mean = 0.0, cov = 0.0;

  if (x == NULL || n < 0 || window < 1 || !(step > 0.0) || !isfinite (step)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "evaluation needs samples, a window >= 1 and a step > 0 (got window %d, step %g)",
        window, step);
    return NULL;
  }
  if (!check_plateaus (n, p, n_p, error))
    return NULL;

  r = g_new0 (TpStepsResult, 1);
  r->n_positions = n_p;
  r->n_steps = n_p - 1;
  r->step = step;
  r->window = window;
  r->mean = g_new (double, n_p);
  r->noise = g_new (double, n_p);
  r->mavg_noise = g_new (double, n_p);
  r->count = g_new (int, n_p);
  r->step_size = g_new (double, n_p - 1);

  r->n_max = -1.0;
  r->mavg_n_max = -1.0;
  for (int j = 0; j < n_p; j++) {
    int settled = p[j].count - (window - 1);   /* samples whose window is all in position j */
    double unused;
    mean_and_deviation (x + p[j].first, p[j].count, &r->mean[j], &r->noise[j]);
    r->count[j] = p[j].count;
    if (r->noise[j] > r->n_max) {
      r->n_max = r->noise[j];
      r->n_max_position = j;
    }
    r->mavg_noise[j] = NAN;
    if (mavg != NULL && settled >= 2)
      mean_and_deviation (mavg + p[j].first + window - 1, settled, &unused, &r->mavg_noise[j]);
    if (r->mavg_noise[j] > r->mavg_n_max)
      r->mavg_n_max = r->mavg_noise[j];
  }
  /* one unsettled position leaves MAVG(N) undefined */
  for (int j = 0; j < n_p; j++)
    if (isnan (r->mavg_noise[j]))
      r->mavg_n_max = NAN;

  for (int i = 1; i < n_p; i++) {
    r->step_size[i - 1] = r->mean[i] - r->mean[i - 1];      /* eq. (23) */
    sum += fabs (r->step_size[i - 1]);
  }
  r->s_mean = sum / r->n_steps;                              /* eq. (22) */
  r->delta = (r->s_mean - step) / step;                      /* eq. (19) */
  for (int i = 0; i < r->n_steps; i++)
    sq += (fabs (r->step_size[i]) - r->s_mean) * (fabs (r->step_size[i]) - r->s_mean);
  r->s_std = sqrt (sq / (r->n_steps - 1));                   /* eq. (20) */

  /* The target line: the staircase shape fitted to the means by its offset and direction. */
  for (int j = 0; j < n_p; j++) {
    level_mean += (double) p[j].level / n_p;
    value_mean += r->mean[j] / n_p;
  }
  for (int j = 0; j < n_p; j++)
    cov += (p[j].level - level_mean) * (r->mean[j] - value_mean);
  r->direction = cov >= 0.0 ? 1.0 : -1.0;
  r->offset = value_mean - r->direction * step * level_mean;
  return r;
}

void
tp_steps_result_free (TpStepsResult *r)
{
  if (r == NULL)
    return;
  g_free (r->mean);
  g_free (r->noise);
  g_free (r->mavg_noise);
  g_free (r->count);
  g_free (r->step_size);
  g_free (r);
}

void
tp_steps_limits_init (TpStepsLimits *l)
{
  l->delta = 0.20;
  l->s_std = 0.25;
  l->n_max = 0.25;
}

gboolean
tp_steps_judge (const TpStepsResult *r, const TpStepsLimits *l, TpStepsVerdict *v)
{
  v->delta_ok = fabs (r->delta) <= l->delta;
  v->s_std_ok = r->s_std <= l->s_std * r->step;
  v->n_max_ok = r->n_max <= l->n_max * r->step;
  v->passed = v->delta_ok && v->s_std_ok && v->n_max_ok;
  return v->passed;
}

gboolean
tp_steps_plot_png (const char *path, const TpStepsSeries *s, const TpStepsPlateau *p, int n_p,
    const TpStepsResult *r, TpStepsAxis axis, double scale, const char *unit,
    const char *title, GError **error)
{
  double *index, *raw, *avg, *target_x, *target_y;
  char *mavg_label, *y_label;
  TpPlotParams params;
  gboolean ok;

  if (!check_plateaus (s->n, p, n_p, error))
    return FALSE;
  index = g_new (double, s->n);
  raw = g_new (double, s->n);
  avg = g_new (double, s->n);
  target_x = g_new (double, 2 * n_p);
  target_y = g_new (double, 2 * n_p);
  mavg_label = g_strdup_printf ("MAVG(%d)", s->window);
  y_label = g_strdup_printf ("%s − %s₀ (%s)", tp_steps_axis_name (axis),
      tp_steps_axis_name (axis), unit);
  for (int k = 0; k < s->n; k++) {
    index[k] = s->row[k];
    raw[k] = (s->value[k] - r->offset) * scale;
    avg[k] = (s->mavg[k] - r->offset) * scale;
  }
  /* The target as a step function: each level from half a row before its first row to half a
   * row after its last. */
  for (int j = 0; j < n_p; j++) {
    target_x[2 * j] = s->row[p[j].first] - 0.5;
    target_x[2 * j + 1] = s->row[p[j].first + p[j].count - 1] + 0.5;
    target_y[2 * j] = target_y[2 * j + 1] = r->direction * r->step * p[j].level * scale;
  }
  {
    /* drawn in this order: the target under the measurements, as in the paper */
    const TpPlotSeries series[] = {
      { .x = target_x, .y = target_y, .n = 2 * n_p, .rgb = { 0, 0, 0 }, .line_width = 2.0,
        .label = "target" },
      { .x = index, .y = raw, .n = s->n, .rgb = { 0.85, 0.1, 0.1 }, .line_width = 1.0,
        .label = "raw" },
      { .x = index, .y = avg, .n = s->n, .rgb = { 0.1, 0.25, 0.9 }, .line_width = 1.5,
        .label = mavg_label },
    };
    tp_plot_params_init (&params);
    params.title = title;
    params.x_label = "measurement (row of the pose table)";
    params.y_label = y_label;
    ok = tp_plot_write_png (path, &params, series, G_N_ELEMENTS (series), error);
  }
  g_free (y_label);
  g_free (mavg_label);
  g_free (index);
  g_free (raw);
  g_free (avg);
  g_free (target_x);
  g_free (target_y);
  return ok;
}
